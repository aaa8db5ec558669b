//! `evlap._evlap`: the Rust core of the Python package `evlap` (PyO3, abi3).
//!
//! The pure-Python package around it (`python/evlap/`) gives the public API: it checks arrays,
//! builds pandas frames and runs the Ray driver. This module offers the scenario, the
//! simulations, the batch evaluation of decision vectors (with the GIL released), the lower
//! bound, the search, whose generations can be handed to a Python callable (the evaluator seam
//! of `evlap::opt::evaluator`), and the car's uncertainty: `assess` and the robust search.

mod assess;
mod search;
mod sim;

use std::path::PathBuf;

use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    _evlap,
    ScenarioError,
    PyValueError,
    "Bad input (a scenario or a strategy file): `file` is the file at fault, `field` the field \
     path or row in it (None when the whole file is at fault), `message` what was wrong."
);

/// The Python exception for an input error, with its `file`, `field` and `message`.
pub(crate) fn input_error(py: Python<'_>, e: &evlap::io::InputError) -> PyErr {
    let err = ScenarioError::new_err(e.to_string());
    let v = err.value(py);
    let set = v
        .setattr("file", e.file.display().to_string())
        .and_then(|_| v.setattr("field", e.location.clone()))
        .and_then(|_| v.setattr("message", e.message.clone()));
    match set {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// A scenario loaded and validated from its TOML file: the car, the track, the simulator
/// settings, the strategy and the race rules.
#[pyclass(frozen, module = "evlap._evlap")]
pub struct Scenario {
    pub(crate) inner: evlap::io::Scenario,
}

#[pymethods]
impl Scenario {
    /// Loads and validates a scenario file. Raises `FileNotFoundError` when there is no such
    /// file and `evlap.ScenarioError` (a `ValueError`) when it is not a valid scenario.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        if !path.is_file() {
            return Err(PyFileNotFoundError::new_err(format!(
                "{}: no such scenario file",
                path.display()
            )));
        }
        match evlap::io::Scenario::load(&path) {
            Ok(inner) => Ok(Self { inner }),
            Err(e) => Err(input_error(py, &e)),
        }
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.file.name.clone()
    }

    /// The file it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path.clone()
    }

    /// The scenario's TOML text.
    #[getter]
    fn text(&self) -> String {
        self.inner.text.clone()
    }

    /// Length of the track's lap, m.
    #[getter]
    fn lap_m(&self) -> f64 {
        self.inner.track.length_m
    }

    /// True when the scenario has an `[uncertainty]` table (what `assess` and the robust search
    /// sample).
    #[getter]
    fn has_uncertainty(&self) -> bool {
        self.inner.uncertainty.is_some()
    }

    /// Timed attacks of the race.
    #[getter]
    fn attacks(&self) -> usize {
        self.inner.race.attacks
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, path={:?})",
            self.inner.file.name,
            self.inner.path.display().to_string()
        )
    }
}

#[pymodule]
fn _evlap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add_class::<Scenario>()?;
    m.add("TRACE_COLUMNS", evlap::io::results::TRACE_COLUMNS.to_vec())?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::race, m)?)?;
    m.add_function(wrap_pyfunction!(search::space, m)?)?;
    m.add_function(wrap_pyfunction!(search::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(search::bound, m)?)?;
    m.add_function(wrap_pyfunction!(search::optimise, m)?)?;
    m.add_function(wrap_pyfunction!(assess::assess, m)?)?;
    m.add_function(wrap_pyfunction!(assess::robust_search, m)?)?;
    Ok(())
}
