//! `supertwist.sweep`'s native half: flies a campaign as `supertwist sweep` does, on a thread of its own, while the
//! caller's thread shows progress and listens for Ctrl-C.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use pyo3::types::{PyBool, PyFloat, PyInt, PyString};
use supertwist::campaign::row::{Cell, CellType, columns};
use supertwist::sweep::{SweepError, SweepOptions};

/// A campaign's results: column names, column types, and rows of cells (None: empty).
type Table<'py> = (Vec<String>, Vec<&'static str>, Vec<Vec<Option<Bound<'py, PyAny>>>>);

/// Flies the campaign at `path` into `out` (`results.parquet`, `summary.json`, `summary.md`, with `figures` the
/// figures, with `csv` every flight's records) on `jobs` threads (None: every core), calling `progress(done,
/// total)` about ten times a second. Returns `(columns, types, rows)`: the column names of `results.parquet`, their
/// types (`int`, `float`, `bool`, `text`) and its rows as lists of Python values (None where a row has no value). Ctrl-C stops the campaign as `supertwist sweep`'s
/// first SIGINT does: the flights in the air finish and their rows are written, then KeyboardInterrupt is raised.
#[pyfunction]
#[pyo3(signature = (path, out, jobs=None, csv=false, figures=false, progress=None))]
pub fn sweep<'py>(
    py: Python<'py>,
    path: PathBuf,
    out: PathBuf,
    jobs: Option<usize>,
    csv: bool,
    figures: bool,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Table<'py>> {
    let prepared = match py.detach(|| supertwist::sweep::prepare(&path, true)) {
        Ok(p) => p,
        Err(SweepError::Config(e)) => return Err(crate::config_error(py, &e)),
        Err(e) => return Err(crate::argument_refused(py, "path", e.to_string())),
    };
    let total = prepared.loaded.campaign.flight_count();
    let flown = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicUsize::new(0));
    let opts = SweepOptions { out, jobs, shard: (0, 1), csv, figures, progress: false, flown: Some(flown.clone()) };
    let cols = columns(&prepared.loaded.campaign.columns);
    let types: Vec<&'static str> = cols
        .iter()
        .map(|c| match c.ty {
            CellType::Int => "int",
            CellType::Float => "float",
            CellType::Bool => "bool",
            CellType::Text => "text",
        })
        .collect();
    let names: Vec<String> = cols.into_iter().map(|c| c.name).collect();
    let outcome = std::thread::scope(|scope| -> PyResult<_> {
        let worker = scope.spawn(|| supertwist::sweep::sweep(&prepared, &opts, &stop));
        // The first error of the progress callback or of Ctrl-C: the campaign is told to stop (the flights in the
        // air finish and their rows are written, as on `supertwist sweep`'s first SIGINT), then it is raised.
        let mut failure: Option<PyErr> = None;
        let mut fail = |e: PyErr| {
            // SIGINT's number: what `supertwist sweep` records for its first Ctrl-C.
            stop.store(2, Ordering::Relaxed);
            failure.get_or_insert(e);
        };
        while !worker.is_finished() {
            py.detach(|| std::thread::sleep(Duration::from_millis(100)));
            if let Some(p) = &progress
                && let Err(e) = p.call1((flown.load(Ordering::Relaxed), total))
            {
                fail(e);
            }
            if let Err(e) = py.check_signals() {
                fail(e);
            }
        }
        let result =
            py.detach(|| worker.join()).map_err(|_| PyRuntimeError::new_err("the campaign's thread panicked"))?;
        if let Some(e) = failure {
            return Err(e);
        }
        if let Some(p) = &progress {
            p.call1((flown.load(Ordering::Relaxed), total))?;
        }
        result.map_err(|e| PyRuntimeError::new_err(e.to_string()))
    })?;
    let rows = outcome.rows.iter().map(|r| r.cells().into_iter().map(|c| c.map(|c| cell(py, c))).collect()).collect();
    Ok((names, types, rows))
}

/// A cell of `results.parquet` as a Python value.
fn cell(py: Python<'_>, c: Cell) -> Bound<'_, PyAny> {
    match c {
        Cell::Int(i) => PyInt::new(py, i).into_any(),
        Cell::Float(f) => PyFloat::new(py, f).into_any(),
        Cell::Bool(b) => PyBool::new(py, b).to_owned().into_any(),
        Cell::Text(s) => PyString::new(py, &s).into_any(),
    }
}
