//! A run's MCAP as tables from Python: the library's own export
//! (`imstwin::export`, the one `imstwin export` runs), written to files or
//! handed over column by column for pandas.

use std::path::PathBuf;

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, StringArray};
use arrow_schema::DataType;
use imstwin::error::Error;
use imstwin::export::{self, Format};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::to_py_err;

/// `imstwin export MCAP --format FORMAT --out OUT_DIR`: one table per
/// channel (and the joined `signals`); returns the files written.
#[pyfunction]
pub(crate) fn export_files(
    py: Python<'_>,
    mcap: PathBuf,
    format: &str,
    out_dir: PathBuf,
) -> PyResult<Vec<PathBuf>> {
    let f: Format = format
        .parse()
        .map_err(|e: String| PyValueError::new_err(e.replacen("--format", "format", 1)))?;
    py.detach(|| export::export(&mcap, f, &out_dir))
        .map_err(to_py_err)
}

/// The export's tables of `mcap`, typed as its Parquet files are
/// (`export::record_batch`): `(metadata, {table: {"columns": [(name,
/// dtype, values)], "units": {...}, "source": {...}}})`, dtype one of
/// `int64`, `float64`, `bool`, `str`, values a list with None for null.
#[pyfunction]
pub(crate) fn mcap_tables(py: Python<'_>, mcap: PathBuf) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let ex = py
        .detach(|| -> Result<_, Error> {
            let bytes = imstwin::input::read(&mcap, imstwin::input::MAX_MCAP_BYTES)?;
            export::tables(&bytes, &mcap.display().to_string())
        })
        .map_err(to_py_err)?;
    let meta = PyDict::new(py);
    for (k, v) in &ex.metadata {
        meta.set_item(k, v)?;
    }
    let tables = PyDict::new(py);
    for (name, table) in &ex.tables {
        let batch = export::record_batch(table).map_err(to_py_err)?;
        let columns = PyList::empty(py);
        for (field, array) in batch.schema().fields().iter().zip(batch.columns()) {
            let a = array.as_any();
            let (dtype, values): (&str, Bound<'_, PyAny>) = match field.data_type() {
                DataType::Int64 => {
                    let a = a.downcast_ref::<Int64Array>().ok_or_else(bad_array)?;
                    ("int64", a.iter().collect::<Vec<_>>().into_pyobject(py)?)
                }
                DataType::Float64 => {
                    let a = a.downcast_ref::<Float64Array>().ok_or_else(bad_array)?;
                    ("float64", a.iter().collect::<Vec<_>>().into_pyobject(py)?)
                }
                DataType::Boolean => {
                    let a = a.downcast_ref::<BooleanArray>().ok_or_else(bad_array)?;
                    ("bool", a.iter().collect::<Vec<_>>().into_pyobject(py)?)
                }
                DataType::Utf8 => {
                    let a = a.downcast_ref::<StringArray>().ok_or_else(bad_array)?;
                    ("str", a.iter().collect::<Vec<_>>().into_pyobject(py)?)
                }
                other => {
                    return Err(PyRuntimeError::new_err(format!(
                        "table {name}, column {}: type {other} has no Python form",
                        field.name()
                    )))
                }
            };
            columns.append((field.name(), dtype, values))?;
        }
        let t = PyDict::new(py);
        t.set_item("columns", columns)?;
        t.set_item("units", table.units.clone().into_pyobject(py)?)?;
        t.set_item("source", table.source.clone().into_pyobject(py)?)?;
        tables.set_item(name, t)?;
    }
    Ok((meta.into_any().unbind(), tables.into_any().unbind()))
}

fn bad_array() -> PyErr {
    PyRuntimeError::new_err("an export column's array does not match its type")
}
