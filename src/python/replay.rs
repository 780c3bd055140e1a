//! Replaying recorded pressures through the mechanics.

use super::parameters::PyRig;
use super::IntoPy;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Replays recorded gauge pressures [Pa] at `time` [s] through the mechanics of `rig`
/// (linear interpolation, RK4 sub-steps of at most `substep` s); returns dict(theta, omega).
#[pyfunction]
#[pyo3(signature = (rig, time, p1, p2, substep = 0.001))]
pub(crate) fn replay_pressures<'py>(
    py: Python<'py>,
    rig: PyRef<'_, PyRig>,
    time: PyReadonlyArray1<'_, f64>,
    p1: PyReadonlyArray1<'_, f64>,
    p2: PyReadonlyArray1<'_, f64>,
    substep: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let geometry = rig.inner.geometry().py_err()?;
    let (time, p1, p2) = (
        time.as_slice()?.to_vec(),
        p1.as_slice()?.to_vec(),
        p2.as_slice()?.to_vec(),
    );
    let states = py
        .detach(|| crate::physics::replay::replay_pressures(&geometry, &time, &p1, &p2, substep))
        .py_err()?;
    let dict = PyDict::new(py);
    dict.set_item(
        "theta",
        Array1::from_iter(states.iter().map(|s| s.0)).into_pyarray(py),
    )?;
    dict.set_item(
        "omega",
        Array1::from_iter(states.iter().map(|s| s.1)).into_pyarray(py),
    )?;
    Ok(dict)
}
