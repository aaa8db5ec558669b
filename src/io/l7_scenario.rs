//! L7 scenario files (TOML; docs/scenario.md § "L7 scenario"): parsed with unknown keys denied,
//! validated once on load with the field path in every error, then turned into the model
//! ([`crate::l7`]). Data tables (cycle, cell OCV, motor efficiency map, pedal inputs) are read
//! here too; their paths are relative to the scenario file's folder.
//!
//! Physical parameters have no defaults; solver and controller settings do.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::InputError;
use super::ranges::short;
use super::scenario::{Checker, finite, parse_toml};
use super::tables::{
    check_each, ocv_table, read_columns, read_wide_table, table_error, wide_table_csv,
};
use crate::l7::L7Car;
use crate::l7::body::{Aero, AxleSuspension, Environment, HalfCar};
use crate::l7::control::{Driver, Pedals, PiGains, SpeedProfile};
use crate::l7::dcdc::DcDc;
use crate::l7::driveline::{Brakes, Reduction};
use crate::l7::pack::{Cell, Pack};
use crate::l7::pmsm::{LossModel, Pmsm, RPM_TO_RAD_PER_S};
use crate::l7::sim::{BodyModel, SimSettings, Start};
use crate::l7::tyre::{MagicFormula, Tyre};
use crate::model::table::{Table1, Table2};

/// The schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// An L7 scenario file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct L7ScenarioFile {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Short name.
    pub name: String,
    /// What the scenario is for.
    #[serde(default)]
    pub description: String,
    /// Air, gravity, road.
    pub environment: EnvironmentSpec,
    /// Masses and geometry.
    pub body: BodySpec,
    /// Springs and dampers.
    pub suspension: SuspensionSpec,
    /// Aerodynamic coefficients.
    pub aero: AeroSpec,
    /// Tyres and wheels.
    pub tyre: TyreSpec,
    /// Traction motor and inverter.
    pub motor: MotorSpec,
    /// Reduction and differential.
    pub driveline: DrivelineSpec,
    /// Friction brakes and regeneration blending.
    pub brakes: BrakesSpec,
    /// Li-ion pack.
    pub battery: BatterySpec,
    /// DC-DC converter.
    pub dcdc: DcDcSpec,
    /// Driver.
    pub control: ControlSpec,
    /// Solver settings.
    #[serde(default)]
    pub sim: SimSpec,
}

/// `[environment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Air density, kg/m³.
    pub air_density_kgpm3: f64,
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Wind along the direction of travel, m/s (positive: tail wind).
    #[serde(default)]
    pub wind_speed_mps: f64,
    /// Road grade, % (rise over run × 100, positive uphill), constant.
    pub grade_percent: f64,
}

/// `[body]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// Total mass with driver, kg.
    pub mass_kg: f64,
    /// Wheelbase, m.
    pub wheelbase_m: f64,
    /// Front axle to the car's centre of mass, m.
    pub cg_to_front_axle_m: f64,
    /// Centre-of-mass height above the road, m.
    pub cg_height_m: f64,
    /// Pitch inertia of the sprung body about its centre of mass, kg·m².
    pub pitch_inertia_kgm2: f64,
    /// Unsprung mass of one front wheel corner, kg.
    pub front_unsprung_mass_per_wheel_kg: f64,
    /// Unsprung mass of one rear wheel corner, kg.
    pub rear_unsprung_mass_per_wheel_kg: f64,
}

/// `[suspension]`, per wheel corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuspensionSpec {
    /// Front spring rate at the wheel, N/m.
    pub front_spring_npm: f64,
    /// Front damping at the wheel, N·s/m.
    pub front_damping_nspm: f64,
    /// Rear spring rate at the wheel, N/m.
    pub rear_spring_npm: f64,
    /// Rear damping at the wheel, N·s/m.
    pub rear_damping_nspm: f64,
}

/// `[aero]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroSpec {
    /// Drag coefficient.
    pub drag_coefficient: f64,
    /// Lift coefficient (positive: lift).
    pub lift_coefficient: f64,
    /// Pitching-moment coefficient (positive: nose up).
    pub pitch_moment_coefficient: f64,
    /// Frontal area, m².
    pub frontal_area_m2: f64,
}

/// `[tyre]`, per wheel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TyreSpec {
    /// Effective rolling radius, m.
    pub radius_m: f64,
    /// Spin inertia of one wheel with tyre, hub and disc, kg·m².
    pub wheel_inertia_kgm2: f64,
    /// Rolling-resistance coefficient.
    pub rolling_resistance: f64,
    /// Vertical stiffness of one tyre, N/m.
    pub vertical_stiffness_npm: f64,
    /// Vertical damping of one tyre, N·s/m.
    pub vertical_damping_nspm: f64,
    /// Speed below which slip takes its low-speed form, m/s.
    pub slip_threshold_mps: f64,
    /// Longitudinal Magic Formula.
    pub magic_formula: MagicFormulaSpec,
}

/// `[tyre.magic_formula]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagicFormulaSpec {
    /// Stiffness factor B.
    pub b: f64,
    /// Shape factor C.
    pub c: f64,
    /// Peak factor D.
    pub d: f64,
    /// Curvature factor E.
    pub e: f64,
}

/// `[motor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorSpec {
    /// Efficiency map CSV (motor + inverter): header `torque_nm\speed_rpm` then speeds; rows of
    /// torque then efficiencies.
    pub efficiency_map_csv: PathBuf,
    /// Peak torque, N·m.
    pub peak_torque_nm: f64,
    /// Power limit, W.
    pub max_power_w: f64,
    /// Top speed, rpm.
    pub max_speed_rpm: f64,
    /// Rotor inertia, kg·m².
    pub rotor_inertia_kgm2: f64,
}

/// `[driveline]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivelineSpec {
    /// Motor speed over wheel speed.
    pub reduction_ratio: f64,
    /// Reduction and differential efficiency.
    pub efficiency: f64,
}

/// `[brakes]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrakesSpec {
    /// Largest friction torque of the four wheels, N·m.
    pub max_torque_nm: f64,
    /// Front share of the friction torque.
    pub front_share: f64,
    /// Regeneration fades out between twice this speed and this speed, m/s.
    pub regen_fade_speed_mps: f64,
    /// Smoothing speed of the Coulomb friction at rest, m/s.
    #[serde(default = "default_brake_smoothing")]
    pub smoothing_speed_mps: f64,
}

fn default_brake_smoothing() -> f64 {
    0.05
}

/// `[battery]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatterySpec {
    /// Cell OCV table CSV (`soc, ocv_v`).
    pub cell_ocv_csv: PathBuf,
    /// Cell capacity, A·h.
    pub cell_capacity_ah: f64,
    /// Cell series resistance R0, Ω.
    pub cell_r0_ohm: f64,
    /// Cell polarisation resistance R1, Ω.
    pub cell_r1_ohm: f64,
    /// Cell polarisation capacitance C1, F.
    pub cell_c1_f: f64,
    /// Largest cell charge current, A.
    pub cell_max_charge_current_a: f64,
    /// Largest cell discharge current, A.
    pub cell_max_discharge_current_a: f64,
    /// Cell cut-off voltage, V.
    pub cell_min_voltage_v: f64,
    /// Cells in series.
    pub cells_in_series: u32,
    /// Strings in parallel.
    pub strings_in_parallel: u32,
    /// SOC at the start.
    pub initial_soc: f64,
}

/// `[dcdc]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcDcSpec {
    /// Efficiency.
    pub efficiency: f64,
    /// Motor-side bus voltage, V.
    pub motor_side_voltage_v: f64,
}

/// The driver modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// Follow `cycle_csv` with the PI controller.
    Cycle,
    /// Cruise at `cruise_speed_kmh` for `duration_s`.
    Cruise,
    /// Replay `pedals_csv` for `duration_s`.
    Pedals,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// Who drives.
    pub mode: ControlMode,
    /// Driving cycle CSV (`time_s, speed_kmh`), mode `cycle`.
    #[serde(default)]
    pub cycle_csv: Option<PathBuf>,
    /// Set speed, km/h, mode `cruise`.
    #[serde(default)]
    pub cruise_speed_kmh: Option<f64>,
    /// Acceleration of the cruise reference ramp, m/s², mode `cruise`.
    #[serde(default)]
    pub cruise_accel_mps2: Option<f64>,
    /// Pedal inputs CSV (`time_s, accelerator, brake`), mode `pedals`.
    #[serde(default)]
    pub pedals_csv: Option<PathBuf>,
    /// How long to drive, s, modes `cruise` and `pedals`.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Speed at the start, km/h.
    #[serde(default)]
    pub initial_speed_kmh: f64,
    /// Proportional gain, N per m/s (speed modes).
    #[serde(default)]
    pub kp_n_per_mps: Option<f64>,
    /// Integral gain, N per m (speed modes).
    #[serde(default)]
    pub ki_n_per_m: Option<f64>,
    /// Below this speed with the reference at rest, the brakes hold the car, m/s.
    #[serde(default = "default_stop_speed")]
    pub stop_speed_mps: f64,
    /// Holding brake as a share of the largest friction torque.
    #[serde(default = "default_hold_share")]
    pub hold_share: f64,
    /// Add the model-based feed-forward to the PI (speed modes).
    #[serde(default = "default_feed_forward")]
    pub feed_forward: bool,
}

fn default_stop_speed() -> f64 {
    0.3
}
fn default_hold_share() -> f64 {
    0.3
}
fn default_feed_forward() -> bool {
    true
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// Integrator step, s.
    #[serde(default = "default_step")]
    pub step_s: f64,
    /// Driver update period, s (a whole number of steps).
    #[serde(default = "default_control_period")]
    pub control_period_s: f64,
    /// Trace sample period, s (a whole number of control periods).
    #[serde(default = "default_trace_period")]
    pub trace_period_s: f64,
    /// `half_car` (default) or `advance_only`.
    #[serde(default = "default_body_model")]
    pub body_model: BodyModel,
}

fn default_step() -> f64 {
    0.005
}
fn default_control_period() -> f64 {
    0.01
}
fn default_trace_period() -> f64 {
    0.1
}
fn default_body_model() -> BodyModel {
    BodyModel::HalfCar
}

impl Default for SimSpec {
    fn default() -> Self {
        Self {
            step_s: default_step(),
            control_period_s: default_control_period(),
            trace_period_s: default_trace_period(),
            body_model: default_body_model(),
        }
    }
}

/// A loaded, validated L7 scenario and the model built from it.
#[derive(Debug, Clone)]
pub struct L7Scenario {
    /// Where it was read from.
    pub path: PathBuf,
    /// The file's text, for copies into results.
    pub text: String,
    /// The file as parsed.
    pub file: L7ScenarioFile,
    /// The car.
    pub car: L7Car,
    /// The driver.
    pub driver: Driver,
    /// Solver settings.
    pub settings: SimSettings,
    /// Start of the run.
    pub start: Start,
}

impl L7Scenario {
    /// Reads, parses and validates a scenario file and the tables it names.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        Self::read(path, None)
    }

    /// Like [`L7Scenario::load`], but follows the cycle in `cycle` (whatever the file's
    /// `[control]` mode says; its gains are used).
    pub fn load_with_cycle(path: &Path, cycle: &Path) -> Result<Self, InputError> {
        Self::read(path, Some(cycle))
    }

    fn read(path: &Path, cycle: Option<&Path>) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
        let file: L7ScenarioFile = parse_toml(path, &text)?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        build(path, &dir, text, file, cycle)
    }
}

fn build(
    path: &Path,
    dir: &Path,
    text: String,
    f: L7ScenarioFile,
    cycle_override: Option<&Path>,
) -> Result<L7Scenario, InputError> {
    let c = Checker {
        path,
        ranges: super::ranges::L7,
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
    if steps > super::ranges::MAX_STEPS {
        return Err(c.err(
            "sim.step_s",
            format!(
                "the run of {} s in steps of {} s takes {} steps, beyond the limit of {}: take a longer step or a shorter run",
                short(t1 - t0),
                short(step),
                short(steps.round()),
                short(super::ranges::MAX_STEPS)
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

/// The fastest speed a driving cycle may ask for, km/h (as `control.cruise_speed_kmh`).
pub const MAX_CYCLE_SPEED_KMH: f64 = 300.0;

/// A driving cycle: columns `time_s` (strictly increasing) and `speed_kmh` in [0, 300].
pub fn read_cycle(path: &Path) -> Result<SpeedProfile, InputError> {
    let cols = read_columns(path, &["time_s", "speed_kmh"])?;
    check_each(path, &cols, 0, "time_s", |v| v >= 0.0, "must be ≥ 0")?;
    check_each(path, &cols, 1, "speed_kmh", |v| v >= 0.0, "must be ≥ 0")?;
    // The cruise speed's range (io::ranges): a cell of 1e308 km/h is a typo, not a cycle.
    let top = |v: f64| v <= MAX_CYCLE_SPEED_KMH;
    check_each(path, &cols, 1, "speed_kmh", top, "is outside [0, 300] km/h")?;
    let speeds = cols.values[1].iter().map(|k| k / 3.6).collect();
    let table = Table1::new("time_s", cols.values[0].clone(), speeds)
        .map_err(|e| table_error(path, &cols, "time_s", e))?;
    Ok(SpeedProfile::new(table))
}

/// Pedal inputs: columns `time_s` (strictly increasing), `accelerator` and `brake` in [0, 1].
pub fn read_pedals(path: &Path) -> Result<Pedals, InputError> {
    let cols = read_columns(path, &["time_s", "accelerator", "brake"])?;
    check_each(path, &cols, 0, "time_s", |v| v >= 0.0, "must be ≥ 0")?;
    let unit = |v: f64| (0.0..=1.0).contains(&v);
    check_each(path, &cols, 1, "accelerator", unit, "is outside [0, 1]")?;
    check_each(path, &cols, 2, "brake", unit, "is outside [0, 1]")?;
    let t = cols.values[0].clone();
    let table = |k: usize| {
        Table1::new("time_s", t.clone(), cols.values[k].clone())
            .map_err(|e| table_error(path, &cols, "time_s", e))
    };
    Ok(Pedals {
        accelerator: table(1)?,
        brake: table(2)?,
    })
}

/// A cell OCV table: columns `soc` in [0, 1] (strictly increasing) and `ocv_v` > 0.
pub fn read_ocv_table(path: &Path) -> Result<Table1, InputError> {
    ocv_table(path, &read_columns(path, &["soc", "ocv_v"])?)
}

/// Name of the first header cell of an efficiency map.
pub const EFFICIENCY_MAP_CORNER: &str = "torque_nm\\speed_rpm";

/// A motor + inverter efficiency map in wide layout: header `torque_nm\speed_rpm` followed by
/// the speeds (rpm, > 0, increasing); each row a torque (N·m, > 0, increasing) followed by the
/// efficiencies in (0, 1].
pub fn read_efficiency_map(path: &Path) -> Result<Table2, InputError> {
    let (map, lines) = read_wide_table(path, "torque_nm", "speed_rpm")?;
    let torques = map.x_axis().points();
    let speeds = map.y_axis().points();
    if let Some(i) = torques.iter().position(|&t| t <= 0.0) {
        return Err(InputError::at(
            path,
            format!("row {}, column torque_nm", lines[i]),
            "must be > 0 (the efficiency is not defined at zero torque)",
        ));
    }
    if speeds[0] <= 0.0 {
        return Err(InputError::at(
            path,
            "header",
            "speeds must be > 0 rpm (the efficiency is not defined at standstill)",
        ));
    }
    for (i, line) in lines.iter().enumerate() {
        for (j, n) in speeds.iter().enumerate() {
            let eta = map.node(i, j);
            if !(eta > 0.0 && eta <= 1.0) {
                return Err(InputError::at(
                    path,
                    format!("row {line}, column {} ({n} speed_rpm)", j + 2),
                    format!("efficiency {eta} is outside (0, 1]"),
                ));
            }
        }
    }
    Ok(map)
}

/// Writes an efficiency map generated from a loss model, with a comment header that documents
/// it, in the layout [`read_efficiency_map`] reads.
pub fn efficiency_map_csv(
    model: &LossModel,
    torques_nm: &[f64],
    speeds_rpm: &[f64],
    provenance: &str,
) -> String {
    let comments = format!(
        "{provenance}\nGenerated from P_loss = k_c T^2 + k_i w + k_w w^3 + C with k_c = {} W/(N m)^2, k_i = {} W s/rad, k_w = {} W s^3/rad^3, C = {} W;\nefficiency = T w / (T w + P_loss). Rows: torque (N m). Columns: speed (rpm). Cells: efficiency (motor + inverter).",
        model.copper_w_per_nm2,
        model.iron_w_s_per_rad,
        model.windage_w_s3_per_rad3,
        model.constant_w
    );
    wide_table_csv(
        &comments,
        EFFICIENCY_MAP_CORNER,
        torques_nm,
        speeds_rpm,
        4,
        |t, n| model.efficiency(t, n * RPM_TO_RAD_PER_S),
    )
}
