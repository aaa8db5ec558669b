//! Replay: the (calibrated) car driven with a log's motor current and gears, to compare its
//! speed, battery current, voltage, lap times and energy with the log's.
//!
//! The replay integrates `m_eff dv/dt = η_f F_t(I_m, n) − F_aero − F_roll − F_grade` in steps of
//! at most [`MAX_STEP_S`] with the motor current interpolated between samples. Brakes are not
//! logged: where the log has its drive off for more than a second (where the driver may brake),
//! the replay takes the logged speed. The battery current follows from the controller's power
//! balance and the calibrated pack (`V_b I_b η = V_m I_m`), the SOC from its coulomb count.

use super::position::line_crossings;
use super::{Prepared, Subject, Values};
use crate::model::controller::BatteryCurrentModel;
use crate::model::motor::RPM_TO_RAD_PER_S;

/// Longest stretch past the log's end over which a last lap is extrapolated, s.
pub const EXTRAPOLATE_S: f64 = 5.0;

/// Longest integration step, s.
pub const MAX_STEP_S: f64 = 0.05;

/// A replayed log, sample by sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Replay {
    /// Speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Distance, m (same origin as the log's positions).
    pub distance_m: Vec<f64>,
    /// Battery current, A.
    pub battery_current_a: Vec<f64>,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: Vec<f64>,
    /// Battery energy out over the log, W·h.
    pub energy_wh: f64,
    /// The log's own battery energy (offset removed; with the modelled voltage if none is
    /// logged), W·h.
    pub log_energy_wh: f64,
    /// Lap times of the replay (complete laps), s.
    pub lap_times_s: Vec<f64>,
    /// Lap times of the log, s.
    pub log_lap_times_s: Vec<f64>,
}

fn lap_times(crossings: &[f64]) -> Vec<f64> {
    crossings.windows(2).map(|w| w[1] - w[0]).collect()
}

/// Replays a prepared log with the values `v`, from SOC `soc0`.
pub fn replay(s: &Subject, p: &Prepared, v: &Values, soc0: f64) -> Replay {
    let car = s.car;
    let env = &car.env;
    let b = &car.battery;
    let (t, vlog) = (&p.log.time_s, &p.log.speed_mps);
    let n = t.len();
    let m_eff = v.mass_kg
        + car.body.rotating_inertia_kgm2 / (car.body.wheel_radius_m * car.body.wheel_radius_m);
    let g = env.gravity_mps2;
    let aero_k = 0.5 * env.air_density_kgpm3 * v.cda_m2;
    let capacity_c = 3600.0 * b.pack_capacity_ah(v.cell_capacity_ah);
    let mut out = Replay::default();
    let (mut speed, mut dist, mut soc) = (vlog[0], p.pos.distance_m[0], soc0);
    let mut log_energy_j = 0.0;
    let electrical = |im: f64, rpm: f64, soc: f64| -> (f64, f64) {
        let pack = b.pack_at(soc.clamp(0.0, 1.0));
        let r = v.cell_resistance_factor * (pack.resistance_ohm - b.extra_resistance_ohm)
            + b.extra_resistance_ohm;
        let pack = crate::model::battery::PackState {
            ocv_v: pack.ocv_v,
            resistance_ohm: r,
        };
        if im <= 0.0 {
            return (0.0, pack.ocv_v);
        }
        let ib = match car.controller.model {
            BatteryCurrentModel::EqualsDemand => im,
            BatteryCurrentModel::PowerBalance => {
                let vm = car.motor.voltage_v(im, rpm * RPM_TO_RAD_PER_S);
                pack.current_for_power_a(vm * im / car.controller.efficiency)
            }
        };
        (ib, pack.terminal_voltage_v(ib))
    };
    for i in 0..n {
        let gear = p.gear[i];
        let rpm = speed * car.gears.rpm_per_mps[gear];
        let (ib, vb) = electrical(p.motor_current_a[i], rpm, soc);
        out.speed_mps.push(speed);
        out.distance_m.push(dist);
        out.battery_current_a.push(ib);
        out.battery_voltage_v.push(vb);
        if i + 1 == n {
            break;
        }
        let h_all = t[i + 1] - t[i];
        let vl = p
            .log
            .battery_voltage_v
            .as_ref()
            .map(|x| 0.5 * (x[i] + x[i + 1]))
            .unwrap_or(vb);
        log_energy_j += vl * 0.5 * (p.battery_current_a[i] + p.battery_current_a[i + 1]) * h_all;
        if p.long_drive_off[i] && p.long_drive_off[i + 1] {
            dist += 0.5 * (vlog[i] + vlog[i + 1]) * h_all;
            speed = vlog[i + 1];
            continue;
        }
        let steps = (h_all / MAX_STEP_S).ceil().max(1.0) as usize;
        let h = h_all / steps as f64;
        for k in 0..steps {
            let f = (k as f64 + 0.5) / steps as f64;
            let im = p.motor_current_a[i] + f * (p.motor_current_a[i + 1] - p.motor_current_a[i]);
            let rpm = speed * car.gears.rpm_per_mps[gear];
            let torque = if im > 0.0 {
                car.motor.torque_nm(im, rpm).max(0.0)
            } else {
                0.0
            };
            let tractive = v.drivetrain_factor * torque * car.gears.force_per_nm[gear];
            let sin = p.sin_grade[i];
            let cos = (1.0 - sin * sin).sqrt();
            let rel = speed - env.wind_speed_mps;
            let load = aero_k * rel * rel.abs() + v.crr * v.mass_kg * g * cos + v.mass_kg * g * sin;
            let net = tractive - load;
            let a = if speed > 0.0 || net > 0.0 {
                net / m_eff
            } else {
                0.0
            };
            let v1 = (speed + a * h).max(0.0);
            dist += 0.5 * (speed + v1) * h;
            let (ib, vb) = electrical(im, rpm, soc);
            out.energy_wh += vb * ib * h / 3600.0;
            soc -= ib * h / capacity_c;
            speed = v1;
        }
    }
    out.log_energy_wh = log_energy_j / 3600.0;
    let lap = s.track.length_m;
    let mut crossings = line_crossings(t, &out.distance_m, lap);
    let log_crossings = line_crossings(t, &p.pos.distance_m, lap);
    // A lap the log completes and the replay is short of at the log's end by less than
    // EXTRAPOLATE_S of driving is timed at the replay's final speed.
    if crossings.len() + 1 == log_crossings.len() && speed > 0.0 {
        let (d_end, t_end) = (dist, t[n - 1]);
        let next = lap * ((d_end / lap).floor() + 1.0);
        let dt = (next - d_end) / speed;
        if dt <= EXTRAPOLATE_S {
            crossings.push(t_end + dt);
        }
    }
    out.lap_times_s = lap_times(&crossings);
    out.log_lap_times_s = lap_times(&log_crossings);
    out
}
