//! Decision spaces, the batch evaluation of decision vectors, the lower bound and the search
//! (whose generations a Python callable may race: [`PyEvaluator`]).

use std::path::PathBuf;
use std::sync::Mutex;

use evlap::opt::evaluator::{Evaluator, InProcess, Scored};
use evlap::opt::objective::{Progress, RaceProblem, RunLog};
use evlap::opt::pipeline::{Optimisation, Start, optimise_with};
use evlap::opt::search::SearchSettings;
use evlap::opt::strategy::{
    GLOBAL_SHIFT, PER_GEAR_SHIFT, StrategySpace, default_space, per_gear_climbs_shift,
};
use evlap::sim::race::RaceRules;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::Scenario;
use crate::sim::outcome_json;

/// The decision space of `evlap optimise` (its defaults: the race with 48 target-speed knots,
/// 24 current-cap knots and shift thresholds per gear; a lap with 24 and 12), from the options
/// every function of this module takes.
pub(crate) fn problem_space(
    sc: &evlap::io::Scenario,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
) -> PyResult<(RaceRules, StrategySpace)> {
    let (rules, knots) = match objective {
        "race" => (sc.race, (48, 24)),
        "lap" => (sc.lap_rules(), (24, 12)),
        o => {
            return Err(PyValueError::new_err(format!(
                "objective must be \"race\" or \"lap\", got {o:?}"
            )));
        }
    };
    let target_knots = target_knots.unwrap_or(knots.0);
    let cap_knots = cap_knots.unwrap_or(knots.1);
    if target_knots < 2 {
        return Err(PyValueError::new_err("target_knots must be at least 2"));
    }
    let shift = match shifts {
        "per-gear" => PER_GEAR_SHIFT,
        "global" => GLOBAL_SHIFT,
        "per-gear-climbs" => per_gear_climbs_shift(&sc.track),
        s => {
            return Err(PyValueError::new_err(format!(
                "shifts must be \"per-gear\", \"global\" or \"per-gear-climbs\", got {s:?}"
            )));
        }
    };
    let space = default_space(
        &sc.car,
        sc.track.length_m,
        rules.attacks,
        target_knots,
        cap_knots,
        shift,
    );
    Ok((rules, space))
}

pub(crate) fn race_problem<'a>(
    sc: &'a evlap::io::Scenario,
    rules: RaceRules,
    space: StrategySpace,
    progress: &'a dyn Progress,
) -> RaceProblem<'a> {
    RaceProblem::new(&sc.car, &sc.track, sc.kernel(), rules, space, progress)
}

/// A space's dimension, lower and upper bounds.
type Bounds<'py> = (usize, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The decision space: its dimension and bounds, as `(dim, lower, upper)`.
#[pyfunction]
#[pyo3(signature = (scenario, objective="race", target_knots=None, cap_knots=None, shifts="per-gear"))]
pub fn space<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
) -> PyResult<Bounds<'py>> {
    let (_, sp) = problem_space(&scenario.inner, objective, target_knots, cap_knots, shifts)?;
    let (lo, hi) = sp.bounds();
    Ok((
        sp.dim(),
        PyArray1::from_vec(py, lo),
        PyArray1::from_vec(py, hi),
    ))
}

/// Races a population of decision vectors (an `(n, dim)` float64 array, every value finite
/// and inside the space's bounds) in the batch simulator with the GIL released. Returns a dict
/// of arrays: `cost_s`, `feasible`, `total_time_s`, `energy_wh`, `soc_end`, plus `violation`
/// (a list of the broken rules in words, None where the race counts) and `steps`.
///
/// With `robust=(finish_prob, samples, seed)` every candidate races the `samples` cars of the
/// scenario's `[uncertainty]` drawn from stream `seed` (from index 0), and its cost is the
/// `finish_prob` quantile of their race costs (the robust search's objective); the outcome is
/// that of the race at the quantile.
#[pyfunction]
#[pyo3(signature = (scenario, xs, objective="race", target_knots=None, cap_knots=None, shifts="per-gear", robust=None))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    xs: PyReadonlyArray2<'py, f64>,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
    robust: Option<(f64, usize, u64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = &scenario.inner;
    let (rules, sp) = problem_space(sc, objective, target_knots, cap_knots, shifts)?;
    let rows = checked_rows(&xs, &sp)?;
    let mut problem = race_problem(sc, rules, sp, &evlap::opt::objective::Silent);
    if let Some((finish_prob, samples, seed)) = robust {
        problem.robust = Some(crate::assess::robust_cars(
            py,
            sc,
            &rules,
            finish_prob,
            samples,
            seed,
        )?);
    }
    let (scored, steps) = py
        .detach(|| problem.race(&rows))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&(f64, evlap::sim::race::RaceOutcome)) -> f64| {
        PyArray1::from_vec(py, scored.iter().map(f).collect())
    };
    d.set_item("cost_s", col(&|(c, _)| *c))?;
    d.set_item("total_time_s", col(&|(_, o)| o.total_time_s))?;
    d.set_item("energy_wh", col(&|(_, o)| o.energy_wh()))?;
    d.set_item("soc_end", col(&|(_, o)| o.soc_end()))?;
    d.set_item(
        "feasible",
        PyArray1::from_vec(py, scored.iter().map(|(_, o)| o.feasible()).collect()),
    )?;
    d.set_item(
        "violation",
        scored
            .iter()
            .map(|(_, o)| o.violation.as_ref().map(|v| v.to_string()))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("steps", steps)?;
    Ok(d)
}

/// The rows of a population, checked: `dim` columns, every value finite and in the bounds.
fn checked_rows(xs: &PyReadonlyArray2<'_, f64>, sp: &StrategySpace) -> PyResult<Vec<Vec<f64>>> {
    let shape = xs.shape();
    if shape[1] != sp.dim() {
        return Err(PyValueError::new_err(format!(
            "decision vectors have {} columns; this space has {} dimensions",
            shape[1],
            sp.dim()
        )));
    }
    let (lo, hi) = sp.bounds();
    let a = xs.as_array();
    let mut rows = Vec::with_capacity(shape[0]);
    for (i, row) in a.outer_iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "decision vector {i}, component {j}: {v} is not a finite number"
                )));
            }
            if *v < lo[j] || *v > hi[j] {
                return Err(PyValueError::new_err(format!(
                    "decision vector {i}, component {j}: {v} is outside its bounds [{}, {}]",
                    lo[j], hi[j]
                )));
            }
        }
        rows.push(row.to_vec());
    }
    Ok(rows)
}

/// The convex lower bound on the race (or lap) time for every strategy of the space (its
/// largest cap and fastest flying start), as JSON: `status`, `time_s` (null when not solved).
#[pyfunction]
#[pyo3(signature = (scenario, objective="race", target_knots=None, cap_knots=None, shifts="per-gear"))]
pub fn bound(
    py: Python<'_>,
    scenario: &Scenario,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
) -> PyResult<String> {
    let sc = &scenario.inner;
    let (rules, sp) = problem_space(sc, objective, target_knots, cap_knots, shifts)?;
    let settings = bound_settings(sc, &rules, &sp);
    let r = py
        .detach(|| evlap::opt::bound::bound(&sc.car, &sc.track, &settings))
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let v = serde_json::json!({
        "status": r.status,
        "time_s": r.time_s(),
        "grid_step_m": settings.grid_step_m,
    });
    Ok(v.to_string())
}

/// The plain bound's settings of `evlap optimise`: valid for every strategy of `space`, on a
/// 10 m grid for a race of several attacks (the lap's default grid for one).
fn bound_settings(
    sc: &evlap::io::Scenario,
    rules: &RaceRules,
    space: &StrategySpace,
) -> evlap::opt::bound::BoundSettings {
    let mut settings = evlap::opt::bound::BoundSettings::for_race(
        &sc.car,
        &sc.sim,
        rules,
        space.largest_cap_a(),
        space.fastest_target_mps(),
    );
    if rules.attacks > 1 {
        // The race bound's grid in `evlap optimise` (cli::common::RACE_GRID_M), m.
        settings.grid_step_m = 10.0;
    }
    settings
}

/// A Python error raised inside a callback, kept to be raised again once the search returns.
#[derive(Default)]
struct Raised(Mutex<Option<PyErr>>);

impl Raised {
    fn keep(&self, e: PyErr) {
        self.0.lock().expect("error slot").get_or_insert(e);
    }

    fn take(&self) -> Option<PyErr> {
        self.0.lock().expect("error slot").take()
    }
}

/// The evaluator seam on the Python side: each population is handed to `callable(xs)` (an
/// `(n, dim)` float64 array), which returns `(costs, feasible, steps)`.
struct PyEvaluator {
    callable: Py<PyAny>,
    raised: Raised,
}

impl Evaluator for PyEvaluator {
    fn score(
        &self,
        _problem: &RaceProblem,
        xs: &[Vec<f64>],
    ) -> Result<Scored, argmin::core::Error> {
        Python::attach(|py| {
            let call = || -> PyResult<Scored> {
                py.check_signals()?;
                let arr = PyArray2::from_vec2(py, xs)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?;
                let out = self.callable.bind(py).call1((arr,))?;
                let (costs, feasible, steps): (Vec<f64>, Vec<bool>, u64) = out.extract()?;
                Ok(Scored {
                    costs,
                    feasible,
                    steps,
                })
            };
            call().map_err(|e| {
                self.raised.keep(e);
                argmin::core::Error::msg("the Python evaluator raised")
            })
        })
    }
}

/// Progress on the Python side: `callable(dict)` after every batch with `evaluations`,
/// `best_cost_s`, `best_feasible`, `phase`, `elapsed_s`.
pub(crate) struct PyProgress {
    callable: Option<Py<PyAny>>,
    raised: Raised,
}

impl Progress for PyProgress {
    fn update(&self, log: &RunLog) {
        let Some(f) = &self.callable else { return };
        let Some(row) = log.convergence.last() else {
            return;
        };
        Python::attach(|py| {
            let call = || -> PyResult<()> {
                let d = PyDict::new(py);
                d.set_item("evaluations", row.evaluations)?;
                d.set_item("best_cost_s", row.best_cost_s)?;
                d.set_item("best_feasible", row.best_feasible)?;
                d.set_item("phase", &row.phase)?;
                d.set_item("elapsed_s", row.elapsed_s)?;
                f.bind(py).call1((d,))?;
                Ok(())
            };
            if let Err(e) = call() {
                self.raised.keep(e);
            }
        });
    }
}

/// The optimisation of `evlap optimise`: the constant-target baseline, the seeds from the lower
/// bound's speed profile (with `bound`), the threshold grid, the particle swarm, the CMA-ES, the
/// Nelder–Mead polish, and a scalar re-run of the best. With `evaluator` (a callable, see the
/// package's docs) every generation is raced by it; with `checkpoint_dir` the run checkpoints
/// after every generation and resumes from the checkpoints found there. A time budget is the
/// whole run's, the bound's solve included. Returns the result as JSON.
#[pyfunction]
#[pyo3(signature = (scenario, evals=None, time_s=None, seed=1, population=48, checkpoint_dir=None, progress=None, evaluator=None, objective="race", target_knots=None, cap_knots=None, shifts="per-gear", bound=true))]
#[allow(clippy::too_many_arguments)]
pub fn optimise(
    py: Python<'_>,
    scenario: &Scenario,
    evals: Option<u64>,
    time_s: Option<f64>,
    seed: u64,
    population: usize,
    checkpoint_dir: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
    evaluator: Option<Py<PyAny>>,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
    bound: bool,
) -> PyResult<String> {
    let sc = &scenario.inner;
    let (rules, sp) = problem_space(sc, objective, target_knots, cap_knots, shifts)?;
    check_population(population)?;
    if evals.is_none() && time_s.is_none() {
        return Err(PyValueError::new_err("give evals or time_s (or both)"));
    }
    if let Some(t) = time_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(PyValueError::new_err(format!(
            "time_s must be > 0, got {t}"
        )));
    }
    let calls = Callbacks::new(progress, evaluator);
    let settings = SearchSettings {
        population,
        max_evaluations: evals,
        time_budget: time_s.map(std::time::Duration::from_secs_f64),
        checkpoint_dir,
        ..SearchSettings::evaluations(seed, 0)
    };
    let result = py.detach(|| {
        run_search(
            sc,
            rules,
            sp,
            settings,
            &calls.progress,
            calls.evaluator(),
            bound,
        )
    });
    calls.finish(result)
}

/// A search's Python callbacks: its progress and, if given, its evaluator.
pub(crate) struct Callbacks {
    pub(crate) progress: PyProgress,
    remote: Option<PyEvaluator>,
}

impl Callbacks {
    pub(crate) fn new(progress: Option<Py<PyAny>>, evaluator: Option<Py<PyAny>>) -> Self {
        Self {
            progress: PyProgress {
                callable: progress,
                raised: Raised::default(),
            },
            remote: evaluator.map(|callable| PyEvaluator {
                callable,
                raised: Raised::default(),
            }),
        }
    }

    /// The evaluator of the search: the Python callable, else the batch simulator in process.
    pub(crate) fn evaluator(&self) -> &dyn Evaluator {
        match &self.remote {
            Some(r) => r,
            None => &InProcess,
        }
    }

    /// The search's result, or first the exception a callback raised during it.
    pub(crate) fn finish<T>(self, result: Result<T, String>) -> PyResult<T> {
        if let Some(e) = self.remote.as_ref().and_then(|r| r.raised.take()) {
            return Err(e);
        }
        if let Some(e) = self.progress.raised.take() {
            return Err(e);
        }
        result.map_err(PyRuntimeError::new_err)
    }
}

/// The swarm's smallest population.
pub(crate) fn check_population(population: usize) -> PyResult<()> {
    if population < 4 {
        return Err(PyValueError::new_err("population must be at least 4"));
    }
    Ok(())
}

fn run_search(
    sc: &evlap::io::Scenario,
    rules: RaceRules,
    space: StrategySpace,
    mut settings: SearchSettings,
    progress: &dyn Progress,
    evaluator: &dyn Evaluator,
    use_bound: bool,
) -> Result<String, String> {
    let t0 = std::time::Instant::now();
    let err = |e: argmin::core::Error| e.to_string();
    let solved = if use_bound {
        let b = evlap::opt::bound::bound(&sc.car, &sc.track, &bound_settings(sc, &rules, &space))
            .map_err(|e| format!("the lower bound: {e}"))?;
        Some(b)
    } else {
        None
    };
    // As in `evlap optimise`, the search has what the bound left of a time budget.
    settings.time_budget = settings.time_budget.map(|b| b.saturating_sub(t0.elapsed()));
    let problem = race_problem(sc, rules, space, progress);
    let found = optimise_with(
        &problem,
        &sc.strategy.shift,
        &settings,
        Start {
            search_anyway: false,
            bound: solved.as_ref().and_then(|b| b.solution.as_ref()),
        },
        evaluator,
    )
    .map_err(err)?;
    let o = match found {
        Optimisation::Optimised(o) => *o,
        Optimisation::NoBaseline(closest) => {
            return Err(format!(
                "no constant target makes the race count (closest: {:.2} km/h, {})",
                closest.target_mps * 3.6,
                closest
                    .outcome
                    .violation
                    .as_ref()
                    .map_or(String::new(), |v| v.to_string())
            ));
        }
    };
    let best = o.log.best.clone().ok_or("the search evaluated nothing")?;
    let note = format!(
        "evlap (Python) optimise, seed {} on {}",
        settings.seed, sc.file.name
    );
    let v = serde_json::json!({
        "x": best.x,
        "cost_s": best.cost,
        "feasible": best.feasible,
        "evaluations": o.log.evaluations,
        "steps": o.log.steps,
        "swarm_stop": o.swarm_stop,
        "convergence": o.log.convergence,
        "baseline_target_kmh": o.baseline.target_mps * 3.6,
        "bound_s": solved.as_ref().and_then(|b| b.time_s()),
        "outcome": json_value(&outcome_json(&o.outcome).map_err(|e| e.to_string())?)?,
        "strategy_toml": evlap::io::strategy_file::strategy_toml(&o.strategy, &note),
    });
    Ok(v.to_string())
}

/// A JSON text as a value.
pub(crate) fn json_value(text: &str) -> Result<serde_json::Value, String> {
    serde_json::from_str(text).map_err(|e| e.to_string())
}
