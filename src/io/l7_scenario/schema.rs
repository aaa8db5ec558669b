//! The L7 scenario file as written: its TOML tables, unknown keys denied.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::l7::sim::BodyModel;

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
