//! The optimisation of one decision space, start to end: the constant-target baseline, seeds
//! from the lower bound's speed profile, the search, and a scalar re-run of its best (which must
//! cost exactly what the batch simulator said).

use argmin::core::Error;

use super::baseline::{Baseline, Tuned, bound_seeds, tune_constant_target};
use super::bound::BoundSolution;
use super::evaluator::{Evaluator, InProcess};
use super::objective::{RaceProblem, RunLog, race_cost};
use super::search::{SearchSettings, search_with};
use crate::model::shift::ThresholdShift;
use crate::sim::LapRun;
use crate::sim::plan::RaceStrategy;
use crate::sim::race::{RaceOutcome, run_race};

/// Scales of the bound's speed profile that seed the search (besides the baseline).
const BOUND_SEED_FACTORS: [f64; 4] = [1.0, 1.1, 1.25, 0.95];

/// How a search starts: from the baseline, plus the bound's profile if there is one; and
/// whether it goes on when no constant target makes the race count.
#[derive(Debug, Clone, Copy, Default)]
pub struct Start<'a> {
    /// Search from the closest baseline even if it does not count.
    pub search_anyway: bool,
    /// The lower bound's solution, for seeds.
    pub bound: Option<&'a BoundSolution>,
}

/// A strategy optimised in one decision space.
#[derive(Debug, Clone)]
pub struct Optimised {
    /// The best strategy found.
    pub strategy: RaceStrategy,
    /// Its race (scalar re-run, with traces).
    pub runs: Vec<LapRun>,
    /// Its outcome.
    pub outcome: RaceOutcome,
    /// The search's log.
    pub log: RunLog,
    /// The constant-target baseline with the space's reference thresholds.
    pub baseline: Baseline,
    /// Why the swarm stopped.
    pub swarm_stop: String,
    /// The index of the extra seed (of [`optimise_seeded`]) that is the best strategy, raced as
    /// it is, when it beat the search (`None`: the search's best).
    pub incumbent_seed: Option<usize>,
}

/// What [`optimise`] ended with.
#[derive(Debug, Clone)]
pub enum Optimisation {
    /// The search ran; its best strategy.
    Optimised(Box<Optimised>),
    /// No constant target makes the race count, and the search did not run: the closest
    /// baseline.
    NoBaseline(Baseline),
}

/// Tunes the constant-target baseline with `shift`, then searches the problem's space from it
/// (and from the bound's profile, if `start` has one). If no constant target makes the race
/// count, returns the closest baseline — unless `start.search_anyway`, then the search starts
/// from it (and its best may not count either).
pub fn optimise(
    problem: &RaceProblem,
    shift: &ThresholdShift,
    settings: &SearchSettings,
    start: Start,
) -> Result<Optimisation, Error> {
    optimise_with(problem, shift, settings, start, &InProcess)
}

/// [`optimise`] with every generation of the search raced by `evaluator` (the evaluator seam:
/// the Python package's Ray driver races them on a cluster). The baseline, the threshold grid
/// and the scalar re-run stay in this process.
pub fn optimise_with(
    problem: &RaceProblem,
    shift: &ThresholdShift,
    settings: &SearchSettings,
    start: Start,
    evaluator: &dyn Evaluator,
) -> Result<Optimisation, Error> {
    optimise_seeded(problem, shift, settings, start, &[], evaluator)
}

/// [`optimise_with`] with `extra` strategies (e.g. the dynamic programme's, docs/dp.md) among
/// the search's seeds, each projected into the problem's space. Each is also raced as it is:
/// the projection may lose what the space cannot hold (the race DP's strategy has a cap profile
/// and gear sections per attack at hundreds of knots), so an extra strategy whose own race beats
/// the search's best (by the search's cost) is the result, the incumbent.
pub fn optimise_seeded(
    problem: &RaceProblem,
    shift: &ThresholdShift,
    settings: &SearchSettings,
    start: Start,
    extra: &[RaceStrategy],
    evaluator: &dyn Evaluator,
) -> Result<Optimisation, Error> {
    problem.set_phase("baseline");
    let baseline = match tune_constant_target(
        problem,
        shift,
        problem.car.controller.battery_current_limit_a,
    )? {
        Tuned::Counts(b) => b,
        Tuned::Closest(closest) if start.search_anyway => closest,
        Tuned::Closest(closest) => return Ok(Optimisation::NoBaseline(closest)),
    };
    let mut seeds = vec![baseline.x.clone()];
    if let Some(b) = start.bound {
        seeds.extend(bound_seeds(&problem.space, b, shift, &BOUND_SEED_FACTORS));
    }
    seeds.extend(extra.iter().map(|s| problem.space.encode(s)));
    let result = search_with(problem, &seeds, settings, evaluator)?;
    let best = result
        .log
        .best
        .clone()
        .ok_or_else(|| Error::msg("the search evaluated nothing"))?;
    // A strategy raced by the scalar simulator, with the search's cost.
    let race = |s: &RaceStrategy| {
        let (runs, outcome) = run_race(
            problem.car,
            problem.track,
            &problem.kernel,
            &problem.params,
            &s.attack_strategies(),
            &problem.rules,
        );
        let cost = race_cost(&outcome, &problem.rules, problem.track.length_m);
        (runs, outcome, cost)
    };
    let strategy = problem.space.decode(&best.x);
    let (runs, outcome, cost) = race(&strategy);
    if cost != best.cost {
        return Err(Error::msg(format!(
            "internal error: the scalar re-run ({cost} s) differs from the search ({} s)",
            best.cost
        )));
    }
    let mut found = (strategy, runs, outcome, cost, None);
    for (i, s) in extra.iter().enumerate() {
        let (runs, outcome, cost) = race(s);
        if cost < found.3 {
            found = (s.clone(), runs, outcome, cost, Some(i));
        }
    }
    let (strategy, runs, outcome, _, incumbent_seed) = found;
    Ok(Optimisation::Optimised(Box::new(Optimised {
        strategy,
        runs,
        outcome,
        log: result.log,
        baseline,
        swarm_stop: result.swarm_stop,
        incumbent_seed,
    })))
}
