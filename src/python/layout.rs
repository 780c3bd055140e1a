//! The observation layout and the info keys, exported so that Python never hard-codes them.

use crate::task::observation::layout;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// The observation's entries with `preview_steps` preview targets, in order: one dict each
/// with `name`, `index`, `unit` (before scaling), `scale` (quantity = value * scale) and
/// `description`.
#[pyfunction]
#[pyo3(signature = (preview_steps = None), text_signature = "(preview_steps=0)")]
pub(crate) fn observation_layout<'py>(
    py: Python<'py>,
    preview_steps: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyList>> {
    let preview_steps = match preview_steps {
        Some(object) => super::convert::count_argument("preview_steps", object)?,
        None => 0,
    };
    if preview_steps > crate::task::config::MAX_PREVIEW_STEPS {
        return Err(super::ParameterError::new_err(format!(
            "preview_steps = {preview_steps} is invalid: must be in [0, {}]",
            crate::task::config::MAX_PREVIEW_STEPS
        )));
    }
    let entries: PyResult<Vec<Bound<'py, PyDict>>> = layout(preview_steps)
        .into_iter()
        .map(|entry| {
            let dict = PyDict::new(py);
            dict.set_item("name", entry.name)?;
            dict.set_item("index", entry.index)?;
            dict.set_item("unit", entry.unit)?;
            dict.set_item("scale", entry.scale)?;
            dict.set_item("description", entry.description)?;
            Ok(dict)
        })
        .collect();
    PyList::new(py, entries?)
}
