//! L7 scenario files (TOML; docs/scenario.md § "L7 scenario"): parsed with unknown keys denied,
//! validated once on load with the field path in every error, then turned into the model
//! ([`crate::l7`]). Data tables (cycle, cell OCV, motor efficiency map, pedal inputs) are read
//! here too; their paths are relative to the scenario file's folder.
//!
//! Physical parameters have no defaults; solver and controller settings do.

mod build;
mod schema;

pub use schema::{
    AeroSpec, BatterySpec, BodySpec, BrakesSpec, ControlMode, ControlSpec, DcDcSpec, DrivelineSpec,
    EnvironmentSpec, L7ScenarioFile, MagicFormulaSpec, MotorSpec, SCHEMA_VERSION, SimSpec,
    SuspensionSpec, TyreSpec,
};

use std::path::{Path, PathBuf};

use crate::io::error::InputError;
use crate::io::scenario::parse_toml;
use crate::io::tables::{
    check_each, ocv_table, read_columns, read_wide_table, table_error, wide_table_csv,
};
use crate::l7::L7Car;
use crate::l7::control::{Driver, Pedals, SpeedProfile};
use crate::l7::pmsm::{LossModel, RPM_TO_RAD_PER_S};
use crate::l7::sim::{SimSettings, Start};
use crate::model::table::{Table1, Table2};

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
        build::build(path, &dir, text, file, cycle)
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
) -> Result<String, csv::Error> {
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
