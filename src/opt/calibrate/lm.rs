//! The least-squares fits (Levenberg–Marquardt on nalgebra) and their covariance.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn};

use super::window::{PackSample, RoadConstants, Window, pack_voltage_v, window_residual};
use super::{LogError, MIN_SPEED_MPS, Param, Values};
use crate::model::Car;

enum Rows<'a> {
    Road(&'a [Window], RoadConstants),
    Pack(&'a Car, Vec<(f64, &'a [PackSample])>),
}

struct Problem<'a> {
    rows: Rows<'a>,
    free: Vec<Param>,
    values: Values,
    p: DVector<f64>,
}

impl Problem<'_> {
    fn residuals_at(&self, v: &Values) -> DVector<f64> {
        match &self.rows {
            Rows::Road(w, k) => {
                DVector::from_iterator(w.len(), w.iter().map(|w| window_residual(w, v, k).0))
            }
            Rows::Pack(car, logs) => DVector::from_iterator(
                logs.iter().map(|l| l.1.len()).sum(),
                logs.iter().flat_map(|(soc0, s)| {
                    s.iter()
                        .map(move |s| s.voltage_v - pack_voltage_v(car, *soc0, s, v))
                }),
            ),
        }
    }

    fn jacobian_at(&self, v: &Values) -> DMatrix<f64> {
        match &self.rows {
            Rows::Road(w, k) => {
                let mut j = DMatrix::zeros(w.len(), self.free.len());
                for (r, w) in w.iter().enumerate() {
                    let d = window_residual(w, v, k).1;
                    for (c, p) in self.free.iter().enumerate() {
                        j[(r, c)] = match p {
                            Param::Cda => d[0],
                            Param::Crr => d[1],
                            Param::Mass => d[2],
                            Param::Drivetrain => d[3],
                            _ => 0.0,
                        };
                    }
                }
                j
            }
            Rows::Pack(..) => {
                // Central differences (the cell tables are piecewise linear in SOC).
                let base = self.residuals_at(v);
                let mut j = DMatrix::zeros(base.len(), self.free.len());
                for (c, &p) in self.free.iter().enumerate() {
                    let x = v.get(p);
                    let h = 1e-5 * x.abs().max(1e-3);
                    let (mut a, mut b) = (*v, *v);
                    a.set(p, x + h);
                    b.set(p, x - h);
                    let col = (self.residuals_at(&a) - self.residuals_at(&b)) / (2.0 * h);
                    j.set_column(c, &col);
                }
                j
            }
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
        for (k, &p) in self.free.iter().enumerate() {
            self.values.set(p, x[k]);
        }
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        Some(self.residuals_at(&self.values))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        Some(self.jacobian_at(&self.values))
    }
}

/// One least-squares fit's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOutcome {
    /// Values at the optimum (the free ones fitted).
    pub values: Values,
    /// The free parameters.
    pub free: Vec<Param>,
    /// Their covariance.
    pub covariance: DMatrix<f64>,
    /// RMS residual.
    pub rms: f64,
    /// Residual rows used.
    pub rows: usize,
    /// Residual evaluations the solver made.
    pub evaluations: usize,
    /// Why the solver stopped.
    pub termination: String,
}

fn solve(rows: Rows<'_>, free: &[Param], start: Values) -> FitOutcome {
    let p = DVector::from_iterator(free.len(), free.iter().map(|&f| start.get(f)));
    let problem = Problem {
        rows,
        free: free.to_vec(),
        values: start,
        p,
    };
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    let r = problem.residuals_at(&problem.values);
    let j = problem.jacobian_at(&problem.values);
    let m = r.len();
    let dof = m.saturating_sub(free.len()).max(1);
    let s2 = r.norm_squared() / dof as f64;
    // Residuals next to each other in time share noise (a window's end is the next one's
    // start; GPS and sensor errors drift): σ grows by the AR(1) factor √((1 + ρ₁)/(1 − ρ₁)) of
    // the residuals' lag-1 autocorrelation ρ₁ (never shrinks).
    let rho = if m > 2 {
        let num: f64 = (1..m).map(|i| r[i] * r[i - 1]).sum();
        (num / r.norm_squared()).clamp(0.0, 0.95)
    } else {
        0.0
    };
    let inflation = (1.0 + rho) / (1.0 - rho);
    let jtj = j.transpose() * &j;
    let covariance = jtj
        .clone()
        .try_inverse()
        .map(|inv| inv * (s2 * inflation))
        .unwrap_or_else(|| DMatrix::from_element(free.len(), free.len(), f64::INFINITY));
    FitOutcome {
        values: problem.values,
        free: free.to_vec(),
        covariance,
        rms: (r.norm_squared() / m.max(1) as f64).sqrt(),
        rows: m,
        evaluations: report.number_of_evaluations,
        termination: format!("{:?}", report.termination),
    }
}

/// Fits the force balance on `windows` for the `free` road parameters, starting from `start`;
/// windows whose residual is beyond 4 robust σ (median absolute deviation) are dropped and the
/// fit repeated once.
pub fn fit_road(windows: &[Window], k: RoadConstants, free: &[Param], start: Values) -> FitOutcome {
    let first = solve(Rows::Road(windows, k), free, start);
    let res: Vec<f64> = windows
        .iter()
        .map(|w| window_residual(w, &first.values, &k).0)
        .collect();
    let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let robust = 1.4826 * abs[abs.len() / 2];
    let kept: Vec<Window> = windows
        .iter()
        .zip(&res)
        .filter(|(_, r)| r.abs() <= 4.0 * robust)
        .map(|(w, _)| *w)
        .collect();
    if kept.len() == windows.len() || kept.len() <= free.len() + 2 {
        return first;
    }
    solve(Rows::Road(&kept, k), free, first.values)
}

/// Fits the pack's capacity and resistance factor to the voltage of each log (with its SOC at
/// the start).
pub fn fit_pack(
    car: &Car,
    logs: &[(f64, &[PackSample])],
    free: &[Param],
    start: Values,
) -> FitOutcome {
    solve(Rows::Pack(car, logs.to_vec()), free, start)
}

/// Rejects a log that cannot give a fit.
pub fn check_enough(path: &std::path::Path, windows: usize, free: usize) -> Result<(), LogError> {
    if windows < free + 3 {
        return Err(LogError::file(
            path,
            format!(
                "too short to calibrate: {windows} force-balance windows of driven samples above {MIN_SPEED_MPS} m/s, need at least {}",
                free + 3
            ),
        ));
    }
    Ok(())
}
