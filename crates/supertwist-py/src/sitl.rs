//! `supertwist._supertwist.Sitl`: the daemon's vehicles on threads inside the Python process, on free ports by
//! default, for a MAVLink app's tests. `supertwist.sitl(...)` (Python) is the context manager around it.

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use supertwist::geo::GeoHome;
use supertwist::link::{LinkRole, LinkSpec};
use supertwist::sitl::launch::{Layout, SwarmArgs, launch};
use supertwist::sitl::swarm::{Defaults, VehiclesArg};
use supertwist::sitl::{Speed, Summary};

/// The SITL's rates, `supertwist sitl`'s: 1 kHz control and physics.
const SITL_RATES: supertwist::sim::Rates = crate::sim::RATES;

/// A free UDP port on loopback, for a client to listen on: bound, read and released (the way test fixtures pick
/// one; another process could take it in between, which on a test machine does not happen in practice).
fn free_port() -> PyResult<u16> {
    let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))
        .map_err(|e| PyRuntimeError::new_err(format!("cannot find a free UDP port: {e}")))?;
    Ok(s.local_addr().map_err(|e| PyRuntimeError::new_err(e.to_string()))?.port())
}

/// One vehicle's ports: where its GCS and API links send (the clients listen there) and where they are bound.
#[derive(Clone, Copy)]
struct Ports {
    gcs: u16,
    gcs_local: u16,
    api: Option<u16>,
    api_local: Option<u16>,
}

enum Run {
    /// Set up, not started: the configuration and sockets.
    Ready(Box<supertwist::sitl::launch::Launch>),
    Running {
        stop: tokio::sync::oneshot::Sender<()>,
        thread: JoinHandle<Result<Summary, String>>,
    },
    Stopped,
}

struct Inner {
    run: Run,
    ports: Vec<Ports>,
    system_ids: Vec<u8>,
    help: String,
    summary: Option<Result<Summary, String>>,
}

/// Vehicles that speak MAVLink as PX4 SITL does, run on threads of this process (see `supertwist.sitl`).
#[pyclass(name = "Sitl", module = "supertwist")]
pub struct PySitl {
    inner: Mutex<Inner>,
}

impl PySitl {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

fn speed_of(py: Python<'_>, speed: &Bound<'_, PyAny>) -> PyResult<Speed> {
    let text = match speed.extract::<f64>() {
        Ok(f) => f.to_string(),
        Err(_) => {
            speed.extract::<String>().map_err(|_| crate::argument_error(py, "speed", "a factor > 0 or \"max\""))?
        }
    };
    text.parse::<Speed>().map_err(|e| crate::argument_refused(py, "speed", e.to_string()))
}

#[pymethods]
impl PySitl {
    #[new]
    #[pyo3(signature = (vehicles=1, *, airframe=None, controller=None, world=None, seed=None, mission=None, speed=None, home=None, ports="free", api=true, log_dir=None, data_dir=None, auto_start=false, exit_on_land=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        vehicles: usize,
        airframe: Option<&Bound<'_, PyAny>>,
        controller: Option<String>,
        world: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
        mission: Option<PathBuf>,
        speed: Option<&Bound<'_, PyAny>>,
        home: Option<Vec<f64>>,
        ports: &str,
        api: bool,
        log_dir: Option<PathBuf>,
        data_dir: Option<PathBuf>,
        auto_start: bool,
        exit_on_land: bool,
    ) -> PyResult<Self> {
        if vehicles == 0 || vehicles > supertwist::sitl::swarm::MAX_VEHICLES {
            return Err(crate::argument_error(
                py,
                "vehicles",
                format!("1 to {} vehicles", supertwist::sitl::swarm::MAX_VEHICLES),
            ));
        }
        let airframe = crate::airframe(py, crate::airframe_arg(py, airframe)?.as_deref().unwrap_or("x500"))?;
        let controller = crate::controller(py, controller.as_deref().unwrap_or("st-smc"))?;
        let realistic = pyo3::types::PyString::new(py, "realistic");
        let world = crate::world(py, world.unwrap_or(realistic.as_any()), seed)?;
        let mission = match mission {
            Some(p) => {
                Some(supertwist::mission::load(&p).map_err(|e| crate::argument_error(py, "mission", e.to_string()))?)
            }
            None => None,
        };
        let speed = match speed {
            Some(s) => speed_of(py, s)?,
            None => Speed::Factor(1.0),
        };
        let home = match home.as_deref() {
            Some(&[lat_deg, lon_deg, alt_m]) => {
                let h = GeoHome { lat_deg, lon_deg, alt_m };
                if !(lat_deg.abs() <= 90.0 && lon_deg.abs() <= 180.0 && alt_m.is_finite()) {
                    return Err(crate::argument_error(
                        py,
                        "home",
                        "(latitude deg, longitude deg, altitude m) on the planet",
                    ));
                }
                h
            }
            Some(_) => {
                return Err(crate::argument_error(py, "home", "(latitude deg, longitude deg, altitude m)"));
            }
            None => mission.as_ref().and_then(|m| m.home).unwrap_or_default(),
        };
        let free = match ports {
            "free" => true,
            "px4" => false,
            other => {
                return Err(crate::argument_error(py, "ports", format!("free or px4; found `{other}`")));
            }
        };
        let lo = |port: u16| SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let mut per_vehicle = Vec::new();
        if free {
            for _ in 0..vehicles {
                let mut set = vec![LinkSpec {
                    name: "GCS".into(),
                    role: LinkRole::Gcs,
                    bind: lo(0),
                    target: Some(lo(free_port()?)),
                }];
                if api {
                    set.push(LinkSpec {
                        name: "API".into(),
                        role: LinkRole::Api,
                        bind: lo(0),
                        target: Some(lo(free_port()?)),
                    });
                }
                per_vehicle.push(set);
            }
        }
        let args = SwarmArgs {
            vehicles: VehiclesArg::Count(vehicles),
            layout: Layout::Px4,
            no_api: !api,
            instance: 0,
            mavlink: Vec::new(),
            per_vehicle,
            log_dir,
            data_dir,
            signing_key: None,
            auto_start,
            exit_on_land,
            speed,
            sim_threads: 0,
            rates: SITL_RATES,
            defaults: Defaults { airframe, controller, world: world.clone(), home, mission, seed: world.seed },
        };
        for (key, dir) in [("log_dir", &args.log_dir), ("data_dir", &args.data_dir)] {
            if let Some(d) = dir
                && let Err(e) = std::fs::create_dir_all(d)
            {
                return Err(crate::argument_refused(py, key, format!("{}: cannot be created: {e}", d.display())));
            }
        }
        let launched = launch(args).map_err(|e| crate::argument_refused(py, "sitl", e.to_string()))?;
        let supertwist::sitl::Links::PerVehicle(sets) = &launched.links else {
            return Err(PyRuntimeError::new_err("the in-process SITL lays out PX4's links"));
        };
        let ports = sets
            .iter()
            .map(|set| {
                let of = |role: LinkRole| set.iter().find(|l| l.spec().role == role);
                let gcs = of(LinkRole::Gcs).expect("every vehicle has a GCS link");
                Ports {
                    gcs: gcs.spec().target.map_or(0, |t| t.port()),
                    gcs_local: gcs.local_addr().port(),
                    api: of(LinkRole::Api).and_then(|l| l.spec().target).map(|t| t.port()),
                    api_local: of(LinkRole::Api).map(|l| l.local_addr().port()),
                }
            })
            .collect();
        let system_ids = launched.config.vehicles.iter().map(|v| v.system_id).collect();
        let help = launched.help.clone();
        Ok(PySitl {
            inner: Mutex::new(Inner { run: Run::Ready(Box::new(launched)), ports, system_ids, help, summary: None }),
        })
    }

    /// Starts the vehicles on a thread of their own; they speak MAVLink from the first tick.
    fn start(&self) -> PyResult<()> {
        let mut g = self.lock();
        let Run::Ready(_) = &g.run else { return Err(PyRuntimeError::new_err("this SITL has already been started")) };
        let Run::Ready(launched) = std::mem::replace(&mut g.run, Run::Stopped) else { unreachable!() };
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("supertwist-sitl".into())
            .spawn(move || {
                let rt = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .map_err(|e| format!("cannot start the tokio runtime: {e}"))?;
                let launched = *launched;
                rt.block_on(supertwist::sitl::run_links(launched.config, launched.links, async {
                    let _ = stopped.await;
                }))
                .map_err(|e| e.to_string())
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start the SITL thread: {e}")))?;
        g.run = Run::Running { stop, thread };
        Ok(())
    }

    /// Stops the vehicles cleanly (their logs and records written) and returns what they did (see `summary`).
    fn stop<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let run = std::mem::replace(&mut self.lock().run, Run::Stopped);
        if let Run::Running { stop, thread } = run {
            let _ = stop.send(());
            let result = py.detach(|| thread.join());
            let result = result.unwrap_or_else(|_| Err("the SITL thread panicked".to_string()));
            self.lock().summary = Some(result);
        }
        self.summary(py)
    }

    /// Waits up to `timeout` s (None: for ever) for the vehicles to stop by themselves (every one that flies with
    /// `exit_on_land` has landed); True if they have.
    #[pyo3(signature = (timeout=None))]
    fn wait(&self, py: Python<'_>, timeout: Option<f64>) -> PyResult<bool> {
        let deadline = match timeout {
            // A timeout too long for the clock waits for ever.
            Some(t) if t >= 0.0 => Duration::try_from_secs_f64(t).ok().and_then(|d| Instant::now().checked_add(d)),
            Some(t) => return Err(PyValueError::new_err(format!("timeout must be ≥ 0 s; got {t}"))),
            None => None,
        };
        loop {
            let finished = match &self.lock().run {
                Run::Running { thread, .. } => thread.is_finished(),
                Run::Stopped => true,
                Run::Ready(_) => return Err(PyRuntimeError::new_err("this SITL has not been started")),
            };
            if finished {
                self.stop(py)?;
                return Ok(true);
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Ok(false);
            }
            py.detach(|| std::thread::sleep(Duration::from_millis(20)));
            py.check_signals()?;
        }
    }

    /// True while the vehicles run.
    #[getter]
    fn running(&self) -> bool {
        matches!(&self.lock().run, Run::Running { thread, .. } if !thread.is_finished())
    }

    /// Vehicles.
    fn __len__(&self) -> usize {
        self.lock().ports.len()
    }

    /// Vehicle `i`'s MAVLink system id.
    #[pyo3(signature = (i=0))]
    fn system_id(&self, i: usize) -> PyResult<u8> {
        self.lock().system_ids.get(i).copied().ok_or_else(|| index_error(i))
    }

    /// The pymavlink connection string of vehicle `i`'s GCS link (`udpin:127.0.0.1:PORT`: the client listens
    /// where the vehicle sends), for `pymavlink.mavutil.mavlink_connection`, MAVProxy's `--master`, or
    /// QGroundControl's UDP link.
    #[pyo3(signature = (i=0))]
    fn mavlink_url(&self, i: usize) -> PyResult<String> {
        let p = *self.lock().ports.get(i).ok_or_else(|| index_error(i))?;
        Ok(format!("udpin:127.0.0.1:{}", p.gcs))
    }

    /// The MAVSDK connection URL of vehicle `i`'s API link (`udpin://127.0.0.1:PORT`), for MAVSDK 4's
    /// `Configuration`/`add_any_connection` and mavsdk_server; `System.connect(system_address=...)` of the gRPC
    /// API takes it too.
    #[pyo3(signature = (i=0))]
    fn mavsdk_url(&self, i: usize) -> PyResult<String> {
        let p = *self.lock().ports.get(i).ok_or_else(|| index_error(i))?;
        let port = p.api.ok_or_else(|| PyValueError::new_err("this SITL was started with api=False: no API link"))?;
        Ok(format!("udpin://127.0.0.1:{port}"))
    }

    /// Vehicle `i`'s ports: `gcs` and `api` (where its links send: the clients listen there) and `gcs_local`,
    /// `api_local` (where they are bound).
    #[pyo3(signature = (i=0))]
    fn ports<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let p = *self.lock().ports.get(i).ok_or_else(|| index_error(i))?;
        let d = PyDict::new(py);
        d.set_item("gcs", p.gcs)?;
        d.set_item("gcs_local", p.gcs_local)?;
        d.set_item("api", p.api)?;
        d.set_item("api_local", p.api_local)?;
        Ok(d)
    }

    /// How to connect, as `supertwist sitl` prints it.
    #[getter]
    fn help(&self) -> String {
        self.lock().help.clone()
    }

    /// What the vehicles did, once stopped (None before): `ticks`, `sim_time_s`, `real_time_factor`, `late_ticks`,
    /// and per vehicle its `system_id`, its links' counters and, with `exit_on_land`, its mission's metrics.
    /// Raises if the run failed.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let g = self.lock();
        let Some(result) = &g.summary else { return Ok(None) };
        let s = result.as_ref().map_err(|e| PyRuntimeError::new_err(e.clone()))?;
        let d = PyDict::new(py);
        d.set_item("ticks", s.ticks)?;
        d.set_item("sim_time_s", s.sim_time_s)?;
        d.set_item("wall_s", s.wall_s)?;
        d.set_item("real_time_factor", s.real_time_factor())?;
        d.set_item("late_ticks", s.late_ticks)?;
        d.set_item("collisions", s.separation.collisions)?;
        let loads = py.import("json")?.getattr("loads")?;
        let mut vehicles = Vec::with_capacity(s.vehicles.len());
        for v in &s.vehicles {
            let e = PyDict::new(py);
            e.set_item("system_id", v.system_id)?;
            e.set_item("collided", v.collided)?;
            let links = PyDict::new(py);
            for (name, stats) in &v.links {
                let l = PyDict::new(py);
                l.set_item("messages_in", stats.messages_in)?;
                l.set_item("messages_out", stats.messages_out)?;
                l.set_item("garbage", stats.garbage)?;
                l.set_item("bad_crc", stats.bad_crc)?;
                l.set_item("inbound_dropped", stats.inbound_dropped)?;
                links.set_item(name, l)?;
            }
            e.set_item("links", links)?;
            let mission = match &v.mission {
                Some(m) => Some(
                    loads.call1((serde_json::to_string(m).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,))?,
                ),
                None => None,
            };
            e.set_item("mission", mission)?;
            vehicles.push(e);
        }
        d.set_item("vehicles", vehicles)?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        let g = self.lock();
        let state = match &g.run {
            Run::Ready(_) => "ready",
            Run::Running { .. } => "running",
            Run::Stopped => "stopped",
        };
        format!("Sitl(vehicles={}, {state})", g.ports.len())
    }
}

impl Drop for PySitl {
    fn drop(&mut self) {
        // A SITL dropped while running is stopped, so that its threads and sockets do not outlive it.
        let run = std::mem::replace(&mut self.lock().run, Run::Stopped);
        if let Run::Running { stop, thread } = run {
            let _ = stop.send(());
            let _ = thread.join();
        }
    }
}

fn index_error(i: usize) -> PyErr {
    pyo3::exceptions::PyIndexError::new_err(format!("no vehicle {i}"))
}
