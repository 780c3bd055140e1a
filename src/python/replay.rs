//! Replaying recorded pressures through the mechanics.

use super::convert::{array_argument, class_argument, float_or};
use super::parameters::PyRig;
use super::{IntoPy, ParameterError};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Replays recorded gauge pressures [Pa] at `time` [s] through the mechanics of `rig`
/// (linear interpolation, RK4 sub-steps of at most `substep` s); returns dict(theta, omega).
#[pyfunction]
#[pyo3(
    signature = (rig, time, p1, p2, substep = None),
    text_signature = "(rig, time, p1, p2, substep=0.001)"
)]
pub(crate) fn replay_pressures<'py>(
    py: Python<'py>,
    rig: &Bound<'py, PyAny>,
    time: &Bound<'py, PyAny>,
    p1: &Bound<'py, PyAny>,
    p2: &Bound<'py, PyAny>,
    substep: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let geometry = class_argument::<PyRig>("rig", "Rig", rig)?
        .get()
        .inner
        .geometry()
        .py_err()?;
    let what = "float64 (contiguous)";
    let time: PyReadonlyArray1<'py, f64> = array_argument("time", what, time)?;
    let p1: PyReadonlyArray1<'py, f64> = array_argument("p1", what, p1)?;
    let p2: PyReadonlyArray1<'py, f64> = array_argument("p2", what, p2)?;
    let substep = float_or("substep", substep, 0.001)?;
    let contiguous = |name: &str| {
        ParameterError::new_err(format!(
            "{name} is invalid: must be a contiguous array (numpy.ascontiguousarray)"
        ))
    };
    let (time, p1, p2) = (
        time.as_slice().map_err(|_| contiguous("time"))?.to_vec(),
        p1.as_slice().map_err(|_| contiguous("p1"))?.to_vec(),
        p2.as_slice().map_err(|_| contiguous("p2"))?.to_vec(),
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
