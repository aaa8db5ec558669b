//! The car as the bound sees it: every constant is the most favourable value that any strategy
//! can meet in the simulator, so that each limit it imposes is implied by the simulator's own.
//!
//! Derivations (the numbers refer to the relaxations listed in [`super`]):
//!
//! - **Motor torque per ampere (R3).** On the map's nodes with `0 < I ≤ I_max`,
//!   `k_T = max T(I, n) / I`. Bilinear interpolation is linear along each axis, so between nodes
//!   `T/I` is monotone in `I` (a ratio of affine functions) and linear in `n`: the maximum over
//!   the whole map is at a node, provided `T(0, n) ≤ 0` (checked). So `T ≤ k_T I_m` wherever the
//!   simulator can be. For `T = K_t (I − I₀)` this is `K_t (1 − I₀/I_max)`: the friction current
//!   is charged at the rate it costs when the motor is pulsed at its largest current — the
//!   convex envelope of `I(T)` over a pulse-and-glide.
//! - **Affine torque bound (R3).** `a` the largest slope of `T` in `I` between the map's current
//!   nodes (at least `k_T`), `I₀ = min (I − T/a)` over the nodes and the points at `I_max`: the
//!   difference `T − a (I − I₀)` is bilinear on each cell, so it is at most 0 everywhere. A
//!   motor giving torque `T > 0` draws `I_m ≥ T/a + I₀`.
//! - **Motor power (R3, R4).** `P_m = V_m I_m = K_e ω I_m + R_a I_m²` with `I_m ≥ T/k_T`, and at
//!   the wheel `F v = η_g T ω`, `F = T G η_g / r_w`, so
//!   `P_m ≥ F v · K_e/(k_T η_g) + R_a F² / (k_T G η_g / r_w)²`. Each term is minimised over the
//!   gears separately: the first by the best gear efficiency, the second by the largest
//!   `G η_g / r_w` (the lowest gear). The PWM controller's balance `V_b I_b η_c = V_m I_m` gives
//!   the battery power; in the paper's `equals_demand` mode `V_m = V_b` and
//!   `K_e ω + R_a I_m ≤ V_b` (the controller's voltage limit) give the same bound with `η_c = 1`.
//! - **Battery (R5).** Over the allowed SOC range `[reserve, initial]` the open-circuit voltage
//!   is at most `V̂ = max V_oc` and the resistance at least `R_min`. The battery current is at
//!   most the effective cap `min(cap, (V̂ − V_cut)/R_min, V̂/(2 R_min))` (the strategy's cap,
//!   the cut-off voltage, the controller's clamp at the maximum-power current), and the terminal
//!   power at most `V̂ I_cap − R_min I_cap²`.
//! - **Chemical energy (R5).** With `V_oc(SOC)` replaced by its running maximum from the reserve
//!   up (non-decreasing, never below `V_oc`), the OCV integral
//!   `Φ̂(Q) = C ∫_{SOC₀ − Q/C}^{SOC₀} V̂_oc dσ` is concave in the charge `Q` drawn and bounds
//!   `∫ V_oc I dt = E_terminal + ∫ R I² dt` from above. Its tangents are linear constraints.
//! - **Breaker (R6).** Each node obeys `τ_j θ_j' = w_j k² − θ_j` with the current held over a
//!   step, so over any interval `τ_j Δθ_j = w_j ∫k² dt − ∫θ_j dt` exactly; `k = I/(N_p I_rated)`.
//!   Between attacks the nodes cool by `e^{−rest/τ_j}`.

use super::{BoundError, BoundSettings};
use crate::model::Car;
use crate::model::controller::BatteryCurrentModel;

/// The relaxed car: constants of the bound, SI units.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RelaxedCar {
    /// Mass with driver, kg (gravity and rolling resistance).
    pub mass_kg: f64,
    /// Effective mass including the rotating inertia, kg (kinetic energy).
    pub effective_mass_kg: f64,
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Aerodynamic coefficient `k = ½ ρ C_d A`, N/(m/s)².
    pub drag_n_per_mps2: f64,
    /// Wind along the direction of travel, m/s (positive = tail wind).
    pub wind_speed_mps: f64,
    /// Rolling-resistance coefficient.
    pub rolling_resistance: f64,
    /// Largest motor current the controller and the driver allow, A.
    pub max_motor_current_a: f64,
    /// Largest torque per motor ampere on the map, `k_T`, N·m/A.
    pub torque_per_amp_nm_per_a: f64,
    /// Largest motor torque at currents up to the limit, N·m.
    pub max_motor_torque_nm: f64,
    /// Largest wheel force per N·m of motor torque over the gears (lowest gear), N/(N·m).
    pub best_force_per_nm: f64,
    /// Best gear efficiency (chain × hub).
    pub best_gear_efficiency: f64,
    /// Largest tractive force at the wheel, N.
    pub max_tractive_force_n: f64,
    /// Controller efficiency used in the power balance (1 in `equals_demand` mode).
    pub controller_efficiency: f64,
    /// Battery energy per joule of wheel work, lower bound: `K_e / (k_T η_g η_c)`.
    pub battery_j_per_wheel_j: f64,
    /// Copper loss coefficient at the wheel, `R_a / (k_T G η_g / r_w)²`, W/N².
    pub copper_w_per_n2: f64,
    /// Slope `a` of the affine torque bound `T ≤ a (I − I₀)`, N·m/A.
    pub torque_slope_nm_per_a: f64,
    /// Friction current `I₀` of the affine torque bound, A.
    pub friction_current_a: f64,
    /// Armature resistance `R_a`, Ω.
    pub armature_resistance_ohm: f64,
    /// Every gear of the hub, in the car's order (R4): each term of the loss at the gear that
    /// does the work.
    pub gears: Vec<RelaxedGear>,
    /// Copper loss at the duty limit per `(F v / V_b)²`, `R_a K_e² / (k_T² η_g² η_c)`, W·V²/W².
    pub duty_copper_v2_per_w: f64,
    /// Largest pack open-circuit voltage over the SOC range, V.
    pub ocv_max_v: f64,
    /// Smallest pack resistance over the SOC range, Ω.
    pub resistance_min_ohm: f64,
    /// Effective battery-current cap, A.
    pub battery_current_cap_a: f64,
    /// Largest battery terminal power, W.
    pub battery_power_max_w: f64,
    /// Pack capacity, C.
    pub capacity_c: f64,
    /// SOC at the start of the first attack.
    pub initial_soc: f64,
    /// SOC the race must end above.
    pub soc_reserve: f64,
    /// Charge available between the initial and the reserve SOC, C.
    pub charge_available_c: f64,
    /// OCV integral over the allowed SOC range: the terminal energy no race can exceed, J.
    pub energy_available_j: f64,
    /// Breakpoints `(soc, V̂_oc)` of the non-decreasing OCV envelope, SOC ascending.
    pub ocv_envelope: Vec<(f64, f64)>,
    /// Breakpoints `(soc, R)` of the pack resistance over the SOC range, SOC ascending.
    pub resistance_nodes: Vec<(f64, f64)>,
    /// Terminal voltage the battery current never takes the pack below: the cut-off (below it
    /// the lap ends), or the controller's low-voltage cutback when that is higher, V.
    pub cutoff_voltage_v: f64,
    /// The battery-current cap of the settings, A.
    pub current_cap_setting_a: f64,
    /// `(N_p I_rated)²`: battery amperes squared per unit of the breaker's `k²`, A².
    pub breaker_string_a2: f64,
    /// Largest heat `θ₁ + θ₂` a counted race reaches: the margin × `k_u²`, in units of `k²`.
    pub max_breaker_heat_k2: f64,
    /// Share `a` of the heating on the fast node.
    pub breaker_fast_share: f64,
    /// Time constants `(τ₁, τ₂)` of the fast and the slow node, s.
    pub breaker_time_constants_s: (f64, f64),
    /// Node heats `(θ₁, θ₂)` at the start of the first attack, units of `k²`.
    pub breaker_initial: (f64, f64),
    /// Factors `(e^{−rest/τ₁}, e^{−rest/τ₂})` by which the nodes cool between attacks.
    pub breaker_rest_decay: (f64, f64),
    /// Brake deceleration the simulator's driver uses above the cornering envelope, m/s².
    pub brake_decel_mps2: f64,
    /// Time in which the brakes close a speed excess, s.
    pub brake_response_s: f64,
    /// Largest battery current without tractive force, A.
    pub off_current_a: f64,
}

impl RelaxedCar {
    /// Derives the relaxed constants of `car` under `settings`.
    pub fn new(car: &Car, settings: &BoundSettings) -> Result<Self, BoundError> {
        let p = &car.params;
        let i_max = car
            .controller
            .motor_current_rating_a
            .min(car.driver.max_current_a);
        let (k_t, t_max) = torque_bounds(car, i_max)?;
        let (slope, i0) = torque_affine(car, i_max, k_t);
        let eta_g = car.gears.efficiency.iter().copied().fold(0.0, f64::max);
        let fpn = car.gears.force_per_nm.iter().copied().fold(0.0, f64::max);
        if !(eta_g > 0.0 && fpn > 0.0) {
            return Err(BoundError::Car("the drivetrain transmits no force".into()));
        }
        let eta_c = match car.controller.model {
            BatteryCurrentModel::PowerBalance => car.controller.efficiency,
            BatteryCurrentModel::EqualsDemand => 1.0,
        };
        let ke = car.motor.back_emf_vs_per_rad;
        let ra = car.motor.armature_resistance_ohm;
        let gears: Vec<RelaxedGear> = (0..car.gears.efficiency.len())
            .map(|g| {
                let eta = car.gears.efficiency[g];
                let fpn_g = car.gears.force_per_nm[g];
                let omega_per_mps =
                    car.gears.rpm_per_mps[g] * crate::model::motor::RPM_TO_RAD_PER_S;
                RelaxedGear {
                    efficiency: eta,
                    emf_j_per_wheel_j: ke / (slope * eta * eta_c),
                    battery_j_per_wheel_j: ke / (k_t * eta * eta_c),
                    copper_w_per_n2: ra / (k_t * fpn_g).powi(2),
                    force_per_nm: fpn_g,
                    friction_j_per_m: ke * i0 * omega_per_mps / eta_c,
                    back_emf_v_per_mps: ke * omega_per_mps,
                }
            })
            .collect();
        let (soc0, soc_r) = (settings.initial_soc, settings.soc_reserve);
        let bat = &car.battery;
        let ocv_nodes = nodes_in(bat.cell_ocv_v.axis().points(), soc_r, soc0);
        let r_nodes = nodes_in(bat.cell_resistance_ohm.axis().points(), soc_r, soc0);
        let ocv_max_v = ocv_nodes
            .iter()
            .map(|&s| bat.pack_at(s).ocv_v)
            .fold(f64::NEG_INFINITY, f64::max);
        let resistance_min_ohm = r_nodes
            .iter()
            .map(|&s| bat.pack_at(s).resistance_ohm)
            .fold(f64::INFINITY, f64::min);
        // The cutback holds every step's current to (V_oc − V_cb)/R at the step's SOC.
        let cutoff_v = car
            .controller
            .undervoltage_limit_v
            .map_or(bat.cutoff_voltage_v, |v| v.max(bat.cutoff_voltage_v));
        let cap = effective_cap(
            settings.battery_current_cap_a,
            ocv_max_v,
            resistance_min_ohm,
            cutoff_v,
        );
        let capacity_c = bat.pack_capacity_ah(p.cell_capacity_ah) * 3600.0;

        // Running maximum of the pack OCV from the reserve up.
        let mut ocv_envelope: Vec<(f64, f64)> = Vec::with_capacity(ocv_nodes.len());
        let mut run = f64::NEG_INFINITY;
        for &s in &ocv_nodes {
            run = run.max(bat.pack_at(s).ocv_v);
            ocv_envelope.push((s, run));
        }
        let energy_available_j = capacity_c
            * ocv_nodes
                .windows(2)
                .map(|w| 0.5 * (bat.pack_at(w[0]).ocv_v + bat.pack_at(w[1]).ocv_v) * (w[1] - w[0]))
                .sum::<f64>();

        let b = &car.breaker;
        let np = bat.strings_in_parallel as f64;
        let string_a2 = (np * b.rated_current_a).powi(2);
        let st = settings.initial_breaker;
        Ok(Self {
            mass_kg: p.mass_kg,
            effective_mass_kg: car.body.effective_mass_kg(p.mass_kg),
            gravity_mps2: car.env.gravity_mps2,
            drag_n_per_mps2: 0.5 * car.env.air_density_kgpm3 * p.drag_area_m2,
            wind_speed_mps: car.env.wind_speed_mps,
            rolling_resistance: p.rolling_resistance,
            max_motor_current_a: i_max,
            torque_per_amp_nm_per_a: k_t,
            max_motor_torque_nm: t_max,
            best_force_per_nm: fpn,
            best_gear_efficiency: eta_g,
            max_tractive_force_n: t_max * fpn,
            controller_efficiency: eta_c,
            battery_j_per_wheel_j: ke / (k_t * eta_g * eta_c),
            copper_w_per_n2: ra / (k_t * fpn).powi(2),
            torque_slope_nm_per_a: slope,
            friction_current_a: i0,
            armature_resistance_ohm: ra,
            gears,
            duty_copper_v2_per_w: ra * ke * ke / (k_t * k_t * eta_g * eta_g * eta_c),
            ocv_max_v,
            resistance_min_ohm,
            battery_current_cap_a: cap,
            battery_power_max_w: ocv_max_v * cap - resistance_min_ohm * cap * cap,
            capacity_c,
            initial_soc: soc0,
            soc_reserve: soc_r,
            charge_available_c: capacity_c * (soc0 - soc_r),
            energy_available_j,
            ocv_envelope,
            resistance_nodes: r_nodes
                .iter()
                .map(|&s| (s, bat.pack_at(s).resistance_ohm))
                .collect(),
            cutoff_voltage_v: cutoff_v,
            current_cap_setting_a: settings.battery_current_cap_a,
            breaker_string_a2: string_a2,
            max_breaker_heat_k2: settings.breaker_heat_margin * b.trip_threshold(),
            breaker_fast_share: b.fast_share,
            breaker_time_constants_s: (b.fast_time_constant_s, b.slow_time_constant_s),
            breaker_initial: (st.fast, st.slow),
            breaker_rest_decay: (
                (-settings.rest_s / b.fast_time_constant_s).exp(),
                (-settings.rest_s / b.slow_time_constant_s).exp(),
            ),
            brake_decel_mps2: car.brakes.max_decel_mps2,
            brake_response_s: car.brakes.response_time_s,
            off_current_a: zero_torque_current_a(car, i_max) / eta_c,
        })
    }

    /// Largest tractive force at the wheel at speed `speed_mps`, N: the torque limit, and the
    /// battery power limit through `P_b η_c ≥ F v K_e/(k_T η_g) + R_a (…) F²`.
    pub fn max_tractive_force_at_n(&self, speed_mps: f64) -> f64 {
        let pm = self.controller_efficiency * self.battery_power_max_w;
        let a = self.battery_j_per_wheel_j * self.controller_efficiency * speed_mps.max(0.0);
        let r = self.copper_w_per_n2;
        // Larger root of r F² + a F − pm = 0, in the stable form 2 pm / (a + √(a² + 4 r pm)).
        let f_power = if pm <= 0.0 {
            0.0
        } else {
            2.0 * pm / (a + (a * a + 4.0 * r * pm).sqrt())
        };
        self.max_tractive_force_n.min(f_power)
    }

    /// Aerodynamic force at speed `speed_mps`, N (negative when a tail wind pushes).
    pub fn aero_n(&self, speed_mps: f64) -> f64 {
        let rel = speed_mps - self.wind_speed_mps;
        self.drag_n_per_mps2 * rel * rel.abs()
    }

    /// Road force `m g (C_rr cos θ + sin θ)` on a grade `sin_grade`, N.
    pub fn road_n(&self, sin_grade: f64) -> f64 {
        let cos = (1.0 - sin_grade * sin_grade).sqrt();
        self.mass_kg * self.gravity_mps2 * (self.rolling_resistance * cos + sin_grade)
    }

    /// The upper OCV envelope at `soc`, V: the largest pack OCV between the reserve and `soc`.
    pub fn ocv_hat_v(&self, soc: f64) -> f64 {
        interpolate(&self.ocv_envelope, soc)
    }

    /// The most favourable battery for SOC between `soc_min` and `soc_max` (and above the
    /// reserve): the largest OCV and the least resistance over that range.
    pub fn battery_between(&self, soc_min: f64, soc_max: f64) -> BatteryLimits {
        let soc_max = soc_max.clamp(self.soc_reserve, self.initial_soc);
        let soc_min = soc_min.clamp(self.soc_reserve, soc_max);
        let ocv_v = self.ocv_hat_v(soc_max);
        let resistance_ohm = self
            .resistance_nodes
            .iter()
            .filter(|n| n.0 >= soc_min && n.0 <= soc_max)
            .map(|n| n.1)
            .fold(
                interpolate(&self.resistance_nodes, soc_max)
                    .min(interpolate(&self.resistance_nodes, soc_min)),
                f64::min,
            );
        let current_a = effective_cap(
            self.current_cap_setting_a,
            ocv_v,
            resistance_ohm,
            self.cutoff_voltage_v,
        );
        BatteryLimits {
            ocv_v,
            resistance_ohm,
            current_a,
            power_w: ocv_v * current_a - resistance_ohm * current_a * current_a,
        }
    }

    /// The least charge drawn from the initial SOC whose OCV-envelope integral reaches
    /// `energy_j` (the inverse of [`Self::ocv_integral_j`]), C; the available charge if none does.
    pub fn charge_for_ocv_energy_c(&self, energy_j: f64) -> f64 {
        if energy_j <= 0.0 {
            return 0.0;
        }
        let (mut lo, mut hi) = (0.0, self.charge_available_c);
        if self.ocv_integral_j(hi) <= energy_j {
            return hi;
        }
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if self.ocv_integral_j(mid) < energy_j {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// `Φ̂(Q)`: the OCV-envelope integral over the charge `charge_c` drawn from the initial SOC, J.
    pub fn ocv_integral_j(&self, charge_c: f64) -> f64 {
        let lo = self.initial_soc - charge_c / self.capacity_c;
        let mut pts: Vec<f64> = vec![lo, self.initial_soc];
        pts.extend(
            self.ocv_envelope
                .iter()
                .map(|p| p.0)
                .filter(|&s| s > lo && s < self.initial_soc),
        );
        pts.sort_by(f64::total_cmp);
        self.capacity_c
            * pts
                .windows(2)
                .map(|w| 0.5 * (self.ocv_hat_v(w[0]) + self.ocv_hat_v(w[1])) * (w[1] - w[0]))
                .sum::<f64>()
    }

    /// Tangents `(Q_k, Φ̂(Q_k), Φ̂'(Q_k))` of the concave OCV integral at the envelope's
    /// breakpoints and between them (C, J, V): `E + R_min ∫I² ≤ Φ̂(Q_k) + Φ̂'(Q_k)(Q − Q_k)`.
    pub fn ocv_tangents(&self) -> Vec<(f64, f64, f64)> {
        let mut socs = Vec::new();
        for w in self.ocv_envelope.windows(2) {
            socs.push(w[0].0);
            socs.push(0.5 * (w[0].0 + w[1].0));
        }
        socs.push(self.initial_soc);
        socs.into_iter()
            .map(|s| {
                let q = (self.initial_soc - s) * self.capacity_c;
                (q, self.ocv_integral_j(q), self.ocv_hat_v(s))
            })
            .collect()
    }

    /// Lines `(α, β)`, A and A/C, with `α − β Q ≥ g(Q)` for every charge `Q` between `from_c`
    /// and `to_c` (clamped to the allowance), where `g(Q) = (V̂_oc − V_cut)/R` is the most
    /// current the battery gives above the cut-off voltage after drawing `Q` (R5): tangents of
    /// the concave envelope of `g`'s non-increasing upper envelope over that range, the first at
    /// `from_c`, `count` in all. `g` is a ratio of affine functions between the breakpoints of
    /// the OCV envelope and of the resistance, so it is monotone between the samples (the
    /// breakpoints among them) and each line is raised by its slope × the sample spacing; `lag_c`
    /// raises it by its slope × that charge more (the kernel checks the cut-off at a step's start,
    /// up to one step's charge before the segment's). Only falling lines are returned.
    pub fn cutoff_lines(
        &self,
        from_c: f64,
        to_c: f64,
        count: usize,
        lag_c: f64,
    ) -> Vec<(f64, f64)> {
        let lo = from_c.max(0.0);
        let hi = to_c.min(self.charge_available_c);
        if hi.is_nan() || hi <= lo || count == 0 || self.cutoff_voltage_v <= 0.0 {
            return Vec::new();
        }
        let soc_at = |q: f64| self.initial_soc - q / self.capacity_c;
        let q_at = |soc: f64| (self.initial_soc - soc) * self.capacity_c;
        const SAMPLES: usize = 400;
        let spacing = (hi - lo) / SAMPLES as f64;
        let mut qs: Vec<f64> = (0..=SAMPLES).map(|k| lo + k as f64 * spacing).collect();
        qs.extend(
            self.ocv_envelope
                .iter()
                .chain(&self.resistance_nodes)
                .map(|p| q_at(p.0))
                .filter(|&q| q > lo && q < hi),
        );
        qs.sort_by(f64::total_cmp);
        let g = |q: f64| {
            let soc = soc_at(q);
            effective_cap(
                f64::INFINITY,
                self.ocv_hat_v(soc),
                interpolate(&self.resistance_nodes, soc),
                self.cutoff_voltage_v,
            )
        };
        // Upper envelope from the high-charge end (non-increasing in Q), then its concave hull.
        let mut pts: Vec<(f64, f64)> = qs.iter().map(|&q| (q, g(q))).collect();
        for k in (0..pts.len() - 1).rev() {
            pts[k].1 = pts[k].1.max(pts[k + 1].1);
        }
        let mut hull: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
        for p in pts {
            while hull.len() >= 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                // Drop b when it lies on or below the chord from a to p.
                if (b.1 - a.1) * (p.0 - a.0) <= (p.1 - a.1) * (b.0 - a.0) {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(p);
        }
        let mut lines: Vec<(f64, f64)> = Vec::with_capacity(count);
        for k in 0..count {
            let q = lo + k as f64 / count as f64 * (hi - lo);
            let e = hull
                .windows(2)
                .position(|w| w[1].0 > q)
                .unwrap_or(hull.len().saturating_sub(2));
            if e + 1 >= hull.len() {
                break;
            }
            let (a, b) = (hull[e], hull[e + 1]);
            let beta = ((a.1 - b.1) / (b.0 - a.0)).max(0.0);
            let alpha = a.1 + beta * a.0 + beta * (spacing + lag_c);
            if beta > 0.0 && lines.last() != Some(&(alpha, beta)) {
                lines.push((alpha, beta));
            }
        }
        lines
    }
}

/// One gear of the hub as the bound sees it (R4).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RelaxedGear {
    /// Efficiency, chain × hub.
    pub efficiency: f64,
    /// Battery energy per joule of wheel work through the back-EMF of the affine torque bound
    /// in this gear, `K_e / (a η η_c)`.
    pub emf_j_per_wheel_j: f64,
    /// The same with `k_T` for `a`, `K_e / (k_T η η_c)` (the kernel-lag allowances).
    pub battery_j_per_wheel_j: f64,
    /// Copper loss coefficient at the wheel in this gear, `R_a / (k_T G η / r_w)²`, W/N².
    pub copper_w_per_n2: f64,
    /// Wheel force per N·m of motor torque, N/(N·m).
    pub force_per_nm: f64,
    /// Battery energy per metre driven with torque from the friction current,
    /// `K_e I₀ ω/v / η_c`, J/m.
    pub friction_j_per_m: f64,
    /// Back-EMF per car speed, `K_e ω/v`, V/(m/s): the motor gives torque only below
    /// `V_oc / (K_e ω/v)`.
    pub back_emf_v_per_mps: f64,
}

/// The most favourable battery over a SOC range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryLimits {
    /// Largest open-circuit voltage, V.
    pub ocv_v: f64,
    /// Smallest resistance, Ω.
    pub resistance_ohm: f64,
    /// Effective current cap, A.
    pub current_a: f64,
    /// Largest terminal power, W.
    pub power_w: f64,
}

/// The cap, the cut-off `(V − V_cut)/R` and the controller's clamp `V/(2R)`, A.
fn effective_cap(cap_a: f64, ocv_v: f64, r_ohm: f64, cutoff_v: f64) -> f64 {
    let cap = if r_ohm > 0.0 {
        cap_a
            .min((ocv_v - cutoff_v) / r_ohm)
            .min(ocv_v / (2.0 * r_ohm))
    } else if ocv_v <= cutoff_v {
        0.0
    } else {
        cap_a
    };
    cap.max(0.0)
}

/// Piecewise-linear interpolation in breakpoints `(x, y)`, clamped at the ends.
fn interpolate(pts: &[(f64, f64)], x: f64) -> f64 {
    if x <= pts[0].0 {
        return pts[0].1;
    }
    for w in pts.windows(2) {
        if x <= w[1].0 {
            let t = (x - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + t * (w[1].1 - w[0].1);
        }
    }
    pts[pts.len() - 1].1
}

/// `(k_T, T_max)` of the torque map for currents up to `i_max_a`.
fn torque_bounds(car: &Car, i_max_a: f64) -> Result<(f64, f64), BoundError> {
    let map = &car.motor.torque_map;
    let currents = map.x_axis().points();
    let speeds = map.y_axis().points();
    let (mut k_t, mut t_max) = (0.0f64, 0.0f64);
    for (j, &n) in speeds.iter().enumerate() {
        let t0 = map.eval(0.0, n);
        if t0 > 1e-12 {
            return Err(BoundError::Car(format!(
                "the motor map gives {t0} N·m at zero current and {n} rpm; the bound needs \
                 T(0, n) ≤ 0 to bound the torque per ampere"
            )));
        }
        for (i, &c) in currents.iter().enumerate() {
            if c > 0.0 && c <= i_max_a {
                let t = map.node(i, j);
                k_t = k_t.max(t / c);
                t_max = t_max.max(t);
            }
        }
        let t = map.eval(i_max_a, n);
        k_t = k_t.max(t / i_max_a);
        t_max = t_max.max(t);
    }
    if !(k_t > 0.0 && t_max > 0.0) {
        return Err(BoundError::Car(format!(
            "the motor map gives no positive torque at currents up to {i_max_a} A"
        )));
    }
    Ok((k_t, t_max))
}

/// The largest motor current in `[0, i_max_a]` at which the map gives no positive torque at some
/// speed, A: below it the hub may freewheel with current flowing. The map is bilinear, so
/// between two speed nodes the torque is at least the smaller of theirs: the nodes decide.
fn zero_torque_current_a(car: &Car, i_max_a: f64) -> f64 {
    let map = &car.motor.torque_map;
    let mut currents = current_points(car, i_max_a);
    if currents[0] > 0.0 {
        currents.insert(0, 0.0);
    }
    let mut most = 0.0f64;
    for &n in map.y_axis().points() {
        for w in currents.windows(2) {
            let (t0, t1) = (map.eval(w[0], n), map.eval(w[1], n));
            if t1 <= 0.0 {
                most = most.max(w[1]);
            } else if t0 <= 0.0 {
                most = most.max(w[0] + (w[1] - w[0]) * (-t0) / (t1 - t0));
            }
        }
    }
    most
}

/// `(a, I₀)` of an affine bound `T ≤ a (I − I₀)` on the torque map for currents in
/// `[0, i_max_a]`: `a` the largest slope between current nodes (at least `k_T`, so that `I₀ ≥ 0`),
/// `I₀` the largest value that keeps every node (and the points at `i_max_a`) below the line. The
/// map is bilinear, so a node check covers every cell.
fn torque_affine(car: &Car, i_max_a: f64, k_t: f64) -> (f64, f64) {
    let map = &car.motor.torque_map;
    let speeds = map.y_axis().points();
    let currents = current_points(car, i_max_a);
    let mut slope = k_t;
    for &n in speeds {
        for w in currents.windows(2) {
            slope = slope.max((map.eval(w[1], n) - map.eval(w[0], n)) / (w[1] - w[0]));
        }
    }
    let i0 = speeds
        .iter()
        .flat_map(|&n| currents.iter().map(move |&c| (c, n)))
        .map(|(c, n)| c - map.eval(c, n) / slope)
        .fold(f64::INFINITY, f64::min)
        .max(0.0);
    (slope, i0)
}

/// The motor map's current nodes in `[0, i_max_a)`, then `i_max_a`, ascending, A.
fn current_points(car: &Car, i_max_a: f64) -> Vec<f64> {
    let mut currents: Vec<f64> = car
        .motor
        .torque_map
        .x_axis()
        .points()
        .iter()
        .copied()
        .filter(|&c| (0.0..i_max_a).contains(&c))
        .collect();
    currents.push(i_max_a);
    currents
}

/// The table nodes strictly inside `(lo, hi)` with both ends, ascending.
fn nodes_in(points: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let mut v = vec![lo];
    v.extend(points.iter().copied().filter(|&s| s > lo && s < hi));
    v.push(hi);
    v
}
