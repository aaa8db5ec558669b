//! The car's uncertainty from Python: the Monte Carlo assessment of a plan (`evlap assess`) and
//! the robust search of `evlap optimise --robust`, whose generations a Python callable may race.

use std::path::PathBuf;

use evlap::io::InputError;
use evlap::opt::assess::{
    ASSESS_CHUNK_CARS, Assessment, Robust, SampleRow, assess as assess_plan, failure_mode,
    sample_cars,
};
use evlap::opt::robust;
use evlap::opt::search::SearchSettings;
use evlap::opt::strategy::RaceStrategy;
use evlap::sim::race::RaceRules;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::search::{Callbacks, check_population, problem_space, race_problem};
use crate::{Scenario, input_error};

/// The scenario's `[uncertainty]`, or a `ScenarioError` naming the table.
fn uncertainty(
    py: Python<'_>,
    sc: &evlap::io::Scenario,
) -> PyResult<evlap::model::uncertainty::Uncertainty> {
    sc.uncertainty.clone().ok_or_else(|| {
        input_error(
            py,
            &InputError::at(
                &sc.path,
                "uncertainty",
                "the scenario has no [uncertainty] table to sample",
            ),
        )
    })
}

/// `plan` raced on `count` cars of stream `seed` from index `first`, as `evlap assess` races
/// them.
fn race_cars(
    sc: &evlap::io::Scenario,
    rules: &RaceRules,
    u: &evlap::model::uncertainty::Uncertainty,
    plan: &RaceStrategy,
    seed: u64,
    first: u64,
    count: usize,
) -> Result<(Assessment, Vec<SampleRow>), evlap::sim::batch::BatchError> {
    assess_plan(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        rules,
        u,
        plan,
        seed,
        first,
        count,
        ASSESS_CHUNK_CARS,
        &|_| {},
    )
}

/// The robust objective: `samples` cars of stream `seed` (from index 0), which every candidate
/// races; its cost is the `finish_prob` quantile of their race costs.
pub(crate) fn robust_cars(
    py: Python<'_>,
    sc: &evlap::io::Scenario,
    rules: &RaceRules,
    finish_prob: f64,
    samples: usize,
    seed: u64,
) -> PyResult<Robust> {
    if !(finish_prob > 0.0 && finish_prob <= 1.0) {
        return Err(PyValueError::new_err(format!(
            "finish_prob must be in (0, 1], got {finish_prob}"
        )));
    }
    if samples == 0 {
        return Err(PyValueError::new_err("samples must be at least 1"));
    }
    let u = uncertainty(py, sc)?;
    let (_, cars) = sample_cars(&u, &sc.car, rules, seed, 0, samples);
    Ok(Robust { cars, finish_prob })
}

/// Races the plan of a strategy file on `samples` cars drawn from the scenario's
/// `[uncertainty]` (stream `seed`, from sample `first_index`) under the race rules, with the GIL
/// released, as `evlap assess`. Returns the assessment as JSON (assess.json's fields) and the
/// per-sample table (samples.csv's columns) as a dict of arrays (`outcome` a list).
#[pyfunction]
#[pyo3(signature = (scenario, strategy_path, samples=2000, seed=1, first_index=0))]
pub fn assess<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    strategy_path: PathBuf,
    samples: usize,
    seed: u64,
    first_index: u64,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    let sc = &scenario.inner;
    let u = uncertainty(py, sc)?;
    if samples == 0 {
        return Err(PyValueError::new_err("samples must be at least 1"));
    }
    let rules = sc.race;
    let strategy = crate::sim::load_strategy(py, sc, &strategy_path, rules.attacks)?;
    let (report, rows) = py
        .detach(|| race_cars(sc, &rules, &u, &strategy, seed, first_index, samples))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    d.set_item(
        "sample",
        PyArray1::from_vec(py, rows.iter().map(|r| r.index).collect()),
    )?;
    for (c, name) in u.column_names(rules.attacks).iter().enumerate() {
        d.set_item(
            name,
            PyArray1::from_vec(py, rows.iter().map(|r| r.values[c]).collect()),
        )?;
    }
    d.set_item(
        "outcome",
        rows.iter()
            .map(|r| failure_mode(&r.race))
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "counts",
        PyArray1::from_vec(py, rows.iter().map(|r| r.race.outcome.feasible()).collect()),
    )?;
    let col = |f: &dyn Fn(&SampleRow) -> f64| PyArray1::from_vec(py, rows.iter().map(f).collect());
    d.set_item("race_time_s", col(&|r| r.race.outcome.total_time_s))?;
    d.set_item("max_breaker_heat", col(&|r| r.race.max_breaker_heat))?;
    let attacks = rows
        .iter()
        .map(|r| r.race.outcome.attacks.len())
        .max()
        .unwrap_or(0);
    for k in 0..attacks {
        d.set_item(
            format!("attack{}_time_s", k + 1),
            col(&|r| {
                r.race
                    .outcome
                    .attacks
                    .get(k)
                    .map_or(f64::NAN, |s| s.lap_time_s)
            }),
        )?;
    }
    let text = serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((text, d))
}

/// The robust search of `evlap optimise --robust`, from the deterministic optimum `x` (a
/// decision vector of the same space): every candidate races the same `samples` cars of stream
/// `seed`, its cost the `finish_prob` quantile of their race costs; seeded with the optimum and
/// three gentler scalings of it; `evals` candidates. Both plans are then assessed on
/// `out_of_sample` fresh cars. With `evaluator`, every generation is raced by it (it must race
/// the robust objective: `evaluate(..., robust=(finish_prob, samples, seed))`). Returns JSON.
#[pyfunction]
#[pyo3(signature = (scenario, x, finish_prob=0.95, samples=32, evals=2000, seed=1, population=48, checkpoint_dir=None, progress=None, evaluator=None, out_of_sample=2000, objective="race", target_knots=None, cap_knots=None, shifts="per-gear"))]
#[allow(clippy::too_many_arguments)]
pub fn robust_search(
    py: Python<'_>,
    scenario: &Scenario,
    x: Vec<f64>,
    finish_prob: f64,
    samples: usize,
    evals: u64,
    seed: u64,
    population: usize,
    checkpoint_dir: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
    evaluator: Option<Py<PyAny>>,
    out_of_sample: usize,
    objective: &str,
    target_knots: Option<usize>,
    cap_knots: Option<usize>,
    shifts: &str,
) -> PyResult<String> {
    let sc = &scenario.inner;
    let (rules, space) = problem_space(sc, objective, target_knots, cap_knots, shifts)?;
    check_population(population)?;
    if evals == 0 || out_of_sample == 0 {
        return Err(PyValueError::new_err(
            "evals and out_of_sample must be at least 1",
        ));
    }
    if x.len() != space.dim() || x.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "x must be {} finite numbers (a decision vector of this space), got {}",
            space.dim(),
            x.len()
        )));
    }
    let robust = robust_cars(py, sc, &rules, finish_prob, samples, seed)?;
    let u = uncertainty(py, sc)?;
    let calls = Callbacks::new(progress, evaluator);
    let settings = SearchSettings {
        population,
        checkpoint_dir,
        ..SearchSettings::evaluations(seed, evals)
    };
    let det = space.decode(&x);
    let run = || -> Result<serde_json::Value, String> {
        let problem = race_problem(sc, rules, space, &calls.progress);
        let found = robust::robust_search(
            problem,
            robust,
            &u,
            &det,
            &settings,
            calls.evaluator(),
            seed,
            out_of_sample,
        )
        .map_err(|e| e.to_string())?;
        let (log, best) = (&found.result.log, &found.best);
        let note = format!(
            "evlap (Python) optimise --robust --finish-prob {finish_prob} --samples {samples} \
             --seed {seed} on {}",
            sc.file.name
        );
        Ok(serde_json::json!({
            "x": best.x,
            "cost_s": best.cost,
            "feasible": best.feasible,
            "evaluations": log.evaluations,
            "steps": log.steps,
            "convergence": log.convergence,
            "strategy_toml": evlap::io::strategy_file::strategy_toml(&found.plan, &note),
            "finish_prob": finish_prob,
            "samples": samples,
            "out_of_sample_cars": out_of_sample,
            "deterministic": found.deterministic,
            "robust": found.robust,
        }))
    };
    let result = py.detach(run);
    calls.finish(result.map(|v| v.to_string()))
}
