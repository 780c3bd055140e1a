//! The controller banks `BangBangCore` and `PidCore`.

use super::{IntoPy, ParameterError};
use crate::control::{validate_gains, BangBang, Gains, Modulation, PidMemory, PidSettings};
use crate::physics::valve::Valves;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

pub(crate) fn angle_and_target(
    measured_angle: PyReadonlyArray1<'_, f64>,
    target: PyReadonlyArray1<'_, f64>,
    n: usize,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let angle = measured_angle.as_slice()?.to_vec();
    let target = target.as_slice()?.to_vec();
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
    num_envs: usize,
}

#[pymethods]
impl PyBangBangCore {
    #[new]
    #[pyo3(signature = (num_envs, band = 0.02))]
    fn new(num_envs: usize, band: f64) -> PyResult<Self> {
        Ok(PyBangBangCore {
            controller: BangBang::new(band).py_err()?,
            num_envs,
        })
    }
    /// Valve states (N, 4) uint8 from measured angles and targets [rad].
    fn act<'py>(
        &self,
        py: Python<'py>,
        measured_angle: PyReadonlyArray1<'_, f64>,
        target: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let (angle, target) = angle_and_target(measured_angle, target, self.num_envs)?;
        let valves: Vec<Valves> = angle
            .iter()
            .zip(&target)
            .map(|(a, t)| self.controller.act(*a, *t))
            .collect();
        Ok(valves_array(py, &valves))
    }
    /// Bang-bang has no memory; present so that every controller resets alike.
    #[pyo3(signature = (mask = None))]
    fn reset(&self, mask: Option<PyReadonlyArray1<'_, bool>>) {
        let _ = mask;
    }
    #[getter]
    fn band(&self) -> f64 {
        self.controller.band
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }
}

/// A bank of two-PID signal-mixing controllers (thesis Fig. 20), one gain set per lane.
#[pyclass(module = "mckibben_env._core", name = "PidCore")]
pub struct PyPidCore {
    gains: Vec<Gains>,
    settings: PidSettings,
    memories: Vec<PidMemory>,
}

#[pymethods]
impl PyPidCore {
    #[new]
    #[pyo3(signature = (num_envs, gains, control_dt = 0.01, modulation = "pwm", pwm_period = 5, derivative_filter = 0.02, integral_limit = 1.0, dead_band = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        gains: &Bound<'_, PyAny>,
        control_dt: f64,
        modulation: &str,
        pwm_period: i64,
        derivative_filter: f64,
        integral_limit: f64,
        dead_band: f64,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(ParameterError::new_err(
                "num_envs = 0 is invalid: must be >= 1",
            ));
        }
        if pwm_period < 1 {
            return Err(ParameterError::new_err(format!(
                "pwm_period = {pwm_period} is invalid: must be >= 1 control step"
            )));
        }
        let numpy = gains.py().import("numpy")?;
        let array = numpy.call_method1("asarray", (gains, "float64"))?;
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
        let settings = PidSettings {
            control_dt,
            modulation: Modulation::parse(modulation, pwm_period as u32).py_err()?,
            derivative_filter,
            integral_limit,
            dead_band,
        };
        settings.validate().py_err()?;
        Ok(PyPidCore {
            gains: rows,
            settings,
            memories: vec![PidMemory::default(); num_envs],
        })
    }
    /// Valve states (N, 4) uint8 from measured angles and targets [rad].
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        measured_angle: PyReadonlyArray1<'_, f64>,
        target: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let (angle, target) = angle_and_target(measured_angle, target, self.memories.len())?;
        let settings = self.settings;
        let valves: Vec<Valves> = self
            .memories
            .iter_mut()
            .zip(&self.gains)
            .zip(angle.iter().zip(&target))
            .map(|((memory, gains), (a, t))| memory.act(gains, &settings, *a, *t))
            .collect();
        Ok(valves_array(py, &valves))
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
    fn reset(&mut self, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<()> {
        match mask {
            None => self
                .memories
                .iter_mut()
                .for_each(|m| *m = PidMemory::default()),
            Some(mask) => {
                let mask = mask.as_slice()?;
                if mask.len() != self.memories.len() {
                    return Err(ParameterError::new_err(format!(
                        "mask has {} entries; must have {}",
                        mask.len(),
                        self.memories.len()
                    )));
                }
                for (memory, reset) in self.memories.iter_mut().zip(mask) {
                    if *reset {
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
    #[getter]
    fn num_envs(&self) -> usize {
        self.memories.len()
    }
}
