//! The scenario file's schema as written: one serde struct per TOML table, unknown keys denied.
//! Validation and the model built from it are in [`super::build`].

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::model::breaker::TripAction;
use crate::model::controller::BatteryCurrentModel;
use crate::model::cornering::CornerLine;

/// The schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Short name.
    pub name: String,
    /// What the scenario is for.
    #[serde(default)]
    pub description: String,
    /// Air and gravity.
    pub environment: EnvironmentSpec,
    /// Track data.
    pub track: TrackSpec,
    /// Vehicle body.
    pub vehicle: VehicleSpec,
    /// Motor.
    pub motor: MotorSpec,
    /// Chain and hub.
    pub drivetrain: DrivetrainSpec,
    /// Motor controller.
    pub controller: ControllerSpec,
    /// Battery pack.
    pub battery: BatterySpec,
    /// Breaker.
    pub breaker: BreakerSpec,
    /// Driver.
    pub driver: DriverSpec,
    /// Gear-shift strategy.
    pub shift: ShiftSpec,
    /// Simulation settings.
    #[serde(default)]
    pub sim: SimSpec,
    /// Race rules (docs/race.md).
    #[serde(default)]
    pub race: RaceSpec,
    /// The car's uncertainty (optional; `evlap assess`, `evlap optimise --robust`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<super::uncertainty::UncertaintySpec>,
}

/// `[race]`: the KV-40 event's format, with defaults for what the rules leave open.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RaceSpec {
    /// Timed attacks on one charge.
    #[serde(default = "default_attacks")]
    pub attacks: usize,
    /// `standing` or `flying` (default: as `[sim] start`).
    #[serde(default)]
    pub start: Option<StartKind>,
    /// Speed at a flying start, km/h (default: each attack's target at the line).
    #[serde(default)]
    pub flying_start_speed_kmh: Option<f64>,
    /// Rest between attacks, s.
    #[serde(default = "default_rest")]
    pub rest_s: f64,
    /// SOC that must remain at the end.
    #[serde(default = "default_reserve")]
    pub soc_reserve: f64,
    /// Breaker trips allowed over the race.
    #[serde(default)]
    pub max_breaker_trips: u32,
    /// Largest breaker heat allowed, fraction of the trip threshold (default 1: up to the trip).
    #[serde(default = "default_max_heat")]
    pub max_breaker_heat: f64,
}

fn default_max_heat() -> f64 {
    1.0
}

fn default_attacks() -> usize {
    3
}
fn default_rest() -> f64 {
    600.0
}
fn default_reserve() -> f64 {
    0.05
}

impl Default for RaceSpec {
    fn default() -> Self {
        Self {
            attacks: default_attacks(),
            start: None,
            flying_start_speed_kmh: None,
            rest_s: default_rest(),
            soc_reserve: default_reserve(),
            max_breaker_trips: 0,
            max_breaker_heat: default_max_heat(),
        }
    }
}

/// `[environment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Air density, kg/m³.
    pub air_density_kgpm3: f64,
    /// Gravity, m/s².
    pub gravity_mps2: f64,
    /// Wind along the direction of travel, m/s (positive = tail wind).
    #[serde(default)]
    pub wind_speed_mps: f64,
}

/// `[track]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackSpec {
    /// Profile CSV with `s_m, x_m, y_m` and an elevation column.
    pub profile_csv: PathBuf,
    /// Name of the elevation column.
    #[serde(default = "default_elevation_column")]
    pub elevation_column: String,
    /// Lap length, m; default: the last profile distance plus the closing segment back to the
    /// first point of the centre line.
    #[serde(default)]
    pub lap_length_m: Option<f64>,
    /// Corner table CSV (names and distances of the corners).
    #[serde(default)]
    pub corners_csv: Option<PathBuf>,
    /// Optional cornering speed limit.
    #[serde(default)]
    pub cornering: Option<CorneringSpec>,
}

fn default_elevation_column() -> String {
    "z_smooth_m".into()
}

/// `[track.cornering]`.
///
/// The lateral limit is the smallest of those given: `lateral_accel_mps2` directly, tyre grip
/// `tyre_grip · g`, and roll-over `g · twin_axle_load_share · (track_width_m / 2) / cg_height_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorneringSpec {
    /// The line whose curvature sets the limit: `centre` (default) or `racing`.
    #[serde(default)]
    pub line: CornerLine,
    /// Racing line CSV (`x_m, y_m` in the profile's frame, closed loop; TUMFTM layout with a
    /// commented header accepted). Required with `line = "racing"`.
    #[serde(default)]
    pub racing_line_csv: Option<PathBuf>,
    /// Lateral acceleration limit given directly, m/s².
    #[serde(default)]
    pub lateral_accel_mps2: Option<f64>,
    /// Usable tyre grip μ (side force over load).
    #[serde(default)]
    pub tyre_grip: Option<f64>,
    /// Track width of the twin axle, m (roll-over, with `cg_height_m`).
    #[serde(default)]
    pub track_width_m: Option<f64>,
    /// Height of the centre of gravity with the driver, m.
    #[serde(default)]
    pub cg_height_m: Option<f64>,
    /// Share of the weight on the twin axle of a three-wheeler (1: a rigid four-wheeler).
    #[serde(default = "default_twin_share")]
    pub twin_axle_load_share: f64,
    /// Braking deceleration the driver uses before corners, m/s².
    pub brake_decel_mps2: f64,
    /// Gaussian smoothing of the line's curvature, m.
    #[serde(default = "default_smoothing")]
    pub curvature_smoothing_m: f64,
}

fn default_twin_share() -> f64 {
    1.0
}

fn default_smoothing() -> f64 {
    8.0
}

/// `[vehicle]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Mass with driver, kg.
    pub mass_kg: f64,
    /// Driven wheel rolling radius, m.
    pub wheel_radius_m: f64,
    /// Drag coefficient C_d.
    pub drag_coefficient: f64,
    /// Frontal area, m².
    pub frontal_area_m2: f64,
    /// Rolling-resistance coefficient C_rr.
    pub rolling_resistance: f64,
    /// Rotating inertia referred to the wheel, kg·m².
    #[serde(default)]
    pub rotating_inertia_kgm2: f64,
    /// Front track, m (informational).
    #[serde(default)]
    pub front_track_m: Option<f64>,
    /// Wheelbase, m (informational).
    #[serde(default)]
    pub wheelbase_m: Option<f64>,
}

/// `[motor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorSpec {
    /// Torque map CSV (wide layout, see `io::tables::read_motor_map`).
    pub map_csv: PathBuf,
    /// Back-EMF constant, V·s/rad.
    pub back_emf_vs_per_rad: f64,
    /// Armature resistance, Ω.
    pub armature_resistance_ohm: f64,
}

/// `[drivetrain]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivetrainSpec {
    /// Motor sprocket teeth.
    pub driver_sprocket_teeth: u32,
    /// Wheel sprocket teeth.
    pub driven_sprocket_teeth: u32,
    /// Chain efficiency.
    pub chain_efficiency: f64,
    /// Hub ratios (output/input), lowest gear first.
    pub hub_ratios: Vec<f64>,
    /// Hub efficiency per gear.
    pub hub_efficiencies: Vec<f64>,
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Motor-current rating, A.
    pub motor_current_rating_a: f64,
    /// Converter efficiency.
    pub efficiency: f64,
    /// Default battery-current limit, A; default: the breaker's rating × strings in parallel.
    #[serde(default)]
    pub battery_current_limit_a: Option<f64>,
    /// `power_balance` (default) or `equals_demand` (paper A).
    #[serde(default = "default_current_model")]
    pub battery_current_model: BatteryCurrentModel,
    /// Low-voltage cutback: the controller holds the battery current so that the terminal
    /// voltage stays at or above this, V (at least `battery.cutoff_voltage_v`; default: none).
    #[serde(default)]
    pub undervoltage_limit_v: Option<f64>,
    /// I²t limiter: the controller holds the battery current so that the breaker's modelled
    /// heat stays at or below this fraction of its trip heat, in (0, 1] (default: none).
    #[serde(default)]
    pub breaker_heat_limit: Option<f64>,
}

fn default_current_model() -> BatteryCurrentModel {
    BatteryCurrentModel::PowerBalance
}

/// `[battery]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatterySpec {
    /// Cell table CSV (`soc, ocv_v, r_int_ohm`).
    pub cell_csv: PathBuf,
    /// Cell capacity, A·h.
    pub cell_capacity_ah: f64,
    /// Cells in series.
    pub cells_in_series: u32,
    /// Strings in parallel.
    pub strings_in_parallel: u32,
    /// Holder, wiring and breaker resistance, Ω.
    pub extra_resistance_ohm: f64,
    /// SOC at the start of the first lap.
    pub initial_soc: f64,
    /// Terminal voltage cut-off, V.
    pub cutoff_voltage_v: f64,
}

/// `[breaker]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BreakerSpec {
    /// Rated current, A.
    pub rated_current_a: f64,
    /// Ultimate trip multiple.
    pub ultimate_trip_multiple: f64,
    /// Share of heating on the fast node.
    pub fast_share: f64,
    /// Fast node time constant, s.
    pub fast_time_constant_s: f64,
    /// Slow node time constant, s.
    pub slow_time_constant_s: f64,
    /// `end` (default), `coast` or `reset`.
    #[serde(default = "default_trip_action")]
    pub on_trip: TripAction,
    /// With `reset`: heat fraction below which it can be reset.
    #[serde(default = "default_reset_fraction")]
    pub reset_heat_fraction: f64,
}

fn default_trip_action() -> TripAction {
    TripAction::End
}

fn default_reset_fraction() -> f64 {
    0.7
}

/// `[driver]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverSpec {
    /// Proportional gain, A/(m/s).
    pub kp_a_per_mps: f64,
    /// Integral gain, A/m.
    pub ki_a_per_m: f64,
    /// Derivative gain, A/(m/s²).
    #[serde(default)]
    pub kd_a_per_mps2: f64,
    /// Largest current demand, A.
    pub max_current_a: f64,
    /// Constant target speed, km/h (one of this or `target_table_csv`).
    #[serde(default)]
    pub target_speed_kmh: Option<f64>,
    /// Target table CSV `distance_m, target_speed_kmh`.
    #[serde(default)]
    pub target_table_csv: Option<PathBuf>,
}

/// `[shift]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShiftSpec {
    /// Shift up above this motor speed, rpm (all gears unless `up_rpm_per_gear`).
    pub up_rpm: f64,
    /// Shift down below this motor speed, rpm.
    pub down_rpm: f64,
    /// Per-gear up thresholds, rpm (one per gear).
    #[serde(default)]
    pub up_rpm_per_gear: Option<Vec<f64>>,
    /// Per-gear down thresholds, rpm.
    #[serde(default)]
    pub down_rpm_per_gear: Option<Vec<f64>>,
    /// Minimum time between shifts, s.
    #[serde(default = "default_min_interval")]
    pub min_interval_s: f64,
    /// Time without drive during a shift, s.
    #[serde(default)]
    pub duration_s: f64,
    /// Most gears one shift may move (one pause); 1 (the default) is one gear at a time.
    #[serde(default = "default_max_gears_per_shift")]
    pub max_gears_per_shift: u32,
    /// Track sections with their own thresholds or a gear limit.
    #[serde(default)]
    pub sections: Vec<SectionSpec>,
}

fn default_max_gears_per_shift() -> u32 {
    1
}

fn default_min_interval() -> f64 {
    1.0
}

/// `[[shift.sections]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionSpec {
    /// Start, m from the line.
    pub start_m: f64,
    /// End, m from the line.
    pub end_m: f64,
    /// Up threshold in the section, rpm (default: the global one).
    #[serde(default)]
    pub up_rpm: Option<f64>,
    /// Down threshold in the section, rpm (default: the global one).
    #[serde(default)]
    pub down_rpm: Option<f64>,
    /// Highest gear allowed (1-based; default: the top gear).
    #[serde(default)]
    pub max_gear: Option<usize>,
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// Time step, s.
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// `standing` or `flying`.
    #[serde(default = "default_start")]
    pub start: StartKind,
    /// Speed at a flying start, km/h (default: the target at the line).
    #[serde(default)]
    pub flying_start_speed_kmh: Option<f64>,
    /// A lap ends after this long, s.
    #[serde(default = "default_time_limit")]
    pub time_limit_s: f64,
    /// A lap ends as stalled after standing this long, s.
    #[serde(default = "default_stall_time")]
    pub stall_time_s: f64,
}

/// How a lap starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// From rest on the line.
    Standing,
    /// Crossing the line at speed.
    Flying,
}

fn default_dt() -> f64 {
    0.05
}
fn default_start() -> StartKind {
    StartKind::Standing
}
fn default_time_limit() -> f64 {
    3600.0
}
fn default_stall_time() -> f64 {
    3.0
}

impl Default for SimSpec {
    fn default() -> Self {
        Self {
            dt_s: default_dt(),
            start: default_start(),
            flying_start_speed_kmh: None,
            time_limit_s: default_time_limit(),
            stall_time_s: default_stall_time(),
        }
    }
}
