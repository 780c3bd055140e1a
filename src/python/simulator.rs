//! The `Simulator` class: one apparatus stepped by valve commands.

use super::actions::{batch_actions, single_action, ActionMode};
use super::convert::{class_argument, describe, dict_argument, float_or, seed_argument, text_or};
use super::parameters::{noise_argument, PyNoise, PyRig};
use super::{ActionError, IntoPy, ParameterError};
use crate::physics::rig::Rig;
use crate::physics::sensor::Measurement;
use crate::physics::simulator::Simulator;
use crate::physics::timing::Delays;
use crate::physics::valve::ValveModel;
use numpy::{IntoPyArray, PyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The true state as dict(theta [rad], omega [rad/s], p1, p2 [Pa gauge]).
pub(crate) fn state_dict<'py>(
    py: Python<'py>,
    state: &crate::physics::plant::State,
) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("theta", state.theta)?;
    dict.set_item("omega", state.omega)?;
    dict.set_item("p1", state.pressure1)?;
    dict.set_item("p2", state.pressure2)?;
    Ok(dict)
}

pub(crate) fn measurement_array<'py>(
    py: Python<'py>,
    m: &Measurement,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[m.angle, m.pressure1, m.pressure2])
}

/// `delays`: a dict of `Delays` fields (the env's `delays` setting), each named in its error.
fn delays_argument(delays: &Bound<'_, PyAny>) -> PyResult<Delays> {
    let fields = dict_argument("delays", delays)?;
    let mut deserializer = pythonize::Depythonizer::from_object(fields.as_any());
    serde_path_to_error::deserialize(&mut deserializer).map_err(|error| {
        ParameterError::new_err(format!("delays.{}: {}", error.path(), error.inner()))
    })
}

/// One apparatus, stepped by valve commands; see docs/CORE_API.md.
#[pyclass(module = "mckibben_env._core", name = "Simulator")]
pub struct PySimulator {
    pub(crate) inner: Simulator,
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(
        signature = (rig = None, valve_model = None, noise = None, control_dt = None, substep = None, seed = None, delays = None),
        text_signature = "(rig=None, valve_model='ramp', noise=None, control_dt=0.01, substep=0.001, seed=None, delays=None)"
    )]
    fn new(
        rig: Option<&Bound<'_, PyAny>>,
        valve_model: Option<&Bound<'_, PyAny>>,
        noise: Option<&Bound<'_, PyAny>>,
        control_dt: Option<&Bound<'_, PyAny>>,
        substep: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        delays: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let rig = match rig.filter(|r| !r.is_none()) {
            Some(rig) => class_argument::<PyRig>("rig", "Rig", rig)?.get().inner,
            None => Rig::default(),
        };
        let noise = noise
            .filter(|n| !n.is_none())
            .map(noise_argument)
            .transpose()?
            .unwrap_or_default();
        let model = ValveModel::parse(&text_or("valve_model", valve_model, "ramp")?).py_err()?;
        let control_dt = float_or("control_dt", control_dt, 0.01)?;
        let substep = float_or("substep", substep, 0.001)?;
        let seed = seed_argument(seed)?;
        let delays = match delays.filter(|d| !d.is_none()) {
            Some(delays) => delays_argument(delays)?,
            None => Delays::default(),
        };
        let inner = Simulator::new(&rig, model, noise, control_dt, substep, seed)
            .and_then(|simulator| simulator.with_delays(delays))
            .py_err()?;
        Ok(PySimulator { inner })
    }
    /// Sensor latency and command delay: the env's `delays` setting, as a dict.
    #[getter]
    fn delays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize::pythonize(py, self.inner.delays())?)
    }
    /// Back to rest; returns the measurement [angle rad, p1 Pa, p2 Pa].
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let seed = seed_argument(seed)?;
        Ok(measurement_array(py, &self.inner.reset(seed)))
    }
    /// One control step with `valves` held; returns the measurement.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        valves: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let valves = single_action(valves, ActionMode::MultiBinary)?;
        Ok(measurement_array(py, &self.inner.step(valves)))
    }
    /// True state: dict(theta [rad], omega [rad/s], p1, p2 [Pa gauge]).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, self.inner.state())
    }
    /// Steps through a (T, 4) array of valve states in one call (GIL released); returns a
    /// dict of length-T arrays recorded after each step.
    fn rollout<'py>(
        &mut self,
        py: Python<'py>,
        valves: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let count = match valves.cast::<numpy::PyUntypedArray>() {
            Ok(a) if a.ndim() == 2 => a.shape()[0],
            _ => {
                let numpy = py.import("numpy")?;
                let invalid = || {
                    ActionError::new_err(format!(
                        "invalid action: rollout expects a (T, 4) array of valve states; got {}",
                        describe(valves)
                    ))
                };
                let array = numpy
                    .call_method1("asarray", (valves,))
                    .map_err(|_| invalid())?;
                let untyped = array
                    .cast::<numpy::PyUntypedArray>()
                    .map_err(|_| invalid())?;
                if untyped.ndim() != 2 {
                    return Err(ActionError::new_err(format!(
                        "invalid action: rollout expects a (T, 4) array of valve states; got {}",
                        describe(valves)
                    )));
                }
                untyped.shape()[0]
            }
        };
        let commands = batch_actions(valves, count, ActionMode::MultiBinary)?;
        let simulator = &mut self.inner;
        let columns = py.detach(|| {
            let mut columns: Vec<Vec<f64>> = (0..9).map(|_| Vec::with_capacity(count)).collect();
            for command in &commands {
                let m = simulator.step(*command);
                let s = *simulator.state();
                for (column, value) in columns.iter_mut().zip([
                    simulator.time(),
                    s.theta,
                    s.omega,
                    s.pressure1,
                    s.pressure2,
                    m.angle,
                    m.pressure1,
                    m.pressure2,
                    simulator.air_used(),
                ]) {
                    column.push(value);
                }
            }
            columns
        });
        let dict = PyDict::new(py);
        let names = [
            "time",
            "theta",
            "omega",
            "p1",
            "p2",
            "measured_angle",
            "measured_p1",
            "measured_p2",
            "air_used",
        ];
        for (name, column) in names.iter().zip(columns) {
            dict.set_item(name, column.into_pyarray(py))?;
        }
        Ok(dict)
    }
}

getters!(PySimulator, |simulator| {
    time: f64 => simulator.inner.time();
    /// Air drawn from the supply since reset [standard litres].
    air_used: f64 => simulator.inner.air_used();
    rig: PyRig => PyRig::from(simulator.inner.geometry().rig);
    noise: PyNoise => PyNoise::from(*simulator.inner.noise());
    control_dt: f64 => simulator.inner.stepping().control_dt;
    substep: f64 => simulator.inner.stepping().substep();
    valve_model: &'static str => simulator.inner.stepping().valve_model.name();
});
