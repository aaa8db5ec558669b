//! Calibration: the car's road load, drivetrain and pack fitted to a team's logs by nonlinear
//! least squares (Levenberg–Marquardt, the `levenberg-marquardt` crate on nalgebra).
//!
//! **Force balance, in energy form.** Over a window of consecutive driven samples (default
//! 20 s) the work–energy theorem of the car's equation of motion reads
//!
//! `η_f ∫F_t v dt = m_eff ½(v₁² − v₀²) + m g ∫sin θ v dt + C_rr m g ∫cos θ v dt + ½ ρ C_d·A ∫(v − v_w)|v − v_w| v dt`,
//!
//! with `F_t = T(I_m, n) · G_gear η_chain η_hub / r_w` from the logged motor current (or the
//! battery current through the controller's power balance), the motor map and the gear, and
//! `η_f` the drivetrain efficiency factor. The residual of a window is the imbalance divided by
//! the window's distance (a mean force, N). The energy form needs no differentiated speed, so
//! speed noise enters only through the window's two end points. Windows with the drive off for
//! more than [`BRAKE_RUN_S`] (where the driver may brake) and samples below [`MIN_SPEED_MPS`]
//! are left out.
//!
//! **Pack.** Each sample with a logged voltage gives the residual
//! `V − [V_oc(SOC) − I (f_R R_cells(SOC) + R_extra)]`, with
//! `SOC = SOC₀ − ∫I dt / (3600 N_p C)`: the cell capacity `C` and the resistance factor `f_R`.
//!
//! **Uncertainty.** `Cov = k s² (JᵀJ)⁻¹` at the optimum, `s² = RSS / (m − p)`, with
//! `k = (1 + ρ₁)/(1 − ρ₁) ≥ 1` for the lag-1 autocorrelation ρ₁ of the residuals; σ are its
//! diagonal's roots, the correlation matrix its normalised form. The two fits are independent
//! (the force balance does not involve the pack), so their cross correlations are zero.

pub mod coastdown;
pub mod fit;
mod lm;
pub mod position;
mod prepare;
pub mod replay;
mod window;

use std::path::{Path, PathBuf};

use crate::model::Car;
use crate::model::shift::ThresholdShift;
use crate::model::track::Track;
pub use lm::{FitOutcome, check_enough, fit_pack, fit_road};
pub use prepare::{Prepared, prepare, sensor_offset_a};
pub use window::{
    END_MEAN_S, PackSample, RoadConstants, Window, pack_samples, pack_voltage_v, window_residual,
    windows,
};

/// What a calibration needs to know besides the logs: the car, its track, the shift thresholds
/// the logs were driven with (for a log without gears) and the SOC at the start of every log (a
/// log starts on a charged pack).
#[derive(Debug, Clone, Copy)]
pub struct Subject<'a> {
    /// The car as the scenario has it (the fit's starting point).
    pub car: &'a Car,
    /// The track.
    pub track: &'a Track,
    /// The shift thresholds.
    pub shift: &'a ThresholdShift,
    /// SOC at the start of a log.
    pub initial_soc: f64,
}

/// A log that cannot be calibrated on: the file, where in it (a row, a column, or none) and
/// what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {}{message}", path.display(), location.as_ref().map(|l| format!("{l}: ")).unwrap_or_default())]
pub struct LogError {
    /// The log file.
    pub path: PathBuf,
    /// Where in it.
    pub location: Option<String>,
    /// What was wrong.
    pub message: String,
}

impl LogError {
    /// An error about the whole file.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            location: None,
            message: message.into(),
        }
    }

    /// An error at a place in the file.
    pub fn at(path: &Path, location: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            location: Some(location.into()),
            message: message.into(),
        }
    }
}

/// Samples slower than this are left out of the force balance, m/s (static rolling resistance).
pub const MIN_SPEED_MPS: f64 = 1.0;
/// A run with the drive off longer than this may hide braking: left out of the force balance, s.
pub const BRAKE_RUN_S: f64 = 1.0;
/// Below this motor current the drive counts as off, A.
pub const DRIVE_OFF_A: f64 = 0.2;
/// Readings below this (in magnitude) are taken as the sensor at rest when estimating its
/// offset, A.
pub const IDLE_READING_A: f64 = 0.3;

/// The parameters a calibration can fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// C_d·A, m².
    Cda,
    /// C_rr.
    Crr,
    /// Mass with driver, kg.
    Mass,
    /// Drivetrain efficiency factor (multiplies chain × hub).
    Drivetrain,
    /// Cell capacity, A·h.
    Capacity,
    /// Cell resistance factor (multiplies the cell table's resistance).
    Resistance,
}

impl Param {
    /// The name in `calibration.json`.
    pub fn name(self) -> &'static str {
        match self {
            Param::Cda => "cda_m2",
            Param::Crr => "crr",
            Param::Mass => "mass_kg",
            Param::Drivetrain => "drivetrain_efficiency_factor",
            Param::Capacity => "cell_capacity_ah",
            Param::Resistance => "cell_resistance_factor",
        }
    }
}

/// The values of every calibratable parameter (fitted or held at the scenario's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Values {
    /// C_d·A, m².
    pub cda_m2: f64,
    /// C_rr.
    pub crr: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Drivetrain efficiency factor.
    pub drivetrain_factor: f64,
    /// Cell capacity, A·h.
    pub cell_capacity_ah: f64,
    /// Cell resistance factor.
    pub cell_resistance_factor: f64,
}

impl Values {
    /// The car's own values (factors 1).
    pub fn of(car: &Car) -> Self {
        let p = &car.params;
        Values {
            cda_m2: p.drag_area_m2,
            crr: p.rolling_resistance,
            mass_kg: p.mass_kg,
            drivetrain_factor: 1.0,
            cell_capacity_ah: p.cell_capacity_ah,
            cell_resistance_factor: 1.0,
        }
    }

    /// The value of one parameter.
    pub fn get(&self, p: Param) -> f64 {
        match p {
            Param::Cda => self.cda_m2,
            Param::Crr => self.crr,
            Param::Mass => self.mass_kg,
            Param::Drivetrain => self.drivetrain_factor,
            Param::Capacity => self.cell_capacity_ah,
            Param::Resistance => self.cell_resistance_factor,
        }
    }

    fn set(&mut self, p: Param, v: f64) {
        match p {
            Param::Cda => self.cda_m2 = v,
            Param::Crr => self.crr = v,
            Param::Mass => self.mass_kg = v,
            Param::Drivetrain => self.drivetrain_factor = v,
            Param::Capacity => self.cell_capacity_ah = v,
            Param::Resistance => self.cell_resistance_factor = v,
        }
    }
}
