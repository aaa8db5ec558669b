//! Validation of an L7 scenario file and the model built from it.

use super::{
    ControlMode, ControlSpec, L7Scenario, L7ScenarioFile, SCHEMA_VERSION, read_cycle,
    read_efficiency_map, read_ocv_table, read_pedals,
};
use std::path::Path;

use crate::io::error::InputError;
use crate::io::ranges::short;
use crate::io::scenario::{Checker, finite};
use crate::l7::L7Car;
use crate::l7::body::{Aero, AxleSuspension, Environment, HalfCar};
use crate::l7::control::{Driver, PiGains};
use crate::l7::dcdc::DcDc;
use crate::l7::driveline::{Brakes, Reduction};
use crate::l7::pack::{Cell, Pack};
use crate::l7::pmsm::{Pmsm, RPM_TO_RAD_PER_S};
use crate::l7::sim::{SimSettings, Start};
use crate::l7::tyre::{MagicFormula, Tyre};

pub(super) fn build(
    path: &Path,
    dir: &Path,
    text: String,
    f: L7ScenarioFile,
    cycle_override: Option<&Path>,
) -> Result<L7Scenario, InputError> {
    let c = Checker {
        path,
        ranges: crate::io::ranges::L7,
    };
    if f.schema_version != SCHEMA_VERSION {
        return Err(c.err(
            "schema_version",
            format!(
                "this evlap reads L7 scenario version {SCHEMA_VERSION}, the file is version {}",
                f.schema_version
            ),
        ));
    }

    let e = &f.environment;
    let grade = finite(&c, "environment.grade_percent", e.grade_percent)?;
    if grade.abs() > 50.0 {
        return Err(c.err(
            "environment.grade_percent",
            format!("{grade} % is outside ±50 %"),
        ));
    }
    let env = Environment {
        air_density_kgpm3: c.non_negative("environment.air_density_kgpm3", e.air_density_kgpm3)?,
        gravity_mps2: c.positive("environment.gravity_mps2", e.gravity_mps2)?,
        wind_speed_mps: finite(&c, "environment.wind_speed_mps", e.wind_speed_mps)?,
        grade_rad: (grade / 100.0).atan(),
    };

    let t = &f.tyre;
    let mf = &t.magic_formula;
    let tyre = Tyre {
        radius_m: c.positive("tyre.radius_m", t.radius_m)?,
        wheel_inertia_kgm2: c.positive("tyre.wheel_inertia_kgm2", t.wheel_inertia_kgm2)?,
        rolling_resistance: c.non_negative("tyre.rolling_resistance", t.rolling_resistance)?,
        vertical_stiffness_npm: c
            .positive("tyre.vertical_stiffness_npm", t.vertical_stiffness_npm)?,
        vertical_damping_nspm: c
            .non_negative("tyre.vertical_damping_nspm", t.vertical_damping_nspm)?,
        slip_threshold_mps: c.positive("tyre.slip_threshold_mps", t.slip_threshold_mps)?,
        magic_formula: MagicFormula {
            b: c.positive("tyre.magic_formula.b", mf.b)?,
            c: c.positive("tyre.magic_formula.c", mf.c)?,
            d: c.positive("tyre.magic_formula.d", mf.d)?,
            e: finite(&c, "tyre.magic_formula.e", mf.e)?,
        },
    };
    if mf.e > 1.0 {
        return Err(c.err(
            "tyre.magic_formula.e",
            format!(
                "E = {} > 1 makes the force fall back through zero at large slip",
                mf.e
            ),
        ));
    }

    let b = &f.body;
    let s = &f.suspension;
    let a = &f.aero;
    let mass = c.positive("body.mass_kg", b.mass_kg)?;
    let wheelbase = c.positive("body.wheelbase_m", b.wheelbase_m)?;
    let cg_x = c.positive("body.cg_to_front_axle_m", b.cg_to_front_axle_m)?;
    if cg_x >= wheelbase {
        return Err(c.err(
            "body.cg_to_front_axle_m",
            format!("{cg_x} m must lie between the axles (wheelbase {wheelbase} m)"),
        ));
    }
    let body = HalfCar {
        mass_kg: mass,
        wheelbase_m: wheelbase,
        cg_to_front_axle_m: cg_x,
        cg_height_m: c.positive("body.cg_height_m", b.cg_height_m)?,
        pitch_inertia_kgm2: c.positive("body.pitch_inertia_kgm2", b.pitch_inertia_kgm2)?,
        unsprung_front_kg: 2.0
            * c.positive(
                "body.front_unsprung_mass_per_wheel_kg",
                b.front_unsprung_mass_per_wheel_kg,
            )?,
        unsprung_rear_kg: 2.0
            * c.positive(
                "body.rear_unsprung_mass_per_wheel_kg",
                b.rear_unsprung_mass_per_wheel_kg,
            )?,
        front: AxleSuspension {
            spring_npm: 2.0 * c.positive("suspension.front_spring_npm", s.front_spring_npm)?,
            damping_nspm: 2.0
                * c.non_negative("suspension.front_damping_nspm", s.front_damping_nspm)?,
        },
        rear: AxleSuspension {
            spring_npm: 2.0 * c.positive("suspension.rear_spring_npm", s.rear_spring_npm)?,
            damping_nspm: 2.0
                * c.non_negative("suspension.rear_damping_nspm", s.rear_damping_nspm)?,
        },
        aero: Aero {
            drag_coefficient: c.non_negative("aero.drag_coefficient", a.drag_coefficient)?,
            lift_coefficient: finite(&c, "aero.lift_coefficient", a.lift_coefficient)?,
            pitch_moment_coefficient: finite(
                &c,
                "aero.pitch_moment_coefficient",
                a.pitch_moment_coefficient,
            )?,
            frontal_area_m2: c.non_negative("aero.frontal_area_m2", a.frontal_area_m2)?,
        },
    };
    if body.unsprung_kg() >= mass {
        return Err(c.err(
            "body",
            format!(
                "the four unsprung corners ({} kg) must weigh less than the car ({mass} kg)",
                body.unsprung_kg()
            ),
        ));
    }
    let sp = body.sprung(tyre.radius_m);
    if !(sp.to_front_m > 0.0 && sp.to_rear_m > 0.0) {
        return Err(c.err(
            "body.cg_to_front_axle_m",
            "with the unsprung masses at the axles, the sprung body's centre of mass falls outside the wheelbase",
        ));
    }
    if sp.height_m <= 0.0 {
        return Err(c.err(
            "body.cg_height_m",
            "with the unsprung masses at wheel-centre height, the sprung body's centre of mass is below the road",
        ));
    }

    let m = &f.motor;
    let map_path = dir.join(&m.efficiency_map_csv);
    let eff =
        read_efficiency_map(&map_path).map_err(|e| e.named_by(path, "motor.efficiency_map_csv"))?;
    let motor = Pmsm::from_efficiency_map(
        c.positive("motor.peak_torque_nm", m.peak_torque_nm)?,
        c.positive("motor.max_power_w", m.max_power_w)?,
        c.positive("motor.max_speed_rpm", m.max_speed_rpm)? * RPM_TO_RAD_PER_S,
        c.non_negative("motor.rotor_inertia_kgm2", m.rotor_inertia_kgm2)?,
        &eff,
    )
    .map_err(|e| InputError::file(&map_path, e.to_string()))?;

    let d = &f.driveline;
    let reduction = Reduction {
        ratio: c.positive("driveline.reduction_ratio", d.reduction_ratio)?,
        efficiency: c.efficiency("driveline.efficiency", d.efficiency)?,
    };

    let br = &f.brakes;
    let brakes = Brakes {
        max_torque_nm: c.positive("brakes.max_torque_nm", br.max_torque_nm)?,
        front_share: c.fraction("brakes.front_share", br.front_share)?,
        smoothing_speed_mps: c.positive("brakes.smoothing_speed_mps", br.smoothing_speed_mps)?,
        regen_fade_speed_mps: c
            .non_negative("brakes.regen_fade_speed_mps", br.regen_fade_speed_mps)?,
    };

    let bt = &f.battery;
    let cell = Cell {
        ocv_v: read_ocv_table(&dir.join(&bt.cell_ocv_csv))
            .map_err(|e| e.named_by(path, "battery.cell_ocv_csv"))?,
        r0_ohm: c.positive("battery.cell_r0_ohm", bt.cell_r0_ohm)?,
        r1_ohm: c.positive("battery.cell_r1_ohm", bt.cell_r1_ohm)?,
        c1_f: c.positive("battery.cell_c1_f", bt.cell_c1_f)?,
        capacity_ah: c.positive("battery.cell_capacity_ah", bt.cell_capacity_ah)?,
        max_charge_current_a: c.non_negative(
            "battery.cell_max_charge_current_a",
            bt.cell_max_charge_current_a,
        )?,
        max_discharge_current_a: c.positive(
            "battery.cell_max_discharge_current_a",
            bt.cell_max_discharge_current_a,
        )?,
        min_voltage_v: c.non_negative("battery.cell_min_voltage_v", bt.cell_min_voltage_v)?,
    };
    let pack = Pack {
        cell,
        cells_in_series: c.count("battery.cells_in_series", bt.cells_in_series)?,
        strings_in_parallel: c.count("battery.strings_in_parallel", bt.strings_in_parallel)?,
    };
    let soc0 = c.fraction("battery.initial_soc", bt.initial_soc)?;
    let ocv0 = pack.cell.ocv_v.eval(soc0);
    if pack.cell.min_voltage_v >= ocv0 {
        return Err(c.err(
            "battery.cell_min_voltage_v",
            format!(
                "{} V is not below the cell's open-circuit voltage at the initial SOC ({ocv0:.3} V)",
                pack.cell.min_voltage_v
            ),
        ));
    }

    let dc = &f.dcdc;
    let dcdc = DcDc {
        efficiency: c.efficiency("dcdc.efficiency", dc.efficiency)?,
        motor_side_voltage_v: c.positive("dcdc.motor_side_voltage_v", dc.motor_side_voltage_v)?,
    };

    let driver = build_driver(&c, dir, &f.control, cycle_override)?;

    let sm = &f.sim;
    let step = c.positive("sim.step_s", sm.step_s)?;
    let period = c.positive("sim.control_period_s", sm.control_period_s)?;
    let trace = c.positive("sim.trace_period_s", sm.trace_period_s)?;
    whole_multiple(&c, "sim.control_period_s", period, step, "sim.step_s")?;
    whole_multiple(
        &c,
        "sim.trace_period_s",
        trace,
        period,
        "sim.control_period_s",
    )?;
    if step > 0.02 {
        return Err(c.err(
            "sim.step_s",
            format!("{step} s is too coarse for the wheel hop (≈ 15 Hz): use ≤ 0.02 s"),
        ));
    }
    let (t0, t1) = driver.span_s();
    let steps = (t1 - t0) / step;
    if steps > crate::io::ranges::MAX_STEPS {
        return Err(c.err(
            "sim.step_s",
            format!(
                "the run of {} s in steps of {} s takes {} steps, beyond the limit of {}: take a longer step or a shorter run",
                short(t1 - t0),
                short(step),
                short(steps.round()),
                short(crate::io::ranges::MAX_STEPS)
            ),
        ));
    }
    let settings = SimSettings {
        step_s: step,
        control_period_s: period,
        trace_period_s: trace,
        body_model: sm.body_model,
    };
    let start = Start {
        soc: soc0,
        speed_mps: c.non_negative("control.initial_speed_kmh", f.control.initial_speed_kmh)? / 3.6,
        vertical: None,
    };

    Ok(L7Scenario {
        path: path.to_path_buf(),
        text,
        file: f,
        car: L7Car {
            env,
            body,
            tyre,
            motor,
            reduction,
            brakes,
            pack,
            dcdc,
        },
        driver,
        settings,
        start,
    })
}

fn whole_multiple(
    c: &Checker,
    field: &str,
    value: f64,
    unit: f64,
    unit_field: &str,
) -> Result<(), InputError> {
    let n = value / unit;
    if n < 1.0 - 1e-9 || (n - n.round()).abs() > 1e-6 {
        return Err(c.err(
            field,
            format!("{value} s must be a whole number of {unit_field} ({unit} s)"),
        ));
    }
    Ok(())
}

fn build_driver(
    c: &Checker,
    dir: &Path,
    ctl: &ControlSpec,
    cycle_override: Option<&Path>,
) -> Result<Driver, InputError> {
    let need = |field: &str, v: Option<f64>, mode: &str| {
        v.ok_or_else(|| {
            c.err(
                &format!("control.{field}"),
                format!("is required with mode = \"{mode}\""),
            )
        })
    };
    let gains = |mode: &str| -> Result<PiGains, InputError> {
        Ok(PiGains {
            kp_n_per_mps: c.non_negative(
                "control.kp_n_per_mps",
                need("kp_n_per_mps", ctl.kp_n_per_mps, mode)?,
            )?,
            ki_n_per_m: c.non_negative(
                "control.ki_n_per_m",
                need("ki_n_per_m", ctl.ki_n_per_m, mode)?,
            )?,
            stop_speed_mps: c.non_negative("control.stop_speed_mps", ctl.stop_speed_mps)?,
            hold_share: c.fraction("control.hold_share", ctl.hold_share)?,
            feed_forward: ctl.feed_forward,
        })
    };
    if let Some(cycle) = cycle_override {
        return Ok(Driver::Cycle {
            profile: read_cycle(cycle)?,
            gains: gains("cycle")?,
        });
    }
    match ctl.mode {
        ControlMode::Cycle => {
            let p = ctl
                .cycle_csv
                .as_ref()
                .ok_or_else(|| c.err("control.cycle_csv", "is required with mode = \"cycle\""))?;
            Ok(Driver::Cycle {
                profile: read_cycle(&dir.join(p))
                    .map_err(|e| e.named_by(c.path, "control.cycle_csv"))?,
                gains: gains("cycle")?,
            })
        }
        ControlMode::Cruise => Ok(Driver::Cruise {
            speed_mps: c.positive(
                "control.cruise_speed_kmh",
                need("cruise_speed_kmh", ctl.cruise_speed_kmh, "cruise")?,
            )? / 3.6,
            accel_mps2: c.positive(
                "control.cruise_accel_mps2",
                need("cruise_accel_mps2", ctl.cruise_accel_mps2, "cruise")?,
            )?,
            duration_s: c.positive(
                "control.duration_s",
                need("duration_s", ctl.duration_s, "cruise")?,
            )?,
            gains: gains("cruise")?,
        }),
        ControlMode::Pedals => {
            let p = ctl
                .pedals_csv
                .as_ref()
                .ok_or_else(|| c.err("control.pedals_csv", "is required with mode = \"pedals\""))?;
            Ok(Driver::Pedals {
                pedals: read_pedals(&dir.join(p))
                    .map_err(|e| e.named_by(c.path, "control.pedals_csv"))?,
                duration_s: c.positive(
                    "control.duration_s",
                    need("duration_s", ctl.duration_s, "pedals")?,
                )?,
            })
        }
    }
}
