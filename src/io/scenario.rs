//! Scenario files (TOML): parsed with unknown keys denied, validated once on load, then turned
//! into the model. Every error names the file and the field path (`vehicle.mass_kg`).
//!
//! Paths to data tables are relative to the scenario file's folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::InputError;
use super::tables;
use crate::model::battery::Battery;
use crate::model::breaker::{Breaker, BreakerState, TripAction};
use crate::model::controller::{BatteryCurrentModel, Controller};
use crate::model::driver::Pid;
use crate::model::drivetrain::Drivetrain;
use crate::model::motor::Motor;
use crate::model::profile::Profile;
use crate::model::shift::{SectionRule, ShiftSection, ThresholdShift, Thresholds};
use crate::model::track::Track;
use crate::model::vehicle::{Body, Environment, VehicleParams};
use crate::model::{Brakes, Car, ShiftTiming};
use crate::sim::race::{AttackStart, RaceRules};
use crate::sim::{Kernel, LapStart, SimSettings, Strategy};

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
    /// Race rules (SPEC §2).
    #[serde(default)]
    pub race: RaceSpec,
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorneringSpec {
    /// Lateral acceleration limit, m/s².
    pub lateral_accel_mps2: f64,
    /// Braking deceleration the driver uses before corners, m/s².
    pub brake_decel_mps2: f64,
    /// Gaussian smoothing of the centre line's curvature, m.
    #[serde(default = "default_smoothing")]
    pub curvature_smoothing_m: f64,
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
    /// Track sections with their own thresholds or a gear limit.
    #[serde(default)]
    pub sections: Vec<SectionSpec>,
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

/// A loaded, validated scenario and the model built from it.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Where it was read from.
    pub path: PathBuf,
    /// The file's text, for copies into results.
    pub text: String,
    /// The file as parsed.
    pub file: ScenarioFile,
    /// The car.
    pub car: Car,
    /// The track.
    pub track: Track,
    /// Simulation settings.
    pub sim: SimSettings,
    /// The scenario's own strategy (its target and thresholds).
    pub strategy: Strategy<ThresholdShift>,
    /// Start of the first lap.
    pub start: LapStart,
    /// The race rules.
    pub race: RaceRules,
}

impl Scenario {
    /// Reads, parses and validates a scenario file and the tables it names.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
        let file = parse(path, &text)?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        build(path, &dir, text, file)
    }

    /// The rules of a single-lap objective: one attack, the same start and reserve.
    pub fn lap_rules(&self) -> RaceRules {
        RaceRules {
            attacks: 1,
            ..self.race
        }
    }

    /// The step-kernel constants for a lap of the full track.
    pub fn kernel(&self) -> Kernel {
        Kernel::new(&self.car, &self.track, self.sim)
    }

    /// A strategy with a constant target speed and the scenario's shift thresholds.
    pub fn strategy_at_kmh(&self, target_kmh: f64) -> Strategy<ThresholdShift> {
        Strategy {
            target_speed_mps: Profile::Constant(target_kmh / 3.6),
            ..self.strategy.clone()
        }
    }

    /// A start state with the given SOC and breaker state, standing or flying as the scenario says.
    pub fn start_with(&self, soc: f64, breaker: BreakerState, target: &Profile) -> LapStart {
        let speed_mps = match self.file.sim.start {
            StartKind::Standing => 0.0,
            StartKind::Flying => self
                .file
                .sim
                .flying_start_speed_kmh
                .map(|k| k / 3.6)
                .unwrap_or_else(|| target.at(0.0)),
        };
        LapStart {
            soc,
            breaker,
            speed_mps,
        }
    }
}

/// Parses TOML into the scenario file struct; errors carry the line and the field path.
pub fn parse(path: &Path, text: &str) -> Result<ScenarioFile, InputError> {
    parse_toml(path, text)
}

/// Parses any TOML file into `T`; errors carry the line and the field path.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, InputError> {
    let de = toml::Deserializer::parse(text).map_err(|e| toml_error(path, text, &e, None))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        toml_error(path, text, &inner, Some(field))
    })
}

fn toml_error(path: &Path, text: &str, e: &toml::de::Error, field: Option<String>) -> InputError {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let mut loc = Vec::new();
    if let Some(l) = line {
        loc.push(format!("line {l}"));
    }
    if let Some(f) = field.filter(|f| f != ".") {
        loc.push(f);
    }
    if loc.is_empty() {
        InputError::file(path, e.message())
    } else {
        InputError::at(path, loc.join(": "), e.message())
    }
}

/// Validation checks for one file: each returns the value or an error naming the field.
pub(crate) struct Checker<'a> {
    pub(crate) path: &'a Path,
}

impl Checker<'_> {
    pub(crate) fn err(&self, field: &str, msg: impl Into<String>) -> InputError {
        InputError::at(self.path, field, msg)
    }
    pub(crate) fn positive(&self, field: &str, v: f64) -> Result<f64, InputError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be > 0, got {v}")))
        }
    }
    pub(crate) fn non_negative(&self, field: &str, v: f64) -> Result<f64, InputError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be ≥ 0, got {v}")))
        }
    }
    pub(crate) fn fraction(&self, field: &str, v: f64) -> Result<f64, InputError> {
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be in [0, 1], got {v}")))
        }
    }
    pub(crate) fn efficiency(&self, field: &str, v: f64) -> Result<f64, InputError> {
        if v > 0.0 && v <= 1.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be in (0, 1], got {v}")))
        }
    }
    pub(crate) fn count(&self, field: &str, v: u32) -> Result<u32, InputError> {
        if v > 0 {
            Ok(v)
        } else {
            Err(self.err(field, "must be ≥ 1"))
        }
    }
}

fn build(path: &Path, dir: &Path, text: String, f: ScenarioFile) -> Result<Scenario, InputError> {
    let c = Checker { path };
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
        torque_map: tables::read_motor_map(&map_path)?,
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
    let (ocv, r_int) = tables::read_cell_table(&dir.join(&b.cell_csv))?;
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
            Some(v) if v.is_finite() && v >= battery.cutoff_voltage_v => Some(v),
            Some(v) => {
                return Err(c.err(
                    "controller.undervoltage_limit_v",
                    format!(
                        "must be at least battery.cutoff_voltage_v ({} V), got {v}",
                        battery.cutoff_voltage_v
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
    let prof = tables::read_profile(&profile_path, &tr.elevation_column)?;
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
    .map_err(|e| InputError::at(&profile_path, "column s_m", e.to_string()))?;
    let brakes = match &tr.cornering {
        Some(cs) => {
            let a_lat = c.positive("track.cornering.lateral_accel_mps2", cs.lateral_accel_mps2)?;
            let a_brk = c.positive("track.cornering.brake_decel_mps2", cs.brake_decel_mps2)?;
            let sm = c.non_negative(
                "track.cornering.curvature_smoothing_m",
                cs.curvature_smoothing_m,
            )?;
            track = track
                .with_corner_limit(&prof.x_m, &prof.y_m, a_lat, a_brk, sm)
                .map_err(|e| InputError::at(&profile_path, "columns x_m, y_m", e.to_string()))?;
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
        track.corners = tables::read_corners(&dir.join(cp))?;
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
        (None, Some(p)) => tables::read_target_table(&dir.join(p), track.length_m)?,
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
    };

    // Simulation.
    let s = &f.sim;
    let dt = c.positive("sim.dt_s", s.dt_s)?;
    if dt > 1.0 {
        return Err(c.err(
            "sim.dt_s",
            format!("{dt} s is too coarse for the driver and gear models (≤ 1 s)"),
        ));
    }
    let sim = SimSettings {
        dt_s: dt,
        time_limit_s: c.positive("sim.time_limit_s", s.time_limit_s)?,
        stall_time_s: c.positive("sim.stall_time_s", s.stall_time_s)?,
    };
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
    if r.attacks == 0 {
        return Err(c.err("race.attacks", "must be ≥ 1"));
    }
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
    };
    scenario.start = scenario.start_with(
        soc0,
        BreakerState::default(),
        &scenario.strategy.target_speed_mps,
    );
    Ok(scenario)
}

pub(crate) fn finite(c: &Checker, field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() {
        Ok(v)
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
        let up = sec.up_rpm.unwrap_or(s.up_rpm);
        let down = sec.down_rpm.unwrap_or(s.down_rpm);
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
