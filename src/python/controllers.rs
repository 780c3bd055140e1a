//! The controller banks `BangBangCore` and `PidCore`.

use super::convert::{array_argument, count_argument, describe, float_or, text_or};
use super::{IntoPy, ParameterError};
use crate::control::settings::ControllerSettings;
use crate::control::{
    check_bank_size, validate_gains, AngleFeedback, BangBang, Gains, Modulation, PidMemory,
    PidSettings, Preview,
};
use crate::physics::valve::Valves;
use numpy::ndarray::{Array2, ArrayView2};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

/// (N, D) observations in the env's layout: float32 as the env writes them, or float64.
#[derive(FromPyObject)]
pub(crate) enum Observations<'py> {
    Single(PyReadonlyArray2<'py, f32>),
    Double(PyReadonlyArray2<'py, f64>),
}

/// The `observations` argument: a 2-D float32 or float64 array, else a ParameterError.
fn observations_argument<'py>(object: &Bound<'py, PyAny>) -> PyResult<Observations<'py>> {
    object.extract::<Observations<'py>>().map_err(|_| {
        ParameterError::new_err(format!(
            "observations = {} is invalid: must be a 2-D numpy array of float32 or float64 (N, D)",
            describe(object)
        ))
    })
}

/// The optional `mask` argument: None, or a 1-D numpy array of bools (copied, so any layout).
fn mask_argument(object: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<bool>>> {
    match object.filter(|m| !m.is_none()) {
        None => Ok(None),
        Some(object) => {
            let mask: PyReadonlyArray1<'_, bool> = array_argument("mask", "bool", object)?;
            Ok(Some(mask.as_array().iter().copied().collect()))
        }
    }
}

/// Each lane's measured angle and setpoint, read by the core (`Preview::read`) after checking
/// that the rows carry every lane's setpoint.
fn read_observations(
    observations: &Observations<'_>,
    previews: &[Preview],
) -> PyResult<Vec<AngleFeedback>> {
    fn read<T: Copy + Into<f64>>(
        rows: ArrayView2<'_, T>,
        previews: &[Preview],
    ) -> PyResult<Vec<AngleFeedback>> {
        let (count, size) = rows.dim();
        if count != previews.len() {
            return Err(ParameterError::new_err(format!(
                "observations has {count} rows; must have {} (one per controller)",
                previews.len()
            )));
        }
        // The deepest preview decides whether these rows can feed the bank.
        if let Some(deepest) = previews.iter().max_by_key(|preview| preview.steps) {
            deepest.check_fits(size).py_err()?;
        }
        let mut row_buffer = Vec::with_capacity(size);
        Ok(rows
            .outer_iter()
            .zip(previews)
            .map(|(row, preview)| match row.as_slice() {
                Some(contiguous) => preview.read(contiguous),
                None => {
                    row_buffer.clear();
                    row_buffer.extend(row.iter().copied());
                    preview.read(&row_buffer)
                }
            })
            .collect())
    }
    match observations {
        Observations::Single(rows) => read(rows.as_array(), previews),
        Observations::Double(rows) => read(rows.as_array(), previews),
    }
}

/// One non-negative integer per lane from an int or a sequence of N ints (the core checks
/// their ranges).
fn per_lane_counts(
    field: &str,
    object: &Bound<'_, PyAny>,
    num_envs: usize,
) -> PyResult<Vec<usize>> {
    let invalid = || {
        ParameterError::new_err(format!(
            "{field} = {} is invalid: must be a non-negative integer or a sequence of {num_envs} of them",
            object.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    };
    if let Ok(one) = object.extract::<usize>() {
        return Ok(vec![one; num_envs]);
    }
    let many = object.extract::<Vec<usize>>().map_err(|_| invalid())?;
    if many.len() != num_envs {
        return Err(ParameterError::new_err(format!(
            "{field} has {} entries; must be one integer or {num_envs} (one per controller)",
            many.len()
        )));
    }
    Ok(many)
}

pub(crate) fn angle_and_target(
    measured_angle: &Bound<'_, PyAny>,
    target: &Bound<'_, PyAny>,
    n: usize,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let angle: PyReadonlyArray1<'_, f64> =
        array_argument("measured_angle", "float64", measured_angle)?;
    let target: PyReadonlyArray1<'_, f64> = array_argument("target", "float64", target)?;
    let angle = angle.as_array().to_vec();
    let target = target.as_array().to_vec();
    if angle.len() != n || target.len() != n {
        return Err(ParameterError::new_err(format!(
            "measured_angle and target must each have {n} entries (one per controller); got {} and {}",
            angle.len(),
            target.len()
        )));
    }
    Ok((angle, target))
}

pub(crate) fn valves_array<'py>(py: Python<'py>, valves: &[Valves]) -> Bound<'py, PyArray2<u8>> {
    let data: Vec<u8> = valves.iter().flat_map(|v| v.0.map(u8::from)).collect();
    Array2::from_shape_vec((valves.len(), 4), data)
        .expect("shape")
        .into_pyarray(py)
}

/// A bank of apparatus (bang-bang) controllers.
#[pyclass(module = "mckibben_env._core", name = "BangBangCore")]
pub struct PyBangBangCore {
    controller: BangBang,
    preview: Preview,
    num_envs: usize,
}

#[pymethods]
impl PyBangBangCore {
    #[new]
    #[pyo3(
        signature = (num_envs, band = None, preview_steps = None),
        text_signature = "(num_envs, band=None, preview_steps=None)"
    )]
    fn new(
        num_envs: &Bound<'_, PyAny>,
        band: Option<&Bound<'_, PyAny>>,
        preview_steps: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let preview_steps = match preview_steps {
            Some(object) => count_argument("preview_steps", object)?,
            None => 0,
        };
        let num_envs = count_argument("num_envs", num_envs)?;
        check_bank_size(num_envs).py_err()?;
        let band = float_or("band", band, BangBang::DEFAULT_BAND)?;
        Ok(PyBangBangCore {
            controller: BangBang::new(band).py_err()?,
            preview: Preview::new(preview_steps).py_err()?,
            num_envs,
        })
    }
    /// The hold band [rad] a bank gets when `band` is None.
    #[classattr]
    const DEFAULT_BAND: f64 = BangBang::DEFAULT_BAND;
    /// Valve states (N, 4) uint8 from measured angles and targets [rad] (no preview: the
    /// caller chose the targets).
    fn act<'py>(
        &self,
        py: Python<'py>,
        measured_angle: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let (angle, target) = angle_and_target(measured_angle, target, self.num_envs)?;
        let valves: Vec<Valves> = angle
            .iter()
            .zip(&target)
            .map(|(a, t)| self.controller.act(*a, *t))
            .collect();
        Ok(valves_array(py, &valves))
    }
    /// Valve states (N, 4) uint8 from (N, D) observations in the env's layout: the measured
    /// angle, and the target `preview_steps` steps after the next step's target.
    fn act_observations<'py>(
        &self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let observations = observations_argument(observations)?;
        let previews = vec![self.preview; self.num_envs];
        let valves: Vec<Valves> = read_observations(&observations, &previews)?
            .iter()
            .map(|seen| self.controller.act(seen.measured_angle, seen.setpoint))
            .collect();
        Ok(valves_array(py, &valves))
    }
    /// Bang-bang has no memory; present so that every controller resets alike.
    #[pyo3(signature = (mask = None))]
    fn reset(&self, mask: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let mask = mask_argument(mask)?;
        if let Some(mask) = mask.filter(|m| m.len() != self.num_envs) {
            return Err(ParameterError::new_err(format!(
                "mask has {} entries; must have {}",
                mask.len(),
                self.num_envs
            )));
        }
        Ok(())
    }
}

getters!(PyBangBangCore, |bank| {
    band: f64 => bank.controller.band;
    /// Setpoint shift [control steps past the next step's target].
    preview_steps: usize => bank.preview.steps;
    num_envs: usize => bank.num_envs;
});

/// A bank of two-PID signal-mixing controllers (thesis Fig. 20). Gains, PWM period and
/// preview may differ per lane, so that one bank runs every candidate of a tuning generation.
#[pyclass(module = "mckibben_env._core", name = "PidCore")]
pub struct PyPidCore {
    gains: Vec<Gains>,
    settings: Vec<PidSettings>,
    previews: Vec<Preview>,
    memories: Vec<PidMemory>,
}

#[pymethods]
impl PyPidCore {
    #[new]
    #[pyo3(
        signature = (num_envs, gains, control_dt = None, modulation = None, pwm_period = None, derivative_filter = None, integral_limit = None, dead_band = None, preview_steps = None),
        text_signature = "(num_envs, gains, control_dt=None, modulation=None, pwm_period=None, derivative_filter=None, integral_limit=None, dead_band=None, preview_steps=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: &Bound<'_, PyAny>,
        gains: &Bound<'_, PyAny>,
        control_dt: Option<&Bound<'_, PyAny>>,
        modulation: Option<&Bound<'_, PyAny>>,
        pwm_period: Option<&Bound<'_, PyAny>>,
        derivative_filter: Option<&Bound<'_, PyAny>>,
        integral_limit: Option<&Bound<'_, PyAny>>,
        dead_band: Option<&Bound<'_, PyAny>>,
        preview_steps: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let num_envs = count_argument("num_envs", num_envs)?;
        check_bank_size(num_envs).py_err()?;
        // Every default is `ControllerSettings`'s.
        let defaults = ControllerSettings::default();
        let control_dt = float_or("control_dt", control_dt, defaults.control_dt)?;
        let modulation = text_or("modulation", modulation, defaults.modulation.as_str())?;
        let modulation = modulation.as_str();
        let derivative_filter = float_or(
            "derivative_filter",
            derivative_filter,
            defaults.derivative_filter,
        )?;
        let integral_limit = float_or("integral_limit", integral_limit, defaults.integral_limit)?;
        let dead_band = float_or("dead_band", dead_band, defaults.dead_band)?;
        let numpy = gains.py().import("numpy")?;
        let array = numpy
            .call_method1("asarray", (gains, "float64"))
            .map_err(|_| {
                ParameterError::new_err(format!(
                    "gains = {} is invalid: must be 6 numbers or an (N, 6) array",
                    describe(gains)
                ))
            })?;
        let rows: Vec<Gains> = if let Ok(one) = array.cast::<PyArray1<f64>>() {
            let values = one.to_vec()?;
            let row: Gains = values
                .try_into()
                .map_err(|v: Vec<f64>| ParameterError::new_err(format!("gains has {} entries; must be 6 [kp_a, ki_a, kd_a, kp_b, ki_b, kd_b] or (N, 6)", v.len())))?;
            vec![row; num_envs]
        } else if let Ok(table) = array.cast::<PyArray2<f64>>() {
            let shape = table.shape().to_vec();
            if shape != [num_envs, 6] {
                return Err(ParameterError::new_err(format!(
                    "gains has shape {shape:?}; must be (6,) or ({num_envs}, 6)"
                )));
            }
            let values = table.to_vec()?;
            values.chunks(6).map(|c| c.try_into().expect("6")).collect()
        } else {
            return Err(ParameterError::new_err(
                "gains must be 6 numbers or an (N, 6) array",
            ));
        };
        for row in &rows {
            validate_gains(row).py_err()?;
        }
        let periods = match pwm_period {
            Some(object) => per_lane_counts("pwm_period", object, num_envs)?,
            None => vec![defaults.pwm_period; num_envs],
        };
        let settings = periods
            .into_iter()
            .map(|period| {
                let settings = PidSettings {
                    control_dt,
                    modulation: Modulation::parse(modulation, period)?,
                    derivative_filter,
                    integral_limit,
                    dead_band,
                };
                settings.validate().map(|()| settings)
            })
            .collect::<crate::error::Result<Vec<_>>>()
            .py_err()?;
        let previews = match preview_steps {
            Some(object) => per_lane_counts("preview_steps", object, num_envs)?,
            None => vec![defaults.preview_steps; num_envs],
        };
        Ok(PyPidCore {
            gains: rows,
            settings,
            previews: previews
                .into_iter()
                .map(Preview::new)
                .collect::<crate::error::Result<_>>()
                .py_err()?,
            memories: vec![PidMemory::default(); num_envs],
        })
    }
    /// Valve states (N, 4) uint8 from measured angles and targets [rad] (no preview: the
    /// caller chose the targets).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        measured_angle: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let (angle, target) = angle_and_target(measured_angle, target, self.memories.len())?;
        let seen: Vec<AngleFeedback> = angle
            .into_iter()
            .zip(target)
            .map(|(measured_angle, setpoint)| AngleFeedback {
                measured_angle,
                setpoint,
            })
            .collect();
        Ok(valves_array(py, &self.step(&seen)))
    }
    /// Valve states (N, 4) uint8 from (N, D) observations in the env's layout: each lane's
    /// measured angle, and the target its `preview_steps` steps after the next step's target.
    fn act_observations<'py>(
        &mut self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let observations = observations_argument(observations)?;
        let seen = read_observations(&observations, &self.previews)?;
        Ok(valves_array(py, &self.step(&seen)))
    }
    /// Duty cycles U1..U4 of the last call, (N, 4).
    fn duties<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let data: Vec<f64> = self.memories.iter().flat_map(|m| m.duties).collect();
        Array2::from_shape_vec((self.memories.len(), 4), data)
            .expect("shape")
            .into_pyarray(py)
    }
    /// Clears the memory of every controller, or of those where `mask` is true.
    #[pyo3(signature = (mask = None))]
    fn reset(&mut self, mask: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        match mask_argument(mask)? {
            None => self
                .memories
                .iter_mut()
                .for_each(|m| *m = PidMemory::default()),
            Some(mask) => {
                if mask.len() != self.memories.len() {
                    return Err(ParameterError::new_err(format!(
                        "mask has {} entries; must have {}",
                        mask.len(),
                        self.memories.len()
                    )));
                }
                for (memory, reset) in self.memories.iter_mut().zip(mask) {
                    if reset {
                        *memory = PidMemory::default();
                    }
                }
            }
        }
        Ok(())
    }
    /// The gains, (N, 6).
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let data: Vec<f64> = self.gains.iter().flatten().copied().collect();
        Array2::from_shape_vec((self.gains.len(), 6), data)
            .expect("shape")
            .into_pyarray(py)
    }
    /// Each lane's PWM period [control steps], (N,); 0 for sigma-delta lanes.
    #[getter]
    fn pwm_periods<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.settings
            .iter()
            .map(|settings| match settings.modulation {
                Modulation::Pwm { period } => period,
                Modulation::SigmaDelta => 0,
            })
            .collect::<Vec<_>>()
            .into_pyarray(py)
    }
    /// Each lane's setpoint shift [control steps past the next step's target], (N,).
    #[getter]
    fn preview_steps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.previews
            .iter()
            .map(|preview| preview.steps as u64)
            .collect::<Vec<_>>()
            .into_pyarray(py)
    }
}

getters!(PyPidCore, |bank| {
    num_envs: usize => bank.memories.len();
});

impl PyPidCore {
    /// One controller period of every lane.
    fn step(&mut self, seen: &[AngleFeedback]) -> Vec<Valves> {
        self.memories
            .iter_mut()
            .zip(&self.gains)
            .zip(&self.settings)
            .zip(seen)
            .map(|(((memory, gains), settings), seen)| {
                memory.act(gains, settings, seen.measured_angle, seen.setpoint)
            })
            .collect()
    }
}
