//! The whole calibration of a set of prepared logs: which parameters, both fits, σ, the
//! correlation matrix, the warnings of what the logs cannot identify, and the replays.

use serde::Serialize;

use super::replay::{Replay, replay};
use super::{
    FitOutcome, LogError, PackSample, Param, Prepared, RoadConstants, Subject, Values,
    check_enough, fit_pack, fit_road, pack_samples, windows,
};

/// Which parameters to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FitSet {
    /// C_d·A.
    pub cda: bool,
    /// C_rr.
    pub crr: bool,
    /// Mass.
    pub mass: bool,
    /// Drivetrain efficiency factor.
    pub drivetrain: bool,
    /// Cell capacity and resistance factor.
    pub battery: bool,
}

impl FitSet {
    /// Parses `cda,crr,mass,drivetrain,battery` (any subset, comma-separated).
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut f = FitSet::default();
        for w in s.split(',').map(str::trim).filter(|w| !w.is_empty()) {
            match w {
                "cda" => f.cda = true,
                "crr" => f.crr = true,
                "mass" => f.mass = true,
                "drivetrain" => f.drivetrain = true,
                "battery" => f.battery = true,
                other => {
                    return Err(format!(
                        "unknown parameter {other:?} (choose from cda, crr, mass, drivetrain, battery)"
                    ));
                }
            }
        }
        // The force balance is homogeneous in (η_f, m, C_d·A): scaling all three scales every
        // residual, so together they fit to zero. One of them has to be known.
        if f.cda && f.mass && f.drivetrain {
            return Err(
                "cda, mass and drivetrain cannot be fitted together: scaling all three leaves the force balance balanced (it fits them to zero). Weigh the car and leave mass out, or leave drivetrain out"
                    .into(),
            );
        }
        Ok(f)
    }

    fn road(&self) -> Vec<Param> {
        let mut v = Vec::new();
        for (on, p) in [
            (self.cda, Param::Cda),
            (self.crr, Param::Crr),
            (self.mass, Param::Mass),
            (self.drivetrain, Param::Drivetrain),
        ] {
            if on {
                v.push(p);
            }
        }
        v
    }
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    /// Fitted value.
    pub value: f64,
    /// Standard error.
    pub sigma: f64,
}

/// The outcome of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// All values (fitted, or the scenario's).
    pub values: Values,
    /// The fitted parameters with their estimates, in fit order.
    pub fitted: Vec<(Param, Estimate)>,
    /// Correlation matrix over `fitted` (zero between the road and the pack fits).
    pub correlation: Vec<Vec<f64>>,
    /// What the logs cannot identify, and other cautions.
    pub warnings: Vec<String>,
    /// The force-balance fit.
    pub road: Option<FitOutcome>,
    /// The pack fit.
    pub pack: Option<FitOutcome>,
    /// Force-balance windows used.
    pub windows: usize,
}

/// Calibrates the subject's car on `logs`.
pub fn calibrate(
    s: &Subject,
    logs: &[Prepared],
    set: FitSet,
    window_s: f64,
) -> Result<Calibration, LogError> {
    let start = Values::of(s.car);
    let k = RoadConstants::of(s.car);
    let mut warnings = Vec::new();
    let free = set.road();
    let mut all_windows = Vec::new();
    for p in logs {
        all_windows.extend(windows(p, window_s, s.car.env.wind_speed_mps));
    }
    let mut values = start;
    let mut road = None;
    if !free.is_empty() {
        check_enough(&logs[0].log.path, all_windows.len(), free.len())?;
        let out = fit_road(&all_windows, k, &free, start);
        values = out.values;
        road = Some(out);
    }
    let mut pack = None;
    if set.battery {
        let samples: Vec<Vec<PackSample>> = logs.iter().map(pack_samples).collect();
        let with: Vec<(f64, &[PackSample])> = samples
            .iter()
            .filter(|x| !x.is_empty())
            .map(|x| (s.initial_soc, x.as_slice()))
            .collect();
        if with.is_empty() {
            warnings.push(
                "battery: no log has a battery_voltage_v column; the cell capacity and resistance factor are not fitted".into(),
            );
        } else {
            let out = fit_pack(s.car, &with, &[Param::Capacity, Param::Resistance], values);
            values.cell_capacity_ah = out.values.cell_capacity_ah;
            values.cell_resistance_factor = out.values.cell_resistance_factor;
            let drawn_ah: f64 = with
                .iter()
                .map(|(_, x)| x.last().map(|y| y.charge_c).unwrap_or(0.0) / 3600.0)
                .fold(0.0, f64::max);
            let share = drawn_ah / s.car.battery.pack_capacity_ah(out.values.cell_capacity_ah);
            if share < 0.2 {
                warnings.push(format!(
                    "cell_capacity_ah: the longest log draws only {:.0} % of the pack's charge; the capacity rests on a short stretch of the voltage curve",
                    100.0 * share
                ));
            }
            pack = Some(out);
        }
    }
    // Estimates and the correlation matrix.
    let mut fitted = Vec::new();
    let mut blocks: Vec<(usize, &FitOutcome)> = Vec::new();
    for out in [road.as_ref(), pack.as_ref()].into_iter().flatten() {
        blocks.push((fitted.len(), out));
        for (i, &p) in out.free.iter().enumerate() {
            fitted.push((
                p,
                Estimate {
                    value: out.values.get(p),
                    sigma: out.covariance[(i, i)].sqrt(),
                },
            ));
        }
    }
    let n = fitted.len();
    let mut correlation = vec![vec![0.0; n]; n];
    for (o, out) in &blocks {
        let m = out.free.len();
        for i in 0..m {
            for j in 0..m {
                let c = &out.covariance;
                correlation[o + i][o + j] = c[(i, j)] / (c[(i, i)] * c[(j, j)]).sqrt();
            }
        }
    }
    // What the logs cannot identify.
    let idx = |p: Param| fitted.iter().position(|(q, _)| *q == p);
    if let (Some(a), Some(b)) = (idx(Param::Crr), idx(Param::Mass))
        && correlation[a][b].abs() > 0.9
    {
        warnings.push(format!(
            "crr and mass_kg: correlation {:.2}; the logs are too flat to tell rolling resistance from mass. Weigh the car and leave mass out of --fit, or log climbs",
            correlation[a][b]
        ));
    }
    if set.cda {
        let mut speeds: Vec<f64> = logs
            .iter()
            .flat_map(|p| p.log.speed_mps.iter().copied())
            .collect();
        speeds.sort_by(f64::total_cmp);
        let v95 = speeds[(0.95 * (speeds.len() - 1) as f64) as usize];
        if v95 < 30.0 / 3.6 {
            warnings.push(format!(
                "cda_m2: the logs never go fast (95th percentile speed {:.1} km/h); drag is a small share of the road load and C_d·A is poorly identified. Log some laps above 40 km/h",
                v95 * 3.6
            ));
        }
    }
    for (p, e) in &fitted {
        let rel = e.sigma / e.value.abs();
        if !rel.is_finite() || rel > 0.25 {
            warnings.push(format!(
                "{}: σ is {:.0} % of the value; the logs do not identify it (hold it at the scenario's value, or log runs that excite it: speed changes for cda_m2, climbs for mass_kg, a deep discharge for cell_capacity_ah)",
                p.name(),
                100.0 * rel
            ));
        }
    }
    if let (Some(a), Some(b)) = (idx(Param::Cda), idx(Param::Crr))
        && correlation[a][b].abs() > 0.95
    {
        warnings.push(format!(
            "cda_m2 and crr: correlation {:.2}; the logs hold nearly one speed. Drive laps at different speeds (or run a coast-down) to separate them",
            correlation[a][b]
        ));
    }
    Ok(Calibration {
        values,
        fitted,
        correlation,
        warnings,
        road,
        pack,
        windows: all_windows.len(),
    })
}

/// Replays every log with the calibrated values.
pub fn replays(s: &Subject, logs: &[Prepared], values: &Values) -> Vec<Replay> {
    logs.iter()
        .map(|p| replay(s, p, values, s.initial_soc))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fit_set_that_cannot_be_identified_is_refused() {
        assert!(FitSet::parse("cda,crr,mass,drivetrain").is_err());
        let f = FitSet::parse("cda,crr,drivetrain,battery").unwrap();
        assert!(f.cda && f.crr && f.drivetrain && f.battery && !f.mass);
        assert!(FitSet::parse("crr,mass,drivetrain").is_ok());
        assert!(FitSet::parse("cda,wheel").is_err());
    }
}
