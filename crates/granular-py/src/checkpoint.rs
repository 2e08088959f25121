//! Checkpoints: `granular.Simulation.save` and `granular.Simulation.load` call these. The core
//! writes and reads the file; a failure reaches Python as `CheckpointError` (an `OSError`)
//! naming the path and what is wrong.

use std::path::PathBuf;

use pyo3::create_exception;
use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;

use crate::{core_error, PySimulation};

create_exception!(
    granular._granular,
    CheckpointError,
    PyOSError,
    "A checkpoint that cannot be written (a folder that does not exist, a path that is a \
     folder), or a file that cannot be continued from (missing, empty, truncated, corrupted, \
     of another format version, not a checkpoint). The message names the path and the reason; \
     a failed save leaves no file behind."
);

/// Writes `simulation` and `note` (the Python package's own state) to `path`, without the GIL.
#[pyfunction]
fn save_checkpoint(
    py: Python<'_>,
    simulation: PyRef<'_, PySimulation>,
    path: PathBuf,
    note: &str,
) -> PyResult<()> {
    let sim = &simulation.inner;
    py.detach(|| sim.save_with_note(&path, note))
        .map_err(core_error)
}

/// The simulation and note stored at `path`, read without the GIL.
#[pyfunction]
fn load_checkpoint(py: Python<'_>, path: PathBuf) -> PyResult<(PySimulation, String)> {
    let (inner, note) = py
        .detach(|| granular_core::Simulation::load_with_note(&path))
        .map_err(core_error)?;
    Ok((PySimulation { inner }, note))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(save_checkpoint, m)?)?;
    m.add_function(wrap_pyfunction!(load_checkpoint, m)?)?;
    m.add("CheckpointError", m.py().get_type::<CheckpointError>())
}
