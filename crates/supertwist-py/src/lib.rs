//! `supertwist._supertwist`: the Python package's native module, on the core's owned values.
//!
//! - `sim::PySim` is one [`Sim`](supertwist::sim::Sim): built as `supertwist fly` builds a scenario's vehicle, so
//!   that a flight flown from Python is the binary's, bit for bit; stepped with the GIL released.
//! - `batch::PyBatch` is many, stepped in parallel on rayon's pool, their states one `(n, 17)` array that Python
//!   sees without a copy.
//! - `sitl::PySitl` runs the daemon's vehicles on threads inside the interpreter's process.
//! - `campaign::sweep` flies a campaign and hands back its rows.
//!
//! Nothing from Python can crash the interpreter: bad arguments raise `ValueError` or `supertwist.ConfigError`
//! naming the key and what was expected, and every other failure is a Python exception.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use supertwist::config::{self, AirframeFile, ConfigError as CoreConfigError};
use supertwist::control::ControllerKind;
use supertwist::model::{Airframe, State};
use supertwist::world::WorldSpec;

mod batch;
mod campaign;
mod sim;
mod sitl;
mod state;

create_exception!(
    supertwist,
    ConfigError,
    PyValueError,
    "A configuration that cannot be used: a file, a key or a value. `file`, `key` and `expected` say which and what \
     was expected (None where they do not apply)."
);

/// The paper's airframe file, built in beside the x500's.
const PAPER_AIRFRAME_TEXT: &str = include_str!("../../../sitl/paper.toml");
/// The name the paper's built-in airframe is reported under.
const PAPER_AIRFRAME_FILE: &str = "sitl/paper.toml (built in)";

/// `supertwist.ConfigError` for a configuration error of the core, with its file, key and expectation as
/// attributes.
pub(crate) fn config_error(py: Python<'_>, e: &CoreConfigError) -> PyErr {
    let err = ConfigError::new_err(e.to_string());
    let (file, key, expected): (Option<&Path>, Option<&str>, Option<String>) = match e {
        CoreConfigError::Io { file, .. } | CoreConfigError::Syntax { file, .. } => (Some(file), None, None),
        CoreConfigError::Invalid { file, key, expected } => (Some(file), Some(key), Some(expected.clone())),
        CoreConfigError::UnknownController { file, key, source } => (Some(file), Some(key), Some(source.to_string())),
    };
    let value = err.value(py);
    // Setting an attribute on a fresh exception instance cannot fail; were it to, the message still says it all.
    let _ = value.setattr("file", file.map(|f| f.display().to_string()));
    let _ = value.setattr("key", key);
    let _ = value.setattr("expected", expected);
    err
}

/// `supertwist.ConfigError` for an argument given from Python: `key` is the argument, `expected` what it takes.
pub(crate) fn argument_error(py: Python<'_>, key: &str, expected: impl Into<String>) -> PyErr {
    let expected = expected.into();
    argument(py, key, format!("argument `{key}`: expected {expected}"), expected)
}

/// `supertwist.ConfigError` for an argument whose value was refused with `why` (a sentence of its own).
pub(crate) fn argument_refused(py: Python<'_>, key: &str, why: impl Into<String>) -> PyErr {
    let why = why.into();
    argument(py, key, format!("argument `{key}`: {why}"), why)
}

fn argument(py: Python<'_>, key: &str, message: String, expected: String) -> PyErr {
    let err = ConfigError::new_err(message);
    let value = err.value(py);
    // Setting an attribute on a fresh exception instance cannot fail; were it to, the message still says it all.
    let _ = value.setattr("file", None::<String>);
    let _ = value.setattr("key", key);
    let _ = value.setattr("expected", expected);
    err
}

/// An airframe argument: a name or a path (`str` or `os.PathLike`).
pub(crate) fn airframe_arg(py: Python<'_>, value: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
    match value {
        None => Ok(None),
        Some(v) => v.extract::<PathBuf>().map(|p| Some(p.to_string_lossy().into_owned())).map_err(|_| {
            argument_error(py, "airframe", "x500, paper or the path of a TOML airframe file (str or os.PathLike)")
        }),
    }
}

/// An airframe by name (`x500`, `paper`) or as the path of a TOML airframe file.
pub(crate) fn airframe(py: Python<'_>, name: &str) -> PyResult<AirframeFile> {
    let parsed = match name {
        "x500" => config::parse_airframe(Path::new(config::BUILT_IN_AIRFRAME_FILE), config::BUILT_IN_AIRFRAME_TEXT),
        "paper" => config::parse_airframe(Path::new(PAPER_AIRFRAME_FILE), PAPER_AIRFRAME_TEXT),
        path if Path::new(path).is_file() => config::load_airframe(Path::new(path)),
        other => {
            return Err(argument_error(
                py,
                "airframe",
                format!("x500, paper or the path of a TOML airframe file; found `{other}`"),
            ));
        }
    };
    parsed.map_err(|e| config_error(py, &e))
}

/// A controller by its command-line name (`st-smc`, `smc`, `it2-fuzzy`, `pid`, `ast-smc`).
pub(crate) fn controller(py: Python<'_>, name: &str) -> PyResult<ControllerKind> {
    name.parse::<ControllerKind>().map_err(|_| {
        let names: Vec<&str> = supertwist::control::CONTROLLERS.iter().map(|c| c.kind.name()).collect();
        argument_error(py, "controller", format!("one of {}; found `{name}`", names.join(", ")))
    })
}

/// A world: `ideal`, `realistic`, the path of a TOML file holding a `[world]` table, or a dict that is such a
/// table; `seed` (when given) overrides its seed.
pub(crate) fn world(py: Python<'_>, spec: &Bound<'_, PyAny>, seed: Option<u64>) -> PyResult<WorldSpec> {
    let mut w = if let Ok(path) = spec.extract::<PathBuf>() {
        let name = path.to_string_lossy();
        // A bare word that is neither base nor file is a misspelt base; a path that is not there is a file error.
        let bare = !name.contains(std::path::MAIN_SEPARATOR) && !name.ends_with(".toml");
        if bare && !matches!(name.as_ref(), "ideal" | "realistic") && !path.exists() {
            return Err(argument_error(
                py,
                "world",
                format!(
                    "ideal, realistic, a TOML file holding a [world] table, or a dict of that table; found `{name}`, which is none of these (no such file)"
                ),
            ));
        }
        config::world_arg(&path).map_err(|e| config_error(py, &e))?
    } else if spec.is_instance_of::<pyo3::types::PyDict>() {
        let value = toml_value(py, spec, "world")?;
        config::world_from_value(Path::new("<world dict>"), value).map_err(|e| config_error(py, &e))?
    } else {
        return Err(argument_error(
            py,
            "world",
            "ideal, realistic, the path of a TOML file holding a [world] table, or a dict of that table",
        ));
    };
    if seed.is_some() {
        w.seed = seed;
    }
    Ok(w)
}

/// A Python value (dicts, lists, numbers, strings, bools, numpy scalars and arrays) as JSON, for `key`.
pub(crate) fn json_value(py: Python<'_>, value: &Bound<'_, PyAny>, key: &str) -> PyResult<serde_json::Value> {
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("default", py.import("supertwist")?.getattr("_plain")?)?;
    kwargs.set_item("allow_nan", false)?;
    let json = match py.import("json")?.getattr("dumps")?.call((value,), Some(&kwargs)) {
        Ok(text) => text.extract::<String>()?,
        Err(e) => {
            return Err(argument_refused(
                py,
                key,
                format!("takes numbers, strings, lists and dicts of them, all finite: {}", e.value(py)),
            ));
        }
    };
    serde_json::from_str(&json).map_err(|e| argument_refused(py, key, e.to_string()))
}

/// A Python value (a dict, list, number, string or bool) as TOML, through its JSON text.
fn toml_value(py: Python<'_>, value: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    let parsed = json_value(py, value, key)?;
    toml::Value::try_from(parsed)
        .map_err(|e| argument_error(py, key, format!("a table TOML can hold (no None values): {e}")))
}

/// `airframe` with some of its parameters replaced: `params` maps a key of the `[airframe]` table (`mass_kg`,
/// `inertia_kg_m2`, `actuators.tau_s`, ...) to its new value. The result is checked as an airframe file is.
pub(crate) fn with_params(
    py: Python<'_>,
    airframe: &Airframe,
    params: &[(String, serde_json::Value)],
) -> PyResult<Airframe> {
    if params.is_empty() {
        return Ok(airframe.clone());
    }
    let mut value =
        serde_json::to_value(airframe).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    for (key, v) in params {
        let mut at = &mut value;
        for part in key.split('.') {
            at = match at.get_mut(part) {
                Some(next) => next,
                None => {
                    return Err(argument_error(
                        py,
                        &format!("airframe_params[{key:?}]"),
                        format!("a key of the [airframe] table; `{part}` is not one"),
                    ));
                }
            };
        }
        *at = v.clone();
    }
    let a: Airframe = serde_json::from_value(value)
        .map_err(|e| argument_error(py, "airframe_params", format!("values an [airframe] table takes: {e}")))?;
    a.validate().map_err(|e| argument_error(py, &format!("airframe_params ({})", e.key), e.expected))?;
    Ok(a)
}

/// The paper's Z-Y-X Euler angles as the unit quaternion (w, x, y, z) of the body-to-inertial rotation (FLU body
/// in the NWU frame).
pub(crate) fn quaternion(state: &State) -> [f64; 4] {
    let e = &state.euler;
    let q = nalgebra::UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
    [q.w, q.i, q.j, q.k]
}

/// The module.
#[pymodule]
fn _supertwist(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add("STATE_COLUMNS", state::STATE_COLUMNS.to_vec())?;
    m.add("FLIGHT_COLUMNS", supertwist::report::csv::HEADER.split(',').collect::<Vec<_>>())?;
    m.add("CONTROLLERS", supertwist::control::CONTROLLERS.iter().map(|c| c.kind.name()).collect::<Vec<_>>())?;
    m.add_class::<state::PyState>()?;
    m.add_class::<state::PyReference>()?;
    m.add_class::<sim::PySim>()?;
    m.add_class::<batch::PyBatch>()?;
    m.add_class::<sitl::PySitl>()?;
    m.add_function(wrap_pyfunction!(campaign::sweep, m)?)?;
    Ok(())
}
