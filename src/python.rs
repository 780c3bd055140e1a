//! Every pyo3 item of the `mckibben_env._core` extension. Rust errors become Python
//! exceptions in one place (`to_python_error`); the contract is docs/CORE_API.md.

use crate::batch::{Autoreset, Batch, LaneOutcome};
use crate::control::{validate_gains, BangBang, Gains, Modulation, PidMemory, PidSettings};
use crate::env::{Env, EnvConfig, StepInfo, StepOutcome, ANGLE_SCALE, OBSERVATION_BASE_SIZE, PRESSURE_SCALE, VELOCITY_SCALE};
use crate::error::Error;
use crate::muscle::{ForceModel, Muscle};
use crate::randomize::Randomization;
use crate::rig::{Noise, Rig};
use crate::sensor::Measurement;
use crate::simulator::{generator, Simulator};
use crate::task::{RewardWeights, Target};
use crate::valve::{ValveModel, Valves};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::sync::Arc;

create_exception!(_core, McKibbenError, PyValueError, "Base of every mckibben_env error; a ValueError.");
create_exception!(_core, ParameterError, McKibbenError, "A parameter is missing, of the wrong type, or out of range.");
create_exception!(_core, ActionError, McKibbenError, "An action (valve command) is malformed.");
create_exception!(_core, TargetError, McKibbenError, "A target specification is malformed.");
create_exception!(_core, UsageError, McKibbenError, "The environment was used out of order.");

fn to_python_error(error: Error) -> PyErr {
    let message = error.to_string();
    match error {
        Error::Parameter { .. } => ParameterError::new_err(message),
        Error::Action(_) => ActionError::new_err(message),
        Error::Target(_) => TargetError::new_err(message),
        Error::Usage(_) => UsageError::new_err(message),
    }
}

trait IntoPy<T> {
    fn py_err(self) -> PyResult<T>;
}
impl<T> IntoPy<T> for crate::error::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_python_error)
    }
}

// ---------------------------------------------------------------------------------------
// Parameter objects: built from keyword arguments over the Rust defaults, through serde, so
// that every field is named once (in the Rust struct) and errors name the field.

fn value_to_python<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any(),
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(items) => {
            let converted: PyResult<Vec<_>> = items.iter().map(|v| value_to_python(py, v)).collect();
            PyTuple::new(py, converted?)?.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (key, item) in map {
                dict.set_item(key, value_to_python(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

fn float_field(field: &str, object: &Bound<'_, PyAny>) -> PyResult<f64> {
    if object.is_instance_of::<PyBool>() || !(object.is_instance_of::<PyFloat>() || object.is_instance_of::<PyInt>() || object.hasattr("__float__")?) {
        return Err(ParameterError::new_err(format!("{field} = {} is invalid: must be a real number", object.repr()?)));
    }
    object
        .extract::<f64>()
        .map_err(|_| ParameterError::new_err(format!("{field} = {} is invalid: must be a real number", describe(object))))
}

/// Converts a Python value to JSON shaped like `template` (the default of that field).
fn python_to_value(field: &str, object: &Bound<'_, PyAny>, template: &Value) -> PyResult<Value> {
    match template {
        Value::Number(_) => {
            let number = float_field(field, object)?;
            // JSON has no NaN or infinity: carry them as strings, rejected below by validation.
            Ok(serde_json::Number::from_f64(number).map(Value::Number).unwrap_or_else(|| Value::String(format!("{number}"))))
        }
        Value::String(_) => object
            .extract::<String>()
            .map(Value::String)
            .map_err(|_| ParameterError::new_err(format!("{field} = {} is invalid: must be a string", object.repr().map(|r| r.to_string()).unwrap_or_default()))),
        Value::Array(items) => {
            let sequence: Vec<Bound<'_, PyAny>> = object
                .try_iter()
                .and_then(|it| it.collect::<PyResult<Vec<_>>>())
                .map_err(|_| ParameterError::new_err(format!("{field} is invalid: must be a (low, high) pair")))?;
            if sequence.len() != items.len() || object.is_instance_of::<PyString>() {
                return Err(ParameterError::new_err(format!("{field} = {} is invalid: must be a (low, high) pair", object.repr()?)));
            }
            let converted: PyResult<Vec<Value>> = sequence.iter().zip(items).map(|(o, t)| python_to_value(field, o, t)).collect();
            Ok(Value::Array(converted?))
        }
        Value::Object(_) => {
            // A nested parameter object (Rig.muscle1): a Muscle or a dict of its fields.
            if let Ok(muscle) = object.cast::<PyMuscle>() {
                return serde_json::to_value(muscle.get().inner).map_err(|e| PyValueError::new_err(e.to_string()));
            }
            let dict = object
                .cast::<PyDict>()
                .map_err(|_| ParameterError::new_err(format!("{field} is invalid: must be a Muscle or a dict of its fields")))?;
            merge_fields(field, template, Some(dict))
        }
        _ => Err(PyValueError::new_err(format!("{field}: unsupported field type"))),
    }
}

/// Overlays `fields` on `defaults` (a JSON object), checking names and types.
fn merge_fields(owner: &str, defaults: &Value, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Value> {
    let mut map = defaults.as_object().cloned().unwrap_or_default();
    if let Some(fields) = fields {
        for (key, object) in fields.iter() {
            let key: String = key.extract()?;
            let template = map.get(&key).cloned().ok_or_else(|| {
                let names: Vec<&String> = defaults.as_object().map(|m| m.keys().collect()).unwrap_or_default();
                ParameterError::new_err(format!("{owner} has no field {key:?}; its fields are {names:?}"))
            })?;
            let value = python_to_value(&format!("{owner}.{key}"), &object, &template)?;
            map.insert(key, value);
        }
    }
    Ok(Value::Object(map))
}

fn build<T: Serialize + DeserializeOwned + Default>(owner: &str, fields: Option<&Bound<'_, PyDict>>) -> PyResult<T> {
    let defaults = serde_json::to_value(T::default()).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let merged = merge_fields(owner, &defaults, fields)?;
    serde_json::from_value(merged.clone()).map_err(|error| ParameterError::new_err(culprit::<T>(owner, &defaults, &merged, &error)))
}

/// Names the field that made deserialisation fail: the non-finite numbers carried as
/// strings, or an unknown enum variant (force_model).
fn culprit<T: DeserializeOwned>(owner: &str, defaults: &Value, merged: &Value, error: &serde_json::Error) -> String {
    let Some(map) = merged.as_object() else {
        return format!("{owner}: {error}");
    };
    for (key, value) in map {
        let mut single = defaults.clone();
        single[key.as_str()] = value.clone();
        if serde_json::from_value::<T>(single).is_ok() {
            continue;
        }
        return match value {
            Value::String(text) if text.parse::<f64>().is_ok() => format!("{owner}.{key} = {text} is invalid: must be finite"),
            Value::Object(_) => culprit::<Muscle>(&format!("{owner}.{key}"), &defaults[key.as_str()], value, error),
            Value::Array(items) => format!("{owner}.{key} = ({}) is invalid: bounds must be finite", items.iter().map(|i| i.to_string().replace('"', "")).collect::<Vec<_>>().join(", ")),
            other => format!("{owner}.{key} = {other} is invalid: {}", error.to_string().split(" at line").next().unwrap_or("")),
        };
    }
    format!("{owner}: {error}")
}

fn to_dict<'py, T: Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyDict>> {
    let json = serde_json::to_value(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(value_to_python(py, &json)?.cast_into::<PyDict>()?)
}

fn repr_of<T: Serialize>(name: &str, value: &T) -> String {
    let json = serde_json::to_value(value).unwrap_or(Value::Null);
    let fields: Vec<String> = json
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| match v {
                    Value::Object(_) => format!("{k}=Muscle({})", repr_of_object(v)),
                    Value::Array(items) => format!("{k}=({})", items.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")),
                    _ => format!("{k}={v}"),
                })
                .collect()
        })
        .unwrap_or_default();
    format!("{name}({})", fields.join(", "))
}

fn repr_of_object(value: &Value) -> String {
    value
        .as_object()
        .map(|m| m.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", "))
        .unwrap_or_default()
}

fn field_of<'py, T: Serialize>(py: Python<'py>, owner: &str, value: &T, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let json = serde_json::to_value(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    match json.get(name) {
        Some(Value::Object(_)) => {
            let muscle: Muscle = serde_json::from_value(json[name].clone()).map_err(|e| PyValueError::new_err(e.to_string()))?;
            Ok(Bound::new(py, PyMuscle { inner: muscle })?.into_any())
        }
        Some(field) => value_to_python(py, field),
        None => Err(pyo3::exceptions::PyAttributeError::new_err(format!("{owner} has no attribute {name:?}"))),
    }
}

/// The methods every parameter class shares: attribute access to fields, `replace`,
/// `to_dict`, `from_dict`, `repr`, `==` and pickling by keyword arguments.
macro_rules! parameter_methods {
    ($class:ident, $name:literal) => {
        #[pymethods]
        impl $class {
            fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
                field_of(py, $name, &self.inner, name)
            }
            /// A copy with the given fields changed (validated like the constructor).
            #[pyo3(signature = (**changes))]
            fn replace(slf: &Bound<'_, Self>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Py<PyAny>> {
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
            fn from_dict(cls: &Bound<'_, pyo3::types::PyType>, fields: &Bound<'_, PyDict>) -> PyResult<Py<PyAny>> {
                Ok(cls.call((), Some(fields))?.unbind())
            }
            fn __repr__(&self) -> String {
                repr_of($name, &self.inner)
            }
            fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
                other.cast::<$class>().map(|o| o.get().inner == self.inner).unwrap_or(false)
            }
            fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
                Ok((PyTuple::empty(py), to_dict(py, &self.inner)?))
            }
            fn __copy__(slf: Py<Self>) -> Py<Self> {
                slf
            }
            fn __deepcopy__(slf: Py<Self>, _memo: &Bound<'_, PyAny>) -> Py<Self> {
                slf
            }
        }
    };
}

/// One McKibben muscle's parameters; see MODEL.md section 1 for fields and ranges.
#[pyclass(frozen, module = "mckibben_env._core", name = "Muscle")]
pub struct PyMuscle {
    inner: Muscle,
}

#[pymethods]
impl PyMuscle {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: Muscle = build("Muscle", fields)?;
        inner.validate("Muscle").py_err()?;
        Ok(PyMuscle { inner })
    }
    /// Braid length b = L0 / cos(a0) [m].
    #[getter]
    fn braid_length(&self) -> f64 {
        self.inner.geometry().braid_length
    }
    /// Braid turns n.
    #[getter]
    fn turns(&self) -> f64 {
        self.inner.geometry().turns
    }
    /// Bladder volume V_b = pi R0^2 L0 [m^3].
    #[getter]
    fn bladder_volume(&self) -> f64 {
        self.inner.geometry().bladder_volume
    }
    /// Shortest admissible length b / sqrt(3) [m].
    #[getter]
    fn min_length(&self) -> f64 {
        self.inner.geometry().min_length()
    }
    /// Tension at gauge pressure [Pa] and length [m], unclamped [N].
    #[pyo3(signature = (pressure, length, force_model = "thesis"))]
    fn force(&self, pressure: f64, length: f64, force_model: &str) -> PyResult<f64> {
        let model = ForceModel::parse(force_model).py_err()?;
        Ok(self.inner.geometry().force(model, pressure, length))
    }
    /// Radius at length [m].
    fn radius(&self, length: f64) -> f64 {
        self.inner.geometry().radius(length)
    }
    /// Enclosed volume at length [m^3].
    fn volume(&self, length: f64) -> f64 {
        self.inner.geometry().volume(length)
    }
}
parameter_methods!(PyMuscle, "Muscle");

/// The muscle pair on its pulley, supply and valves; MODEL.md sections 2-3.
#[pyclass(frozen, module = "mckibben_env._core", name = "Rig")]
pub struct PyRig {
    inner: Rig,
}

#[pymethods]
impl PyRig {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: Rig = build("Rig", fields)?;
        inner.geometry().py_err()?;
        Ok(PyRig { inner })
    }
    /// (theta_min, theta_max): the joint stops [rad].
    #[getter]
    fn angle_limits(&self) -> (f64, f64) {
        let joint = self.inner.geometry().expect("validated").joint;
        (joint.theta_min, joint.theta_max)
    }
    /// Muscle lengths (L1, L2) at joint angle theta [m].
    fn lengths(&self, theta: f64) -> (f64, f64) {
        self.inner.geometry().expect("validated").joint.lengths(theta)
    }
    /// Net muscle torque on the pulley at theta [rad] and gauge pressures [Pa] [N m].
    fn torque(&self, theta: f64, pressure1: f64, pressure2: f64) -> f64 {
        self.inner.geometry().expect("validated").joint.muscle_torque(theta, pressure1, pressure2)
    }
}
parameter_methods!(PyRig, "Rig");

/// Sensor noise standard deviations and quantisation; MODEL.md section 4.
#[pyclass(frozen, module = "mckibben_env._core", name = "Noise")]
pub struct PyNoise {
    inner: Noise,
}

#[pymethods]
impl PyNoise {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: Noise = build("Noise", fields)?;
        inner.validate().py_err()?;
        Ok(PyNoise { inner })
    }
    /// No noise and no quantisation: measurements equal the truth.
    #[staticmethod]
    fn off() -> Self {
        PyNoise { inner: Noise::off() }
    }
}
parameter_methods!(PyNoise, "Noise");

/// Ranges of domain randomisation (low, high); MODEL.md section 8.
#[pyclass(frozen, module = "mckibben_env._core", name = "Randomization")]
pub struct PyRandomization {
    inner: Randomization,
}

#[pymethods]
impl PyRandomization {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: Randomization = build("Randomization", fields)?;
        inner.validate().py_err()?;
        Ok(PyRandomization { inner })
    }
    /// One valid (Rig, Noise) drawn with `seed`, other fields from `rig` and `noise`.
    #[pyo3(signature = (seed, rig = None, noise = None))]
    fn sample(&self, seed: u64, rig: Option<PyRef<'_, PyRig>>, noise: Option<PyRef<'_, PyNoise>>) -> PyResult<(PyRig, PyNoise)> {
        let base = rig.map(|r| r.inner).unwrap_or_default();
        let base_noise = noise.map(|n| n.inner).unwrap_or_default();
        let mut rng = generator(Some(seed));
        let (rig, noise) = self.inner.sample(&base, &base_noise, &mut rng).py_err()?;
        Ok((PyRig { inner: rig }, PyNoise { inner: noise }))
    }
}
parameter_methods!(PyRandomization, "Randomization");

// ---------------------------------------------------------------------------------------
// Actions.

const VALVE_HELP: &str = "4 valve states in {0, 1} (inlet 1, exhaust 1, inlet 2, exhaust 2)";

fn valve_value(value: f64, index: usize) -> Result<bool, String> {
    if value == 0.0 {
        Ok(false)
    } else if value == 1.0 {
        Ok(true)
    } else {
        Err(format!("expected {VALVE_HELP}; got {value} at index {index}"))
    }
}

fn valves_from_floats(values: impl Iterator<Item = f64>) -> Result<Valves, String> {
    let mut valves = Valves::default();
    for (index, value) in values.enumerate() {
        valves.0[index] = valve_value(value, index)?;
    }
    Ok(valves)
}

/// Evaluates `$body` with `$values`, an iterator of f64 over a 1-D array's data, for the
/// numeric and boolean dtypes an RL library hands over; `$other` for any other object.
macro_rules! with_numeric_slice {
    ($object:expr, |$values:ident| $body:expr, $other:expr) => {{
        let object = $object;
        with_numeric_slice!(@try object, $values, $body, $other; f32, f64, i64, i8, u8, i32, i16, u16, u32, u64)
    }};
    (@try $object:ident, $values:ident, $body:expr, $other:expr; $first:ty $(, $rest:ty)*) => {
        if let Ok(array) = $object.cast::<numpy::PyArray1<$first>>() {
            let readonly = array.readonly();
            let $values = readonly.as_slice().map_err(|e| ActionError::new_err(e.to_string()))?.iter().map(|v| *v as f64);
            $body
        } else {
            with_numeric_slice!(@try $object, $values, $body, $other; $($rest),*)
        }
    };
    (@try $object:ident, $values:ident, $body:expr, $other:expr; ) => {
        if let Ok(array) = $object.cast::<numpy::PyArray1<bool>>() {
            let readonly = array.readonly();
            let $values = readonly.as_slice().map_err(|e| ActionError::new_err(e.to_string()))?.iter().map(|v| f64::from(u8::from(*v)));
            $body
        } else {
            $other
        }
    };
}

/// The action space of an environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ActionMode {
    /// Four valve states.
    MultiBinary,
    /// One integer in [0, 16): bit i = valve i.
    Discrete,
}

impl ActionMode {
    fn parse(name: &str) -> PyResult<Self> {
        match name {
            "multibinary" => Ok(ActionMode::MultiBinary),
            "discrete" => Ok(ActionMode::Discrete),
            other => Err(ParameterError::new_err(format!("action_mode = {other:?} is invalid: must be \"multibinary\" or \"discrete\""))),
        }
    }
}

fn discrete_value(value: f64, index: Option<usize>) -> PyResult<Valves> {
    if value.fract() == 0.0 && (0.0..16.0).contains(&value) {
        Ok(Valves::from_bits(value as u8))
    } else {
        let place = index.map(|i| format!(" at lane {i}")).unwrap_or_default();
        Err(ActionError::new_err(format!("invalid action: expected an integer in [0, 16) (bit i = valve i); got {value}{place}")))
    }
}

fn describe(object: &Bound<'_, PyAny>) -> String {
    if let Ok(shape) = object.getattr("shape") {
        let dtype = object.getattr("dtype").map(|d| d.to_string()).unwrap_or_default();
        return format!("an array of shape {} and dtype {dtype}", shape.repr().map(|r| r.to_string()).unwrap_or_default());
    }
    object.repr().map(|r| r.to_string()).unwrap_or_else(|_| "an unprintable object".into())
}

/// One env's action.
fn single_action(object: &Bound<'_, PyAny>, mode: ActionMode) -> PyResult<Valves> {
    let action_error = |detail: String| ActionError::new_err(format!("invalid action: {detail}"));
    if mode == ActionMode::Discrete {
        // Python and numpy integers (Discrete.sample() returns numpy.int64) but not bools.
        if !object.is_instance_of::<PyBool>() && !object.is_instance_of::<numpy::PyUntypedArray>() {
            if let Ok(value) = object.extract::<i64>() {
                return discrete_value(value as f64, None);
            }
        }
        if let Ok(array) = object.cast::<numpy::PyUntypedArray>() {
            if array.ndim() == 0 || (array.ndim() == 1 && array.len() == 1) {
                let value: f64 = object.call_method0("item")?.extract().map_err(|_| action_error(format!("expected an integer in [0, 16); got {}", describe(object))))?;
                return discrete_value(value, None);
            }
            return Err(action_error(format!("expected an integer in [0, 16); got {}", describe(object))));
        }
        if object.is_instance_of::<PyInt>() && !object.is_instance_of::<PyBool>() {
            let value: i64 = object.extract()?;
            return discrete_value(value as f64, None);
        }
        return Err(action_error(format!("expected an integer in [0, 16); got {}", describe(object))));
    }
    if let Ok(array) = object.cast::<numpy::PyUntypedArray>() {
        if array.shape() != [4] {
            return Err(action_error(format!("expected {VALVE_HELP}, shape (4,); got {}", describe(object))));
        }
        // The common case, a contiguous array, is read in place; a strided view is copied.
        let contiguous = if array.is_c_contiguous() { object.clone() } else { object.call_method0("copy")? };
        return with_numeric_slice!(
            &contiguous,
            |values| valves_from_floats(values).map_err(action_error),
            Err(action_error(format!("expected {VALVE_HELP}; got {}", describe(object))))
        );
    }
    if object.is_instance_of::<PyString>() {
        return Err(action_error(format!("expected {VALVE_HELP}; got {}", describe(object))));
    }
    let items: Vec<Bound<'_, PyAny>> = object
        .try_iter()
        .and_then(|it| it.collect())
        .map_err(|_| action_error(format!("expected {VALVE_HELP}; got {}", describe(object))))?;
    if items.len() != 4 {
        return Err(action_error(format!("expected {VALVE_HELP}; got {} values", items.len())));
    }
    let mut values = [0.0; 4];
    for (index, item) in items.iter().enumerate() {
        values[index] = item
            .extract::<f64>()
            .map_err(|_| action_error(format!("expected {VALVE_HELP}; got {} at index {index}", describe(item))))?;
    }
    valves_from_floats(values.into_iter()).map_err(action_error)
}

/// A batch's actions: (N, 4) valve states, or (N,) integers in discrete mode.
fn batch_actions(object: &Bound<'_, PyAny>, num_envs: usize, mode: ActionMode) -> PyResult<Vec<Valves>> {
    let action_error = |detail: String| ActionError::new_err(format!("invalid action: {detail}"));
    let array = match object.cast::<numpy::PyUntypedArray>() {
        Ok(_) => object.clone(),
        Err(_) => {
            if object.is_instance_of::<PyString>() {
                return Err(action_error(format!("expected an array of actions; got {}", describe(object))));
            }
            let numpy = object.py().import("numpy")?;
            numpy
                .call_method1("asarray", (object,))
                .map_err(|_| action_error(format!("expected an array of actions; got {}", describe(object))))?
        }
    };
    let untyped = array.cast::<numpy::PyUntypedArray>()?;
    let expected: Vec<usize> = match mode {
        ActionMode::MultiBinary => vec![num_envs, 4],
        ActionMode::Discrete => vec![num_envs],
    };
    if untyped.shape() != expected.as_slice() {
        return Err(action_error(format!("expected shape {expected:?} ({}); got {}", if mode == ActionMode::MultiBinary { "one row of 4 valve states in {0, 1} per lane" } else { "one integer in [0, 16) per lane" }, describe(&array))));
    }
    let contiguous = if untyped.is_c_contiguous() { array.clone() } else { array.call_method0("copy")? };
    let flat = contiguous.call_method0("ravel")?;
    let values: Vec<f64> = with_numeric_slice!(
        &flat,
        |values| values.collect(),
        return Err(action_error(format!("expected a numeric or boolean array; got {}", describe(&array))))
    );
    match mode {
        ActionMode::MultiBinary => values
            .chunks(4)
            .enumerate()
            .map(|(lane, row)| valves_from_floats(row.iter().copied()).map_err(|e| action_error(format!("lane {lane}: {e}"))))
            .collect(),
        ActionMode::Discrete => values.iter().enumerate().map(|(lane, v)| discrete_value(*v, Some(lane))).collect(),
    }
}

// ---------------------------------------------------------------------------------------
// Simulator.

fn noise_argument(noise: &Bound<'_, PyAny>) -> PyResult<Noise> {
    if let Ok(flag) = noise.cast::<PyBool>() {
        return Ok(if flag.is_true() { Noise::default() } else { Noise::off() });
    }
    if let Ok(noise) = noise.cast::<PyNoise>() {
        return Ok(noise.get().inner);
    }
    Err(ParameterError::new_err(format!("noise = {} is invalid: must be True, False or a Noise", noise.repr()?)))
}

fn seed_argument(seed: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    match seed {
        None => Ok(None),
        Some(object) if object.is_none() => Ok(None),
        Some(object) => {
            if object.is_instance_of::<PyBool>() {
                return Err(ParameterError::new_err("seed = True/False is invalid: must be None or an integer in [0, 2**64)"));
            }
            object
                .extract::<u64>()
                .map(Some)
                .map_err(|_| ParameterError::new_err(format!("seed = {} is invalid: must be None or an integer in [0, 2**64)", object.repr().map(|r| r.to_string()).unwrap_or_default())))
        }
    }
}

/// The true state as dict(theta [rad], omega [rad/s], p1, p2 [Pa gauge]).
fn state_dict<'py>(py: Python<'py>, state: &crate::plant::State) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("theta", state.theta)?;
    dict.set_item("omega", state.omega)?;
    dict.set_item("p1", state.pressure1)?;
    dict.set_item("p2", state.pressure2)?;
    Ok(dict)
}

fn measurement_array<'py>(py: Python<'py>, m: &Measurement) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[m.angle, m.pressure1, m.pressure2])
}

/// One apparatus, stepped by valve commands; see docs/CORE_API.md.
#[pyclass(module = "mckibben_env._core", name = "Simulator")]
pub struct PySimulator {
    inner: Simulator,
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (rig = None, valve_model = "ramp", noise = None, control_dt = 0.01, substep = 0.001, seed = None))]
    fn new(
        rig: Option<PyRef<'_, PyRig>>,
        valve_model: &str,
        noise: Option<&Bound<'_, PyAny>>,
        control_dt: f64,
        substep: f64,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let rig = rig.map(|r| r.inner).unwrap_or_default();
        let noise = noise.map(noise_argument).transpose()?.unwrap_or_default();
        let model = ValveModel::parse(valve_model).py_err()?;
        let seed = seed_argument(seed)?;
        let inner = Simulator::new(&rig, model, noise, control_dt, substep, seed).py_err()?;
        Ok(PySimulator { inner })
    }
    /// Back to rest; returns the measurement [angle rad, p1 Pa, p2 Pa].
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let seed = seed_argument(seed)?;
        Ok(measurement_array(py, &self.inner.reset(seed)))
    }
    /// One control step with `valves` held; returns the measurement.
    fn step<'py>(&mut self, py: Python<'py>, valves: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let valves = single_action(valves, ActionMode::MultiBinary)?;
        Ok(measurement_array(py, &self.inner.step(valves)))
    }
    /// True state: dict(theta [rad], omega [rad/s], p1, p2 [Pa gauge]).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, &self.inner.state)
    }
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }
    /// Air drawn from the supply since reset [standard litres].
    #[getter]
    fn air_used(&self) -> f64 {
        self.inner.air_used()
    }
    #[getter]
    fn rig(&self) -> PyRig {
        PyRig { inner: self.inner.geometry.rig }
    }
    #[getter]
    fn noise(&self) -> PyNoise {
        PyNoise { inner: self.inner.noise }
    }
    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.stepping.control_dt
    }
    #[getter]
    fn substep(&self) -> f64 {
        self.inner.stepping.substep()
    }
    #[getter]
    fn valve_model(&self) -> &'static str {
        self.inner.stepping.valve_model.name()
    }
    /// Steps through a (T, 4) array of valve states in one call (GIL released); returns a
    /// dict of length-T arrays recorded after each step.
    fn rollout<'py>(&mut self, py: Python<'py>, valves: &Bound<'_, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let count = match valves.cast::<numpy::PyUntypedArray>() {
            Ok(a) if a.ndim() == 2 => a.shape()[0],
            _ => {
                let numpy = py.import("numpy")?;
                let array = numpy.call_method1("asarray", (valves,))?;
                let untyped = array.cast::<numpy::PyUntypedArray>()?;
                if untyped.ndim() != 2 {
                    return Err(ActionError::new_err(format!("invalid action: rollout expects a (T, 4) array of valve states; got {}", describe(valves))));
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
                let s = simulator.state;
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
        let names = ["time", "theta", "omega", "p1", "p2", "measured_angle", "measured_p1", "measured_p2", "air_used"];
        for (name, column) in names.iter().zip(columns) {
            dict.set_item(name, column.into_pyarray(py))?;
        }
        Ok(dict)
    }
}

// ---------------------------------------------------------------------------------------
// The task layer.

fn float_pairs(owner: &str, dict: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, f64)>> {
    let mut pairs = Vec::new();
    if let Some(dict) = dict {
        for (key, value) in dict.iter() {
            let key: String = key
                .extract()
                .map_err(|_| ParameterError::new_err(format!("{owner} keys must be strings; got {}", key.repr().map(|r| r.to_string()).unwrap_or_default())))?;
            let number = float_field(&format!("{owner}.{key}"), &value)?;
            pairs.push((key, number));
        }
    }
    Ok(pairs)
}

#[allow(clippy::too_many_arguments)]
fn env_config(
    rig: Option<PyRef<'_, PyRig>>,
    valve_model: &str,
    noise: Option<&Bound<'_, PyAny>>,
    control_dt: f64,
    substep: f64,
    episode_steps: i64,
    target: &str,
    target_kwargs: Option<&Bound<'_, PyDict>>,
    target_array: Option<&Bound<'_, PyAny>>,
    reward_weights: Option<&Bound<'_, PyDict>>,
    randomization: Option<PyRef<'_, PyRandomization>>,
    preview_steps: i64,
) -> PyResult<EnvConfig> {
    if episode_steps < 1 {
        return Err(ParameterError::new_err(format!("episode_steps = {episode_steps} is invalid: must be >= 1")));
    }
    if !(0..=1000).contains(&preview_steps) {
        return Err(ParameterError::new_err(format!("preview_steps = {preview_steps} is invalid: must be in [0, 1000]")));
    }
    let array = match target_array {
        Some(object) if !object.is_none() => {
            let numpy = object.py().import("numpy")?;
            let converted = numpy
                .call_method1("asarray", (object, "float64"))
                .map_err(|_| TargetError::new_err(format!("invalid target: target_array must be a 1-D array of angles [rad]; got {}", describe(object))))?;
            let array = converted.cast::<PyArray1<f64>>().map_err(|_| TargetError::new_err(format!("invalid target: target_array must be 1-D; got {}", describe(&converted))))?;
            Some(array.to_vec()?)
        }
        _ => None,
    };
    let target = Target::named(target, &float_pairs("target_kwargs", target_kwargs)?, array).py_err()?;
    Ok(EnvConfig {
        rig: rig.map(|r| r.inner).unwrap_or_default(),
        valve_model: ValveModel::parse(valve_model).py_err()?,
        noise: noise.map(noise_argument).transpose()?.unwrap_or_default(),
        control_dt,
        substep,
        episode_steps: episode_steps as usize,
        target,
        reward: RewardWeights::from_pairs(&float_pairs("reward_weights", reward_weights)?).py_err()?,
        randomization: randomization.map(|r| r.inner),
        preview_steps: preview_steps as usize,
    })
}

fn info_dict<'py>(py: Python<'py>, info: &StepInfo, outcome: Option<&StepOutcome>) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item(pyo3::intern!(py, "theta"), info.theta)?;
    dict.set_item(pyo3::intern!(py, "omega"), info.omega)?;
    dict.set_item(pyo3::intern!(py, "p1"), info.pressure1)?;
    dict.set_item(pyo3::intern!(py, "p2"), info.pressure2)?;
    dict.set_item(pyo3::intern!(py, "target"), info.target)?;
    dict.set_item(pyo3::intern!(py, "abs_error"), info.abs_error)?;
    dict.set_item(pyo3::intern!(py, "air_used"), info.air_used)?;
    dict.set_item(pyo3::intern!(py, "valve_switches"), info.valve_switches)?;
    dict.set_item(pyo3::intern!(py, "reward_tracking"), info.terms.tracking)?;
    dict.set_item(pyo3::intern!(py, "reward_switch"), info.terms.switch)?;
    dict.set_item(pyo3::intern!(py, "reward_air"), info.terms.air)?;
    if let Some(reason) = outcome.and_then(|o| o.reason.name()) {
        dict.set_item(pyo3::intern!(py, "termination_reason"), reason)?;
        dict.set_item(pyo3::intern!(py, "episode_return"), info.episode_return)?;
        dict.set_item(pyo3::intern!(py, "episode_length"), info.episode_length)?;
    }
    Ok(dict)
}

/// One RL environment (the engine behind `mckibben_env.McKibbenEnv`).
#[pyclass(module = "mckibben_env._core", name = "EnvCore")]
pub struct PyEnvCore {
    inner: Env,
    observation: Vec<f32>,
    action_mode: ActionMode,
}

#[pymethods]
impl PyEnvCore {
    #[new]
    #[pyo3(signature = (rig = None, valve_model = "ramp", noise = None, control_dt = 0.01, substep = 0.001, episode_steps = 1000,
        target = "random_steps", target_kwargs = None, target_array = None, reward_weights = None, randomization = None,
        preview_steps = 0, action_mode = "multibinary"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        rig: Option<PyRef<'_, PyRig>>,
        valve_model: &str,
        noise: Option<&Bound<'_, PyAny>>,
        control_dt: f64,
        substep: f64,
        episode_steps: i64,
        target: &str,
        target_kwargs: Option<&Bound<'_, PyDict>>,
        target_array: Option<&Bound<'_, PyAny>>,
        reward_weights: Option<&Bound<'_, PyDict>>,
        randomization: Option<PyRef<'_, PyRandomization>>,
        preview_steps: i64,
        action_mode: &str,
    ) -> PyResult<Self> {
        let config = env_config(rig, valve_model, noise, control_dt, substep, episode_steps, target, target_kwargs, target_array, reward_weights, randomization, preview_steps)?;
        let size = config.observation_size();
        Ok(PyEnvCore {
            inner: Env::new(Arc::new(config)).py_err()?,
            observation: vec![0.0; size],
            action_mode: ActionMode::parse(action_mode)?,
        })
    }
    /// Starts an episode; returns (observation, info).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let seed = seed_argument(seed)?;
        let info = self.inner.reset(seed, &mut self.observation).py_err()?;
        Ok((PyArray1::from_slice(py, &self.observation), info_dict(py, &info, None)?))
    }
    /// One control step; returns (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'_, PyAny>) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let valves = single_action(action, self.action_mode)?;
        let outcome = self.inner.step(valves, &mut self.observation).py_err()?;
        Ok((
            PyArray1::from_slice(py, &self.observation),
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            info_dict(py, &outcome.info, Some(&outcome))?,
        ))
    }
    #[getter]
    fn observation_size(&self) -> usize {
        self.inner.config().observation_size()
    }
    #[getter]
    fn episode_steps(&self) -> usize {
        self.inner.config().episode_steps
    }
    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.config().control_dt
    }
    /// The current episode's rig (after randomisation).
    #[getter]
    fn rig(&self) -> PyRig {
        PyRig { inner: self.inner.simulator().geometry.rig }
    }
    #[getter]
    fn noise(&self) -> PyNoise {
        PyNoise { inner: self.inner.simulator().noise }
    }
    #[getter]
    fn time(&self) -> f64 {
        self.inner.simulator().time()
    }
    #[getter]
    fn step_index(&self) -> usize {
        self.inner.step_index()
    }
    /// The current episode's target angles, one per control step [rad].
    #[getter]
    fn targets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.targets())
    }
    /// True state: dict(theta, omega, p1, p2).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, &self.inner.simulator().state)
    }
    /// Current valve states (as applied during the last step).
    #[getter]
    fn valves(&self) -> [bool; 4] {
        self.inner.simulator().valves.0
    }
    /// Test hook: poisons the state so the next step ends with termination_reason "numerical_error".
    fn force_nonfinite(&mut self) {
        self.inner.force_nonfinite();
    }
}

/// N environments stepped in Rust (the engine behind the vector envs).
#[pyclass(module = "mckibben_env._core", name = "BatchCore")]
pub struct PyBatchCore {
    inner: Batch,
    action_mode: ActionMode,
}

fn observations_array<'py>(py: Python<'py>, data: &[f32], rows: usize, columns: usize) -> Bound<'py, PyArray2<f32>> {
    Array2::from_shape_vec((rows, columns), data.to_vec()).expect("shape matches").into_pyarray(py)
}

fn lane_column<'py, T: numpy::Element>(py: Python<'py>, outcomes: &[LaneOutcome], pick: impl Fn(&LaneOutcome) -> T) -> Bound<'py, PyArray1<T>> {
    Array1::from_iter(outcomes.iter().map(pick)).into_pyarray(py)
}

#[pymethods]
impl PyBatchCore {
    #[new]
    #[pyo3(signature = (num_envs, rig = None, valve_model = "ramp", noise = None, control_dt = 0.01, substep = 0.001, episode_steps = 1000,
        target = "random_steps", target_kwargs = None, target_array = None, reward_weights = None, randomization = None,
        preview_steps = 0, action_mode = "multibinary", autoreset_mode = "next_step"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: i64,
        rig: Option<PyRef<'_, PyRig>>,
        valve_model: &str,
        noise: Option<&Bound<'_, PyAny>>,
        control_dt: f64,
        substep: f64,
        episode_steps: i64,
        target: &str,
        target_kwargs: Option<&Bound<'_, PyDict>>,
        target_array: Option<&Bound<'_, PyAny>>,
        reward_weights: Option<&Bound<'_, PyDict>>,
        randomization: Option<PyRef<'_, PyRandomization>>,
        preview_steps: i64,
        action_mode: &str,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        if !(1..=1 << 24).contains(&num_envs) {
            return Err(ParameterError::new_err(format!("num_envs = {num_envs} is invalid: must be in [1, 16777216]")));
        }
        let config = env_config(rig, valve_model, noise, control_dt, substep, episode_steps, target, target_kwargs, target_array, reward_weights, randomization, preview_steps)?;
        let autoreset = Autoreset::parse(autoreset_mode).py_err()?;
        Ok(PyBatchCore {
            inner: Batch::new(num_envs as usize, config, autoreset).py_err()?,
            action_mode: ActionMode::parse(action_mode)?,
        })
    }

    /// Resets lanes: `seeds` None (unseeded), an int s (lane i gets s + i), or a list of N
    /// ints/None; `mask` (N,) bools restricts the reset to some lanes. Returns observations (N, D).
    #[pyo3(signature = (seeds = None, mask = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<&Bound<'_, PyAny>>, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.inner.num_envs();
        let seeds: Vec<Option<u64>> = match seeds {
            None => vec![None; n],
            Some(object) if object.is_none() => vec![None; n],
            Some(object) if object.is_instance_of::<PyInt>() => {
                let base = seed_argument(Some(object))?.expect("an int");
                (0..n as u64).map(|i| Some(base.wrapping_add(i))).collect()
            }
            Some(object) => {
                let items: Vec<Bound<'_, PyAny>> = object
                    .try_iter()
                    .and_then(|it| it.collect())
                    .map_err(|_| ParameterError::new_err(format!("seeds = {} is invalid: must be None, an int, or a list of {n} ints/None", describe(object))))?;
                if items.len() != n {
                    return Err(ParameterError::new_err(format!("seeds has {} entries; must have one per lane ({n})", items.len())));
                }
                items.iter().map(|item| seed_argument(Some(item))).collect::<PyResult<_>>()?
            }
        };
        let mask = match &mask {
            Some(m) => {
                let values = m.as_slice()?.to_vec();
                if values.len() != n {
                    return Err(ParameterError::new_err(format!("mask has {} entries; must have one per lane ({n})", values.len())));
                }
                Some(values)
            }
            None => None,
        };
        self.inner.reset(&seeds, mask.as_deref()).py_err()?;
        Ok(observations_array(py, &self.inner.observations, n, self.inner.observation_size()))
    }

    /// Steps every lane (GIL released); returns fresh arrays (obs (N, D) f32, reward (N,) f64,
    /// terminated (N,) bool, truncated (N,) bool).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'_, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>)> {
        let n = self.inner.num_envs();
        let actions = batch_actions(actions, n, self.action_mode)?;
        let batch = &mut self.inner;
        py.detach(|| batch.step(&actions)).py_err()?;
        let outcomes = &self.inner.outcomes;
        Ok((
            observations_array(py, &self.inner.observations, n, self.inner.observation_size()),
            lane_column(py, outcomes, |o| o.outcome.reward),
            lane_column(py, outcomes, |o| o.outcome.terminated),
            lane_column(py, outcomes, |o| o.outcome.truncated),
        ))
    }

    /// Per-lane details of the last step (or reset) as (N,) arrays; see docs/CORE_API.md.
    fn last_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = &self.inner.outcomes;
        let dict = PyDict::new(py);
        dict.set_item("theta", lane_column(py, o, |l| l.outcome.info.theta))?;
        dict.set_item("omega", lane_column(py, o, |l| l.outcome.info.omega))?;
        dict.set_item("p1", lane_column(py, o, |l| l.outcome.info.pressure1))?;
        dict.set_item("p2", lane_column(py, o, |l| l.outcome.info.pressure2))?;
        dict.set_item("target", lane_column(py, o, |l| l.outcome.info.target))?;
        dict.set_item("abs_error", lane_column(py, o, |l| l.outcome.info.abs_error))?;
        dict.set_item("air_used", lane_column(py, o, |l| l.outcome.info.air_used))?;
        dict.set_item("valve_switches", lane_column(py, o, |l| l.outcome.info.valve_switches as i64))?;
        dict.set_item("reward_tracking", lane_column(py, o, |l| l.outcome.info.terms.tracking))?;
        dict.set_item("reward_switch", lane_column(py, o, |l| l.outcome.info.terms.switch))?;
        dict.set_item("reward_air", lane_column(py, o, |l| l.outcome.info.terms.air))?;
        dict.set_item("episode_return", lane_column(py, o, |l| l.outcome.info.episode_return))?;
        dict.set_item("episode_length", lane_column(py, o, |l| l.outcome.info.episode_length as i64))?;
        dict.set_item("termination_code", lane_column(py, o, |l| l.outcome.reason as i8))?;
        dict.set_item("autoreset", lane_column(py, o, |l| l.autoreset))?;
        let n = self.inner.num_envs();
        dict.set_item("final_obs", observations_array(py, &self.inner.final_observations, n, self.inner.observation_size()))?;
        Ok(dict)
    }

    /// One dict per lane of the last step's per-step info, with exactly the single env's
    /// per-step keys (what stable-baselines3 wants as `infos`); built here because a Python
    /// loop over lanes cost as much as the physics.
    fn lane_infos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let dicts: PyResult<Vec<_>> = self.inner.outcomes.iter().map(|lane| info_dict(py, &lane.outcome.info, None)).collect();
        PyList::new(py, dicts?)
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }
    #[getter]
    fn observation_size(&self) -> usize {
        self.inner.observation_size()
    }
    #[getter]
    fn episode_steps(&self) -> usize {
        self.inner.lanes()[0].config().episode_steps
    }
    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.lanes()[0].config().control_dt
    }
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        match self.inner.autoreset {
            Autoreset::NextStep => "next_step",
            Autoreset::SameStep => "same_step",
            Autoreset::Disabled => "disabled",
        }
    }
    /// Changes the autoreset mode ("next_step", "same_step" or "disabled").
    #[setter]
    fn set_autoreset_mode(&mut self, mode: &str) -> PyResult<()> {
        self.inner.autoreset = Autoreset::parse(mode).py_err()?;
        Ok(())
    }
    /// The rig of every lane's current episode.
    fn rigs(&self) -> Vec<PyRig> {
        self.inner.lanes().iter().map(|l| PyRig { inner: l.simulator().geometry.rig }).collect()
    }
    /// Target angles of one lane's current episode [rad].
    fn targets<'py>(&self, py: Python<'py>, lane: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let lanes = self.inner.lanes();
        let env = lanes.get(lane).ok_or_else(|| ParameterError::new_err(format!("lane = {lane} is invalid: must be in [0, {})", lanes.len())))?;
        Ok(PyArray1::from_slice(py, env.targets()))
    }
    /// Test hook: poisons one lane's state (see EnvCore.force_nonfinite).
    fn force_nonfinite(&mut self, lane: usize) -> PyResult<()> {
        if lane >= self.inner.num_envs() {
            return Err(ParameterError::new_err(format!("lane = {lane} is invalid: must be in [0, {})", self.inner.num_envs())));
        }
        self.inner.lane_mut(lane).force_nonfinite();
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// Controllers.

fn angle_and_target(measured_angle: PyReadonlyArray1<'_, f64>, target: PyReadonlyArray1<'_, f64>, n: usize) -> PyResult<(Vec<f64>, Vec<f64>)> {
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

fn valves_array<'py>(py: Python<'py>, valves: &[Valves]) -> Bound<'py, PyArray2<u8>> {
    let data: Vec<u8> = valves.iter().flat_map(|v| v.0.map(u8::from)).collect();
    Array2::from_shape_vec((valves.len(), 4), data).expect("shape").into_pyarray(py)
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
        Ok(PyBangBangCore { controller: BangBang::new(band).py_err()?, num_envs })
    }
    /// Valve states (N, 4) uint8 from measured angles and targets [rad].
    fn act<'py>(&self, py: Python<'py>, measured_angle: PyReadonlyArray1<'_, f64>, target: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let (angle, target) = angle_and_target(measured_angle, target, self.num_envs)?;
        let valves: Vec<Valves> = angle.iter().zip(&target).map(|(a, t)| self.controller.act(*a, *t)).collect();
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
            return Err(ParameterError::new_err("num_envs = 0 is invalid: must be >= 1"));
        }
        if pwm_period < 1 {
            return Err(ParameterError::new_err(format!("pwm_period = {pwm_period} is invalid: must be >= 1 control step")));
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
                return Err(ParameterError::new_err(format!("gains has shape {shape:?}; must be (6,) or ({num_envs}, 6)")));
            }
            let values = table.to_vec()?;
            values.chunks(6).map(|c| c.try_into().expect("6")).collect()
        } else {
            return Err(ParameterError::new_err("gains must be 6 numbers or an (N, 6) array"));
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
        Ok(PyPidCore { gains: rows, settings, memories: vec![PidMemory::default(); num_envs] })
    }
    /// Valve states (N, 4) uint8 from measured angles and targets [rad].
    fn act<'py>(&mut self, py: Python<'py>, measured_angle: PyReadonlyArray1<'_, f64>, target: PyReadonlyArray1<'_, f64>) -> PyResult<Bound<'py, PyArray2<u8>>> {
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
        Array2::from_shape_vec((self.memories.len(), 4), data).expect("shape").into_pyarray(py)
    }
    /// Clears the memory of every controller, or of those where `mask` is true.
    #[pyo3(signature = (mask = None))]
    fn reset(&mut self, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<()> {
        match mask {
            None => self.memories.iter_mut().for_each(|m| *m = PidMemory::default()),
            Some(mask) => {
                let mask = mask.as_slice()?;
                if mask.len() != self.memories.len() {
                    return Err(ParameterError::new_err(format!("mask has {} entries; must have {}", mask.len(), self.memories.len())));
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
        Array2::from_shape_vec((self.gains.len(), 6), data).expect("shape").into_pyarray(py)
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.memories.len()
    }
}

/// Replays recorded gauge pressures [Pa] at `time` [s] through the mechanics of `rig`
/// (linear interpolation, RK4 sub-steps of at most `substep` s); returns dict(theta, omega).
#[pyfunction]
#[pyo3(signature = (rig, time, p1, p2, substep = 0.001))]
fn replay_pressures<'py>(
    py: Python<'py>,
    rig: PyRef<'_, PyRig>,
    time: PyReadonlyArray1<'_, f64>,
    p1: PyReadonlyArray1<'_, f64>,
    p2: PyReadonlyArray1<'_, f64>,
    substep: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let geometry = rig.inner.geometry().py_err()?;
    let (time, p1, p2) = (time.as_slice()?.to_vec(), p1.as_slice()?.to_vec(), p2.as_slice()?.to_vec());
    let states = py.detach(|| crate::replay::replay_pressures(&geometry, &time, &p1, &p2, substep)).py_err()?;
    let dict = PyDict::new(py);
    dict.set_item("theta", Array1::from_iter(states.iter().map(|s| s.0)).into_pyarray(py))?;
    dict.set_item("omega", Array1::from_iter(states.iter().map(|s| s.1)).into_pyarray(py))?;
    Ok(dict)
}

#[pymodule]
fn _core(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = module.py();
    module.add_class::<PyMuscle>()?;
    module.add_class::<PyRig>()?;
    module.add_class::<PyNoise>()?;
    module.add_class::<PyRandomization>()?;
    module.add_class::<PySimulator>()?;
    module.add_class::<PyEnvCore>()?;
    module.add_class::<PyBatchCore>()?;
    module.add_class::<PyBangBangCore>()?;
    module.add_class::<PyPidCore>()?;
    module.add_function(wrap_pyfunction!(replay_pressures, module)?)?;
    module.add("McKibbenError", py.get_type::<McKibbenError>())?;
    module.add("ParameterError", py.get_type::<ParameterError>())?;
    module.add("ActionError", py.get_type::<ActionError>())?;
    module.add("TargetError", py.get_type::<TargetError>())?;
    module.add("UsageError", py.get_type::<UsageError>())?;
    module.add("ANGLE_SCALE", ANGLE_SCALE)?;
    module.add("VELOCITY_SCALE", VELOCITY_SCALE)?;
    module.add("PRESSURE_SCALE", PRESSURE_SCALE)?;
    module.add("OBSERVATION_BASE_SIZE", OBSERVATION_BASE_SIZE)?;
    module.add("TARGET_NAMES", PyList::new(py, crate::task::TARGET_NAMES)?)?;
    module.add("STEP_LEVELS", PyList::new(py, crate::task::STEP_LEVELS)?)?;
    Ok(())
}
