//! A team's data log in SI columns, as `io::log` reads it from a CSV file: what calibration
//! fits the car to.

use std::path::PathBuf;

/// A log read into SI columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    /// Where it was read from.
    pub path: PathBuf,
    /// Time, s (strictly increasing).
    pub time_s: Vec<f64>,
    /// Speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Battery current, A (positive discharging).
    pub battery_current_a: Vec<f64>,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: Option<Vec<f64>>,
    /// Motor current, A.
    pub motor_current_a: Option<Vec<f64>>,
    /// Motor speed, rpm.
    pub motor_rpm: Option<Vec<f64>>,
    /// Gear, 1-based.
    pub gear: Option<Vec<f64>>,
    /// Distance, m.
    pub distance_m: Option<Vec<f64>>,
    /// Latitude, degrees.
    pub lat_deg: Option<Vec<f64>>,
    /// Longitude, degrees.
    pub lon_deg: Option<Vec<f64>>,
    /// Throttle, 0–1.
    pub throttle: Option<Vec<f64>>,
    /// Altitude, m.
    pub altitude_m: Option<Vec<f64>>,
    /// File line of each row.
    pub lines: Vec<u64>,
}

impl Log {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// The file's name, for messages and annotations.
    pub fn name(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.path.display().to_string())
    }
}
