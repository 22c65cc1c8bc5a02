//! `supertwist.Batch`: many vehicles stepped together, in parallel, their states one array Python reads in place.

use std::sync::{Mutex, MutexGuard};

use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use rayon::prelude::*;

use supertwist::reference::Sample;
use supertwist::sim::Sim;

use crate::sim::{Setup, check_rotors, fly_tick, initial_state};
use crate::state::{STATE_COLUMNS, row};

const W: usize = STATE_COLUMNS.len();

/// The most vehicles a batch holds (each is some 20 kB of state: 10⁶ is 20 GB).
const MAX_VEHICLES: usize = 1_000_000;

struct Vehicle {
    setup: Setup,
    sim: Sim,
    target: Sample,
    /// Rotor speeds commanded from Python (rad/s), flown instead of the controller while set.
    rotors: Option<[f64; 4]>,
}

impl Vehicle {
    fn new(setup: Setup) -> Vehicle {
        let target = setup.hold();
        Vehicle { sim: setup.build(), setup, target, rotors: None }
    }

    /// `k` ticks, or fewer if the flight diverges; a diverged vehicle stays where it stopped until reset.
    fn step(&mut self, k: u64) {
        for _ in 0..k {
            if self.sim.diverged().is_some() {
                return;
            }
            fly_tick(&mut self.sim, &self.target, self.rotors.as_ref());
        }
    }
}

struct Inner {
    vehicles: Vec<Vehicle>,
    /// Every vehicle's state, one row of `STATE_COLUMNS` each. Allocated once and written in place, never
    /// reallocated: `states` hands Python a view of this memory.
    states: Array2<f64>,
}

impl Inner {
    fn write_states(&mut self) {
        let rows = self.states.as_slice_mut().expect("the states array is contiguous");
        rows.par_chunks_mut(W)
            .zip(self.vehicles.par_iter_mut())
            .for_each(|(out, v)| out.copy_from_slice(&row(v.sim.state())));
    }
}

/// `n` vehicles stepped together: `step(k)` advances every one `k` control ticks in Rust, in parallel on every
/// core (rayon; `RAYON_NUM_THREADS` sets the threads), with the GIL released.
///
/// Each argument is one value for every vehicle or a sequence of `n`: `airframe` (x500, paper or a TOML file),
/// `controller`, `world` (ideal, realistic, a TOML file or a dict of a `[world]` table), `seeds` (default
/// 0..n-1), `position` (m) and `airframe_params` (a dict from a key of the `[airframe]` table, such as
/// `mass_kg`, to its value for every vehicle, or to a numpy array whose first dimension is `n`: one per vehicle). Vehicle i flies exactly as `Sim(...)` with its own arguments and seed does.
///
/// `states` is an `(n, 17)` float64 array (`supertwist.STATE_COLUMNS`: position, velocity, attitude quaternion
/// w x y z, body rates, rotor speeds), a read-only view of the batch's own memory that `step` and `reset` update in
/// place: no copy is made, so keep `.copy()` of it to remember a step.
#[pyclass(name = "Batch", module = "supertwist")]
pub struct PyBatch {
    inner: Mutex<Inner>,
}

impl PyBatch {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Element `i` of an argument that is one value or a sequence of `n`.
fn each<'py>(py: Python<'py>, key: &str, value: &Bound<'py, PyAny>, n: usize) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let is_one = value.is_instance_of::<PyString>()
        || value.is_instance_of::<PyDict>()
        || value.extract::<std::path::PathBuf>().is_ok()
        || value.extract::<f64>().is_ok();
    if is_one {
        return Ok(vec![value.clone(); n]);
    }
    let items: Vec<Bound<'py, PyAny>> = match value.try_iter() {
        Ok(it) => it.collect::<PyResult<_>>()?,
        Err(_) => return Err(crate::argument_error(py, key, format!("one value or a sequence of {n}"))),
    };
    if items.len() != n {
        return Err(crate::argument_error(
            py,
            key,
            format!("one value or a sequence of {n}; got {} values", items.len()),
        ));
    }
    Ok(items)
}

#[pymethods]
impl PyBatch {
    #[new]
    #[pyo3(signature = (n, airframe=None, controller=None, world=None, seeds=None, *, position=None, yaw=0.0, rotors="hover", airframe_params=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        n: usize,
        airframe: Option<&Bound<'_, PyAny>>,
        controller: Option<&Bound<'_, PyAny>>,
        world: Option<&Bound<'_, PyAny>>,
        seeds: Option<&Bound<'_, PyAny>>,
        position: Option<&Bound<'_, PyAny>>,
        yaw: f64,
        rotors: &str,
        airframe_params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if n == 0 || n > MAX_VEHICLES {
            return Err(crate::argument_error(py, "n", format!("1 to {MAX_VEHICLES} vehicles; got {n}")));
        }
        let x500 = PyString::new(py, "x500");
        let st = PyString::new(py, "st-smc");
        let ideal = PyString::new(py, "ideal");
        let airframes = each(py, "airframe", airframe.unwrap_or(x500.as_any()), n)?;
        let controllers = each(py, "controller", controller.unwrap_or(st.as_any()), n)?;
        let worlds = each(py, "world", world.unwrap_or(ideal.as_any()), n)?;
        let seeds: Vec<u64> = match seeds {
            None => (0..n as u64).collect(),
            Some(s) => match s.extract::<u64>() {
                Ok(one) => vec![one; n],
                Err(_) => each(py, "seeds", s, n)?.iter().map(|v| v.extract::<u64>()).collect::<PyResult<_>>()?,
            },
        };
        let positions: Vec<[f64; 3]> = match position {
            None => vec![[0.0, 0.0, 2.0]; n],
            Some(p) => match p.extract::<[f64; 3]>() {
                Ok(one) => vec![one; n],
                Err(_) => {
                    let rows: Vec<[f64; 3]> = p.extract().map_err(|_| {
                        crate::argument_error(py, "position", format!("(x, y, z) in m, or {n} of them"))
                    })?;
                    if rows.len() != n {
                        return Err(crate::argument_error(py, "position", format!("(x, y, z) in m, or {n} of them")));
                    }
                    rows
                }
            },
        };
        // Each airframe parameter: one value for all, or a numpy array with one more dimension than the
        // parameter's whose first is n (a mass per vehicle: shape (n,); an inertia per vehicle: (n, 3)).
        let mut params: Vec<Vec<(String, serde_json::Value)>> = vec![Vec::new(); n];
        if let Some(d) = airframe_params {
            let first = crate::airframe(py, &crate::airframe_arg(py, Some(&airframes[0]))?.unwrap_or_default())?;
            let defaults = serde_json::to_value(&first.airframe).unwrap_or_default();
            for (k, v) in d.iter() {
                let key: String = k.extract()?;
                let name = format!("airframe_params[{key:?}]");
                let own_ndim = key
                    .split('.')
                    .try_fold(&defaults, |at, part| at.get(part))
                    .map_or(0, |x| if x.is_array() { 1 } else { 0 });
                let shape: Option<Vec<usize>> =
                    if v.hasattr("shape")? { v.getattr("shape")?.extract().ok() } else { None };
                let per_vehicle = shape.as_deref().is_some_and(|sh| sh.len() == own_ndim + 1 && sh[0] == n);
                if per_vehicle {
                    for (i, item) in v.try_iter()?.enumerate() {
                        params[i].push((key.clone(), crate::json_value(py, &item?, &name)?));
                    }
                } else {
                    let value = crate::json_value(py, &v, &name)?;
                    for p in &mut params {
                        p.push((key.clone(), value.clone()));
                    }
                }
            }
        }
        let mut setups = Vec::with_capacity(n);
        for i in 0..n {
            let name: String = airframes[i].extract().map_err(|_| {
                crate::argument_error(py, "airframe", "x500, paper or the path of a TOML airframe file")
            })?;
            let mut file = crate::airframe(py, &name)?;
            file.airframe = crate::with_params(py, &file.airframe, &params[i])?;
            let kind_name: String = controllers[i].extract().map_err(|_| {
                crate::argument_error(py, "controller", "a controller's name: st-smc, smc, it2-fuzzy, pid, ast-smc")
            })?;
            let kind = crate::controller(py, &kind_name)?;
            let w = crate::world(py, &worlds[i], Some(seeds[i]))?;
            let initial = initial_state(py, &file, positions[i], yaw, rotors)?;
            setups.push(Setup { airframe: file, kind, world: w, seed: seeds[i], initial, scenario: None });
        }
        let vehicles: Vec<Vehicle> = py.detach(|| setups.into_par_iter().map(Vehicle::new).collect());
        let mut inner = Inner { states: Array2::zeros((n, W)), vehicles };
        inner.write_states();
        Ok(PyBatch { inner: Mutex::new(inner) })
    }

    /// Vehicles in the batch.
    fn __len__(&self) -> usize {
        self.lock().vehicles.len()
    }

    /// Advances every vehicle `k` control ticks (1 ms each), in parallel, with the GIL released. A vehicle whose
    /// flight diverges stops there (see `diverged`) until `reset`.
    #[pyo3(signature = (k=1))]
    fn step(&self, py: Python<'_>, k: u64) -> PyResult<()> {
        // In chunks of vehicle-ticks, so that Ctrl-C (KeyboardInterrupt) is heard between them.
        let n = self.lock().vehicles.len() as u64;
        let per_chunk = (crate::sim::SIGNAL_CHUNK * 10 / n).max(1);
        let mut done = 0;
        while done < k {
            let chunk = (k - done).min(per_chunk);
            py.detach(|| {
                let mut g = self.lock();
                let inner = &mut *g;
                let rows = inner.states.as_slice_mut().expect("the states array is contiguous");
                rows.par_chunks_mut(W).zip(inner.vehicles.par_iter_mut()).for_each(|(out, v)| {
                    v.step(chunk);
                    out.copy_from_slice(&row(v.sim.state()));
                });
            });
            done += chunk;
            py.check_signals()?;
        }
        Ok(())
    }

    /// Every vehicle's true state, `(n, 17)` (`supertwist.STATE_COLUMNS`): a read-only view that `step` and
    /// `reset` update in place.
    #[getter]
    fn states<'py>(slf: Bound<'py, Self>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let owner = slf.clone().into_any();
        let view = {
            let this = slf.borrow();
            let g = this.lock();
            // SAFETY: `states` is allocated once in `new` and only ever written in place, never reallocated or
            // dropped while the batch lives; the view keeps the batch alive (its base object).
            unsafe { PyArray2::borrow_from_array(&g.states, owner) }
        };
        view.getattr("flags")?.setattr("writeable", false)?;
        Ok(view)
    }

    /// Every vehicle's estimated state (what its controller flies), `(n, 17)`, a copy.
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let g = self.lock();
        let flat: Vec<f64> = g.vehicles.iter().flat_map(|v| row(v.sim.estimate())).collect();
        PyArray1::from_vec(py, flat).reshape([g.vehicles.len(), W])
    }

    /// Each vehicle's highest rotor speed (rad/s), `(n,)`: its airframe's limit (`omega_max_rad_s`), or twice its
    /// hover speed for an airframe without one (the paper's), as the idle and the telemetry take it.
    #[getter]
    fn rotor_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let g = self.lock();
        let limit = |v: &Vehicle| {
            let af = v.sim.plant().airframe();
            af.omega_max().unwrap_or_else(|| 2.0 * af.hover_rotor_speed())
        };
        PyArray1::from_vec(py, g.vehicles.iter().map(limit).collect())
    }

    /// Each vehicle's simulated time (s), `(n,)`: equal unless some were reset.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let g = self.lock();
        PyArray1::from_vec(py, g.vehicles.iter().map(|v| v.sim.time_s()).collect())
    }

    /// Which vehicles' flights diverged (non-finite, tilted past 90°, or out of bounds), `(n,)` bool.
    #[getter]
    fn diverged<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let g = self.lock();
        PyArray1::from_vec(py, g.vehicles.iter().map(|v| v.sim.diverged().is_some()).collect())
    }

    /// Position setpoints `(n, 4)`: x, y, z (m, NWU) and yaw (rad) for each vehicle to hold, flown by its
    /// controller from the next tick on (this ends any rotor-speed commands).
    fn set_setpoints(&self, setpoints: PyArrayLike2<'_, f64, AllowTypeChange>) -> PyResult<()> {
        let a = setpoints.as_array();
        let mut g = self.lock();
        let n = g.vehicles.len();
        if a.shape() != [n, 4] {
            return Err(PyValueError::new_err(format!(
                "setpoints must be ({n}, 4): x, y, z, yaw; got {:?}",
                a.shape()
            )));
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(PyValueError::new_err("setpoints must be finite"));
        }
        for (v, r) in g.vehicles.iter_mut().zip(a.rows()) {
            v.target = Sample::hold(Vector3::new(r[0], r[1], r[2]), r[3]);
            v.rotors = None;
        }
        Ok(())
    }

    /// Rotor-speed commands `(n, 4)` in rad/s (≥ 0), flown from the next tick on instead of the controllers: a
    /// controller written in Python or learned. They pass through each plant's allocation and motor model.
    fn set_rotor_speeds(&self, speeds: PyArrayLike2<'_, f64, AllowTypeChange>) -> PyResult<()> {
        let a = speeds.as_array();
        let mut g = self.lock();
        let n = g.vehicles.len();
        if a.shape() != [n, 4] {
            return Err(PyValueError::new_err(format!("rotor speeds must be ({n}, 4); got {:?}", a.shape())));
        }
        let mut checked = Vec::with_capacity(n);
        for r in a.rows() {
            checked.push(check_rotors(&r.to_vec())?);
        }
        for (v, w) in g.vehicles.iter_mut().zip(checked) {
            v.rotors = Some(w);
        }
        Ok(())
    }

    /// Builds the vehicles `mask` selects (`(n,)` bool; default all) again at their start, at t = 0, holding their
    /// initial position: for reinforcement learning, the episodes that ended. `seeds` (`(n,)`; only the masked
    /// entries are read) gives them new seeds; without it they keep theirs and fly the same again.
    #[pyo3(signature = (mask=None, seeds=None))]
    fn reset(
        &self,
        py: Python<'_>,
        mask: Option<PyArrayLike1<'_, bool, AllowTypeChange>>,
        seeds: Option<PyArrayLike1<'_, u64, AllowTypeChange>>,
    ) -> PyResult<()> {
        let n = self.lock().vehicles.len();
        let mask: Vec<bool> = match mask {
            Some(m) => m.as_array().to_vec(),
            None => vec![true; n],
        };
        if mask.len() != n {
            return Err(PyValueError::new_err(format!("mask must be ({n},); got {} values", mask.len())));
        }
        let seeds: Option<Vec<u64>> = seeds.map(|s| s.as_array().to_vec());
        if let Some(s) = &seeds
            && s.len() != n
        {
            return Err(PyValueError::new_err(format!("seeds must be ({n},); got {} values", s.len())));
        }
        py.detach(|| {
            let mut g = self.lock();
            g.vehicles.par_iter_mut().enumerate().filter(|(i, _)| mask[*i]).for_each(|(i, v)| {
                let mut setup = v.setup.clone();
                if let Some(s) = &seeds {
                    setup.seed = s[i];
                    setup.world.seed = Some(s[i]);
                }
                *v = Vehicle::new(setup);
            });
            g.write_states();
        });
        Ok(())
    }

    fn __repr__(&self) -> String {
        let g = self.lock();
        format!("Batch(n={}, t={:.3} s)", g.vehicles.len(), g.vehicles.first().map_or(0.0, |v| v.sim.time_s()))
    }
}
