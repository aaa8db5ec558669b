//! Simulations with traces: one lap (`simulate`) and a race of a strategy file (`race`).

use std::path::PathBuf;

use evlap::io::results::{TRACE_COLUMNS, trace_columns};
use evlap::model::profile::Profile;
use evlap::sim::{Trace, run_lap};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{Scenario, input_error};

/// A trace as a dict of float64 arrays keyed by `trace.csv`'s column names.
fn trace_dict<'py>(py: Python<'py>, trace: &Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in TRACE_COLUMNS.iter().zip(trace_columns(trace)) {
        d.set_item(*name, PyArray1::from_slice(py, &col))?;
    }
    Ok(d)
}

fn json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| PyValueError::new_err(e.to_string()))
}

pub(crate) fn load_strategy(
    py: Python<'_>,
    sc: &evlap::io::Scenario,
    path: &std::path::Path,
    attacks: usize,
) -> PyResult<evlap::opt::strategy::RaceStrategy> {
    evlap::io::strategy_file::load_strategy(
        path,
        sc.car.drivetrain.gears(),
        sc.track.length_m,
        attacks,
    )
    .map_err(|e| input_error(py, &e))
}

/// One lap of the scenario with a full trace: the scenario's strategy, or a constant target
/// speed, or attack `attack` (1-based) of a strategy file. Returns the trace as a dict of
/// arrays and the lap's summary as JSON.
#[pyfunction]
#[pyo3(signature = (scenario, target_speed_kmh=None, strategy_path=None, attack=1))]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    target_speed_kmh: Option<f64>,
    strategy_path: Option<PathBuf>,
    attack: usize,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    let sc = &scenario.inner;
    let mut strategy = sc.strategy.clone();
    if let Some(v) = target_speed_kmh {
        if !(v.is_finite() && v > 0.0) {
            return Err(PyValueError::new_err(format!(
                "target_speed_kmh must be > 0, got {v}"
            )));
        }
        if strategy_path.is_some() {
            return Err(PyValueError::new_err(
                "give target_speed_kmh or strategy_path, not both",
            ));
        }
        strategy.target_speed_mps = Profile::Constant(v / 3.6);
    }
    if let Some(p) = &strategy_path {
        // A race plan first, else a one-lap plan (as `evlap simulate --strategy`).
        let s = load_strategy(py, sc, p, sc.race.attacks.max(attack))
            .or_else(|_| load_strategy(py, sc, p, 1))?;
        if attack < 1 || attack > s.attacks.len() {
            return Err(PyValueError::new_err(format!(
                "attack {attack} is not an attack of {} (1..{})",
                p.display(),
                s.attacks.len()
            )));
        }
        strategy = s.attack(attack - 1);
    }
    let start = sc.start_with(sc.start.soc, sc.start.breaker, &strategy.target_speed_mps);
    let kernel = sc.kernel();
    let run = py.detach(|| {
        run_lap(
            &sc.car,
            &sc.track,
            &kernel,
            &sc.car.params,
            &strategy,
            &start,
        )
    });
    Ok((trace_dict(py, &run.trace)?, json(&run.summary)?))
}

/// The race (or one lap with `lap=True`) of a strategy file, as `evlap race`: one trace per
/// attack run, and the outcome as JSON.
#[pyfunction]
#[pyo3(signature = (scenario, strategy_path, lap=false))]
pub fn race<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    strategy_path: PathBuf,
    lap: bool,
) -> PyResult<(Vec<Bound<'py, PyDict>>, String)> {
    let sc = &scenario.inner;
    let rules = if lap { sc.lap_rules() } else { sc.race };
    let strategy = load_strategy(py, sc, &strategy_path, rules.attacks)?;
    let (runs, outcome) = py.detach(|| run_race(sc, &strategy, &rules));
    let traces = runs
        .iter()
        .map(|r| trace_dict(py, &r.trace))
        .collect::<PyResult<Vec<_>>>()?;
    Ok((traces, outcome_json(&outcome)?))
}

/// The scalar race of a strategy, with its traces.
pub(crate) fn run_race(
    sc: &evlap::io::Scenario,
    strategy: &evlap::opt::strategy::RaceStrategy,
    rules: &evlap::sim::race::RaceRules,
) -> (Vec<evlap::sim::LapRun>, evlap::sim::race::RaceOutcome) {
    evlap::sim::race::run_race(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy.attack_strategies(),
        rules,
    )
}

/// A race outcome as JSON, with the broken rule in words.
pub(crate) fn outcome_json(o: &evlap::sim::race::RaceOutcome) -> PyResult<String> {
    let mut v = serde_json::to_value(o).map_err(|e| PyValueError::new_err(e.to_string()))?;
    v["feasible"] = o.feasible().into();
    v["energy_wh"] = o.energy_wh().into();
    v["violation_text"] = o.violation.as_ref().map(|x| x.to_string()).into();
    json(&v)
}
