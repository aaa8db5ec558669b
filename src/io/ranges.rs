//! The plausible range of every physical field of the input files, in one place: the scenario
//! checkers look each field up here, and `docs/validation.md` lists the same table (a test
//! compares the two). A value outside its range is bad input (exit 2), whatever its sign rule.
//!
//! The ranges are wide: they exclude what no car, cell or track of this kind can have (and what
//! would overflow the arithmetic or an allocation), not what is merely unusual. Indices of list
//! fields are written `[]` (`drivetrain.hub_ratios[]`).

/// A closed or half-open interval of allowed values, with its unit for messages and docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Field path, list indices as `[]`.
    pub field: &'static str,
    /// Lower end.
    pub min: f64,
    /// True when `min` itself is excluded.
    pub min_open: bool,
    /// Upper end (included).
    pub max: f64,
    /// Unit, as written in messages (`""` for a pure number).
    pub unit: &'static str,
}

const fn cl(field: &'static str, min: f64, max: f64, unit: &'static str) -> Range {
    Range {
        field,
        min,
        min_open: false,
        max,
        unit,
    }
}

const fn op(field: &'static str, min: f64, max: f64, unit: &'static str) -> Range {
    Range {
        field,
        min,
        min_open: true,
        max,
        unit,
    }
}

impl Range {
    /// Whether `v` is finite and inside the range.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && v <= self.max
            && if self.min_open {
                v > self.min
            } else {
                v >= self.min
            }
    }

    /// The interval as written in messages and docs: `(0, 1e5] kg`.
    pub fn interval(&self) -> String {
        let open = if self.min_open { "(" } else { "[" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{open}{}, {}]{unit}", short(self.min), short(self.max))
    }
}

/// The longest lap or run in time steps (`time_limit_s / dt_s`); beyond it the run is bad input
/// (the trace alone would take gigabytes).
pub const MAX_STEPS: f64 = 5.0e7;

/// A number in short form: plain where that is short (`0.05`, `3600`), else in exponent form
/// (`1e308`, `1e-300`), so that an error message never prints 309 digits.
pub fn short(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e7).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Finds the range of `field` in `table`, list indices (`[3]`) read as `[]`.
pub fn lookup(table: &'static [Range], field: &str) -> Option<&'static Range> {
    let mut key = String::with_capacity(field.len());
    let mut in_index = false;
    for ch in field.chars() {
        match ch {
            '[' => {
                in_index = true;
                key.push('[');
            }
            ']' => {
                in_index = false;
                key.push(']');
            }
            _ if in_index => {}
            _ => key.push(ch),
        }
    }
    table.iter().find(|r| r.field == key)
}

/// The Ene-1 scenario (`evlap check`, `simulate`, `race`, `optimise` …).
pub const ENE1: &[Range] = &[
    op("environment.air_density_kgpm3", 0.0, 5.0, "kg/m³"),
    cl("environment.gravity_mps2", 0.1, 30.0, "m/s²"),
    cl("environment.wind_speed_mps", -50.0, 50.0, "m/s"),
    op("track.lap_length_m", 10.0, 1e6, "m"),
    cl("track.cornering.lateral_accel_mps2", 0.1, 100.0, "m/s²"),
    cl("track.cornering.brake_decel_mps2", 0.1, 100.0, "m/s²"),
    cl("track.cornering.curvature_smoothing_m", 0.0, 1000.0, "m"),
    cl("track.cornering.tyre_grip", 0.05, 3.0, ""),
    cl("track.cornering.track_width_m", 0.05, 5.0, "m"),
    cl("track.cornering.cg_height_m", 0.01, 5.0, "m"),
    op("track.cornering.twin_axle_load_share", 0.0, 1.0, ""),
    cl("vehicle.mass_kg", 1.0, 1e5, "kg"),
    cl("vehicle.wheel_radius_m", 0.01, 5.0, "m"),
    cl("vehicle.drag_coefficient", 0.0, 3.0, ""),
    cl("vehicle.frontal_area_m2", 0.0, 20.0, "m²"),
    cl("vehicle.rolling_resistance", 0.0, 0.5, ""),
    cl("vehicle.rotating_inertia_kgm2", 0.0, 1000.0, "kg·m²"),
    cl("motor.back_emf_vs_per_rad", 1e-4, 10.0, "V·s/rad"),
    cl("motor.armature_resistance_ohm", 1e-5, 100.0, "Ω"),
    cl("drivetrain.driver_sprocket_teeth", 1.0, 1000.0, "teeth"),
    cl("drivetrain.driven_sprocket_teeth", 1.0, 1000.0, "teeth"),
    op("drivetrain.chain_efficiency", 0.0, 1.0, ""),
    cl("drivetrain.hub_ratios[]", 0.05, 20.0, ""),
    op("drivetrain.hub_efficiencies[]", 0.0, 1.0, ""),
    cl("controller.motor_current_rating_a", 1e-3, 1e4, "A"),
    op("controller.efficiency", 0.0, 1.0, ""),
    cl("controller.battery_current_limit_a", 1e-3, 1e4, "A"),
    cl("controller.undervoltage_limit_v", 0.0, 1e5, "V"),
    op("controller.breaker_heat_limit", 0.0, 1.0, ""),
    cl("battery.cell_capacity_ah", 1e-3, 1000.0, "A·h"),
    cl("battery.cells_in_series", 1.0, 10000.0, ""),
    cl("battery.strings_in_parallel", 1.0, 10000.0, ""),
    cl("battery.extra_resistance_ohm", 0.0, 100.0, "Ω"),
    cl("battery.initial_soc", 0.0, 1.0, ""),
    cl("battery.cutoff_voltage_v", 0.0, 1e5, "V"),
    cl("breaker.rated_current_a", 1e-3, 1e4, "A"),
    cl("breaker.ultimate_trip_multiple", 1.0, 1000.0, ""),
    cl("breaker.fast_share", 0.0, 1.0, ""),
    cl("breaker.fast_time_constant_s", 1e-3, 1e5, "s"),
    cl("breaker.slow_time_constant_s", 1e-3, 1e5, "s"),
    cl("breaker.reset_heat_fraction", 0.0, 1.0, ""),
    cl("driver.kp_a_per_mps", 0.0, 1e4, "A/(m/s)"),
    cl("driver.ki_a_per_m", 0.0, 1e4, "A/m"),
    cl("driver.kd_a_per_mps2", 0.0, 1e4, "A/(m/s²)"),
    cl("driver.max_current_a", 1e-3, 1e4, "A"),
    op("driver.target_speed_kmh", 0.0, 500.0, "km/h"),
    op("shift.up_rpm", 0.0, 1e5, "rpm"),
    op("shift.down_rpm", 0.0, 1e5, "rpm"),
    op("shift.up_rpm_per_gear[]", 0.0, 1e5, "rpm"),
    op("shift.down_rpm_per_gear[]", 0.0, 1e5, "rpm"),
    cl("shift.min_interval_s", 0.0, 3600.0, "s"),
    cl("shift.duration_s", 0.0, 60.0, "s"),
    cl("shift.max_gears_per_shift", 1.0, 32.0, "gears"),
    cl("shift.sections[].start_m", 0.0, 1e6, "m"),
    cl("shift.sections[].end_m", 0.0, 1e6, "m"),
    op("shift.sections[].up_rpm", 0.0, 1e5, "rpm"),
    op("shift.sections[].down_rpm", 0.0, 1e5, "rpm"),
    cl("sim.dt_s", 1e-4, 1.0, "s"),
    cl("sim.time_limit_s", 1.0, 1e6, "s"),
    cl("sim.stall_time_s", 0.01, 1e5, "s"),
    cl("sim.flying_start_speed_kmh", 0.0, 500.0, "km/h"),
    cl("race.attacks", 1.0, 100.0, ""),
    cl("race.flying_start_speed_kmh", 0.0, 500.0, "km/h"),
    cl("race.rest_s", 0.0, 1e6, "s"),
    cl("race.soc_reserve", 0.0, 1.0, ""),
    cl("race.max_breaker_trips", 0.0, 1000.0, ""),
    op("race.max_breaker_heat", 0.0, 10.0, ""),
];

/// The L7 scenario (`evlap cycle`).
pub const L7: &[Range] = &[
    cl("environment.air_density_kgpm3", 0.0, 5.0, "kg/m³"),
    cl("environment.gravity_mps2", 0.1, 30.0, "m/s²"),
    cl("environment.wind_speed_mps", -50.0, 50.0, "m/s"),
    cl("environment.grade_percent", -50.0, 50.0, "%"),
    cl("body.mass_kg", 10.0, 1e5, "kg"),
    cl("body.wheelbase_m", 0.2, 20.0, "m"),
    op("body.cg_to_front_axle_m", 0.0, 20.0, "m"),
    cl("body.cg_height_m", 0.01, 10.0, "m"),
    cl("body.pitch_inertia_kgm2", 0.1, 1e7, "kg·m²"),
    cl("body.front_unsprung_mass_per_wheel_kg", 0.1, 1e4, "kg"),
    cl("body.rear_unsprung_mass_per_wheel_kg", 0.1, 1e4, "kg"),
    cl("suspension.front_spring_npm", 100.0, 1e8, "N/m"),
    cl("suspension.front_damping_nspm", 0.0, 1e6, "N·s/m"),
    cl("suspension.rear_spring_npm", 100.0, 1e8, "N/m"),
    cl("suspension.rear_damping_nspm", 0.0, 1e6, "N·s/m"),
    cl("aero.drag_coefficient", 0.0, 3.0, ""),
    cl("aero.lift_coefficient", -5.0, 5.0, ""),
    cl("aero.pitch_moment_coefficient", -5.0, 5.0, ""),
    cl("aero.frontal_area_m2", 0.0, 20.0, "m²"),
    cl("tyre.radius_m", 0.05, 2.0, "m"),
    cl("tyre.wheel_inertia_kgm2", 0.01, 100.0, "kg·m²"),
    cl("tyre.rolling_resistance", 0.0, 0.5, ""),
    cl("tyre.vertical_stiffness_npm", 1e3, 1e8, "N/m"),
    cl("tyre.vertical_damping_nspm", 0.0, 1e6, "N·s/m"),
    cl("tyre.slip_threshold_mps", 1e-3, 10.0, "m/s"),
    cl("tyre.magic_formula.b", 0.1, 100.0, ""),
    cl("tyre.magic_formula.c", 0.1, 10.0, ""),
    cl("tyre.magic_formula.d", 0.05, 5.0, ""),
    cl("tyre.magic_formula.e", -10.0, 1.0, ""),
    cl("motor.peak_torque_nm", 0.1, 1e5, "N·m"),
    cl("motor.max_power_w", 10.0, 1e7, "W"),
    cl("motor.max_speed_rpm", 10.0, 1e5, "rpm"),
    cl("motor.rotor_inertia_kgm2", 0.0, 100.0, "kg·m²"),
    cl("driveline.reduction_ratio", 0.1, 100.0, ""),
    op("driveline.efficiency", 0.0, 1.0, ""),
    cl("brakes.max_torque_nm", 1.0, 1e6, "N·m"),
    cl("brakes.front_share", 0.0, 1.0, ""),
    cl("brakes.smoothing_speed_mps", 1e-3, 10.0, "m/s"),
    cl("brakes.regen_fade_speed_mps", 0.0, 50.0, "m/s"),
    cl("battery.cell_capacity_ah", 1e-3, 1000.0, "A·h"),
    cl("battery.cell_r0_ohm", 1e-6, 10.0, "Ω"),
    cl("battery.cell_r1_ohm", 1e-6, 10.0, "Ω"),
    cl("battery.cell_c1_f", 1e-3, 1e7, "F"),
    cl("battery.cell_max_charge_current_a", 0.0, 1e4, "A"),
    cl("battery.cell_max_discharge_current_a", 1e-3, 1e4, "A"),
    cl("battery.cell_min_voltage_v", 0.0, 10.0, "V"),
    cl("battery.cells_in_series", 1.0, 10000.0, ""),
    cl("battery.strings_in_parallel", 1.0, 10000.0, ""),
    cl("battery.initial_soc", 0.0, 1.0, ""),
    op("dcdc.efficiency", 0.0, 1.0, ""),
    cl("dcdc.motor_side_voltage_v", 1.0, 1e4, "V"),
    cl("control.cruise_speed_kmh", 0.1, 300.0, "km/h"),
    cl("control.cruise_accel_mps2", 0.01, 20.0, "m/s²"),
    cl("control.duration_s", 0.01, 1e5, "s"),
    cl("control.initial_speed_kmh", 0.0, 300.0, "km/h"),
    cl("control.kp_n_per_mps", 0.0, 1e6, "N/(m/s)"),
    cl("control.ki_n_per_m", 0.0, 1e6, "N/m"),
    cl("control.stop_speed_mps", 0.0, 10.0, "m/s"),
    cl("control.hold_share", 0.0, 1.0, ""),
    cl("sim.step_s", 1e-5, 0.02, "s"),
    cl("sim.control_period_s", 1e-5, 1.0, "s"),
    cl("sim.trace_period_s", 1e-5, 100.0, "s"),
];

/// Strategy files (`best_strategy.toml`, `--strategy`).
pub const STRATEGY: &[Range] = &[
    op("shift.up_rpm[]", 0.0, 1e5, "rpm"),
    op("shift.down_rpm[]", 0.0, 1e5, "rpm"),
    cl("shift.sections[].start_m", 0.0, 1e6, "m"),
    cl("shift.sections[].end_m", 0.0, 1e6, "m"),
    op("shift.sections[].up_rpm", 0.0, 1e5, "rpm"),
    op("shift.sections[].down_rpm", 0.0, 1e5, "rpm"),
    cl("target.distance_m[]", 0.0, 1e6, "m"),
    cl("target.speed_mps[]", 0.0, 150.0, "m/s"),
    cl("current_cap.distance_m[]", 0.0, 1e6, "m"),
    cl("current_cap.battery_current_a[]", 0.0, 1e4, "A"),
    cl("attacks[].speed_scale", 0.0, 10.0, ""),
    cl("attacks[].cap_scale", 0.0, 10.0, ""),
    cl("attacks[].speed_mps[]", 0.0, 150.0, "m/s"),
    cl("attacks[].battery_current_a[]", 0.0, 1e4, "A"),
    cl("attacks[].sections[].start_m", 0.0, 1e6, "m"),
    cl("attacks[].sections[].end_m", 0.0, 1e6, "m"),
    op("attacks[].sections[].up_rpm", 0.0, 1e5, "rpm"),
    op("attacks[].sections[].down_rpm", 0.0, 1e5, "rpm"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_short() {
        assert_eq!(short(1e308), "1e308");
        assert_eq!(short(1e-300), "1e-300");
        assert_eq!(short(0.05), "0.05");
        assert_eq!(short(3600.0), "3600");
        assert_eq!(short(-2.5e9), "-2.5e9");
        assert_eq!(short(f64::NAN), "NaN");
    }

    #[test]
    fn indices_are_looked_up_as_brackets() {
        assert_eq!(
            lookup(ENE1, "drivetrain.hub_ratios[3]").map(|r| r.field),
            Some("drivetrain.hub_ratios[]")
        );
        assert_eq!(
            lookup(ENE1, "shift.sections[12].start_m").map(|r| r.field),
            Some("shift.sections[].start_m")
        );
        assert!(lookup(ENE1, "vehicle.no_such_field").is_none());
    }

    #[test]
    fn ranges_are_well_formed_and_unique() {
        for table in [ENE1, L7, STRATEGY] {
            for (i, r) in table.iter().enumerate() {
                assert!(
                    r.min.is_finite() && r.max.is_finite() && r.min < r.max,
                    "{r:?}"
                );
                assert!(
                    table[..i].iter().all(|o| o.field != r.field),
                    "{} twice",
                    r.field
                );
            }
        }
        let dt = lookup(ENE1, "sim.dt_s").unwrap();
        assert!(dt.contains(1e-4) && dt.contains(1.0));
        assert!(!dt.contains(1e-300) && !dt.contains(f64::NAN) && !dt.contains(1.5));
        let m = lookup(ENE1, "vehicle.mass_kg").unwrap();
        assert!(!m.contains(1e308) && !m.contains(f64::INFINITY));
    }

    /// `docs/validation.md` lists every range of the three tables as this code has it: its
    /// row `| `field` | [min, max] | unit |` exists once, with the same ends, the same open or
    /// closed lower end and the same unit.
    #[test]
    fn the_docs_list_the_same_ranges() {
        let doc = include_str!("../../docs/validation.md");
        for r in ENE1.iter().chain(L7).chain(STRATEGY) {
            let key = format!("| `{}` |", r.field);
            let rows: Vec<&str> = doc.lines().filter(|l| l.starts_with(&key)).collect();
            assert!(
                !rows.is_empty(),
                "{} has no row in docs/validation.md",
                r.field
            );
            let matches = |row: &str| {
                let cells: Vec<&str> = row.split('|').map(str::trim).collect();
                let (interval, unit) = (cells[2], cells[3]);
                let open = interval.starts_with('(');
                let ends: Vec<f64> = interval
                    .trim_matches(|c| matches!(c, '(' | '[' | ']'))
                    .split(',')
                    .map(|x| x.trim().parse().expect("a number"))
                    .collect();
                open == r.min_open && ends == [r.min, r.max] && unit == r.unit
            };
            // A field of both scenario kinds (e.g. `sim.dt_s`) has a row under each.
            assert!(
                rows.iter().any(|row| matches(row)),
                "docs/validation.md lists {} as {rows:?}, the code as {}",
                r.field,
                r.interval()
            );
        }
    }
}
