//! Tightening the bound with the charge every fast race must have drawn.
//!
//! The program credits each segment with the battery of the SOC range it can be in, and the
//! a-priori range of R5 assumes the least charge that reaches the segment at all: a race that
//! crawls. A race that finishes within `T` seconds cannot crawl, and has drawn more.
//!
//! **Floors under a time cap.** Let `F_c(T)` be the least cumulative charge at checkpoint `c`
//! over the program's points whose race time is at most `T` (one solve per checkpoint, with the
//! charge at `c` as the objective). Every race of at most `T` seconds is such a point, so it has
//! drawn at least `F_c(T)` by `c`. With those floors in the box the program's battery is
//! tighter, and the floors can be computed again inside it (`rounds`): each round holds every
//! race of at most `T` seconds.
//!
//! **The bound.** Let `T_f(T)` be the least race time with the floors of `T`. A race either takes
//! more than `T`, or satisfies the floors and takes at least `T_f(T)`: so `min(T, T_f(T))` is a
//! lower bound for any `T` (and `T` itself when no point of the program finishes within `T`).
//! `T_f` falls as `T` rises, and the best `T` is the crossing `T_f(T) = T`, bracketed between
//! the untightened bound and `T_f` of the first trial and bisected for a fixed number of trials,
//! so that the result does not depend on the machine. Only a run with a wall-clock budget sets a
//! deadline (`until`), after which no further trial starts, and an end (`stop_by`) at which the
//! solves of a trial under way stop: the bound so far stays valid, and is looser on a slower
//! machine.

use rayon::prelude::*;

use super::problem::ChargeBox;
use super::{BoundError, BoundProblem, BoundSettings, BoundStatus};
use crate::model::Car;
use crate::model::track::Track;

/// How the tightening proceeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TightenSettings {
    /// Trial time caps after the untightened solve.
    pub trials: usize,
    /// Rounds of floors per trial.
    pub rounds: usize,
    /// Floors at every this many checkpoints.
    pub checkpoint_stride: usize,
    /// The first trial cap, as a multiple of the untightened bound.
    pub first_cap: f64,
    /// No trial starts after this instant (`None`: every trial runs).
    #[serde(skip)]
    pub until: Option<std::time::Instant>,
    /// Every trial's solves stop by this instant (the solver's time limit; `None`: no limit). A
    /// solve stopped gives no floor, or no conclusion at its cap: the bound so far stays valid.
    #[serde(skip)]
    pub stop_by: Option<std::time::Instant>,
}

impl Default for TightenSettings {
    fn default() -> Self {
        Self {
            trials: 3,
            rounds: 2,
            checkpoint_stride: 4,
            first_cap: 1.03,
            until: None,
            stop_by: None,
        }
    }
}

impl TightenSettings {
    /// The tightening that `solves` solves allow on a race with `checkpoints` SOC checkpoints:
    /// floors at every fourth checkpoint in two rounds when a trial of those fits, else at every
    /// eighth in one, and as many trials as fit (none when not one does).
    pub fn within(solves: usize, checkpoints: usize) -> Self {
        let fine = Self {
            trials: 1,
            rounds: 2,
            checkpoint_stride: 4,
            ..Self::default()
        };
        let coarse = Self {
            trials: 1,
            rounds: 1,
            checkpoint_stride: 8,
            ..Self::default()
        };
        let pick = if solves >= fine.solves(checkpoints) {
            fine
        } else {
            coarse
        };
        let per_trial = pick.solves(checkpoints) - 1;
        Self {
            trials: solves.saturating_sub(1) / per_trial.max(1),
            ..pick
        }
    }

    /// Solves the tightening makes on a race with `checkpoints` SOC checkpoints, at most.
    pub fn solves(&self, checkpoints: usize) -> usize {
        1 + self.trials * (self.rounds * self.points(checkpoints).len() + 1)
    }

    /// The checkpoints that get floors (the last ends the race: the charge budget bounds it).
    fn points(&self, checkpoints: usize) -> Vec<usize> {
        let stride = self.checkpoint_stride.max(1);
        (0..checkpoints.saturating_sub(1))
            .filter(|c| (c + 1) % stride == 0)
            .collect()
    }
}

/// The tightened bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TightenedBound {
    /// Lower bound on the race time, s.
    pub time_s: f64,
    /// The untightened bound on the same grid, s.
    pub untightened_s: f64,
    /// The grid step the tightening solved on, m.
    pub grid_step_m: f64,
    /// The time cap whose floors gave the bound, s.
    pub cap_s: f64,
    /// The floors of that cap at the checkpoints, C (0: none).
    pub floors_c: Vec<f64>,
    /// Solves made.
    pub solves: usize,
    /// Wall time, s.
    pub wall_s: f64,
}

/// What one trial cap gives.
enum Trial {
    /// No point of the program finishes within the cap: the cap is a bound.
    Empty,
    /// The floors, and the least race time with them (`None`: that solve did not finish).
    Floors(Vec<f64>, Option<f64>),
}

/// Floors on the cumulative charge at the program's checkpoints (`(attack, distance_m)`, as
/// [`BoundProblem::checkpoints`]) that every race of at most a cap (s) draws, found apart from
/// the program (C; `None`: no race is that fast). [`no_prior`] gives none.
pub type Prior<'a> =
    dyn Fn(f64, &[(usize, f64)]) -> Result<Option<Vec<f64>>, BoundError> + Sync + 'a;

/// No prior floors: the tightening's own.
pub fn no_prior(_: f64, checkpoints: &[(usize, f64)]) -> Result<Option<Vec<f64>>, BoundError> {
    Ok(Some(vec![0.0; checkpoints.len()]))
}

#[allow(clippy::too_many_arguments)]
fn trial(
    car: &Car,
    track: &Track,
    settings: &BoundSettings,
    ts: &TightenSettings,
    cap_s: f64,
    checkpoints: &[(usize, f64)],
    prior: &Prior,
    solves: &mut usize,
) -> Result<Trial, BoundError> {
    // The prior floors hold for every race within the cap: the charge solves run inside them.
    let Some(lower_c) = prior(cap_s, checkpoints)? else {
        return Ok(Trial::Empty);
    };
    let mut cbox = ChargeBox {
        lower_c,
        max_time_s: Some(cap_s),
        ..ChargeBox::default()
    };
    // Every solve of the trial stops by `stop_by`.
    let limited = || BoundSettings {
        solver_deadline: ts.stop_by.or(settings.solver_deadline),
        ..settings.clone()
    };
    for _ in 0..ts.rounds {
        let p = BoundProblem::in_box(car, track, &limited(), &cbox)?;
        let k = p.checkpoints().len();
        let points = ts.points(k);
        *solves += points.len();
        let least: Vec<Result<Option<f64>, BoundError>> = points
            .par_iter()
            .map(|&c| p.least_checkpoint_charge_c(c))
            .collect();
        cbox.lower_c.resize(k, 0.0);
        for (&c, q) in points.iter().zip(least) {
            match q {
                Ok(Some(q)) => cbox.lower_c[c] = cbox.lower_c[c].max(q),
                Ok(None) => return Ok(Trial::Empty),
                // A solve that did not finish gives no floor; the others still hold.
                Err(BoundError::Solver(_) | BoundError::Unsolved { .. }) => {}
                Err(e) => return Err(e),
            }
        }
    }
    let floors = cbox.lower_c.clone();
    cbox.max_time_s = None;
    *solves += 1;
    let r = BoundProblem::in_box(car, track, &limited(), &cbox)?.solve()?;
    Ok(if r.status == BoundStatus::Infeasible {
        Trial::Empty
    } else {
        Trial::Floors(floors, r.time_s())
    })
}

/// Tightens the bound of `root` (the untightened program of `car` on `track`) by charge floors
/// under time caps (see the module). `progress` is called after each trial with the bound so far
/// and the solves made. `None` when the untightened program does not solve.
pub fn tightened_bound(
    car: &Car,
    track: &Track,
    root: &BoundProblem,
    ts: &TightenSettings,
    progress: &(dyn Fn(f64, usize) + Sync),
) -> Result<Option<TightenedBound>, BoundError> {
    tightened_bound_with(car, track, root, ts, &no_prior, progress)
}

/// [`tightened_bound`] with the floors `prior` gives at each trial cap in the box from the
/// start (the battery-aware bound's, `crate::opt::dp::bound::ChargeFloors`): with
/// [`TightenSettings::rounds`] 0 a trial is one solve, the program with those floors alone.
pub fn tightened_bound_with(
    car: &Car,
    track: &Track,
    root: &BoundProblem,
    ts: &TightenSettings,
    prior: &Prior,
    progress: &(dyn Fn(f64, usize) + Sync),
) -> Result<Option<TightenedBound>, BoundError> {
    let checkpoints = root.checkpoints();
    let t0 = std::time::Instant::now();
    let settings = &root.settings;
    let Some(untightened_s) = root.solve()?.time_s() else {
        return Ok(None);
    };
    let mut solves = 1;
    progress(untightened_s, solves);
    let mut best = (untightened_s, untightened_s, Vec::new());
    // The crossing lies in [lo, hi].
    let (mut lo, mut hi) = (untightened_s, f64::INFINITY);
    let mut cap = untightened_s * ts.first_cap;
    for _ in 0..ts.trials {
        if ts.until.is_some_and(|u| std::time::Instant::now() >= u) {
            break;
        }
        match trial(
            car,
            track,
            settings,
            ts,
            cap,
            &checkpoints,
            prior,
            &mut solves,
        )? {
            Trial::Empty => {
                if cap > best.0 {
                    best = (cap, cap, Vec::new());
                }
                lo = cap;
            }
            Trial::Floors(floors, Some(tf)) => {
                let b = tf.min(cap);
                if b > best.0 {
                    best = (b, cap, floors);
                }
                if tf >= cap {
                    lo = cap;
                    hi = hi.min(tf);
                } else {
                    lo = lo.max(tf);
                    hi = cap;
                }
            }
            // No conclusion at this cap: look lower.
            Trial::Floors(_, None) => hi = cap,
        }
        progress(best.0, solves);
        cap = if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            lo * ts.first_cap
        };
    }
    Ok(Some(TightenedBound {
        time_s: best.0,
        untightened_s,
        grid_step_m: settings.grid_step_m,
        cap_s: best.1,
        floors_c: best.2,
        solves,
        wall_s: t0.elapsed().as_secs_f64(),
    }))
}
