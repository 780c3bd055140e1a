//! The `Controller` class: an exported controller (`deploy::Controller`) stepped from Python.

use super::config::PyEnvConfig;
use super::convert::{array_argument, class_argument, float_field, text_argument};
use super::parameters::PyRig;
use super::IntoPy;
use crate::deploy::Controller;
use crate::physics::sensor::Measurement;
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

/// A controller loaded from the JSON of `mckibben export`; see docs/RIG.md.
#[pyclass(module = "mckibben_env._core", name = "Controller")]
pub struct PyController {
    inner: Controller,
}

#[pymethods]
impl PyController {
    /// Loads and checks a controller from the text of its JSON file (as `from_json`).
    #[new]
    fn new(text: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::from_json(text)
    }
    /// Loads and checks a controller from the text of its JSON file.
    #[staticmethod]
    fn from_json(text: &Bound<'_, PyAny>) -> PyResult<Self> {
        let text = text_argument("text", text)?;
        Ok(PyController {
            inner: Controller::from_json(&text).py_err()?,
        })
    }
    /// The artefact as JSON text.
    fn to_json(&self) -> String {
        self.inner.artefact().to_json()
    }
    /// Starts an episode: memory cleared, valves counted as closed.
    fn reset(&mut self) {
        self.inner.reset();
    }
    /// Shows `rig` in the observation's rig entries (observe_rig) from the next step on.
    fn set_rig(&mut self, rig: &Bound<'_, PyAny>) -> PyResult<()> {
        let rig = class_argument::<PyRig>("rig", "Rig", rig)?.get().inner;
        self.inner.set_rig(&rig).py_err()
    }
    /// Valve states (4,) uint8 for one control period, from the readings (angle [rad],
    /// gauge pressures [Pa]) and `targets`: the next period's target and the preview [rad].
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        angle: &Bound<'py, PyAny>,
        pressure1: &Bound<'py, PyAny>,
        pressure2: &Bound<'py, PyAny>,
        targets: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<u8>>> {
        let reading = Measurement {
            angle: float_field("angle", angle)?,
            pressure1: float_field("pressure1", pressure1)?,
            pressure2: float_field("pressure2", pressure2)?,
        };
        let targets: PyReadonlyArray1<'_, f64> = array_argument("targets", "float64", targets)?;
        let valves = match targets.as_slice() {
            Ok(contiguous) => self.inner.step(&reading, contiguous),
            Err(_) => {
                let copied: Vec<f64> = targets.as_array().iter().copied().collect();
                self.inner.step(&reading, &copied)
            }
        }
        .py_err()?;
        Ok(PyArray1::from_iter(
            py,
            valves.0.iter().map(|&open| u8::from(open)),
        ))
    }
    /// The last step's observation (float32, the env's layout).
    #[getter]
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.observation())
    }
}

getters!(PyController, |controller| {
    /// `"mlp"` or `"pid"`.
    kind: &'static str => controller.inner.kind();
    /// Targets each step takes: the next one and the preview.
    targets_needed: usize => controller.inner.targets_needed();
    /// Seconds between steps [s].
    control_dt: f64 => controller.inner.config().control_dt;
    /// The env settings the controller was made for.
    config: PyEnvConfig => PyEnvConfig::from(controller.inner.config().clone());
});
