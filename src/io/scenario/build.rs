//! Validation of a parsed scenario file and the model built from it: every check names the field.

use std::path::Path;

use super::schema::*;
use super::{Checker, Scenario};
use crate::io::error::InputError;
use crate::io::ranges::{MAX_STEPS, short};
use crate::io::tables;
use crate::model::battery::Battery;
use crate::model::breaker::{Breaker, BreakerState};
use crate::model::controller::Controller;
use crate::model::cornering::{
    CornerBasis, CornerLine, LateralLimit, racing_line_curvature, rollover_accel_mps2,
};
use crate::model::driver::Pid;
use crate::model::drivetrain::Drivetrain;
use crate::model::motor::Motor;
use crate::model::profile::Profile;
use crate::model::shift::{SectionRule, ShiftSection, ThresholdShift, Thresholds};
use crate::model::track::{Track, smoothed_curvature};
use crate::model::vehicle::{Body, Environment, VehicleParams};
use crate::model::{Brakes, Car, ShiftTiming};
use crate::sim::race::{AttackStart, RaceRules};
use crate::sim::{LapStart, SimSettings, Strategy};

pub(super) fn build(
    path: &Path,
    dir: &Path,
    text: String,
    f: ScenarioFile,
) -> Result<Scenario, InputError> {
    let c = Checker {
        path,
        ranges: crate::io::ranges::ENE1,
    };
    if f.schema_version != SCHEMA_VERSION {
        return Err(c.err(
            "schema_version",
            format!(
                "this evlap reads version {SCHEMA_VERSION}, the file is version {}",
                f.schema_version
            ),
        ));
    }
    let env = Environment {
        air_density_kgpm3: c.positive(
            "environment.air_density_kgpm3",
            f.environment.air_density_kgpm3,
        )?,
        gravity_mps2: c.positive("environment.gravity_mps2", f.environment.gravity_mps2)?,
        wind_speed_mps: finite(
            &c,
            "environment.wind_speed_mps",
            f.environment.wind_speed_mps,
        )?,
    };

    // Vehicle.
    let v = &f.vehicle;
    let body = Body {
        wheel_radius_m: c.positive("vehicle.wheel_radius_m", v.wheel_radius_m)?,
        rotating_inertia_kgm2: c
            .non_negative("vehicle.rotating_inertia_kgm2", v.rotating_inertia_kgm2)?,
    };
    let b = &f.battery;
    let params = VehicleParams {
        mass_kg: c.positive("vehicle.mass_kg", v.mass_kg)?,
        rolling_resistance: c.non_negative("vehicle.rolling_resistance", v.rolling_resistance)?,
        drag_area_m2: c.non_negative("vehicle.drag_coefficient", v.drag_coefficient)?
            * c.non_negative("vehicle.frontal_area_m2", v.frontal_area_m2)?,
        cell_capacity_ah: c.positive("battery.cell_capacity_ah", b.cell_capacity_ah)?,
    };

    // Motor.
    let map_path = dir.join(&f.motor.map_csv);
    let motor = Motor {
        torque_map: tables::read_motor_map(&map_path)
            .map_err(|e| e.named_by(path, "motor.map_csv"))?,
        back_emf_vs_per_rad: c
            .positive("motor.back_emf_vs_per_rad", f.motor.back_emf_vs_per_rad)?,
        armature_resistance_ohm: c.positive(
            "motor.armature_resistance_ohm",
            f.motor.armature_resistance_ohm,
        )?,
    };

    // Drivetrain.
    let d = &f.drivetrain;
    if d.hub_ratios.is_empty() {
        return Err(c.err("drivetrain.hub_ratios", "needs at least one gear"));
    }
    for (i, &r) in d.hub_ratios.iter().enumerate() {
        c.positive(&format!("drivetrain.hub_ratios[{i}]"), r)?;
        if i > 0 && r <= d.hub_ratios[i - 1] {
            return Err(c.err(
                &format!("drivetrain.hub_ratios[{i}]"),
                format!(
                    "ratios must increase from gear 1 up: {r} is not above {}",
                    d.hub_ratios[i - 1]
                ),
            ));
        }
    }
    if d.hub_efficiencies.len() != d.hub_ratios.len() {
        return Err(c.err(
            "drivetrain.hub_efficiencies",
            format!(
                "needs one value per gear ({}), got {}",
                d.hub_ratios.len(),
                d.hub_efficiencies.len()
            ),
        ));
    }
    for (i, &e) in d.hub_efficiencies.iter().enumerate() {
        c.efficiency(&format!("drivetrain.hub_efficiencies[{i}]"), e)?;
    }
    let drivetrain = Drivetrain {
        driver_teeth: c.count("drivetrain.driver_sprocket_teeth", d.driver_sprocket_teeth)?,
        driven_teeth: c.count("drivetrain.driven_sprocket_teeth", d.driven_sprocket_teeth)?,
        chain_efficiency: c.efficiency("drivetrain.chain_efficiency", d.chain_efficiency)?,
        hub_ratios: d.hub_ratios.clone(),
        hub_efficiencies: d.hub_efficiencies.clone(),
    };
    let gears = drivetrain.gear_table(body.wheel_radius_m);
    let n_gears = drivetrain.gears();

    // Battery and breaker.
    let (ocv, r_int) = tables::read_cell_table(&dir.join(&b.cell_csv))
        .map_err(|e| e.named_by(path, "battery.cell_csv"))?;
    let battery = Battery {
        cell_ocv_v: ocv,
        cell_resistance_ohm: r_int,
        cells_in_series: c.count("battery.cells_in_series", b.cells_in_series)?,
        strings_in_parallel: c.count("battery.strings_in_parallel", b.strings_in_parallel)?,
        extra_resistance_ohm: c
            .non_negative("battery.extra_resistance_ohm", b.extra_resistance_ohm)?,
        cutoff_voltage_v: c.non_negative("battery.cutoff_voltage_v", b.cutoff_voltage_v)?,
    };
    let soc0 = c.fraction("battery.initial_soc", b.initial_soc)?;
    let full_ocv = battery.pack_at(soc0).ocv_v;
    if battery.cutoff_voltage_v >= full_ocv {
        return Err(c.err(
            "battery.cutoff_voltage_v",
            format!(
                "{} V is not below the pack's open-circuit voltage at the initial SOC ({full_ocv:.1} V)",
                battery.cutoff_voltage_v
            ),
        ));
    }
    let k = &f.breaker;
    let breaker = Breaker {
        rated_current_a: c.positive("breaker.rated_current_a", k.rated_current_a)?,
        ultimate_trip_multiple: c
            .positive("breaker.ultimate_trip_multiple", k.ultimate_trip_multiple)?,
        fast_share: c.fraction("breaker.fast_share", k.fast_share)?,
        fast_time_constant_s: c.positive("breaker.fast_time_constant_s", k.fast_time_constant_s)?,
        slow_time_constant_s: c.positive("breaker.slow_time_constant_s", k.slow_time_constant_s)?,
        on_trip: k.on_trip,
        reset_heat_fraction: c.fraction("breaker.reset_heat_fraction", k.reset_heat_fraction)?,
    };

    // Controller.
    let ctl = &f.controller;
    let default_limit = breaker.rated_current_a * battery.strings_in_parallel as f64;
    let controller = Controller {
        motor_current_rating_a: c.positive(
            "controller.motor_current_rating_a",
            ctl.motor_current_rating_a,
        )?,
        efficiency: c.efficiency("controller.efficiency", ctl.efficiency)?,
        battery_current_limit_a: c.positive(
            "controller.battery_current_limit_a",
            ctl.battery_current_limit_a.unwrap_or(default_limit),
        )?,
        model: ctl.battery_current_model,
        undervoltage_limit_v: match ctl.undervoltage_limit_v {
            None => None,
            Some(v) if v >= battery.cutoff_voltage_v => {
                Some(c.range("controller.undervoltage_limit_v", v)?)
            }
            Some(v) => {
                return Err(c.err(
                    "controller.undervoltage_limit_v",
                    format!(
                        "must be at least battery.cutoff_voltage_v ({} V), got {}",
                        battery.cutoff_voltage_v,
                        crate::io::ranges::short(v)
                    ),
                ));
            }
        },
        breaker_heat_limit: ctl
            .breaker_heat_limit
            .map(|h| c.efficiency("controller.breaker_heat_limit", h))
            .transpose()?,
    };

    // Track.
    let tr = &f.track;
    let profile_path = dir.join(&tr.profile_csv);
    let prof = tables::read_profile(&profile_path, &tr.elevation_column)
        .map_err(|e| e.named_by(path, "track.profile_csv"))?;
    let closing = {
        let n = prof.x_m.len() - 1;
        (prof.x_m[n] - prof.x_m[0]).hypot(prof.y_m[n] - prof.y_m[0])
    };
    let lap_length = match tr.lap_length_m {
        Some(l) => c.positive("track.lap_length_m", l)?,
        None => prof.distance_m[prof.distance_m.len() - 1] + closing,
    };
    let mut track = Track::closed_loop(
        prof.distance_m.clone(),
        prof.elevation_m.clone(),
        lap_length,
    )
    .map_err(|e| InputError::at(&profile_path, "column s_m", e.to_string()))?
    .with_headings(&prof.x_m, &prof.y_m)
    .map_err(|e| InputError::at(&profile_path, "columns x_m, y_m", e.to_string()))?;
    let brakes = match &tr.cornering {
        Some(cs) => {
            let (a_lat, basis) = lateral_limit(&c, cs, env.gravity_mps2)?;
            let a_brk = c.positive("track.cornering.brake_decel_mps2", cs.brake_decel_mps2)?;
            let sm = c.non_negative(
                "track.cornering.curvature_smoothing_m",
                cs.curvature_smoothing_m,
            )?;
            let curvature = match (cs.line, &cs.racing_line_csv) {
                (CornerLine::Centre, None) => {
                    smoothed_curvature(track.nodes_m(), &prof.x_m, &prof.y_m, sm)
                }
                (CornerLine::Centre, Some(_)) => {
                    return Err(c.err(
                        "track.cornering.racing_line_csv",
                        "is used only with line = \"racing\"",
                    ));
                }
                (CornerLine::Racing, None) => {
                    return Err(c.err(
                        "track.cornering.racing_line_csv",
                        "line = \"racing\" needs the racing line's CSV (x_m, y_m)",
                    ));
                }
                (CornerLine::Racing, Some(p)) => {
                    let (rx, ry) = tables::read_polyline(&dir.join(p))?;
                    racing_line_curvature(track.nodes_m(), &prof.x_m, &prof.y_m, &rx, &ry, sm)
                }
            };
            track = track
                .with_corner_envelope(&curvature, a_lat, a_brk)
                .map_err(|e| InputError::at(&profile_path, "columns x_m, y_m", e.to_string()))?;
            track.corner_basis = Some(CornerBasis {
                line: cs.line,
                lateral: basis,
            });
            Brakes {
                max_decel_mps2: a_brk,
                response_time_s: 0.5,
            }
        }
        None => Brakes {
            max_decel_mps2: 0.0,
            response_time_s: 0.5,
        },
    };
    if let Some(cp) = &tr.corners_csv {
        let corners_path = dir.join(cp);
        track.corners = tables::read_corners(&corners_path)
            .map_err(|e| e.named_by(path, "track.corners_csv"))?;
        if let Some(k) = track.corners.iter().find(|k| k.end_m > track.length_m) {
            return Err(InputError::at(
                &corners_path,
                format!("corner {}", k.name),
                format!(
                    "ends at {} m, beyond the lap ({} m, from track.profile_csv): the corner table does not belong to this profile",
                    short(k.end_m),
                    short(track.length_m)
                ),
            ));
        }
    }

    // Driver and target.
    let dr = &f.driver;
    let driver = Pid {
        kp_a_per_mps: c.non_negative("driver.kp_a_per_mps", dr.kp_a_per_mps)?,
        ki_a_per_m: c.non_negative("driver.ki_a_per_m", dr.ki_a_per_m)?,
        kd_a_per_mps2: c.non_negative("driver.kd_a_per_mps2", dr.kd_a_per_mps2)?,
        max_current_a: c.positive("driver.max_current_a", dr.max_current_a)?,
    };
    let target = match (&dr.target_speed_kmh, &dr.target_table_csv) {
        (Some(kmh), None) => Profile::Constant(c.positive("driver.target_speed_kmh", *kmh)? / 3.6),
        (None, Some(p)) => tables::read_target_table(&dir.join(p), track.length_m)
            .map_err(|e| e.named_by(path, "driver.target_table_csv"))?,
        (Some(_), Some(_)) => {
            return Err(c.err(
                "driver",
                "give either target_speed_kmh or target_table_csv, not both",
            ));
        }
        (None, None) => {
            return Err(c.err(
                "driver",
                "missing target: give target_speed_kmh or target_table_csv",
            ));
        }
    };

    // Shift strategy.
    let shift = build_shift(&c, &f.shift, n_gears)?;
    let shift_timing = ShiftTiming {
        min_interval_s: c.non_negative("shift.min_interval_s", f.shift.min_interval_s)?,
        duration_s: c.non_negative("shift.duration_s", f.shift.duration_s)?,
        max_gears_per_shift: c.count("shift.max_gears_per_shift", f.shift.max_gears_per_shift)?
            as usize,
    };

    // Simulation.
    let s = &f.sim;
    // The driver and gear models need dt ≤ 1 s; the range also bounds the step count.
    let dt = c.positive("sim.dt_s", s.dt_s)?;
    let sim = SimSettings {
        dt_s: dt,
        time_limit_s: c.positive("sim.time_limit_s", s.time_limit_s)?,
        stall_time_s: c.positive("sim.stall_time_s", s.stall_time_s)?,
    };
    let steps = sim.time_limit_s / dt;
    if steps > MAX_STEPS {
        return Err(c.err(
            "sim.dt_s",
            format!(
                "sim.time_limit_s / sim.dt_s = {} steps per lap exceeds the limit of {}: take a longer step or a shorter time limit",
                short(steps.round()),
                short(MAX_STEPS)
            ),
        ));
    }
    if let Some(v) = s.flying_start_speed_kmh {
        c.non_negative("sim.flying_start_speed_kmh", v)?;
    }

    let car = Car {
        env,
        body,
        params,
        motor,
        drivetrain,
        gears,
        controller,
        battery,
        breaker,
        driver,
        shift_timing,
        brakes,
    };
    let strategy = Strategy {
        target_speed_mps: target,
        battery_current_cap_a: None,
        shift,
    };
    let r = &f.race;
    if !(1..=100).contains(&r.attacks) {
        return Err(c.err(
            "race.attacks",
            format!("must be in [1, 100], got {}", r.attacks),
        ));
    }
    c.range("race.max_breaker_trips", f64::from(r.max_breaker_trips))?;
    let race_start = match r.start.unwrap_or(s.start) {
        StartKind::Standing => AttackStart::Standing,
        StartKind::Flying => AttackStart::Flying(match r.flying_start_speed_kmh {
            Some(v) => Some(c.non_negative("race.flying_start_speed_kmh", v)? / 3.6),
            None => None,
        }),
    };
    let race = RaceRules {
        attacks: r.attacks,
        start: race_start,
        rest_s: c.non_negative("race.rest_s", r.rest_s)?,
        soc_reserve: c.fraction("race.soc_reserve", r.soc_reserve)?,
        max_breaker_trips: r.max_breaker_trips,
        max_breaker_heat: c.positive("race.max_breaker_heat", r.max_breaker_heat)?,
        initial_soc: soc0,
        energy_budget_wh: None,
    };
    let uncertainty = match &f.uncertainty {
        None => None,
        Some(u) => Some(super::uncertainty::build_uncertainty(&c, u, |p| {
            use crate::model::uncertainty::Param;
            match p {
                Param::BreakerTripMultiple => car.breaker.ultimate_trip_multiple,
                Param::BreakerFastTau => car.breaker.fast_time_constant_s,
                Param::BreakerSlowTau => car.breaker.slow_time_constant_s,
                Param::CellCapacityScale | Param::CellResistanceScale => 1.0,
                Param::InitialSoc => soc0,
                Param::AmbientC => u.reference_temperature_c,
                Param::MassKg => car.params.mass_kg,
                Param::RollingResistance => car.params.rolling_resistance,
                Param::DragAreaM2 => car.params.drag_area_m2,
                Param::WindSpeedMps
                | Param::WindFromDeg
                | Param::DriverSpeedOffset
                | Param::DriverDelayS => 0.0,
            }
        })?),
    };
    let mut scenario = Scenario {
        path: path.to_path_buf(),
        text,
        file: f,
        car,
        track,
        sim,
        strategy,
        start: LapStart {
            soc: soc0,
            breaker: BreakerState::default(),
            speed_mps: 0.0,
        },
        race,
        uncertainty,
    };
    scenario.start = scenario.start_with(
        soc0,
        BreakerState::default(),
        &scenario.strategy.target_speed_mps,
    );
    Ok(scenario)
}

/// The lateral limit of `[track.cornering]`: the smallest of the limits given, and all of them.
fn lateral_limit(
    c: &Checker,
    cs: &CorneringSpec,
    gravity_mps2: f64,
) -> Result<(f64, LateralLimit), InputError> {
    let f = "track.cornering";
    let given = cs
        .lateral_accel_mps2
        .map(|a| c.positive(&format!("{f}.lateral_accel_mps2"), a))
        .transpose()?;
    let grip = cs
        .tyre_grip
        .map(|mu| {
            c.positive(&format!("{f}.tyre_grip"), mu)
                .map(|mu| mu * gravity_mps2)
        })
        .transpose()?;
    let share = c.fraction(
        &format!("{f}.twin_axle_load_share"),
        cs.twin_axle_load_share,
    )?;
    if share == 0.0 {
        return Err(c.err(&format!("{f}.twin_axle_load_share"), "must be above 0"));
    }
    let rollover = match (cs.track_width_m, cs.cg_height_m) {
        (None, None) => None,
        (Some(t), Some(h)) => Some(rollover_accel_mps2(
            gravity_mps2,
            c.positive(&format!("{f}.track_width_m"), t)?,
            c.positive(&format!("{f}.cg_height_m"), h)?,
            share,
        )),
        (Some(_), None) => {
            return Err(c.err(
                &format!("{f}.cg_height_m"),
                "roll-over needs cg_height_m with track_width_m",
            ));
        }
        (None, Some(_)) => {
            return Err(c.err(
                &format!("{f}.track_width_m"),
                "roll-over needs track_width_m with cg_height_m",
            ));
        }
    };
    let limit = LateralLimit {
        given_mps2: given,
        grip_mps2: grip,
        rollover_mps2: rollover,
    };
    match limit.binding() {
        Some((a, _)) => Ok((a, limit)),
        None => Err(c.err(
            f,
            "needs a lateral limit: lateral_accel_mps2, tyre_grip, or track_width_m with cg_height_m",
        )),
    }
}

/// The value if it is finite and inside the field's stated range.
pub(crate) fn finite(c: &Checker, field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() {
        c.range(field, v)
    } else {
        Err(c.err(field, "must be a finite number"))
    }
}

fn per_gear(
    c: &Checker,
    field: &str,
    given: &Option<Vec<f64>>,
    global: f64,
    gears: usize,
) -> Result<Vec<f64>, InputError> {
    match given {
        None => Ok(vec![global; gears]),
        Some(v) if v.len() != gears => Err(c.err(
            field,
            format!("needs one value per gear ({gears}), got {}", v.len()),
        )),
        Some(v) => {
            for (i, &x) in v.iter().enumerate() {
                c.positive(&format!("{field}[{i}]"), x)?;
            }
            Ok(v.clone())
        }
    }
}

fn build_shift(c: &Checker, s: &ShiftSpec, gears: usize) -> Result<ThresholdShift, InputError> {
    c.positive("shift.up_rpm", s.up_rpm)?;
    c.positive("shift.down_rpm", s.down_rpm)?;
    let base = Thresholds {
        up_rpm: per_gear(
            c,
            "shift.up_rpm_per_gear",
            &s.up_rpm_per_gear,
            s.up_rpm,
            gears,
        )?,
        down_rpm: per_gear(
            c,
            "shift.down_rpm_per_gear",
            &s.down_rpm_per_gear,
            s.down_rpm,
            gears,
        )?,
    };
    for g in 0..gears {
        if base.down_rpm[g] >= base.up_rpm[g] {
            return Err(c.err(
                "shift",
                format!(
                    "gear {}: the down threshold ({} rpm) must be below the up threshold ({} rpm)",
                    g + 1,
                    base.down_rpm[g],
                    base.up_rpm[g]
                ),
            ));
        }
    }
    let mut sections = Vec::new();
    for (i, sec) in s.sections.iter().enumerate() {
        let f = format!("shift.sections[{i}]");
        c.non_negative(&format!("{f}.start_m"), sec.start_m)?;
        c.non_negative(&format!("{f}.end_m"), sec.end_m)?;
        if sec.end_m <= sec.start_m {
            return Err(c.err(&format!("{f}.end_m"), "must be above start_m"));
        }
        let max_gear = match sec.max_gear {
            None => gears - 1,
            Some(g) if g >= 1 && g <= gears => g - 1,
            Some(g) => {
                return Err(c.err(
                    &format!("{f}.max_gear"),
                    format!("must be a gear 1..{gears}, got {g}"),
                ));
            }
        };
        let up = c.positive(&format!("{f}.up_rpm"), sec.up_rpm.unwrap_or(s.up_rpm))?;
        let down = c.positive(&format!("{f}.down_rpm"), sec.down_rpm.unwrap_or(s.down_rpm))?;
        if down >= up {
            return Err(c.err(&f, "down_rpm must be below up_rpm"));
        }
        if sections
            .iter()
            .any(|o: &ShiftSection| sec.start_m < o.end_m && o.start_m < sec.end_m)
        {
            return Err(c.err(&f, "overlaps another section"));
        }
        sections.push(ShiftSection {
            start_m: sec.start_m,
            end_m: sec.end_m,
            rule: SectionRule {
                up_rpm: up,
                down_rpm: down,
                max_gear,
            },
        });
    }
    Ok(ThresholdShift { base, sections })
}
