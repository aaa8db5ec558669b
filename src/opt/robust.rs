//! The robust search of `evlap optimise --robust`, shared by the command line and Python: from
//! the deterministic optimum, a search whose every candidate races the same sampled cars, then
//! both plans assessed on fresh cars the search never saw (docs/robust.md).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::assess::{
    ASSESS_CHUNK_CARS, Assessment, OUT_OF_SAMPLE_INDEX, Robust, assess, robust_seeds,
};
use super::evaluator::Evaluator;
use super::objective::{Best, RaceProblem};
use super::search::{SearchResult, SearchSettings, search_with};
use super::strategy::RaceStrategy;
use crate::model::uncertainty::Uncertainty;
use crate::sim::batch::BatchError;

/// One plan's out-of-sample figures (`summary.json`'s `robust.deterministic` and
/// `robust.robust`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFigures {
    /// P(count).
    pub p_count: f64,
    /// Its Wilson 95 % interval.
    pub p_count_ci: [f64; 2],
    /// Median race time of the races that count, s.
    pub p50_s: f64,
    /// 95 % race time of the races that count, s.
    pub p95_s: f64,
    /// Race time on the nominal car, s.
    pub nominal_time_s: f64,
    /// Failure modes.
    pub failure_modes: BTreeMap<String, usize>,
    /// The three strongest failure drivers, as [`watch`] words them.
    pub drivers: Vec<String>,
}

impl PlanFigures {
    /// The figures of assessment `a`, for a plan whose nominal race takes `nominal_time_s`.
    pub fn new(a: &Assessment, nominal_time_s: f64) -> Self {
        Self {
            p_count: a.p_count,
            p_count_ci: a.p_count_ci,
            p50_s: a.time_quantiles_s.p50,
            p95_s: a.time_quantiles_s.p95,
            nominal_time_s,
            failure_modes: a.failure_modes.clone(),
            drivers: watch(a, 3),
        }
    }
}

/// The `n` strongest failure drivers as short phrases ("breaker_ultimate_trip_multiple low:
/// 62 % of races fail in its lowest decile, 3 % in its highest").
pub fn watch(a: &Assessment, n: usize) -> Vec<String> {
    a.drivers
        .iter()
        .filter(|d| d.spread > 0.0)
        .take(n)
        .map(|d| {
            let (first, last) = (d.decile_failure_rate[0], d.decile_failure_rate[9]);
            format!(
                "{} {}: {:.0} % of races fail in its lowest decile, {:.0} % in its highest",
                d.parameter,
                d.fails_when,
                100.0 * first,
                100.0 * last
            )
        })
        .collect()
}

/// What the robust search found.
#[derive(Debug, Clone)]
pub struct RobustOutcome {
    /// The search's result (its log holds the best candidate, the evaluations, the steps and
    /// the convergence).
    pub result: SearchResult,
    /// The search's wall time, s, with that of the sessions it resumed (not the assessments).
    pub search_s: f64,
    /// The search's best candidate (the log's; a search that evaluated nothing is an error).
    pub best: Best,
    /// The robust plan (`best` decoded).
    pub plan: RaceStrategy,
    /// The deterministic optimum, out of sample.
    pub deterministic: PlanFigures,
    /// The robust plan, out of sample.
    pub robust: PlanFigures,
    /// What the driver of the robust plan should watch: its two strongest failure drivers.
    pub watch: Vec<String>,
}

/// Why the robust search failed.
#[derive(Debug, thiserror::Error)]
pub enum RobustError {
    /// The search itself (a checkpoint, an evaluator).
    #[error("the robust search: {0}")]
    Search(argmin::core::Error),
    /// The search evaluated no candidate.
    #[error("the robust search evaluated nothing")]
    Empty,
    /// Racing a plan out of sample.
    #[error("assessing a plan out of sample: {0}")]
    Assess(#[from] BatchError),
}

/// Searches the robust plan of `problem` (its space and rules; its nominal car) on the sampled
/// cars of `robust`, from the deterministic optimum `det` and the gentler scalings of
/// [`robust_seeds`], with every generation raced by `evaluator`. Then races both plans on
/// `out_of_sample` fresh cars of `u`'s stream `seed` from [`OUT_OF_SAMPLE_INDEX`], and on the
/// nominal car.
#[allow(clippy::too_many_arguments)]
pub fn robust_search(
    mut problem: RaceProblem<'_>,
    robust: Robust,
    u: &Uncertainty,
    det: &RaceStrategy,
    settings: &SearchSettings,
    evaluator: &dyn Evaluator,
    seed: u64,
    out_of_sample: usize,
) -> Result<RobustOutcome, RobustError> {
    problem.robust = Some(robust);
    problem.set_phase("robust");
    let seeds = robust_seeds(&problem.space, det);
    let t0 = std::time::Instant::now();
    let result = search_with(&problem, &seeds, settings, evaluator).map_err(RobustError::Search)?;
    let search_s = result.log.elapsed_before_s + t0.elapsed().as_secs_f64();
    let best = result.log.best.clone().ok_or(RobustError::Empty)?;
    let plan = problem.space.decode(&best.x);
    let p = &problem;
    let figures = |s: &RaceStrategy| -> Result<(Assessment, PlanFigures), BatchError> {
        let (a, _) = assess(
            p.car,
            p.track,
            &p.kernel,
            &p.rules,
            u,
            s,
            seed,
            OUT_OF_SAMPLE_INDEX,
            out_of_sample,
            ASSESS_CHUNK_CARS,
            &|_| {},
        )?;
        let nominal = crate::sim::race::run_race(
            p.car,
            p.track,
            &p.kernel,
            &p.params,
            &s.attack_strategies(),
            &p.rules,
        )
        .1
        .total_time_s;
        let f = PlanFigures::new(&a, nominal);
        Ok((a, f))
    };
    let (_, deterministic) = figures(det)?;
    let (rob_a, robust) = figures(&plan)?;
    Ok(RobustOutcome {
        watch: watch(&rob_a, 2),
        result,
        search_s,
        best,
        plan,
        deterministic,
        robust,
    })
}
