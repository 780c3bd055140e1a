//! The observation layout and the info keys, exported so that Python never hard-codes them.

use crate::python::config::PyEnvConfig;
use crate::python::convert::class_argument;
use crate::task::config::EnvConfig;
use crate::task::observation::layout;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// The observation's entries under `config` (default: the default `EnvConfig`), in order: one
/// dict each with `name`, `index`, `unit` (before scaling), `scale` (quantity = value *
/// scale), `description`, and `low`/`high`, the bounds of the value.
#[pyfunction]
#[pyo3(signature = (config = None))]
pub(crate) fn observation_layout<'py>(
    py: Python<'py>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyList>> {
    let given = config
        .map(|object| class_argument::<PyEnvConfig>("config", "EnvConfig", object))
        .transpose()?;
    let borrowed = given.as_ref().map(|config| config.borrow());
    let default = EnvConfig::default();
    let config = borrowed.as_ref().map_or(&default, |config| &config.inner);
    let entries: PyResult<Vec<Bound<'_, PyDict>>> = layout(config)
        .into_iter()
        .map(|entry| {
            let dict = PyDict::new(py);
            dict.set_item("name", entry.name)?;
            dict.set_item("index", entry.index)?;
            dict.set_item("unit", entry.unit)?;
            dict.set_item("scale", entry.scale)?;
            dict.set_item("description", entry.description)?;
            dict.set_item("low", entry.low)?;
            dict.set_item("high", entry.high)?;
            Ok(dict)
        })
        .collect();
    PyList::new(py, entries?)
}
