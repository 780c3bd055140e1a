//! The arguments of the binding's functions and methods (a count, a real number, a name, an
//! array, an instance of a binding class) from Python values, each refused with an error that
//! names the argument, the value and what it must be. Settings structs go through
//! `fields` (pythonize) instead.

use super::{kind_error, ParameterError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

/// A name (a valve model, a mode): a str, else a ParameterError naming the field.
pub(crate) fn text_argument(field: &str, object: &Bound<'_, PyAny>) -> PyResult<String> {
    match object.cast::<PyString>() {
        Ok(text) => Ok(text.to_str()?.to_owned()),
        Err(_) => Err(kind_error(format!(
            "{field} = {} is invalid: must be a str",
            describe(object)
        ))),
    }
}

/// An optional real argument: `default` when left out (None counts as a value, and is refused).
pub(crate) fn float_or(
    field: &str,
    object: Option<&Bound<'_, PyAny>>,
    default: f64,
) -> PyResult<f64> {
    object.map_or(Ok(default), |object| float_field(field, object))
}

/// An optional name argument: `default` when left out.
pub(crate) fn text_or(
    field: &str,
    object: Option<&Bound<'_, PyAny>>,
    default: &str,
) -> PyResult<String> {
    object.map_or(Ok(default.to_owned()), |object| {
        text_argument(field, object)
    })
}

/// An instance of the Python type `T` (`what` names it), else a ParameterError.
pub(crate) fn class_argument<'py, T: pyo3::type_object::PyTypeCheck>(
    field: &str,
    what: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, T>> {
    object.cast::<T>().cloned().map_err(|_| {
        kind_error(format!(
            "{field} = {} is invalid: must be a {what}",
            describe(object)
        ))
    })
}

/// A dict, else a ParameterError naming the field.
pub(crate) fn dict_argument<'py>(
    field: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    class_argument::<PyDict>(field, "dict of field names to values", object)
}

/// A 1-D numpy array of `T` (float64 or bool), else a ParameterError naming the field.
pub(crate) fn array_argument<'py, T: numpy::Element>(
    field: &str,
    what: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<numpy::PyReadonlyArray1<'py, T>> {
    object
        .extract::<numpy::PyReadonlyArray1<'py, T>>()
        .map_err(|_| {
            kind_error(format!(
                "{field} = {} is invalid: must be a 1-D numpy array of {what}",
                describe(object)
            ))
        })
}

pub(crate) fn float_field(field: &str, object: &Bound<'_, PyAny>) -> PyResult<f64> {
    if object.is_instance_of::<PyBool>()
        || !(object.is_instance_of::<PyFloat>()
            || object.is_instance_of::<PyInt>()
            || object.hasattr("__float__")?)
    {
        return Err(kind_error(format!(
            "{field} = {} is invalid: must be a real number",
            shown(object)
        )));
    }
    object.extract::<f64>().map_err(|_| {
        kind_error(format!(
            "{field} = {} is invalid: must be a real number",
            describe(object)
        ))
    })
}

/// `repr(object)`, cut to `crate::error::MAX_VALUE_CHARS` characters: an error message shows
/// a value, not a million-entry list.
pub(crate) fn shown(object: &Bound<'_, PyAny>) -> String {
    let text = object
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an unprintable object".into());
    crate::error::cut(&text, crate::error::MAX_VALUE_CHARS)
}

pub(crate) fn describe(object: &Bound<'_, PyAny>) -> String {
    if let Ok(shape) = object.getattr("shape") {
        let dtype = object
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_default();
        return format!(
            "an array of shape {} and dtype {dtype}",
            shape.repr().map(|r| r.to_string()).unwrap_or_default()
        );
    }
    shown(object)
}

pub(crate) fn seed_argument(seed: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    match seed {
        None => Ok(None),
        Some(object) if object.is_none() => Ok(None),
        Some(object) => {
            if object.is_instance_of::<PyBool>() {
                return Err(kind_error(
                    "seed = True/False is invalid: must be None or an integer in [0, 2**64)".into(),
                ));
            }
            object.extract::<u64>().map(Some).map_err(|_| {
                ParameterError::new_err(format!(
                    "seed = {} is invalid: must be None or an integer in [0, 2**64)",
                    object.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })
        }
    }
}

/// A count (lanes, steps): a Python or numpy integer >= 0, not a bool; checked before any
/// narrowing so that 2**70 is an error, not a wrap.
pub(crate) fn count_argument(field: &str, object: &Bound<'_, PyAny>) -> PyResult<usize> {
    let message = || {
        format!(
            "{field} = {} is invalid: must be a non-negative integer",
            object.repr().map(|r| r.to_string()).unwrap_or_default()
        )
    };
    if object.is_instance_of::<PyBool>() {
        return Err(kind_error(message()));
    }
    // Not an integer at all is a wrong kind; a negative or huge integer a wrong value.
    let integer = object
        .call_method0("__index__")
        .map_err(|_| kind_error(message()))?;
    integer
        .extract::<usize>()
        .map_err(|_| ParameterError::new_err(message()))
}
