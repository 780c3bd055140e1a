//! The pyo3 bindings of the `mckibben_env._core` extension, one file per concern. The
//! bindings only convert: every check lives in the core. Rust errors become Python
//! exceptions in one place (`to_python_error`); the contract is docs/CORE_API.md.

/// `==` by the core value, and copying and pickling by keyword arguments, of a frozen binding
/// class `$class` whose `inner` the keyword arguments `$kwargs(py, &inner)` rebuild.
macro_rules! frozen_value_methods {
    ($class:ident, $kwargs:path) => {
        #[pyo3::pymethods]
        impl $class {
            fn __eq__(&self, other: &pyo3::Bound<'_, pyo3::PyAny>) -> bool {
                other
                    .cast::<$class>()
                    .map(|o| o.get().inner == self.inner)
                    .unwrap_or(false)
            }
            fn __getnewargs_ex__<'py>(
                &self,
                py: pyo3::Python<'py>,
            ) -> pyo3::PyResult<(
                pyo3::Bound<'py, pyo3::types::PyTuple>,
                pyo3::Bound<'py, pyo3::PyAny>,
            )> {
                Ok((
                    pyo3::types::PyTuple::empty(py),
                    $kwargs(py, &self.inner)?.into_any(),
                ))
            }
            fn __copy__(slf: pyo3::Py<Self>) -> pyo3::Py<Self> {
                slf
            }
            fn __deepcopy__(
                slf: pyo3::Py<Self>,
                _memo: &pyo3::Bound<'_, pyo3::PyAny>,
            ) -> pyo3::Py<Self> {
                slf
            }
        }
    };
}

/// Read-only properties of the binding class `$class`, one a line: `name: Type => value`,
/// where `value` is an expression of the object, bound to `$this`, with the property's doc
/// comment above it. pyo3 asks four lines of each such property.
macro_rules! getters {
    ($class:ident, |$this:ident| { $($(#[$doc:meta])* $name:ident: $type:ty => $value:expr;)+ }) => {
        #[pyo3::pymethods]
        impl $class {
            $(
                $(#[$doc])*
                #[getter]
                fn $name(&self) -> $type {
                    let $this = self;
                    $value
                }
            )+
        }
    };
}

mod actions;
mod batch;
mod config;
mod controllers;
mod convert;
mod deploy;
mod env;
mod fields;
mod layout;
mod parameters;
mod replay;
mod simulator;

use batch::PyBatchCore;
use config::PyEnvConfig;
use controllers::{PyBangBangCore, PyPidCore};
use deploy::PyController;
use env::PyEnvCore;
use layout::observation_layout;
use parameters::{PyControllerSettings, PyMuscle, PyNoise, PyRandomization, PyRig};
use replay::replay_pressures;
use simulator::PySimulator;

use crate::error::Error;
use crate::physics::valve::ValveModel;
use crate::task::env::STEP_INFO_KEYS;
use crate::task::observation::{
    ANGLE_SCALE, ERROR_INTEGRAL_SCALE, OBSERVATION_BASE_SIZE, PRESSURE_SCALE, VELOCITY_SCALE,
    VELOCITY_SMOOTHING,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};

create_exception!(
    _core,
    McKibbenError,
    PyValueError,
    "Base of every mckibben_env error; a ValueError."
);
create_exception!(
    _core,
    ParameterError,
    McKibbenError,
    "A parameter is missing, of the wrong type, or out of range."
);
create_exception!(
    _core,
    ActionError,
    McKibbenError,
    "An action (valve command) is malformed."
);
create_exception!(
    _core,
    TargetError,
    McKibbenError,
    "A target specification is malformed."
);
create_exception!(
    _core,
    UsageError,
    McKibbenError,
    "The environment was used out of order."
);

/// `KindError(ParameterError, TypeError)`: an argument of the wrong kind (a str where a number
/// goes, a bool where a count goes). It is made at import with Python's `type()`, because
/// `create_exception!` takes a single base and the error must be both a `McKibbenError` and a
/// `TypeError`.
static KIND_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// A `KindError` with `message` (a `ParameterError` before the module has made the class).
pub(crate) fn kind_error(message: String) -> PyErr {
    let message = crate::error::cut(&message, crate::error::MAX_MESSAGE_CHARS);
    Python::attach(|py| match KIND_ERROR.get(py) {
        Some(kind) => PyErr::from_type(kind.bind(py).clone(), message),
        None => ParameterError::new_err(message),
    })
}

fn make_kind_error(py: Python<'_>) -> PyResult<Bound<'_, PyType>> {
    let bases = PyTuple::new(
        py,
        [
            py.get_type::<ParameterError>().into_any(),
            py.get_type::<PyTypeError>().into_any(),
        ],
    )?;
    let namespace = PyDict::new(py);
    namespace.set_item(
        "__doc__",
        "An argument of the wrong kind; both a ParameterError and a TypeError.",
    )?;
    namespace.set_item("__module__", "mckibben_env._core")?;
    let kind = py
        .get_type::<PyType>()
        .call1(("KindError", bases, namespace))?
        .cast_into::<PyType>()?;
    Ok(kind)
}

pub(crate) fn to_python_error(error: Error) -> PyErr {
    let message = crate::error::cut(&error.to_string(), crate::error::MAX_MESSAGE_CHARS);
    match error {
        Error::Parameter { .. } => ParameterError::new_err(message),
        Error::Action(_) => ActionError::new_err(message),
        Error::Target(_) => TargetError::new_err(message),
        Error::Usage(_) => UsageError::new_err(message),
    }
}

pub(crate) trait IntoPy<T> {
    fn py_err(self) -> PyResult<T>;
}
impl<T> IntoPy<T> for crate::error::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_python_error)
    }
}

/// `module.add_class::<T>()?` for each class `T`.
macro_rules! add_classes {
    ($module:ident, $($class:ty),+ $(,)?) => {
        $($module.add_class::<$class>()?;)+
    };
}

#[pymodule]
pub(crate) fn _core(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = module.py();
    add_classes!(
        module,
        PyMuscle,
        PyRig,
        PyNoise,
        PyRandomization,
        PySimulator,
        PyEnvConfig,
        PyControllerSettings,
        PyEnvCore,
        PyBatchCore,
        PyBangBangCore,
        PyPidCore,
        PyController
    );
    module.add_function(wrap_pyfunction!(replay_pressures, module)?)?;
    module.add_function(wrap_pyfunction!(observation_layout, module)?)?;
    module.add("McKibbenError", py.get_type::<McKibbenError>())?;
    module.add("ParameterError", py.get_type::<ParameterError>())?;
    module.add("ActionError", py.get_type::<ActionError>())?;
    module.add("TargetError", py.get_type::<TargetError>())?;
    module.add("UsageError", py.get_type::<UsageError>())?;
    let kind = make_kind_error(py)?;
    module.add("KindError", &kind)?;
    let _ = KIND_ERROR.set(py, kind.unbind());
    module.add("ANGLE_SCALE", ANGLE_SCALE)?;
    module.add("VELOCITY_SCALE", VELOCITY_SCALE)?;
    module.add("PRESSURE_SCALE", PRESSURE_SCALE)?;
    module.add("ERROR_INTEGRAL_SCALE", ERROR_INTEGRAL_SCALE)?;
    module.add("OBSERVATION_BASE_SIZE", OBSERVATION_BASE_SIZE)?;
    module.add("VELOCITY_SMOOTHING", VELOCITY_SMOOTHING)?;
    module.add("STEP_INFO_KEYS", PyTuple::new(py, STEP_INFO_KEYS)?)?;
    module.add(
        "VALVE_MODELS",
        PyTuple::new(py, ValveModel::ALL.map(ValveModel::name))?,
    )?;
    module.add(
        "TARGET_NAMES",
        PyList::new(py, crate::task::target::TARGET_NAMES)?,
    )?;
    module.add(
        "STEP_LEVELS",
        PyList::new(py, crate::task::target::STEP_LEVELS)?,
    )?;
    Ok(())
}
