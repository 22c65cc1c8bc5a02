//! Airframe files (`sitl/*.toml`: the airframe and every controller's gains) and scenario files (`mission/*.toml`:
//! airframe, controllers, initial state, reference, duration and rates), read and validated once. Every error names
//! the file, the key and what was expected.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Deserialize;
use serde::de::DeserializeOwned;

use crate::control::{ControllerKind, Gains, UnknownController};
use crate::error::SpecError;
use crate::model::{Airframe, State};
use crate::reference::{Reference, ReferenceSpec};
use crate::sim::Rates;
use crate::world::{WorldFile, WorldSpec};

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{}: line {line}: not valid TOML: {message}", file.display())]
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// What the parser said.
        message: String,
    },
    /// A key is missing, unknown, of the wrong type or out of range.
    #[error("{}: key `{key}`: expected {expected}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The dotted key path, e.g. `airframe.mass_kg` or `reference.segments[1].duration_s`.
        key: String,
        /// What was expected (and what was found).
        expected: String,
    },
    /// A controller's name that is not in the controller table ([`crate::control::CONTROLLERS`]).
    #[error("{}: key `{key}`: {source}", file.display())]
    UnknownController {
        /// The file.
        file: PathBuf,
        /// The dotted key, e.g. `controllers[1]`.
        key: String,
        /// The name, and the names there are.
        source: UnknownController,
    },
}

/// An airframe file: the airframe and the gains of every controller for it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AirframeFile {
    /// The physical parameters.
    pub airframe: Airframe,
    /// Controller gains and limits.
    pub gains: Gains,
}

/// How the rotors start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RotorStart {
    /// Stopped, as on the ground before take-off.
    #[default]
    Stopped,
    /// Spinning at hover speed, for a flight that starts in the air.
    Hover,
}

/// The state at t = 0 as a scenario file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Position (m), inertial NWU z up; z = 0 is the ground.
    pub position: [f64; 3],
    /// Velocity (m/s).
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Roll, pitch, yaw (rad).
    #[serde(default)]
    pub attitude: [f64; 3],
    /// Rotor speeds at start.
    #[serde(default)]
    pub rotors: RotorStart,
}

/// Rates as a scenario file writes them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RatesSpec {
    /// Plant integration rate (Hz).
    pub physics_hz: u32,
    /// Controller rate (Hz), dividing `physics_hz`.
    pub control_hz: u32,
}

fn default_bound() -> f64 {
    1000.0
}

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    airframe: PathBuf,
    controllers: Vec<String>,
    duration_s: f64,
    #[serde(default = "default_bound")]
    position_bound_m: f64,
    rates: RatesSpec,
    initial: InitialSpec,
    reference: ReferenceSpec,
    /// The world flown in (default "ideal").
    #[serde(default)]
    world: WorldSpec,
}

/// A validated scenario, with its airframe file loaded.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The scenario's name.
    pub name: String,
    /// What it flies.
    pub description: String,
    /// Where it was read from.
    pub path: PathBuf,
    /// The airframe file it names (resolved relative to the scenario file), or the one given instead.
    pub airframe_path: PathBuf,
    /// The airframe and gains.
    pub airframe: AirframeFile,
    /// The controllers the scenario compares, in order.
    pub controllers: Vec<ControllerKind>,
    /// Length of the flight (s).
    pub duration_s: f64,
    /// The flight diverges past this distance from the origin on any axis (m).
    pub position_bound_m: f64,
    /// Rates.
    pub rates: Rates,
    /// The initial state as written.
    pub initial: InitialSpec,
    /// The reference as written.
    pub reference_spec: ReferenceSpec,
    /// The compiled reference.
    pub reference: Reference,
    /// The world the scenario is flown in (its `world` key, or `--world`).
    pub world: WorldSpec,
}

impl Scenario {
    /// The initial plant state for the scenario's airframe.
    pub fn initial_state(&self) -> State {
        let i = &self.initial;
        let rotor = match i.rotors {
            RotorStart::Stopped => 0.0,
            RotorStart::Hover => self.airframe.airframe.hover_rotor_speed(),
        };
        let mut s = State::at_rest(Vector3::from(i.position), i.attitude[2], rotor);
        s.velocity = Vector3::from(i.velocity);
        s.euler.x = i.attitude[0];
        s.euler.y = i.attitude[1];
        s
    }
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: path.to_path_buf(), source })
}

/// Parses TOML into `T`, turning serde's errors into ones that name the key.
fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    let de = toml::Deserializer::parse(text).map_err(|e| syntax(path, text, &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let line = inner.span().map(|s| line_of(text, s.start));
        invalid_key(path, key, inner.message(), line)
    })
}

/// Deserialises a TOML value into `T`, with errors that name the key (and no line: a value has none).
fn from_value<T: DeserializeOwned>(path: &Path, value: toml::Value) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        invalid_key(path, key, e.into_inner().message(), None)
    })
}

fn invalid_key(path: &Path, key: String, message: &str, line: Option<usize>) -> ConfigError {
    // serde reports a missing field at its parent table; name the field itself.
    let key = match message.strip_prefix("missing field `").and_then(|m| m.split('`').next()) {
        Some(field) if key == "." => field.to_string(),
        Some(field) => format!("{key}.{field}"),
        None => key,
    };
    let expected = match line {
        Some(l) => format!("{} (line {l})", describe(message)),
        None => describe(message),
    };
    ConfigError::Invalid { file: path.to_path_buf(), key, expected }
}

fn describe(message: &str) -> String {
    if message.starts_with("missing field") {
        "this key to be present".to_string()
    } else if let Some(rest) = message.strip_prefix("unknown field ") {
        format!("a known key; found unknown key {rest}")
    } else {
        message.trim_end().to_string()
    }
}

fn syntax(path: &Path, text: &str, e: &toml::de::Error) -> ConfigError {
    ConfigError::Syntax {
        file: path.to_path_buf(),
        line: e.span().map_or(0, |s| line_of(text, s.start)),
        message: e.message().trim_end().to_string(),
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
}

/// The error `e` of the table `table` in `path`.
fn invalid(path: &Path, table: &str, e: impl Into<SpecError>) -> ConfigError {
    let SpecError { key, expected } = e.into().within(table);
    ConfigError::Invalid { file: path.to_path_buf(), key, expected }
}

/// Reads and validates an airframe file.
pub fn load_airframe(path: &Path) -> Result<AirframeFile, ConfigError> {
    let text = read(path)?;
    parse_airframe(path, &text)
}

/// Parses and validates the text of an airframe file; `path` names it in errors. What [`load_airframe`] does once
/// the file is read.
pub fn parse_airframe(path: &Path, text: &str) -> Result<AirframeFile, ConfigError> {
    let file: AirframeFile = parse(path, text)?;
    file.airframe.validate().map_err(|e| invalid(path, "airframe", e))?;
    file.gains.validate().map_err(|e| invalid(path, "gains", e))?;
    Ok(file)
}

/// `sitl/x500.toml` as it was when the binary was built: the airframe `sitl` and `fly MISSION` fly when no
/// `--airframe` is given, compiled in so that the binary runs from any directory (also after `cargo install`).
pub const BUILT_IN_AIRFRAME_TEXT: &str = include_str!("../../../sitl/x500.toml");

/// The file the built-in airframe was compiled from, relative to the repository, as its errors name it.
pub const BUILT_IN_AIRFRAME_FILE: &str = "sitl/x500.toml (built in)";

/// Where the airframe a command flies came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AirframeSource {
    /// The copy of `sitl/x500.toml` compiled into the binary.
    BuiltIn,
    /// A file given with `--airframe`.
    File(PathBuf),
}

impl AirframeSource {
    /// The airframe from an optional `--airframe FILE`: that file, or the built-in one.
    pub fn from_arg(arg: Option<PathBuf>) -> AirframeSource {
        arg.map_or(AirframeSource::BuiltIn, AirframeSource::File)
    }

    /// Reads and validates the airframe.
    pub fn load(&self) -> Result<AirframeFile, ConfigError> {
        match self {
            AirframeSource::BuiltIn => parse_airframe(Path::new(BUILT_IN_AIRFRAME_FILE), BUILT_IN_AIRFRAME_TEXT),
            AirframeSource::File(path) => load_airframe(path),
        }
    }

    /// One line for the start-up banner: which airframe is flown and where it came from.
    pub fn banner(&self, airframe: &AirframeFile) -> String {
        let name = &airframe.airframe.name;
        match self {
            AirframeSource::BuiltIn => format!("airframe: {name} (built in; --airframe FILE to fly another)"),
            AirframeSource::File(path) => format!("airframe: {name} from {}", path.display()),
        }
    }
}

/// Reads and validates a scenario file and the airframe file it names (or `airframe_override`).
pub fn load_scenario(path: &Path, airframe_override: Option<&Path>) -> Result<Scenario, ConfigError> {
    let text = read(path)?;
    let file: ScenarioFile = parse(path, &text)?;
    build_scenario(path, file, airframe_override, load_airframe)
}

/// Parses and validates the text of a scenario file (`path` names it in errors) with `airframe` as the airframe it
/// names, which is not read: the checks of [`load_scenario`] without a file system.
pub fn parse_scenario(path: &Path, text: &str, airframe: &AirframeFile) -> Result<Scenario, ConfigError> {
    let file: ScenarioFile = parse(path, text)?;
    build_scenario(path, file, None, |_| Ok(airframe.clone()))
}

/// Validates a scenario given as a TOML value, as [`scenario_from_value`] does, with `airframe` as the airframe it
/// names (not read).
pub fn scenario_from_value_with(
    path: &Path,
    value: toml::Value,
    airframe: &AirframeFile,
) -> Result<Scenario, ConfigError> {
    let file: ScenarioFile = from_value(path, value)?;
    build_scenario(path, file, None, |_| Ok(airframe.clone()))
}

/// Parses TOML text into `T` (`path` names it in errors), with errors that name the key and its line: what
/// [`load_toml`] does once the file is read.
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    parse(path, text)
}

/// Reads a TOML file and deserialises it into `T`, with errors that name the file, the key and its line.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = read(path)?;
    parse(path, &text)
}

/// Reads a TOML file as a table, for a caller that edits it before it is deserialised (a campaign setting keys of
/// a scenario file).
pub fn read_table(path: &Path) -> Result<toml::Table, ConfigError> {
    let text = read(path)?;
    text.parse::<toml::Table>().map_err(|e| syntax(path, &text, &e))
}

/// Validates a scenario given as a TOML value: the table of the scenario file at `path` (which names it in errors
/// and against which its `airframe` is resolved), edited by the caller, and the airframe file it names (or
/// `airframe_override`). The same checks as [`load_scenario`]; errors carry no line, the value having none.
pub fn scenario_from_value(
    path: &Path,
    value: toml::Value,
    airframe_override: Option<&Path>,
) -> Result<Scenario, ConfigError> {
    let file: ScenarioFile = from_value(path, value)?;
    build_scenario(path, file, airframe_override, load_airframe)
}

/// Validates a world given as the TOML value of a `[world]` table (or `"ideal"` / `"realistic"`); `file` names it
/// in errors, whose keys start with `world.`.
pub fn world_from_value(file: &Path, value: toml::Value) -> Result<WorldSpec, ConfigError> {
    let world: WorldSpec = from_value(file, value).map_err(|e| match e {
        ConfigError::Invalid { file, key, expected } if key == "." => {
            ConfigError::Invalid { file, key: "world".into(), expected }
        }
        ConfigError::Invalid { file, key, expected } => {
            ConfigError::Invalid { file, key: format!("world.{key}"), expected }
        }
        e => e,
    })?;
    world.validate().map_err(|e| invalid(file, "world", e))?;
    Ok(world)
}

/// Validates a scenario file; its airframe (at `airframe_override`, else the path the file names) comes from
/// `read_airframe`.
fn build_scenario(
    path: &Path,
    file: ScenarioFile,
    airframe_override: Option<&Path>,
    read_airframe: impl FnOnce(&Path) -> Result<AirframeFile, ConfigError>,
) -> Result<Scenario, ConfigError> {
    let bad =
        |key: &str, expected: String| ConfigError::Invalid { file: path.to_path_buf(), key: key.into(), expected };
    if !(file.duration_s.is_finite() && file.duration_s > 0.0) {
        return Err(bad("duration_s", format!("a finite number of seconds > 0, found {}", file.duration_s)));
    }
    if !(file.position_bound_m.is_finite() && file.position_bound_m > 0.0) {
        return Err(bad("position_bound_m", format!("a finite distance > 0, found {}", file.position_bound_m)));
    }
    let r = file.rates;
    if r.control_hz == 0 || r.physics_hz == 0 || !r.physics_hz.is_multiple_of(r.control_hz) {
        return Err(bad(
            "rates",
            format!(
                "physics_hz and control_hz > 0 with control_hz dividing physics_hz, found {} and {}",
                r.physics_hz, r.control_hz
            ),
        ));
    }
    let ticks = file.duration_s * f64::from(r.control_hz);
    if ticks > 1e8 {
        return Err(bad(
            "duration_s",
            format!(
                "at most 1e8 control ticks ({} s at {} Hz), found {}",
                1e8 / f64::from(r.control_hz),
                r.control_hz,
                file.duration_s
            ),
        ));
    }
    if file.controllers.is_empty() {
        return Err(bad("controllers", format!("at least one of {}", crate::control::table::names())));
    }
    let mut controllers = Vec::new();
    for (i, c) in file.controllers.iter().enumerate() {
        let kind: ControllerKind = c.parse().map_err(|source| ConfigError::UnknownController {
            file: path.to_path_buf(),
            key: format!("controllers[{i}]"),
            source,
        })?;
        controllers.push(kind);
    }
    let i = &file.initial;
    for (name, v) in
        [("initial.position", &i.position), ("initial.velocity", &i.velocity), ("initial.attitude", &i.attitude)]
    {
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(&format!("{name}[{k}]"), format!("a finite number, found {}", v[k])));
        }
    }
    if i.position[2] < 0.0 {
        return Err(bad(
            "initial.position[2]",
            format!("an altitude >= 0 (the ground is z = 0), found {}", i.position[2]),
        ));
    }
    if i.attitude[0].abs() >= std::f64::consts::FRAC_PI_2 || i.attitude[1].abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(bad("initial.attitude", "roll and pitch within (-pi/2, pi/2) rad".into()));
    }
    let reference = Reference::from_spec(&file.reference).map_err(|e| invalid(path, "reference", e))?;
    file.world.validate().map_err(|e| invalid(path, "world", e))?;
    let airframe_path = match airframe_override {
        Some(p) => p.to_path_buf(),
        None => path.parent().unwrap_or(Path::new(".")).join(&file.airframe),
    };
    let airframe = read_airframe(&airframe_path)?;
    if let crate::model::Actuators::Rotors { tau_up_s, tau_down_s, .. } = airframe.airframe.actuators {
        // RK4 resolves a first-order lag only when its time constant spans a few integration steps.
        let min_tau = 2.0 / f64::from(r.physics_hz);
        for (key, tau) in [("airframe.actuators.tau_up_s", tau_up_s), ("airframe.actuators.tau_down_s", tau_down_s)] {
            if tau < min_tau {
                return Err(ConfigError::Invalid {
                    file: airframe_path.clone(),
                    key: key.into(),
                    expected: format!(
                        "a motor time constant of at least two plant steps ({min_tau} s at {} Hz), found {tau}",
                        r.physics_hz
                    ),
                });
            }
        }
    }
    Ok(Scenario {
        name: file.name,
        description: file.description,
        path: path.to_path_buf(),
        airframe_path,
        airframe,
        controllers,
        duration_s: file.duration_s,
        position_bound_m: file.position_bound_m,
        rates: Rates { physics_hz: r.physics_hz, control_hz: r.control_hz },
        initial: file.initial,
        reference_spec: file.reference,
        reference,
        world: file.world,
    })
}

/// Reads and validates a world file (`--world FILE`: only the `[world]` table).
pub fn load_world(path: &Path) -> Result<WorldSpec, ConfigError> {
    let text = read(path)?;
    parse_world(path, &text)
}

/// Parses and validates the text of a world file (`path` names it in errors): what [`load_world`] does once the
/// file is read.
pub fn parse_world(path: &Path, text: &str) -> Result<WorldSpec, ConfigError> {
    let file: WorldFile = parse(path, text)?;
    file.world.validate().map_err(|e| invalid(path, "world", e))?;
    Ok(file.world)
}

/// The world `--world` names: `ideal`, `realistic`, or a world file.
pub fn world_arg(arg: &Path) -> Result<WorldSpec, ConfigError> {
    match arg.to_str().and_then(crate::world::Base::from_name) {
        Some(base) => Ok(WorldSpec::of(base)),
        None => load_world(arg),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each row of the controller table names, as its `gains_key`, a table of an airframe file: a field of
    /// [`crate::control::Gains`] as serialised.
    #[test]
    fn every_gains_key_is_a_table_of_the_gains() {
        let file = AirframeSource::BuiltIn.load().unwrap();
        let table = toml::Table::try_from(&file.gains).unwrap();
        let keys: std::collections::BTreeSet<&str> =
            table.keys().map(String::as_str).filter(|k| *k != "limits").collect();
        assert_eq!(
            keys,
            crate::control::CONTROLLERS.iter().map(|c| c.gains_key).collect::<std::collections::BTreeSet<_>>()
        );
    }

    #[test]
    fn the_built_in_airframe_is_sitl_x500() {
        let built_in = AirframeSource::BuiltIn.load().unwrap();
        let file = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml");
        assert_eq!(built_in, load_airframe(&file).unwrap());
        assert_eq!(
            AirframeSource::BuiltIn.banner(&built_in),
            "airframe: x500 (built in; --airframe FILE to fly another)"
        );
        let given = AirframeSource::from_arg(Some(file.clone()));
        assert_eq!(given.banner(&built_in), format!("airframe: x500 from {}", file.display()));
    }

    #[test]
    fn a_scenario_read_from_its_value_is_the_scenario_read_from_its_file() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("mission/helix.toml");
        let from_file = load_scenario(&path, None).unwrap();
        let value = toml::Value::Table(read_table(&path).unwrap());
        let from_value = scenario_from_value(&path, value, None).unwrap();
        assert_eq!(format!("{from_file:?}"), format!("{from_value:?}"));
        let mut t = read_table(&path).unwrap();
        t.insert("duration_s".into(), toml::Value::Float(-1.0));
        let e = scenario_from_value(&path, toml::Value::Table(t), None).unwrap_err();
        assert!(matches!(e, ConfigError::Invalid { ref key, .. } if key == "duration_s"), "{e}");
        let w = world_from_value(&path, toml::Value::String("nowhere".into())).unwrap_err();
        assert!(matches!(w, ConfigError::Invalid { ref key, .. } if key == "world"), "{w}");
    }

    /// Each kind of error is its own variant, carrying the file, the key and what was expected.
    #[test]
    fn errors_are_typed_with_the_file_and_the_key() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("mission/helix.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let airframe = AirframeSource::BuiltIn.load().unwrap();
        let lqr = text.replace(r#"controllers = ["st-smc", "smc""#, r#"controllers = ["st-smc", "lqr""#);
        let e = parse_scenario(&path, &lqr, &airframe).unwrap_err();
        let ConfigError::UnknownController { file, key, source } = &e else { panic!("{e:?}") };
        assert_eq!((file, key.as_str(), source.name.as_str()), (&path, "controllers[1]", "lqr"));
        assert_eq!(
            e.to_string(),
            format!(
                "{}: key `controllers[1]`: unknown controller `lqr`: expected one of st-smc, smc, it2-fuzzy, pid, ast-smc",
                path.display()
            )
        );
        // A gain, the airframe and the world each name their key below the table they are in.
        let af = "sitl/x500.toml (edited)";
        let gains = BUILT_IN_AIRFRAME_TEXT.replace("c1 = 40.0", "c1 = 1.0");
        let e = parse_airframe(Path::new(af), &gains).unwrap_err();
        let ConfigError::Invalid { key, expected, .. } = &e else { panic!("{e:?}") };
        assert_eq!(key, "gains.st_smc.roll.c1");
        assert!(expected.starts_with("c1 > 17.3205 = sqrt(c2 + C) for C = 100, c2 = 200"), "{expected}");
        let heavy = BUILT_IN_AIRFRAME_TEXT.replace("mass_kg = 2.064", "mass_kg = -2.064");
        let e = parse_airframe(Path::new(af), &heavy).unwrap_err();
        assert!(matches!(&e, ConfigError::Invalid { key, .. } if key == "airframe.mass_kg"), "{e:?}");
        let e = parse_world(
            Path::new("w.toml"),
            "[world]
wind = { speed_m_s = -1.0 }
",
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "w.toml: key `world.wind.speed_m_s`: expected a finite number >= 0, found -1");
        let mut g = airframe.gains.clone();
        g.pid.rate.i = -1.0;
        assert_eq!(g.validate(), Err(crate::control::GainError::new("pid.rate.i", "a finite number >= 0, found -1")));
    }

    #[test]
    fn a_given_airframe_file_that_cannot_be_read_is_named() {
        let e = AirframeSource::from_arg(Some("no/such/airframe.toml".into())).load().unwrap_err();
        assert!(e.to_string().starts_with("no/such/airframe.toml: cannot read"), "{e}");
    }
}
