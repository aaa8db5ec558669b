//! The search pipeline: an exhaustive grid over the shift thresholds where that space is small,
//! then argmin's particle swarm over the whole decision vector (each generation one batch in the
//! batch simulator), then a separable CMA-ES from the swarm's best (also one batch per
//! generation), then a Nelder–Mead polish of the best.
//!
//! Deterministic for a given seed: the swarm's random numbers come from a seeded xoshiro
//! generator, the population's first members are the given seeds, and the batch simulator's
//! results do not depend on the number of threads. With a checkpoint folder, the solver's state,
//! its generator and the run's log are written (atomically) after every generation, so a killed
//! run resumes where it was and, with an evaluation budget, ends with the same result as an
//! uninterrupted one.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use argmin::core::checkpointing::{Checkpoint, CheckpointingFrequency};
use argmin::core::{Error, Executor, State};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use serde::de::DeserializeOwned;

use super::cmaes::SepCmaes;
use super::evaluator::{Evaluator, InProcess, evaluate_costs};
use super::objective::{RaceProblem, RunLog};
use super::strategy::ShiftSpace;
use crate::files::create_dir;

/// How long and how hard to search.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSettings {
    /// Seed of every random choice.
    pub seed: u64,
    /// Particles in the swarm.
    pub population: usize,
    /// Stop after about this many evaluations (`None`: no limit).
    pub max_evaluations: Option<u64>,
    /// Stop after this much wall time (`None`: no limit).
    pub time_budget: Option<Duration>,
    /// Stop once the best race is within this relative gap of `bound_s`.
    pub gap_tolerance: Option<f64>,
    /// The lower bound on the cost, s (for the gap), if known.
    pub bound_s: Option<f64>,
    /// Share of the budget for the particle swarm (the CMA-ES takes what the swarm and the
    /// polish leave).
    pub swarm_share: f64,
    /// Share of the budget for the Nelder–Mead polish.
    pub polish_share: f64,
    /// Folder for checkpoints (`None`: no checkpoints).
    pub checkpoint_dir: Option<PathBuf>,
}

impl SearchSettings {
    /// A search of about `evaluations` candidates with the default swarm (48 particles) and
    /// shares (30 % swarm, 60 % CMA-ES, 10 % polish), no time budget, no gap, no checkpoints.
    pub fn evaluations(seed: u64, evaluations: u64) -> Self {
        Self {
            seed,
            population: 48,
            max_evaluations: Some(evaluations),
            time_budget: None,
            gap_tolerance: None,
            bound_s: None,
            swarm_share: 0.3,
            polish_share: 0.1,
            checkpoint_dir: None,
        }
    }
}

/// A checkpoint of an argmin solver, its state and the run's log, in one file written
/// atomically with bincode (which, unlike JSON, keeps infinities and every bit of a float).
struct RunCheckpoint {
    path: PathBuf,
    log: Arc<Mutex<RunLog>>,
    /// Start of this session: the saved log's `elapsed_before_s` is the run's whole wall time.
    started: std::time::Instant,
}

impl<S, I> Checkpoint<S, I> for RunCheckpoint
where
    S: Serialize + DeserializeOwned,
    I: Serialize + DeserializeOwned,
{
    fn save(&self, solver: &S, state: &I) -> Result<(), Error> {
        let mut log = self.log.lock().expect("log lock").clone();
        log.elapsed_before_s += self.started.elapsed().as_secs_f64();
        let bytes = bincode::serialize(&(solver, state, log))?;
        crate::files::write_checkpoint(&self.path, &bytes)?;
        Ok(())
    }

    fn load(&self) -> Result<Option<(S, I)>, Error> {
        match read_checkpoint::<S, I>(&self.path)? {
            None => Ok(None),
            Some((s, i, log)) => {
                *self.log.lock().expect("log lock") = log;
                Ok(Some((s, i)))
            }
        }
    }

    fn frequency(&self) -> CheckpointingFrequency {
        CheckpointingFrequency::Always
    }
}

fn read_checkpoint<S: DeserializeOwned, I: DeserializeOwned>(
    path: &Path,
) -> Result<Option<(S, I, RunLog)>, Error> {
    if !path.exists() {
        return Ok(None);
    }
    let bytes = std::fs::read(path)?;
    Ok(Some(bincode::deserialize(&bytes).map_err(|e| {
        argmin::core::ArgminError::InvalidParameter {
            text: format!("{}: not a checkpoint of this evlap ({e})", path.display()),
        }
    })?))
}

type Swarm = ParticleSwarm<Vec<f64>, f64, Xoshiro256PlusPlus>;
type SwarmState = argmin::core::PopulationState<Particle<Vec<f64>, f64>, f64>;
type Simplex = NelderMead<Vec<f64>, f64>;
type SimplexState = argmin::core::IterState<Vec<f64>, (), (), (), (), f64>;

const SWARM_FILE: &str = "swarm.checkpoint";
const CMAES_FILE: &str = "cmaes.checkpoint";
const POLISH_FILE: &str = "polish.checkpoint";

/// The log of the latest checkpoint in `dir`, if any (to resume a run).
pub fn resume_log(dir: &Path) -> Result<Option<RunLog>, Error> {
    if let Some((_, _, log)) = read_checkpoint::<Simplex, SimplexState>(&dir.join(POLISH_FILE))? {
        return Ok(Some(log));
    }
    if let Some((_, _, log)) = read_checkpoint::<SepCmaes, SimplexState>(&dir.join(CMAES_FILE))? {
        return Ok(Some(log));
    }
    Ok(read_checkpoint::<Swarm, SwarmState>(&dir.join(SWARM_FILE))?.map(|(_, _, l)| l))
}

/// Evaluates every combination of a grid of global shift thresholds with the rest of `base`
/// fixed, and returns the best decision vector (the grid is skipped unless the space has global
/// thresholds).
pub fn threshold_grid(problem: &RaceProblem, base: &[f64]) -> Result<Vec<f64>, Error> {
    let ShiftSpace::Global { up_rpm, down_ratio } = problem.space.shift else {
        return Ok(base.to_vec());
    };
    problem.set_phase("grid");
    let k = problem.space.target_knots_m.len() + problem.space.cap_knots_m.len();
    let mut xs = Vec::new();
    let steps = 10;
    for i in 0..=steps {
        for j in 0..=6 {
            let mut x = base.to_vec();
            x[k] = up_rpm.0 + (up_rpm.1 - up_rpm.0) * i as f64 / steps as f64;
            x[k + 1] = down_ratio.0 + (down_ratio.1 - down_ratio.0) * j as f64 / 6.0;
            xs.push(x);
        }
    }
    let scored = problem.evaluate(&xs)?;
    let (best, _) =
        scored.iter().enumerate().fold(
            (0, f64::INFINITY),
            |acc, (i, (c, _))| if *c < acc.1 { (i, *c) } else { acc },
        );
    Ok(xs.swap_remove(best))
}

/// What a search found.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchResult {
    /// The run's log (best, evaluations, convergence).
    pub log: RunLog,
    /// Why the swarm stopped.
    pub swarm_stop: String,
}

fn remaining(budget: Option<Duration>, used_s: f64, share: f64) -> Option<Duration> {
    budget.map(|b| Duration::from_secs_f64((b.as_secs_f64() * share - used_s).max(0.0)))
}

/// Runs the grid (if the space is small enough), the swarm, the CMA-ES and the polish. `seeds`
/// are decision vectors to start the swarm from (clamped to the bounds). With
/// `settings.checkpoint_dir` set and checkpoints in it, the run continues from them.
pub fn search(
    problem: &RaceProblem,
    seeds: &[Vec<f64>],
    settings: &SearchSettings,
) -> Result<SearchResult, Error> {
    search_with(problem, seeds, settings, &InProcess)
}

/// [`search`] with every generation of the swarm, the CMA-ES and the polish raced by
/// `evaluator` (the threshold grid runs in process).
pub fn search_with(
    problem: &RaceProblem,
    seeds: &[Vec<f64>],
    settings: &SearchSettings,
    evaluator: &dyn Evaluator,
) -> Result<SearchResult, Error> {
    let dir = settings.checkpoint_dir.clone();
    let file = |name: &str| dir.as_ref().map(|d| d.join(name));
    let (swarm_file, cmaes_file, polish_file) =
        (file(SWARM_FILE), file(CMAES_FILE), file(POLISH_FILE));
    let exists = |f: &Option<PathBuf>| f.as_ref().is_some_and(|p| p.exists());
    // The latest checkpoint tells which phase the run was in.
    let phase_reached = if exists(&polish_file) {
        3
    } else if exists(&cmaes_file) {
        2
    } else if exists(&swarm_file) {
        1
    } else {
        0
    };
    if let Some(d) = &dir {
        create_dir(d)?;
        if let Some(log) = resume_log(d)? {
            *problem.log.lock().expect("log lock") = log;
        }
    }
    let (lo, hi) = problem.space.bounds();
    let pop = settings.population.max(4);
    let target_cost = match (settings.bound_s, settings.gap_tolerance) {
        (Some(b), Some(t)) => b * (1.0 + t),
        _ => f64::NEG_INFINITY,
    };
    // Budget shares: swarm, then CMA-ES, then polish, as cumulative fractions of the budget.
    let swarm_end = settings.swarm_share;
    let cmaes_end = 1.0 - settings.polish_share;
    let used = || problem.log.lock().expect("log lock").evaluations;
    let evals_left = |until: f64| {
        settings
            .max_evaluations
            .map(|e| ((e as f64 * until) as u64).saturating_sub(used()))
    };
    let elapsed = || {
        problem.log.lock().expect("log lock").elapsed_before_s
            + problem.started.elapsed().as_secs_f64()
    };
    let time_left = |until: f64| remaining(settings.time_budget, elapsed(), until);
    let checkpoint = |f: &Option<PathBuf>| {
        f.as_ref().map(|p| RunCheckpoint {
            path: p.clone(),
            log: problem.log.clone(),
            started: problem.started,
        })
    };

    if phase_reached <= 1 {
        problem.set_phase("swarm");
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(settings.seed);
        let mut executor_state = SwarmState::new();
        if phase_reached == 0 {
            // Seeds first (the first goes through the threshold grid), then random particles.
            let mut positions: Vec<Vec<f64>> = Vec::new();
            if let Some(first) = seeds.first() {
                positions.push(threshold_grid(problem, &problem.space.clamp(first))?);
                problem.set_phase("swarm");
            }
            positions.extend(
                seeds
                    .iter()
                    .skip(1)
                    .take(pop.saturating_sub(1))
                    .map(|s| problem.space.clamp(s)),
            );
            while positions.len() < pop {
                positions.push(
                    lo.iter()
                        .zip(&hi)
                        .map(|(l, h)| rng.random_range(*l..=*h))
                        .collect(),
                );
            }
            let costs = evaluate_costs(problem, evaluator, &positions)?;
            let particles: Vec<_> = positions
                .into_iter()
                .zip(costs)
                .map(|(p, c)| {
                    let v = lo
                        .iter()
                        .zip(&hi)
                        .map(|(l, h)| rng.random_range(-0.1..=0.1) * (h - l))
                        .collect();
                    Particle::new(p, c, v)
                })
                .collect();
            executor_state = executor_state.population(particles);
        }
        let max_iters = evals_left(swarm_end).map_or(u64::MAX, |e| e / pop as u64);
        let solver: Swarm =
            ParticleSwarm::new((lo.clone(), hi.clone()), pop).with_rng_generator(rng);
        let mut ex = Executor::new(Clamped(problem, evaluator), solver).configure(|_| {
            executor_state
                .max_iters(if phase_reached == 1 {
                    u64::MAX
                } else {
                    max_iters
                })
                .target_cost(target_cost)
        });
        if let Some(c) = checkpoint(&swarm_file) {
            ex = ex.checkpointing(c);
        }
        if let Some(t) = time_left(swarm_end) {
            ex = ex.timeout(t);
        }
        let res = ex.run()?;
        // Kept in the log, so that a run resumed in a later phase reports it too.
        problem.log.lock().expect("log lock").swarm_stop = res
            .state()
            .get_termination_reason()
            .map_or("stopped".into(), |r| r.text().to_string());
    }

    // A separable CMA-ES from the best so far: steps of 10 % of each range.
    if phase_reached <= 2 {
        problem.set_phase("cmaes");
        let best = problem.log.lock().expect("log lock").best.clone();
        if let Some(best) = best {
            let solver = SepCmaes::new(
                lo.clone(),
                hi.clone(),
                &best.x,
                0.1,
                pop,
                settings.seed.wrapping_add(1),
            )?;
            let max_iters = evals_left(cmaes_end).map_or(u64::MAX, |e| e / pop as u64);
            let mut ex = Executor::new(Clamped(problem, evaluator), solver).configure(|s| {
                s.max_iters(if phase_reached == 2 {
                    u64::MAX
                } else {
                    max_iters
                })
                .target_cost(target_cost)
            });
            if let Some(c) = checkpoint(&cmaes_file) {
                ex = ex.checkpointing(c);
            }
            if let Some(t) = time_left(cmaes_end) {
                ex = ex.timeout(t);
            }
            ex.run()?;
        }
    }

    // Polish the best with Nelder–Mead, in a simplex of 5 % of each range around it.
    problem.set_phase("polish");
    let best = problem.log.lock().expect("log lock").best.clone();
    let polish_evals = evals_left(1.0).unwrap_or(u64::MAX);
    if let Some(best) =
        best.filter(|_| polish_evals > problem.space.dim() as u64 + 1 || phase_reached == 3)
    {
        let mut simplex = vec![best.x.clone()];
        for i in 0..best.x.len() {
            let mut v = best.x.clone();
            let step = 0.05 * (hi[i] - lo[i]);
            v[i] = if v[i] + step <= hi[i] {
                v[i] + step
            } else {
                v[i] - step
            };
            simplex.push(v);
        }
        let solver = Simplex::new(simplex).with_sd_tolerance(1e-4)?;
        let nm_iters = polish_evals.saturating_sub(best.x.len() as u64 + 1) / 2;
        let mut ex = Executor::new(Clamped(problem, evaluator), solver).configure(|s| {
            s.max_iters(if phase_reached == 3 {
                u64::MAX
            } else {
                nm_iters
            })
            .target_cost(target_cost)
        });
        if let Some(c) = checkpoint(&polish_file) {
            ex = ex.checkpointing(c);
        }
        if let Some(t) = time_left(1.0) {
            ex = ex.timeout(t);
        }
        ex.run()?;
    }
    problem.set_phase("done");
    let log = problem.log.lock().expect("log lock").clone();
    let swarm_stop = log.swarm_stop.clone();
    Ok(SearchResult { log, swarm_stop })
}

/// The problem as the executors see it: every candidate clamped into the box (Nelder–Mead
/// knows no bounds; the swarm clamps its own), a population evaluated as one batch by the
/// evaluator.
struct Clamped<'p, 'a>(&'p RaceProblem<'a>, &'p dyn Evaluator);

impl argmin::core::CostFunction for Clamped<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
        Ok(evaluate_costs(self.0, self.1, &[self.0.space.clamp(x)])?[0])
    }

    fn bulk_cost<P>(&self, params: &[P]) -> Result<Vec<f64>, Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + argmin::core::SyncAlias,
        f64: argmin::core::SendAlias,
        Self: argmin::core::SyncAlias,
    {
        let xs: Vec<Vec<f64>> = params
            .iter()
            .map(|p| self.0.space.clamp(p.borrow()))
            .collect();
        evaluate_costs(self.0, self.1, &xs)
    }
}
