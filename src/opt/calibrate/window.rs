//! The force balance's windows and the pack's samples, with their residuals.

use super::prepare::Prepared;
use super::{MIN_SPEED_MPS, Values};
use crate::model::Car;

/// The integrals of one force-balance window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    /// ∫F_t v dt at drivetrain factor 1, J.
    pub tractive_work_j: f64,
    /// ½(v₁² − v₀²), m²/s².
    pub half_dv2: f64,
    /// Height gained, ∫sin θ v dt, m (the grade at each sample's position: a position error
    /// moves it by the change of grade, not by the grade).
    pub rise_m: f64,
    /// ∫cos θ v dt, m.
    pub rolling_m: f64,
    /// ∫(v − v_w)|v − v_w| v dt, m³/s².
    pub aero_m3ps2: f64,
    /// ∫v dt, m.
    pub distance_m: f64,
    /// Mean speed, m/s.
    pub mean_speed_mps: f64,
}

/// Cuts a prepared log into force-balance windows of about `window_s`.
pub fn windows(p: &Prepared, window_s: f64, wind_mps: f64) -> Vec<Window> {
    let (t, v) = (&p.log.time_s, &p.log.speed_mps);
    let ok = |i: usize| v[i] >= MIN_SPEED_MPS && !p.long_drive_off[i];
    let mut out = Vec::new();
    let mut start = None::<usize>;
    let n = t.len();
    for i in 0..n {
        if !ok(i) {
            start = None;
            continue;
        }
        let s = *start.get_or_insert(i);
        if t[i] - t[s] >= window_s {
            let mut w = Window::default();
            for k in s..i {
                let h = t[k + 1] - t[k];
                let f = |j: usize| {
                    let rel = v[j] - wind_mps;
                    (
                        p.unit_force_n[j] * v[j],
                        p.pos.cos_grade[j] * v[j],
                        rel * rel.abs() * v[j],
                        p.sin_grade[j] * v[j],
                    )
                };
                let (a, b) = (f(k), f(k + 1));
                w.tractive_work_j += 0.5 * (a.0 + b.0) * h;
                w.rolling_m += 0.5 * (a.1 + b.1) * h;
                w.aero_m3ps2 += 0.5 * (a.2 + b.2) * h;
                w.rise_m += 0.5 * (a.3 + b.3) * h;
                w.distance_m += 0.5 * (v[k] + v[k + 1]) * h;
            }
            let (mut lo, mut hi) = (s, i);
            while lo > 0 && ok(lo - 1) {
                lo -= 1;
            }
            while hi + 1 < n && ok(hi + 1) {
                hi += 1;
            }
            w.half_dv2 = 0.5 * (end_v2(t, v, i, lo, hi) - end_v2(t, v, s, lo, hi));
            w.mean_speed_mps = w.distance_m / (t[i] - t[s]);
            out.push(w);
            start = Some(i);
        }
    }
    out
}

/// Half-width of the mean that takes a window's end speeds, s.
pub const END_MEAN_S: f64 = 0.5;

/// v² at sample `i` from a straight line fitted to the speeds within ±[`END_MEAN_S`] of it and
/// inside samples `lo..=hi` (speed noise enters the kinetic energy only at a window's ends; the
/// line is unbiased for a speed that changes steadily).
fn end_v2(t: &[f64], v: &[f64], i: usize, lo: usize, hi: usize) -> f64 {
    let (mut a, mut b) = (i, i);
    while a > lo && t[i] - t[a - 1] <= END_MEAN_S {
        a -= 1;
    }
    while b < hi && t[b + 1] - t[i] <= END_MEAN_S {
        b += 1;
    }
    let k = (b - a + 1) as f64;
    let mt = t[a..=b].iter().sum::<f64>() / k;
    let mv = v[a..=b].iter().sum::<f64>() / k;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for j in a..=b {
        sxy += (t[j] - mt) * (v[j] - mv);
        sxx += (t[j] - mt) * (t[j] - mt);
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let vi = mv + slope * (t[i] - mt);
    vi * vi
}

/// Constants of the force balance that are not fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadConstants {
    /// Air density, kg/m³.
    pub air_density_kgpm3: f64,
    /// g, m/s².
    pub gravity_mps2: f64,
    /// Rotating inertia over r², kg (added to the mass).
    pub rotating_mass_kg: f64,
}

impl RoadConstants {
    /// The car's constants.
    pub fn of(car: &Car) -> Self {
        let b = &car.body;
        RoadConstants {
            air_density_kgpm3: car.env.air_density_kgpm3,
            gravity_mps2: car.env.gravity_mps2,
            rotating_mass_kg: b.rotating_inertia_kgm2 / (b.wheel_radius_m * b.wheel_radius_m),
        }
    }
}

/// The residual of a window, N, and its derivatives by C_d·A, C_rr, mass and drivetrain factor.
pub fn window_residual(w: &Window, v: &Values, k: &RoadConstants) -> (f64, [f64; 4]) {
    let g = k.gravity_mps2;
    let m_eff = v.mass_kg + k.rotating_mass_kg;
    let aero = 0.5 * k.air_density_kgpm3 * w.aero_m3ps2;
    let r = (v.drivetrain_factor * w.tractive_work_j
        - m_eff * w.half_dv2
        - v.mass_kg * g * w.rise_m
        - v.crr * v.mass_kg * g * w.rolling_m
        - v.cda_m2 * aero)
        / w.distance_m;
    let d = [
        -aero / w.distance_m,
        -v.mass_kg * g * w.rolling_m / w.distance_m,
        -(w.half_dv2 + g * w.rise_m + v.crr * g * w.rolling_m) / w.distance_m,
        w.tractive_work_j / w.distance_m,
    ];
    (r, d)
}

/// One pack sample: the current, the charge drawn so far and the voltage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackSample {
    /// Battery current, A.
    pub current_a: f64,
    /// Charge drawn since the start of the log, C.
    pub charge_c: f64,
    /// Logged terminal voltage, V.
    pub voltage_v: f64,
}

/// The pack samples of a prepared log (empty without a voltage column).
pub fn pack_samples(p: &Prepared) -> Vec<PackSample> {
    let Some(vb) = &p.log.battery_voltage_v else {
        return Vec::new();
    };
    let t = &p.log.time_s;
    let i = &p.battery_current_a;
    let mut q = 0.0;
    let mut out = Vec::with_capacity(t.len());
    for k in 0..t.len() {
        if k > 0 {
            q += 0.5 * (i[k] + i[k - 1]) * (t[k] - t[k - 1]);
        }
        out.push(PackSample {
            current_a: i[k],
            charge_c: q,
            voltage_v: vb[k],
        });
    }
    out
}

/// The modelled terminal voltage of a pack sample, V.
pub fn pack_voltage_v(car: &Car, soc0: f64, s: &PackSample, v: &Values) -> f64 {
    let b = &car.battery;
    let soc = soc0 - s.charge_c / (3600.0 * b.pack_capacity_ah(v.cell_capacity_ah));
    let pack = b.pack_at(soc.clamp(0.0, 1.0));
    let r_cells = pack.resistance_ohm - b.extra_resistance_ohm;
    pack.ocv_v - s.current_a * (v.cell_resistance_factor * r_cells + b.extra_resistance_ohm)
}
