//! The parameter classes (Muscle, Rig, Noise, Randomization): frozen wrappers of the core's
//! serde structs with the same fields.

use super::convert::{class_argument, float_field, seed_argument, shown, text_or};
use super::fields::{build, repr_of, to_dict};
use super::{kind_error, IntoPy, ParameterError};
use crate::control::settings::{ControllerSettings, FIELD_DOCS as CONTROLLER_FIELD_DOCS};
use crate::physics::muscle::{ForceModel, Muscle};
use crate::physics::rig::{Noise, Rig};
use crate::physics::simulator::generator;
use crate::task::randomize::Randomization;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyDict};
use serde::Serialize;

/// A parameter object's fields as a dict of Python values for attribute access; a nested
/// object (a `Rig`'s muscles, the only nesting) becomes a `Muscle`.
pub(crate) fn attribute_fields<T: Serialize>(py: Python<'_>, value: &T) -> PyResult<Py<PyDict>> {
    let fields = to_dict(py, value)?;
    let nested: Vec<_> = fields
        .iter()
        .filter(|(_, field)| field.is_instance_of::<PyDict>())
        .collect();
    for (name, field) in nested {
        let muscle: Muscle = pythonize::depythonize(&field)?;
        fields.set_item(name, PyMuscle::from(muscle))?;
    }
    Ok(fields.unbind())
}

/// A parameter object given for a nested field (`Rig(muscle1=Muscle(...))`) as the dict of
/// its fields, which `build` reads like any dict of fields; a nested field given as anything
/// else but a dict is refused here, where the class it takes is known.
fn nested_as_dicts<'py>(
    fields: Option<&Bound<'py, PyDict>>,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(fields) = fields else {
        return Ok(None);
    };
    let py = fields.py();
    let defaults = to_dict(py, &Rig::default())?;
    let converted = PyDict::new(py);
    for (key, value) in fields.iter() {
        let nested = defaults
            .get_item(&key)?
            .is_some_and(|default| default.is_instance_of::<PyDict>());
        if let Ok(muscle) = value.cast::<PyMuscle>() {
            converted.set_item(key, to_dict(py, &muscle.get().inner)?)?;
        } else if nested && !value.is_instance_of::<PyDict>() {
            return Err(kind_error(format!(
                "Rig.{key} = {} is invalid: must be a Muscle or a dict of its fields",
                shown(&value)
            )));
        } else {
            converted.set_item(key, value)?;
        }
    }
    Ok(Some(converted))
}

/// The fields of a class without nested parameter objects, as given.
fn no_nesting<'py>(fields: Option<&Bound<'py, PyDict>>) -> PyResult<Option<Bound<'py, PyDict>>> {
    Ok(fields.cloned())
}

/// The `noise` argument of a simulator: True (the default noise), False (none) or a `Noise`.
pub(crate) fn noise_argument(noise: &Bound<'_, PyAny>) -> PyResult<Noise> {
    if let Ok(flag) = noise.cast::<PyBool>() {
        return Ok(if flag.is_true() {
            Noise::default()
        } else {
            Noise::off()
        });
    }
    if let Ok(noise) = noise.cast::<PyNoise>() {
        return Ok(noise.get().inner);
    }
    Err(kind_error(format!(
        "noise = {} is invalid: must be True, False or a Noise",
        noise.repr()?
    )))
}

/// A real argument of a physics function, which must also be finite: the model has no
/// meaning at an infinite or NaN pressure, length or angle.
fn finite_argument(field: &str, object: &Bound<'_, PyAny>) -> PyResult<f64> {
    let value = float_field(field, object)?;
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParameterError::new_err(format!(
            "{field} = {value} is invalid: must be finite"
        )))
    }
}

/// A parameter class: a frozen wrapper of the core struct `$inner`, built from keyword
/// arguments (`$fields` prepares them for `build`, `$check` validates the result), with the
/// methods every parameter class shares: attribute access to fields, `replace`, `to_dict`,
/// `from_dict`, `repr`, `==` and pickling by keyword arguments.
macro_rules! parameter_class {
    ($(#[$doc:meta])* $class:ident($inner:ty, $name:literal), $fields:expr, $check:expr) => {
        $(#[$doc])*
        #[pyclass(frozen, module = "mckibben_env._core", name = $name)]
        pub struct $class {
            pub(crate) inner: $inner,
            /// The fields as Python values, made on the first attribute read.
            fields: PyOnceLock<Py<PyDict>>,
        }

        impl From<$inner> for $class {
            fn from(inner: $inner) -> Self {
                $class {
                    inner,
                    fields: PyOnceLock::new(),
                }
            }
        }

        #[pymethods]
        impl $class {
            #[new]
            #[pyo3(signature = (**fields))]
            fn new(py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                let inner: $inner = build(py, $name, ($fields)(fields)?.as_ref())?;
                ($check)(&inner).py_err()?;
                Ok($class::from(inner))
            }
            /// A field's value, from a dict of the fields made on the first read (a
            /// frozen object's fields never change).
            fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
                let fields = self
                    .fields
                    .get_or_try_init(py, || attribute_fields(py, &self.inner))?
                    .bind(py);
                fields.get_item(name)?.ok_or_else(|| {
                    pyo3::exceptions::PyAttributeError::new_err(format!(
                        "{} has no attribute {name:?}",
                        $name
                    ))
                })
            }
            /// A copy with the given fields changed (validated like the constructor).
            #[pyo3(signature = (**changes))]
            fn replace(
                slf: &Bound<'_, Self>,
                changes: Option<&Bound<'_, PyDict>>,
            ) -> PyResult<Py<PyAny>> {
                let fields = to_dict(slf.py(), &slf.get().inner)?;
                if let Some(changes) = changes {
                    fields.update(changes.as_mapping())?;
                }
                Ok(slf.get_type().call((), Some(&fields))?.unbind())
            }
            /// The fields as a dict of plain Python values (JSON-ready).
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                to_dict(py, &self.inner)
            }
            #[classmethod]
            fn from_dict(
                cls: &Bound<'_, pyo3::types::PyType>,
                fields: &Bound<'_, PyAny>,
            ) -> PyResult<Py<PyAny>> {
                let fields =
                    super::convert::dict_argument(concat!($name, ".from_dict fields"), fields)?;
                Ok(cls.call((), Some(&fields))?.unbind())
            }
            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let fields = self
                    .fields
                    .get_or_try_init(py, || attribute_fields(py, &self.inner))?
                    .bind(py);
                repr_of($name, fields)
            }
        }
        frozen_value_methods!($class, to_dict);
    };
}

parameter_class!(
    /// One McKibben muscle's parameters; see MODEL.md section 1 for fields and ranges.
    PyMuscle(Muscle, "Muscle"),
    no_nesting,
    |inner: &Muscle| inner.validate("Muscle")
);

#[pymethods]
impl PyMuscle {
    /// Tension at gauge pressure [Pa] and length [m], unclamped [N].
    #[pyo3(
        signature = (pressure, length, force_model = None),
        text_signature = "($self, pressure, length, force_model='thesis')"
    )]
    fn force(
        &self,
        pressure: &Bound<'_, PyAny>,
        length: &Bound<'_, PyAny>,
        force_model: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<f64> {
        let pressure = finite_argument("pressure", pressure)?;
        let length = finite_argument("length", length)?;
        let model = ForceModel::parse(&text_or("force_model", force_model, "thesis")?).py_err()?;
        Ok(self.inner.geometry().force(model, pressure, length))
    }
    /// Radius at length [m].
    fn radius(&self, length: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self
            .inner
            .geometry()
            .radius(finite_argument("length", length)?))
    }
    /// Enclosed volume at length [m^3].
    fn volume(&self, length: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self
            .inner
            .geometry()
            .volume(finite_argument("length", length)?))
    }
}

getters!(PyMuscle, |muscle| {
    /// Braid length b = L0 / cos(a0) [m].
    braid_length: f64 => muscle.inner.geometry().braid_length;
    /// Braid turns n.
    turns: f64 => muscle.inner.geometry().turns;
    /// Bladder volume V_b = pi R0^2 L0 [m^3].
    bladder_volume: f64 => muscle.inner.geometry().bladder_volume;
    /// Shortest admissible length b / sqrt(3) [m].
    min_length: f64 => muscle.inner.geometry().min_length();
});

parameter_class!(
    /// The muscle pair on its pulley, supply and valves; MODEL.md sections 2-3.
    PyRig(Rig, "Rig"),
    nested_as_dicts,
    |inner: &Rig| inner.geometry().map(drop)
);

#[pymethods]
impl PyRig {
    /// (theta_min, theta_max): the joint stops [rad].
    #[getter]
    fn angle_limits(&self) -> (f64, f64) {
        let joint = self.inner.geometry().expect("validated").joint;
        (joint.theta_min, joint.theta_max)
    }
    /// Muscle lengths (L1, L2) at joint angle theta [m].
    fn lengths(&self, theta: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let theta = finite_argument("theta", theta)?;
        Ok(self.inner.geometry().py_err()?.joint.lengths(theta))
    }
    /// Net muscle torque on the pulley at theta [rad] and gauge pressures [Pa] [N m].
    fn torque(
        &self,
        theta: &Bound<'_, PyAny>,
        pressure1: &Bound<'_, PyAny>,
        pressure2: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        let theta = finite_argument("theta", theta)?;
        let pressure1 = finite_argument("pressure1", pressure1)?;
        let pressure2 = finite_argument("pressure2", pressure2)?;
        Ok(self
            .inner
            .geometry()
            .py_err()?
            .joint
            .muscle_torque(theta, pressure1, pressure2))
    }
}

parameter_class!(
    /// Sensor noise standard deviations and quantisation; MODEL.md section 4.
    PyNoise(Noise, "Noise"),
    no_nesting,
    Noise::validate
);

#[pymethods]
impl PyNoise {
    /// No noise and no quantisation: measurements equal the truth.
    #[staticmethod]
    fn off() -> Self {
        PyNoise::from(Noise::off())
    }
}

parameter_class!(
    /// Ranges of domain randomisation (low, high); MODEL.md section 8.
    PyRandomization(Randomization, "Randomization"),
    no_nesting,
    Randomization::validate
);

#[pymethods]
impl PyRandomization {
    /// One valid (Rig, Noise) drawn with `seed`, other fields from `rig` and `noise`.
    #[pyo3(signature = (seed, rig = None, noise = None))]
    fn sample(
        &self,
        seed: &Bound<'_, PyAny>,
        rig: Option<&Bound<'_, PyAny>>,
        noise: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<(PyRig, PyNoise)> {
        let seed = seed_argument(Some(seed))?.ok_or_else(|| {
            ParameterError::new_err("seed = None is invalid: must be an integer in [0, 2**64)")
        })?;
        let base = match rig.filter(|r| !r.is_none()) {
            Some(rig) => class_argument::<PyRig>("rig", "Rig", rig)?.get().inner,
            None => Rig::default(),
        };
        let base_noise = match noise.filter(|n| !n.is_none()) {
            Some(noise) => {
                class_argument::<PyNoise>("noise", "Noise", noise)?
                    .get()
                    .inner
            }
            None => Noise::default(),
        };
        let mut rng = generator(Some(seed));
        let (rig, noise) = self.inner.sample(&base, &base_noise, &mut rng).py_err()?;
        Ok((PyRig::from(rig), PyNoise::from(noise)))
    }
}

parameter_class!(
    /// Every setting of the two-PID controller but its gains (modulation, PWM period, derivative
    /// filter, anti-windup, dead band, control period, setpoint shift); `PidCore` and the Python
    /// `PIDPolicy` take their defaults and checks from it. See `ControllerSettings.field_docs()`.
    PyControllerSettings(ControllerSettings, "ControllerSettings"),
    no_nesting,
    ControllerSettings::validate
);

#[pymethods]
impl PyControllerSettings {
    /// (name, meaning with unit) of every field, in order.
    #[staticmethod]
    fn field_docs() -> Vec<(&'static str, &'static str)> {
        CONTROLLER_FIELD_DOCS.to_vec()
    }
}
