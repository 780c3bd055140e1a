//! Parsing actions (valve commands) from the shapes and dtypes RL libraries hand over.

use super::convert::describe;
use super::ActionError;
use crate::physics::valve::Valves;
pub(crate) use crate::task::config::ActionMode;
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyInt, PyString};

pub(crate) const VALVE_HELP: &str =
    "4 valve states in {0, 1} (inlet 1, exhaust 1, inlet 2, exhaust 2)";

pub(crate) fn valve_value(value: f64, index: usize) -> Result<bool, String> {
    if value == 0.0 {
        Ok(false)
    } else if value == 1.0 {
        Ok(true)
    } else {
        Err(format!(
            "expected {VALVE_HELP}; got {value} at index {index}"
        ))
    }
}

pub(crate) fn valves_from_floats(values: impl Iterator<Item = f64>) -> Result<Valves, String> {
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

pub(crate) fn discrete_value(value: f64, index: Option<usize>) -> PyResult<Valves> {
    if value.fract() == 0.0 && (0.0..16.0).contains(&value) {
        Ok(Valves::from_bits(value as u8))
    } else {
        let place = index.map(|i| format!(" at lane {i}")).unwrap_or_default();
        Err(ActionError::new_err(format!(
            "invalid action: expected an integer in [0, 16) (bit i = valve i); got {value}{place}"
        )))
    }
}

/// One env's action.
pub(crate) fn single_action(object: &Bound<'_, PyAny>, mode: ActionMode) -> PyResult<Valves> {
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
                let value: f64 = object.call_method0("item")?.extract().map_err(|_| {
                    action_error(format!(
                        "expected an integer in [0, 16); got {}",
                        describe(object)
                    ))
                })?;
                return discrete_value(value, None);
            }
            return Err(action_error(format!(
                "expected an integer in [0, 16); got {}",
                describe(object)
            )));
        }
        // An int that did not fit an i64 above (2**70) is out of range, not an overflow.
        if object.is_instance_of::<PyInt>() && !object.is_instance_of::<PyBool>() {
            return Err(action_error(format!(
                "expected an integer in [0, 16) (bit i = valve i); got {}",
                describe(object)
            )));
        }
        return Err(action_error(format!(
            "expected an integer in [0, 16); got {}",
            describe(object)
        )));
    }
    if let Ok(array) = object.cast::<numpy::PyUntypedArray>() {
        if array.shape() != [4] {
            return Err(action_error(format!(
                "expected {VALVE_HELP}, shape (4,); got {}",
                describe(object)
            )));
        }
        // The common case, a contiguous array, is read in place; a strided view is copied.
        let contiguous = if array.is_c_contiguous() {
            object.clone()
        } else {
            object.call_method0("copy")?
        };
        return with_numeric_slice!(
            &contiguous,
            |values| valves_from_floats(values).map_err(action_error),
            Err(action_error(format!(
                "expected {VALVE_HELP}; got {}",
                describe(object)
            )))
        );
    }
    if object.is_instance_of::<PyString>() {
        return Err(action_error(format!(
            "expected {VALVE_HELP}; got {}",
            describe(object)
        )));
    }
    let items: Vec<Bound<'_, PyAny>> = object
        .try_iter()
        .and_then(|it| it.collect())
        .map_err(|_| action_error(format!("expected {VALVE_HELP}; got {}", describe(object))))?;
    if items.len() != 4 {
        return Err(action_error(format!(
            "expected {VALVE_HELP}; got {} values",
            items.len()
        )));
    }
    let mut values = [0.0; 4];
    for (index, item) in items.iter().enumerate() {
        values[index] = item.extract::<f64>().map_err(|_| {
            action_error(format!(
                "expected {VALVE_HELP}; got {} at index {index}",
                describe(item)
            ))
        })?;
    }
    valves_from_floats(values.into_iter()).map_err(action_error)
}

/// A batch's actions: (N, 4) valve states, or (N,) integers in discrete mode.
pub(crate) fn batch_actions(
    object: &Bound<'_, PyAny>,
    num_envs: usize,
    mode: ActionMode,
) -> PyResult<Vec<Valves>> {
    let action_error = |detail: String| ActionError::new_err(format!("invalid action: {detail}"));
    let array = match object.cast::<numpy::PyUntypedArray>() {
        Ok(_) => object.clone(),
        Err(_) => {
            if object.is_instance_of::<PyString>() {
                return Err(action_error(format!(
                    "expected an array of actions; got {}",
                    describe(object)
                )));
            }
            let numpy = object.py().import("numpy")?;
            numpy.call_method1("asarray", (object,)).map_err(|_| {
                action_error(format!(
                    "expected an array of actions; got {}",
                    describe(object)
                ))
            })?
        }
    };
    let untyped = array.cast::<numpy::PyUntypedArray>()?;
    let expected: Vec<usize> = match mode {
        ActionMode::MultiBinary => vec![num_envs, 4],
        ActionMode::Discrete => vec![num_envs],
    };
    if untyped.shape() != expected.as_slice() {
        return Err(action_error(format!(
            "expected shape {expected:?} ({}); got {}",
            if mode == ActionMode::MultiBinary {
                "one row of 4 valve states in {0, 1} per lane"
            } else {
                "one integer in [0, 16) per lane"
            },
            describe(&array)
        )));
    }
    let contiguous = if untyped.is_c_contiguous() {
        array.clone()
    } else {
        array.call_method0("copy")?
    };
    let flat = contiguous.call_method0("ravel")?;
    let values: Vec<f64> = with_numeric_slice!(
        &flat,
        |values| values.collect(),
        return Err(action_error(format!(
            "expected a numeric or boolean array; got {}",
            describe(&array)
        )))
    );
    match mode {
        ActionMode::MultiBinary => values
            .chunks(4)
            .enumerate()
            .map(|(lane, row)| {
                valves_from_floats(row.iter().copied())
                    .map_err(|e| action_error(format!("lane {lane}: {e}")))
            })
            .collect(),
        ActionMode::Discrete => values
            .iter()
            .enumerate()
            .map(|(lane, v)| discrete_value(*v, Some(lane)))
            .collect(),
    }
}
