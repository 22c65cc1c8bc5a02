//! `supertwist.Sim`: one vehicle, the core's [`Sim`], stepped from Python.

use std::path::Path;
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use nalgebra::Vector3;
use numpy::{PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use supertwist::config::{AirframeFile, Scenario};
use supertwist::control::{ControlOutput, ControllerKind};
use supertwist::model::{State, mix};
use supertwist::reference::{Reference, Sample};
use supertwist::report::csv::{COLUMNS, values};
use supertwist::score::metrics::MetricsAccumulator;
use supertwist::sim::{Control, Rates, Record, Sim};
use supertwist::world::WorldSpec;

use crate::state::{PyReference, PyState};

/// The rates of a vehicle built without a scenario: the SITL's and a mission's, 1 kHz control and physics.
pub(crate) const RATES: Rates = Rates { physics_hz: 1000, control_hz: 1000 };

/// Ticks stepped between two looks for Ctrl-C (0.1 s of simulated time at 1 kHz, a few ms of wall time).
pub(crate) const SIGNAL_CHUNK: u64 = 100_000;

/// The longest flight `fly` records (ticks): 10⁸, a day at 1 kHz, 50 GB of rows.
const MAX_FLY_TICKS: u64 = 100_000_000;

/// A vehicle built without a scenario diverges past this distance from the origin on any axis (m).
pub(crate) const POSITION_BOUND_M: f64 = 10_000.0;

/// Everything a vehicle is built from, kept so that it can be built again (`reset`).
#[derive(Clone)]
pub(crate) struct Setup {
    pub airframe: AirframeFile,
    pub kind: ControllerKind,
    pub world: WorldSpec,
    pub seed: u64,
    pub initial: State,
    /// The scenario it was built for, if any: its sim is then exactly `supertwist fly`'s.
    pub scenario: Option<Scenario>,
}

impl Setup {
    /// The vehicle at its start.
    pub fn build(&self) -> Sim {
        if let Some(sc) = &self.scenario {
            return supertwist::run::scenario_sim(sc, self.kind);
        }
        supertwist::run::headless_sim(
            &self.airframe,
            self.kind,
            &self.world,
            self.seed,
            RATES,
            self.initial,
            POSITION_BOUND_M,
        )
    }

    /// Where the vehicle is asked to be at the start: holding its initial position and heading.
    pub fn hold(&self) -> Sample {
        Sample::hold(self.initial.position, self.initial.euler.z)
    }
}

/// The initial state of a vehicle built without a scenario.
pub(crate) fn initial_state(
    py: Python<'_>,
    airframe: &AirframeFile,
    position: [f64; 3],
    yaw: f64,
    rotors: &str,
) -> PyResult<State> {
    let w = match rotors {
        "hover" => airframe.airframe.hover_rotor_speed(),
        "stopped" => 0.0,
        other => return Err(crate::argument_error(py, "rotors", format!("hover or stopped; found `{other}`"))),
    };
    if !position.iter().all(|p| p.is_finite()) || !yaw.is_finite() {
        return Err(PyValueError::new_err("position and yaw must be finite"));
    }
    Ok(State::at_rest(Vector3::from(position), yaw, w))
}

/// What the vehicle is asked to do.
#[derive(Clone)]
pub(crate) enum Target {
    /// A fixed sample (a setpoint).
    Sample(Sample),
    /// A scenario's reference, sampled at the tick's time.
    Reference(Reference),
}

impl Target {
    pub fn at(&self, t: f64) -> Sample {
        match self {
            Target::Sample(s) => *s,
            Target::Reference(r) => r.sample(t),
        }
    }
}

/// The output of a tick whose rotor speeds were commanded directly (rad/s): eq. (5) of their squares, which the
/// plant's allocation turns back into the same speeds where they are in range.
pub(crate) fn rotor_output(airframe: &supertwist::model::Airframe, w: &[f64; 4]) -> ControlOutput {
    let w2 = w.map(|x| x * x);
    ControlOutput {
        u: mix(airframe, &w2),
        sliding: [f64::NAN; 6],
        integrals: [0.0; 6],
        gains: [f64::NAN; 6],
        attitude_target: Vector3::zeros(),
    }
}

/// One tick tracking `r`: flown by the controller, or by the rotor speeds commanded (rad/s) when there are some.
pub(crate) fn fly_tick(sim: &mut Sim, r: &Sample, rotors: Option<&[f64; 4]>) -> Record {
    match rotors {
        Some(w) => {
            let out = rotor_output(sim.plant().airframe(), w);
            sim.step_with(r, Control::Output(out))
        }
        None => sim.step(r),
    }
}

/// Checks rotor-speed commands (rad/s): finite and not negative.
pub(crate) fn check_rotors(w: &[f64]) -> PyResult<[f64; 4]> {
    let w: [f64; 4] =
        w.try_into().map_err(|_| PyValueError::new_err(format!("expected 4 rotor speeds, got {}", w.len())))?;
    if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
        return Err(PyValueError::new_err(format!("rotor speeds must be finite and ≥ 0 rad/s; got {w:?}")));
    }
    Ok(w)
}

struct Inner {
    setup: Setup,
    sim: Sim,
    target: Target,
    /// Rotor speeds commanded from Python, flown instead of the controller while set.
    rotors: Option<[f64; 4]>,
    last: Option<Record>,
    metrics: Option<String>,
}

impl Inner {
    /// One tick as this vehicle is told to fly it (the controller, or commanded rotor speeds).
    fn tick(&mut self) -> Record {
        let r = self.target.at(self.sim.time_s());
        let record = fly_tick(&mut self.sim, &r, self.rotors.as_ref());
        self.last = Some(record);
        record
    }
}

/// One simulated quadcopter: the plant in its world, the sensors and estimator, and a controller, stepped one
/// control tick (1 ms) at a time.
///
/// `Sim(airframe="x500", controller="st-smc", world="ideal", seed=0)` builds a vehicle hovering 2 m up, holding
/// that point. `Sim(scenario="mission/helix.toml", controller=...)` builds the vehicle `supertwist fly` flies on
/// that scenario (the same numbers, bit for bit); `airframe`, `world` and `seed` then override the scenario's as
/// `fly`'s options do. `controller` may also be an object with `update(state, reference, dt)` returning the four
/// rotor speeds (rad/s): a law written in Python, flown on the estimate the built-in ones fly (slow: one Python
/// call per tick).
#[pyclass(name = "Sim", module = "supertwist")]
pub struct PySim {
    inner: Mutex<Inner>,
    /// A controller written in Python, if one flies.
    py_controller: Option<Py<PyAny>>,
}

impl PySim {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// A scenario file loaded as `supertwist fly` loads it.
pub(crate) fn load_scenario(
    py: Python<'_>,
    path: &Path,
    airframe: Option<&str>,
    world: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
) -> PyResult<Scenario> {
    let mut sc = supertwist::config::load_scenario(path, None).map_err(|e| crate::config_error(py, &e))?;
    if let Some(a) = airframe {
        sc.airframe = crate::airframe(py, a)?;
    }
    match world {
        Some(w) => sc.world = crate::world(py, w, seed)?,
        None if seed.is_some() => sc.world.seed = seed,
        None => {}
    }
    Ok(sc)
}

#[pymethods]
impl PySim {
    #[new]
    #[pyo3(signature = (airframe=None, controller=None, world=None, seed=None, *, scenario=None, position=None, yaw=None, rotors=None, airframe_params=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        airframe: Option<&Bound<'_, PyAny>>,
        controller: Option<&Bound<'_, PyAny>>,
        world: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
        scenario: Option<std::path::PathBuf>,
        position: Option<[f64; 3]>,
        yaw: Option<f64>,
        rotors: Option<&str>,
        airframe_params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let airframe = crate::airframe_arg(py, airframe)?;
        if scenario.is_some() && (position.is_some() || yaw.is_some() || rotors.is_some()) {
            return Err(crate::argument_refused(
                py,
                "scenario",
                "a scenario gives the initial state: position, yaw and rotors are for a Sim built without one",
            ));
        }
        let (kind, py_controller) = match controller {
            None => (None, None),
            Some(c) => match c.extract::<String>() {
                Ok(name) => (Some(crate::controller(py, &name)?), None),
                Err(_) if c.hasattr("update")? => (None, Some(c.clone().unbind())),
                Err(_) => {
                    return Err(crate::argument_error(
                        py,
                        "controller",
                        "a controller's name (st-smc, smc, it2-fuzzy, pid, ast-smc) or an object with \
                         update(state, reference, dt) -> 4 rotor speeds",
                    ));
                }
            },
        };
        let params = params_of(py, airframe_params)?;
        let setup = match scenario {
            Some(path) => {
                let mut sc = load_scenario(py, &path, airframe.as_deref(), world, seed)?;
                sc.airframe.airframe = crate::with_params(py, &sc.airframe.airframe, &params)?;
                let kind = kind.unwrap_or(sc.controllers[0]);
                Setup {
                    airframe: sc.airframe.clone(),
                    kind,
                    world: sc.world.clone(),
                    seed: sc.world.seed.unwrap_or(0),
                    initial: sc.initial_state(),
                    scenario: Some(sc),
                }
            }
            None => {
                let mut file = crate::airframe(py, airframe.as_deref().unwrap_or("x500"))?;
                file.airframe = crate::with_params(py, &file.airframe, &params)?;
                let ideal = pyo3::types::PyString::new(py, "ideal");
                let w = crate::world(py, world.unwrap_or(ideal.as_any()), seed)?;
                let initial = initial_state(
                    py,
                    &file,
                    position.unwrap_or([0.0, 0.0, 2.0]),
                    yaw.unwrap_or(0.0),
                    rotors.unwrap_or("hover"),
                )?;
                Setup {
                    airframe: file,
                    kind: kind.unwrap_or(ControllerKind::StSmc),
                    seed: w.seed.unwrap_or(0),
                    world: w,
                    initial,
                    scenario: None,
                }
            }
        };
        let target = match &setup.scenario {
            Some(sc) => Target::Reference(sc.reference.clone()),
            None => Target::Sample(setup.hold()),
        };
        let sim = setup.build();
        Ok(PySim {
            inner: Mutex::new(Inner { setup, sim, target, rotors: None, last: None, metrics: None }),
            py_controller,
        })
    }

    /// Advances `n` control ticks; stops early if the flight diverges. Returns the ticks stepped.
    #[pyo3(signature = (n=1))]
    fn step(&self, py: Python<'_>, n: u64) -> PyResult<u64> {
        match &self.py_controller {
            None => {
                // In chunks, so that Ctrl-C (KeyboardInterrupt) is heard between them.
                let mut done = 0;
                while done < n {
                    let chunk = (n - done).min(SIGNAL_CHUNK);
                    let (stepped, diverged) = py.detach(|| {
                        let mut g = self.lock();
                        let mut k = 0;
                        while k < chunk && g.sim.diverged().is_none() {
                            g.tick();
                            k += 1;
                        }
                        (k, g.sim.diverged().is_some())
                    });
                    done += stepped;
                    if diverged {
                        break;
                    }
                    py.check_signals()?;
                }
                Ok(done)
            }
            Some(c) => {
                let mut done = 0;
                while done < n && self.lock().sim.diverged().is_none() {
                    self.python_tick(py, c.bind(py))?;
                    done += 1;
                }
                Ok(done)
            }
        }
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.lock().sim.time_s()
    }

    /// Control ticks stepped.
    #[getter]
    fn ticks(&self) -> u64 {
        self.lock().sim.ticks()
    }

    /// The control period (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().sim.rates().control_dt()
    }

    /// The true state of the plant.
    #[getter]
    fn state(&self) -> PyState {
        PyState { state: *self.lock().sim.state() }
    }

    /// The state the controller flies: the estimator's, or the true state when the sensors are ideal.
    #[getter]
    fn estimate(&self) -> PyState {
        PyState { state: *self.lock().sim.estimate() }
    }

    /// What the vehicle is asked to do now.
    #[getter]
    fn reference(&self) -> PyReference {
        let g = self.lock();
        PyReference { sample: g.target.at(g.sim.time_s()) }
    }

    /// The controller's name (`python` for a controller written in Python).
    #[getter]
    fn controller(&self) -> String {
        if self.py_controller.is_some() { "python".into() } else { self.lock().setup.kind.name().to_string() }
    }

    /// Why the flight diverged (`non_finite`, `tilt`, `out_of_bounds`), or None.
    #[getter]
    fn diverged(&self) -> Option<String> {
        self.lock().sim.diverged().map(|d| divergence_name(d).to_string())
    }

    /// The last tick's controller output: `u` (U_z N, U_φ U_θ U_ψ N m), `sliding` (s_x, s_y, s_z, s_φ, s_θ, s_ψ),
    /// `gains` (the adaptive law's α per axis, NaN for fixed gains), `attitude_target` (rad); None before the first
    /// tick.
    #[getter]
    fn output<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = self.lock().last else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("u", r.output.u.to_vec())?;
        d.set_item("sliding", r.output.sliding.to_vec())?;
        d.set_item("gains", r.output.gains.to_vec())?;
        d.set_item("attitude_target", r.output.attitude_target.as_slice().to_vec())?;
        Ok(Some(d))
    }

    /// The metrics of the last `fly` (the fields of `metrics.json`), or None.
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(text) = self.lock().metrics.clone() else { return Ok(None) };
        Ok(Some(py.import("json")?.getattr("loads")?.call1((text,))?))
    }

    /// Holds `position` (m, NWU) facing `yaw` (rad), with `velocity` (m/s) and `acceleration` (m/s²) as
    /// feed-forward; or, with `scenario` (a scenario file), follows that scenario's reference from now on, at the
    /// simulated time.
    #[pyo3(signature = (position=None, yaw=0.0, velocity=None, acceleration=None, *, scenario=None))]
    fn set_reference(
        &self,
        py: Python<'_>,
        position: Option<[f64; 3]>,
        yaw: f64,
        velocity: Option<[f64; 3]>,
        acceleration: Option<[f64; 3]>,
        scenario: Option<std::path::PathBuf>,
    ) -> PyResult<()> {
        let target = match (scenario, position) {
            (Some(_), Some(_)) => {
                return Err(PyValueError::new_err("set_reference takes a position or a scenario, not both"));
            }
            (Some(path), None) => Target::Reference(load_scenario(py, &path, None, None, None)?.reference),
            (None, Some(p)) => {
                let all = p.iter().chain(velocity.iter().flatten()).chain(acceleration.iter().flatten());
                if !all.clone().all(|v| v.is_finite()) || !yaw.is_finite() {
                    return Err(PyValueError::new_err("a reference must be finite"));
                }
                let mut s = Sample::hold(Vector3::from(p), yaw);
                s.velocity = Vector3::from(velocity.unwrap_or_default());
                s.acceleration = Vector3::from(acceleration.unwrap_or_default());
                Target::Sample(s)
            }
            (None, None) => return Err(PyValueError::new_err("set_reference needs a position or a scenario")),
        };
        self.lock().target = target;
        Ok(())
    }

    /// Flies these rotor speeds (rad/s, four values ≥ 0) from the next tick on instead of the controller, until
    /// called with None. They pass through the plant's allocation and motor model as the controller's would.
    fn set_rotor_speeds(&self, speeds: Option<Vec<f64>>) -> PyResult<()> {
        let w = match speeds {
            Some(a) => Some(check_rotors(&a)?),
            None => None,
        };
        self.lock().rotors = w;
        Ok(())
    }

    /// Builds the vehicle again as it started (same seed): state, estimator, controller and world at t = 0.
    fn reset(&self) {
        let mut g = self.lock();
        g.sim = g.setup.build();
        g.target = match &g.setup.scenario {
            Some(sc) => Target::Reference(sc.reference.clone()),
            None => Target::Sample(g.setup.hold()),
        };
        g.rotors = None;
        g.last = None;
        g.metrics = None;
    }

    /// Flies a scenario's reference for its duration (or `duration` s) from the current state, recording every
    /// tick, and returns the flight as a pandas DataFrame with the columns of `flight.csv` (in double precision);
    /// its metrics are then in `metrics`. Without `scenario`, flies the scenario the vehicle was built for.
    #[pyo3(signature = (scenario=None, duration=None))]
    fn fly<'py>(
        &self,
        py: Python<'py>,
        scenario: Option<std::path::PathBuf>,
        duration: Option<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let sc = match scenario {
            Some(path) => Some(load_scenario(py, &path, None, None, None)?),
            None => self.lock().setup.scenario.clone(),
        };
        let Some(sc) = sc else {
            return Err(PyValueError::new_err("fly needs a scenario: this Sim was built without one"));
        };
        let duration = duration.unwrap_or(sc.duration_s);
        let hz = f64::from(self.lock().sim.rates().control_hz);
        if !(duration.is_finite() && duration >= 0.0 && duration * hz <= MAX_FLY_TICKS as f64) {
            return Err(crate::argument_refused(
                py,
                "duration",
                format!("a flight of 0 to {} s to record; got {duration}", MAX_FLY_TICKS as f64 / hz),
            ));
        }
        self.lock().target = Target::Reference(sc.reference.clone());
        let (rows, metrics) = match &self.py_controller {
            None => py.detach(|| fly_records(self, &sc, duration, || Ok::<_, PyErr>(self.lock().tick())))?,
            // The lock is not held while the law runs: it may read this Sim (its `state`, `time`).
            Some(c) => fly_records(self, &sc, duration, || {
                self.python_tick(py, c.bind(py))?;
                Ok::<_, PyErr>(self.lock().last.expect("a tick was flown"))
            })?,
        };
        let text = serde_json::to_string(&metrics).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        self.lock().metrics = Some(text);
        frame(py, rows)
    }

    fn __repr__(&self) -> String {
        let g = self.lock();
        format!(
            "Sim(airframe={:?}, controller={:?}, t={:.3} s{})",
            g.setup.airframe.airframe.name,
            if self.py_controller.is_some() { "python" } else { g.setup.kind.name() },
            g.sim.time_s(),
            g.setup.scenario.as_ref().map_or(String::new(), |s| format!(", scenario={:?}", s.name))
        )
    }
}

impl PySim {
    /// One tick flown by the controller written in Python.
    fn python_tick(&self, py: Python<'_>, c: &Bound<'_, PyAny>) -> PyResult<()> {
        let (estimate, r, dt) = {
            let g = self.lock();
            (*g.sim.estimate(), g.target.at(g.sim.time_s()), g.sim.rates().control_dt())
        };
        let w = call_controller(py, c, &estimate, &r, dt)?;
        let mut g = self.lock();
        let record = fly_tick(&mut g.sim, &r, Some(&w));
        g.last = Some(record);
        Ok(())
    }
}

/// Asks a controller written in Python for the tick's rotor speeds.
fn call_controller(py: Python<'_>, c: &Bound<'_, PyAny>, estimate: &State, r: &Sample, dt: f64) -> PyResult<[f64; 4]> {
    let state = Py::new(py, PyState { state: *estimate })?;
    let reference = Py::new(py, PyReference { sample: *r })?;
    let out = c.call_method1("update", (state, reference, dt))?;
    let w: Vec<f64> = out.extract().map_err(|_| {
        PyValueError::new_err("a Python controller's update(state, reference, dt) must return 4 rotor speeds (rad/s)")
    })?;
    check_rotors(&w)
}

/// Flies `sc`'s reference for `duration` s with `tick`, keeping every row of the flight table and scoring the
/// flight as `supertwist fly` does.
fn fly_records<E: From<PyErr>>(
    sim: &PySim,
    sc: &Scenario,
    duration: f64,
    mut tick: impl FnMut() -> Result<Record, E>,
) -> Result<(Vec<f64>, supertwist::score::metrics::Metrics), E> {
    let (rates, steps) = {
        let g = sim.lock();
        (g.sim.rates(), g.sim.plant_steps())
    };
    let ticks = (duration * f64::from(rates.control_hz)).round() as u64;
    let mut acc = MetricsAccumulator::new(duration, rates.control_dt());
    let mut rows = Vec::new();
    if rows.try_reserve_exact(ticks as usize * COLUMNS).is_err() {
        return Err(PyMemoryError::new_err(format!("not enough memory for a flight of {ticks} ticks")).into());
    }
    let start = Instant::now();
    for _ in 0..ticks {
        let r = tick()?;
        acc.push(&r);
        rows.extend_from_slice(&values(&r));
        if sim.lock().sim.diverged().is_some() {
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let name = if sim.py_controller.is_some() { "python" } else { sim.lock().setup.kind.name() };
    let g = sim.lock();
    let metrics = acc.finish(
        name,
        &g.sim.plant().airframe().name,
        &sc.name,
        g.sim.plant_steps().saturating_sub(steps),
        g.sim.diverged(),
        wall,
    );
    Ok((rows, metrics))
}

/// A flight table's rows (63 values each) as a pandas DataFrame with `flight.csv`'s columns.
pub(crate) fn frame(py: Python<'_>, rows: Vec<f64>) -> PyResult<Bound<'_, PyAny>> {
    let n = rows.len() / COLUMNS;
    let array = numpy::PyArray1::from_vec(py, rows).reshape([n, COLUMNS])?;
    let array: Bound<'_, PyArray2<f64>> = array;
    let columns: Vec<&str> = supertwist::report::csv::HEADER.split(',').collect();
    let kwargs = PyDict::new(py);
    kwargs.set_item("columns", columns)?;
    py.import("pandas")?.getattr("DataFrame")?.call((array,), Some(&kwargs))
}

/// The snake-case name of a divergence, as `metrics.json` spells it.
pub(crate) fn divergence_name(d: supertwist::sim::Divergence) -> &'static str {
    match d {
        supertwist::sim::Divergence::NonFinite => "non_finite",
        supertwist::sim::Divergence::Tilt => "tilt",
        supertwist::sim::Divergence::OutOfBounds => "out_of_bounds",
    }
}

/// `airframe_params` of a single vehicle: a key of the `[airframe]` table to its value.
fn params_of(py: Python<'_>, params: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, serde_json::Value)>> {
    let Some(d) = params else { return Ok(Vec::new()) };
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let value = crate::json_value(py, &v, &format!("airframe_params[{key:?}]"))?;
        out.push((key, value));
    }
    Ok(out)
}
