//! The SITL shell: nodes ([`Node`], one MAVLink vehicle each) stepped by one simulation thread at the fixed
//! control rate, paced by one [`Pacer`] against wall-clock deadlines × speed, so that every node is in lockstep;
//! every link of the run served by one [`Hub`] (one thread reading every socket, one writing), with channels
//! between. One vehicle or hundreds (`--vehicles N`): the threads are the same.
//!
//! Threads and channels:
//!
//! ```text
//!   hub reader ──── Inbound per (vehicle, link) (bounded, try_send) ──▶ sim thread, each tick, for each node:
//!   (every socket)  + a bit per port: "queued"                          drain its links' inbound (if a bit says
//!                                                                       so) → node.handle, node.tick (vehicle
//!                                                                       step, logs, protocol)
//!   hub writer ◀─── one batch of the tick's messages (per port bound) ── ; then the swarm's separation check
//! ```
//!
//! The simulation thread never blocks on the network: a full queue drops the message and counts it. Pacing is the
//! [`Pacer`]'s (`pacer.rs`): tick `k` starts no earlier than its deadline, `k × control_dt / speed` after the
//! start, and simulated time is always `k × control_dt`; a machine that cannot keep up slows simulated time for
//! every vehicle at once. `--speed max` runs unpaced.
//!
//! Links come in two layouts ([`Links`]): each vehicle with sockets of its own (PX4's multi-instance ports), or
//! every vehicle on the same sockets, told apart by system id (`--layout shared`).
//!
//! With a log directory the simulation thread also writes `flight.ulg` ([`crate::report::ulog_topics`]) itself,
//! encoding at PX4-like rates into 64 kB blocks: the parameters in force at the start, a `P` message for each
//! parameter a message changed, and each STATUSTEXT the tick produced as a logged string, once however many links
//! it went to. A lone vehicle's `flight.csv` is formatted on a thread of its own; a swarm's on the simulation
//! thread, so that no vehicle owns a thread.
//!
//! The log directory is also served, read-only, to log download and MAVLink FTP ([`crate::log_dir`]); the
//! component metadata is made from the parameters as they are before anything stored or sent changes them.
//!
//! With a data directory ([`crate::persist`]) the stored state is applied before the first tick, and after each
//! tick's messages the simulation thread hands what changed to the persistence thread (one for the whole run),
//! which writes it.
//!
//! Shutdown: when the `shutdown` future completes the simulation thread is told to stop; it finishes its tick,
//! flushes `flight.csv` and `flight.ulg` and drops its sender; the persistence thread writes what is pending; the
//! hub's writer sends what is still queued and ends, and its reader with it; the `.tlog`s are flushed last.

use std::fmt;
use std::fs;
use std::future::Future;
use std::io;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use mavlink::dialects::common::MavMessage;
use nalgebra::Vector3;
use rayon::prelude::*;
use tokio::sync::{mpsc, oneshot};

use crate::autopilot::{LandedState, VehicleConfig};
use crate::geo::GeoHome;
use crate::link::{self, Batch, BoundLink, Endpoint, Hub, HubSender, Inbound, LinkRole, LinkStats, PortSpec, Tlog};
use crate::mission::{Fence, Mission, Rally};
use crate::persist::{self, Persisted};
use crate::protocol::telemetry::StreamSet;
use crate::protocol::{self, LinkId};
use crate::report::csv::{CsvLogger, CsvWriter};
use crate::report::swarm_plot::{self, Sampler, Track};
use crate::score::mission::MissionMetrics;
use crate::signing::{self, SharedSigning, SigningCounters, SigningSetup, SigningState, SimSigning};
use crate::sim::separation::{Body, Separation};

pub mod launch;
mod node;
mod pacer;
pub mod swarm;

pub use node::{CsvSink, Node, NodeLogs, NodeReport, Now};
pub use pacer::{BEHIND_WARN, MAX_DEBT, Pacer};

/// Messages queued from each link to the simulation thread before new ones are dropped: one queue per vehicle and
/// link, so that a flood on one link cannot fill another's (the sim thread takes the queues in turn). Four times the
/// burst a single source is admitted ([`crate::link::fairness::PEER_LIMIT`], 1 000), so that a source's whole burst
/// fits with room for everyone else's traffic while the simulation thread is late: at 1 024 the margin was 24
/// messages, and a thread held up for some 50 ms on a loaded 2-core machine during a flood's burst dropped an honest
/// peer's messages. The queue's memory is taken as it fills, not reserved.
const INBOUND_QUEUE: usize = 4096;

/// How often a run says how fast it runs (wall time).
pub const RATE_REPORT: std::time::Duration = std::time::Duration::from_secs(5);

/// How fast simulated time runs against the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// Simulated seconds per wall-clock second (> 0).
    Factor(f64),
    /// As fast as the machine can.
    Max,
}

/// A `--speed` that is neither a factor > 0 nor `max`: the text given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a speed: expected a factor > 0 (1 = real time) or `max`")]
pub struct SpeedError(pub String);

impl FromStr for Speed {
    type Err = SpeedError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("max") {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(f) if f.is_finite() && f > 0.0 => Ok(Speed::Factor(f)),
            _ => Err(SpeedError(s.to_string())),
        }
    }
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}x"),
            Speed::Max => f.write_str("max"),
        }
    }
}

/// One vehicle of a run: what it flies, who it is, what it starts with and where it keeps its records.
#[derive(Debug, Clone)]
pub struct VehicleSpec {
    /// The vehicle (airframe, controller, rates, world and its seed).
    pub vehicle: VehicleConfig,
    /// Our MAVLink system id (1 + instance).
    pub system_id: u8,
    /// The local frame's origin on the planet.
    pub home: GeoHome,
    /// Where the home lies in the swarm's shared frame: metres north and east of the swarm's origin (zero for a
    /// lone vehicle). Collisions and separations are measured in that frame.
    pub offset_ne_m: [f64; 2],
    /// Where to write `flight.csv`, `flight.ulg` and `mavlink.tlog` (none: no records).
    pub log_dir: Option<PathBuf>,
    /// A mission to load before the first tick (`--mission`).
    pub mission: Option<Mission>,
    /// A geofence to load before the first tick (a `--mission` plan's `geoFence`; empty: none).
    pub fence: Fence,
    /// Rally points to load before the first tick (a `--mission` plan's `rallyPoints`; empty: none).
    pub rally: Rally,
    /// Arm and start the loaded mission at once (`--auto-start`).
    pub auto_start: bool,
    /// Stop once the vehicle has flown and is disarmed on the ground again (`--exit-on-land`), writing the
    /// mission's metrics. A run stops once every vehicle that asks for this has.
    pub exit_on_land: bool,
    /// The data directory (`--data-dir`), opened and checked (none: nothing is kept).
    pub data: Option<Persisted>,
    /// MAVLink 2 signing: the key and timestamp at start, and where to save them ([`crate::signing`]).
    pub signing: SigningSetup,
}

impl VehicleSpec {
    /// The radius of the vehicle's rotor disc, centre to the tip of the farthest propeller (m): the arm plus half
    /// a propeller as long as the arm (the x500's 10-inch, 0.254 m propellers on its 0.246 m arms).
    pub fn disc_radius_m(&self) -> f64 {
        1.5 * self.vehicle.airframe.airframe.arm_m
    }
}

/// What a run flies and how: its vehicles, and the one pace they all share.
#[derive(Debug, Clone)]
pub struct SitlConfig {
    /// Pace, for every vehicle.
    pub speed: Speed,
    /// The vehicles, each with links of its own.
    pub vehicles: Vec<VehicleSpec>,
    /// A swarm's own records (`--log-dir` of a swarm, whose vehicles write theirs in folders below): its
    /// `metrics.json` and `tracks.png`, every vehicle's track from above. None: no swarm records.
    pub swarm_dir: Option<PathBuf>,
    /// Threads that step the vehicles within a tick (`--sim-threads`; 1: the simulation thread alone). The
    /// vehicles are independent within a tick, so the flight is the same, bit for bit, on any number.
    pub sim_threads: usize,
}

/// A run's sockets, bound: each vehicle's own, or one set every vehicle shares.
#[derive(Debug)]
pub enum Links {
    /// One set per vehicle, in the vehicles' order (PX4's multi-instance ports: vehicle i on 18570+i and
    /// 14580+i).
    PerVehicle(Vec<Vec<BoundLink>>),
    /// One set for every vehicle: each socket carries every vehicle's frames, and a message goes to the vehicle its
    /// `target_system` names (to all for a broadcast).
    Shared(Vec<BoundLink>),
}

/// Why the daemon could not run or did not end cleanly.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// A record file could not be created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
    /// The sockets could not be set up for the hub.
    #[error("links: {0}")]
    Link(io::Error),
    /// The simulation thread could not be started.
    #[error("cannot start the simulation thread: {0}")]
    Thread(io::Error),
    /// The simulation thread panicked.
    #[error("the simulation thread panicked")]
    SimPanicked,
    /// The links given do not match the vehicles.
    #[error("{vehicles} vehicles but links for {links}")]
    Links {
        /// Vehicles configured.
        vehicles: usize,
        /// Link sets given.
        links: usize,
    },
    /// Two vehicles on shared links with one system id: their messages could not be told apart.
    #[error("vehicles {first} and {second} share the links and system id {system_id}")]
    SameSystem {
        /// The first vehicle's index.
        first: usize,
        /// The second's.
        second: usize,
        /// The system id.
        system_id: u8,
    },
    /// Vehicles of one run fly at different control rates: one pacer cannot step them in lockstep.
    #[error("vehicle {index} flies at {hz} Hz, the first at {first_hz} Hz: one run steps every vehicle at one rate")]
    Rates {
        /// The vehicle that differs.
        index: usize,
        /// Its control rate (Hz).
        hz: u32,
        /// The first vehicle's (Hz).
        first_hz: u32,
    },
}

/// What one vehicle of a run did.
#[derive(Debug, Clone)]
pub struct VehicleSummary {
    /// Its system id.
    pub system_id: u8,
    /// Per link (in the order given): name and counters. On shared links the counters are the socket's, for every
    /// vehicle on it.
    pub links: Vec<(String, LinkStats)>,
    /// Messages the simulation produced for a link whose queue was full, per link.
    pub outbound_dropped: Vec<u64>,
    /// What the protocol refused.
    pub protocol: protocol::Counters,
    /// What signing accepted and rejected.
    pub signing: SigningCounters,
    /// With `--exit-on-land`: the mission's metrics (also written to `metrics.json` in the log directory).
    pub mission: Option<MissionMetrics>,
    /// It crashed into another vehicle.
    pub collided: bool,
}

/// How the vehicles of a run kept apart.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SwarmSeparation {
    /// Pairs that came into contact (each crashed both).
    pub collisions: u64,
    /// The smallest distance between two vehicles in the air (m); none if two never flew at once.
    pub min_separation_m: Option<f64>,
    /// The system ids of that pair.
    pub min_separation_pair: Option<(u8, u8)>,
}

/// What a run did, returned after a clean shutdown.
#[derive(Debug, Clone)]
pub struct Summary {
    /// Control ticks stepped (by each vehicle: they are in lockstep).
    pub ticks: u64,
    /// Simulated time reached (s).
    pub sim_time_s: f64,
    /// Wall time the simulation thread ran (s).
    pub wall_s: f64,
    /// Largest lateness of a tick against its deadline (wall s; 0 unpaced).
    pub max_late_s: f64,
    /// Ticks that started more than [`BEHIND_WARN`] late.
    pub late_ticks: u64,
    /// Each socket: its name, its counters and the messages the simulation dropped for it on a full queue, in the
    /// order bound.
    pub links: Vec<(String, LinkStats, u64)>,
    /// Each vehicle, in the order configured.
    pub vehicles: Vec<VehicleSummary>,
    /// Collisions and the closest approach (a lone vehicle: none).
    pub separation: SwarmSeparation,
    /// With a swarm directory: every vehicle's track, from above.
    pub tracks: Vec<Track>,
}

impl Summary {
    /// Simulated seconds per wall-clock second over the run.
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_s > 0.0 { self.sim_time_s / self.wall_s } else { 0.0 }
    }
}

/// What the simulation thread hands back when it stops.
struct SimReport {
    ticks: u64,
    sim_time_s: f64,
    wall_s: f64,
    max_late_s: f64,
    late_ticks: u64,
    /// Per vehicle: the node's report, the messages dropped on a full queue per link, and whether it collided.
    nodes: Vec<(NodeReport, Vec<u64>, bool)>,
    separation: SwarmSeparation,
    tracks: Vec<Track>,
}

/// The streams a link starts with, as PX4 SITL starts its links: the GCS link in PX4's `normal` mode, the API
/// link in `onboard` mode; a `--mavlink` link carries the contract's table.
fn stream_set(role: LinkRole) -> StreamSet {
    match role {
        LinkRole::Gcs => StreamSet::Normal,
        LinkRole::Api => StreamSet::Onboard,
        LinkRole::Custom => StreamSet::Table,
    }
}

/// A vehicle's part of the simulation thread: what it needs to build its node there, and its queues.
struct Member {
    spec: VehicleSpec,
    logs: NodeLogs,
    submitter: Option<persist::Submitter>,
    signing: SimSigning,
    sets: Vec<StreamSet>,
    inbound: Vec<mpsc::Receiver<Inbound>>,
    /// For each of its links, its port on the hub.
    ports: Vec<usize>,
}

/// A vehicle's shell-side state while the run lasts: its files, kept to end them.
struct Shell {
    names: Vec<String>,
    tlog: Option<Arc<Mutex<Tlog>>>,
    log_dir: Option<PathBuf>,
    /// For each of its links, the socket's index.
    sockets: Vec<usize>,
}

/// What [`open_vehicle`] makes of a vehicle before the hub exists.
struct Opened {
    logs: NodeLogs,
    tlog: Option<Arc<Mutex<Tlog>>>,
    signing: SharedSigning,
    inbound_tx: Vec<mpsc::Sender<Inbound>>,
    inbound_rx: Vec<mpsc::Receiver<Inbound>>,
}

/// Runs the daemon on already bound `links` (one set per vehicle, in the vehicles' order) until `shutdown`
/// completes, or until every vehicle that flies with `--exit-on-land` has landed; see [`run_links`].
///
/// # Errors
///
/// As [`run_links`].
pub async fn run(
    config: SitlConfig,
    links: Vec<Vec<BoundLink>>,
    shutdown: impl Future<Output = ()>,
) -> Result<Summary, SitlError> {
    run_links(config, Links::PerVehicle(links), shutdown).await
}

/// Runs the daemon on already bound `links` until `shutdown` completes, or until every vehicle that flies with
/// `--exit-on-land` has landed, then stops cleanly and returns what it did. Must be called inside a tokio runtime
/// (any flavour).
///
/// # Errors
///
/// A record file in a log directory that cannot be created or written, a socket the hub cannot take, links that
/// do not match the vehicles, two vehicles with one system id on shared links, vehicles at different rates, or a
/// panic in the simulation thread.
pub async fn run_links(
    config: SitlConfig,
    links: Links,
    shutdown: impl Future<Output = ()>,
) -> Result<Summary, SitlError> {
    let n = config.vehicles.len();
    let first_hz = config.vehicles.first().map_or(0, |v| v.vehicle.rates.control_hz);
    if let Some((index, v)) = config.vehicles.iter().enumerate().find(|(_, v)| v.vehicle.rates.control_hz != first_hz) {
        return Err(SitlError::Rates { index, hz: v.vehicle.rates.control_hz, first_hz });
    }
    // Each vehicle's link sets, as (socket index) per link, and the sockets with the vehicles on each.
    let (sockets, link_of): (Vec<BoundLink>, Vec<Vec<usize>>) = match links {
        Links::PerVehicle(sets) => {
            if sets.len() != n {
                return Err(SitlError::Links { vehicles: n, links: sets.len() });
            }
            let mut sockets = Vec::new();
            let mut link_of = Vec::with_capacity(n);
            for set in sets {
                link_of.push((sockets.len()..sockets.len() + set.len()).collect());
                sockets.extend(set);
            }
            (sockets, link_of)
        }
        Links::Shared(set) => {
            for (second, v) in config.vehicles.iter().enumerate() {
                if let Some(first) = config.vehicles[..second].iter().position(|w| w.system_id == v.system_id) {
                    return Err(SitlError::SameSystem { first, second, system_id: v.system_id });
                }
            }
            let k = set.len();
            (set, vec![(0..k).collect(); n])
        }
    };
    let names: Vec<String> = sockets.iter().map(|l| l.spec().name.clone()).collect();

    let mut opened = Vec::with_capacity(n);
    for (spec, links) in config.vehicles.iter().zip(&link_of) {
        opened.push(open_vehicle(spec, links.len(), n > 1)?);
    }
    // The hub's endpoints: each socket with its vehicles' ports, in vehicle order.
    let roles: Vec<LinkRole> = sockets.iter().map(|l| l.spec().role).collect();
    let mut endpoints: Vec<Endpoint> = sockets.into_iter().map(|link| Endpoint { link, ports: Vec::new() }).collect();
    // (socket, position on it) of each vehicle's links.
    let mut placed: Vec<Vec<(usize, usize)>> = Vec::with_capacity(n);
    for (v, (spec, o)) in config.vehicles.iter().zip(&mut opened).enumerate() {
        let mut at = Vec::with_capacity(link_of[v].len());
        for (id, &socket) in link_of[v].iter().enumerate() {
            let e = &mut endpoints[socket];
            at.push((socket, e.ports.len()));
            e.ports.push(PortSpec {
                system_id: spec.system_id,
                link: id,
                signing: Some(o.signing.clone()),
                tlog: o.tlog.clone(),
                inbound: o.inbound_tx[id].clone(),
            });
        }
        placed.push(at);
    }
    let (hub, sender) = Hub::start(endpoints).map_err(SitlError::Link)?;

    // One persistence thread for every vehicle with a data directory.
    let dirs: Vec<(usize, Arc<persist::DataDir>)> = (config.vehicles.iter().enumerate())
        .filter_map(|(v, s)| s.data.as_ref().map(|d| (v, Arc::clone(&d.dir))))
        .collect();
    let writer = if dirs.is_empty() {
        None
    } else {
        Some(
            persist::Writer::spawn_many(dirs.iter().map(|(_, d)| Arc::clone(d)).collect())
                .map_err(SitlError::Thread)?,
        )
    };
    let mut submitters: Vec<Option<persist::Submitter>> = vec![None; n];
    if let Some(w) = &writer {
        for (k, (v, _)) in dirs.iter().enumerate() {
            submitters[*v] = Some(w.submitter_for(k));
        }
    }

    let mut members = Vec::with_capacity(n);
    let mut shells = Vec::with_capacity(n);
    for (v, (spec, o)) in config.vehicles.iter().zip(opened).enumerate() {
        let submitter = submitters[v].take();
        // Without a store of its own the signing state is kept in the data directory, through the writer thread,
        // so that saving the timestamp never holds up a tick.
        let store =
            spec.signing.store.clone().or_else(|| {
                submitter.clone().map(|s| signing::store_handle(Box::new(s) as Box<dyn signing::KeyStore>))
            });
        let signing = SimSigning::new(o.signing, store, link_of[v].len());
        let sets = link_of[v].iter().map(|&s| stream_set(roles[s])).collect();
        let ports = placed[v].iter().map(|&(e, k)| hub.port(e, k).expect("every port was placed")).collect();
        members.push(Member {
            spec: spec.clone(),
            logs: o.logs,
            submitter,
            signing,
            sets,
            inbound: o.inbound_rx,
            ports,
        });
        shells.push(Shell {
            names: link_of[v].iter().map(|&s| names[s].clone()).collect(),
            tlog: o.tlog,
            log_dir: spec.log_dir.clone(),
            sockets: link_of[v].clone(),
        });
    }

    let stop = Arc::new(AtomicBool::new(false));
    let (done_tx, done_rx) = oneshot::channel();
    let control_dt = config.vehicles.first().map_or(1e-3, |v| v.vehicle.rates.control_dt());
    let speed = config.speed;
    let tracked = config.swarm_dir.is_some();
    let threads = config.sim_threads.clamp(1, n.max(1));
    let sim = {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("sim".into())
            .spawn(move || {
                let report = sim_loop(members, sender, control_dt, speed, tracked, threads, &stop);
                let _ = done_tx.send(report);
            })
            .map_err(SitlError::Thread)?
    };
    tracing::info!(speed = %config.speed, vehicles = n, "simulation running");

    let mut done_rx = done_rx;
    let early = tokio::select! {
        () = shutdown => None,
        r = &mut done_rx => Some(r),
    };
    stop.store(true, Ordering::Relaxed);
    sim.thread().unpark();
    let report = match early {
        Some(r) => r,
        None => done_rx.await,
    };
    let joined = sim.join();
    let persisted = writer.map(persist::Writer::finish_many);
    // The simulation thread dropped its sender: the writer sends what is queued and stops, the reader with it.
    let link_stats = tokio::task::spawn_blocking(move || hub.finish()).await.unwrap_or_default();
    let report = match (report, joined) {
        (Ok(r), Ok(())) => r,
        _ => return Err(SitlError::SimPanicked),
    };
    let mut persisted: Vec<Option<persist::writer::WriterReport>> =
        persisted.map(|r| r.into_iter().map(Some).collect()).unwrap_or_default();
    let mut reports: Vec<Option<persist::writer::WriterReport>> = (0..n).map(|_| None).collect();
    for (k, (v, _)) in dirs.iter().enumerate() {
        reports[*v] = persisted.get_mut(k).and_then(Option::take);
    }
    // What the simulation dropped on a full queue, per socket (its vehicles' links on it).
    let mut socket_drops = vec![0u64; names.len()];
    for (v, (_, dropped, _)) in report.nodes.iter().enumerate() {
        for (&socket, d) in link_of[v].iter().zip(dropped) {
            socket_drops[socket] += d;
        }
    }
    let links: Vec<(String, LinkStats, u64)> =
        (names.into_iter().zip(link_stats.iter().cloned()).zip(socket_drops)).map(|((n, s), d)| (n, s, d)).collect();

    let mut vehicles = Vec::with_capacity(n);
    let mut first_err = None;
    for ((shell, persisted), ((node, dropped, collided), spec)) in
        shells.into_iter().zip(reports).zip(report.nodes.into_iter().zip(&config.vehicles))
    {
        match finish_vehicle(shell, persisted, node, dropped, spec, &link_stats) {
            Ok(v) => vehicles.push(VehicleSummary { collided, ..v }),
            Err(e) => first_err = first_err.or(Some(e)),
        }
    }
    if let Some(e) = first_err {
        return Err(e);
    }
    let summary = Summary {
        ticks: report.ticks,
        sim_time_s: report.sim_time_s,
        wall_s: report.wall_s,
        max_late_s: report.max_late_s,
        late_ticks: report.late_ticks,
        links,
        vehicles,
        separation: report.separation,
        tracks: report.tracks,
    };
    log_summary(&summary);
    if let Some(dir) = &config.swarm_dir {
        write_swarm_records(dir, &summary)?;
    }
    Ok(summary)
}

/// A swarm's `metrics.json` (the fleet's missions, collisions, closest approach, pace) and `tracks.png`.
///
/// # Errors
///
/// A file that cannot be written.
fn write_swarm_records(dir: &Path, s: &Summary) -> Result<(), SitlError> {
    fs::create_dir_all(dir).map_err(|source| SitlError::Io { path: dir.to_path_buf(), source })?;
    let judged: Vec<_> = s.vehicles.iter().filter_map(|v| v.mission.as_ref().map(|m| (v.system_id, m))).collect();
    let sep = s.separation;
    let metrics = serde_json::json!({
        "vehicles": s.vehicles.len(),
        "missions": judged.len(),
        "completed": judged.iter().filter(|(_, m)| m.completed).count(),
        "incomplete": judged.iter().filter(|(_, m)| !m.completed).map(|(id, _)| id).collect::<Vec<_>>(),
        "collided": s.vehicles.iter().filter(|v| v.collided).map(|v| v.system_id).collect::<Vec<_>>(),
        "collisions": sep.collisions,
        "min_separation_m": sep.min_separation_m,
        "min_separation_pair": sep.min_separation_pair,
        "real_time_factor": s.real_time_factor(),
        "sim_time_s": s.sim_time_s,
        "wall_time_s": s.wall_s,
        "ticks": s.ticks,
        "late_ticks": s.late_ticks,
        "max_late_s": s.max_late_s,
    });
    write_json(&dir.join("metrics.json"), &metrics)?;
    let path = dir.join("tracks.png");
    let title = format!(
        "{} vehicles, {:.0} s: {}, closest approach {}",
        s.vehicles.len(),
        s.sim_time_s,
        collisions_text(sep.collisions),
        sep.min_separation_m.map_or("-".into(), |d| format!("{d:.2} m"))
    );
    if let Err(e) = swarm_plot::tracks(&path, &title, &s.tracks) {
        tracing::warn!("{e}");
    }
    Ok(())
}

/// Opens a vehicle's record files (a swarm's `flight.csv` formatted on the simulation thread) and makes its
/// signing state and inbound queues, one per link.
fn open_vehicle(spec: &VehicleSpec, links: usize, swarm: bool) -> Result<Opened, SitlError> {
    let io_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SitlError::Io { path, source }
    };
    let (logs, tlog) = match &spec.log_dir {
        Some(dir) => {
            fs::create_dir_all(dir).map_err(io_err(dir))?;
            let csv_path = dir.join("flight.csv");
            let csv = if swarm {
                inline_csv(&csv_path)
            } else {
                fs::File::create(&csv_path).and_then(CsvLogger::new).map(CsvSink::Threaded)
            };
            let csv = csv.map_err(io_err(&csv_path))?;
            let ulog_path = dir.join("flight.ulg");
            let ulog = fs::File::create(&ulog_path).map_err(io_err(&ulog_path))?;
            let tlog_path = dir.join("mavlink.tlog");
            let tlog = Tlog::create(&tlog_path).map_err(io_err(&tlog_path))?;
            (NodeLogs { csv: Some(csv), ulog: Some(ulog) }, Some(Arc::new(Mutex::new(tlog))))
        }
        None => (NodeLogs::default(), None),
    };
    let now = signing::timestamp_of_unix_us(link::unix_time_us());
    let signing = SigningState::shared(spec.signing.key, spec.signing.timestamp, now);
    let (inbound_tx, inbound_rx) = (0..links).map(|_| mpsc::channel(INBOUND_QUEUE)).unzip();
    Ok(Opened { logs, tlog, signing, inbound_tx, inbound_rx })
}

/// Opens a swarm vehicle's `flight.csv` to be formatted on the simulation thread (no thread of its own).
///
/// # Errors
///
/// The file cannot be created or its header written.
pub fn inline_csv(path: &Path) -> io::Result<CsvSink> {
    let file = fs::File::create(path)?;
    CsvWriter::new(io::BufWriter::new(file)).map(CsvSink::Inline)
}

/// Ends a vehicle once the simulation thread has: its `.tlog` is flushed, what a file could not take is reported,
/// and `metrics.json` is written.
fn finish_vehicle(
    shell: Shell,
    persisted: Option<persist::writer::WriterReport>,
    report: NodeReport,
    dropped: Vec<u64>,
    spec: &VehicleSpec,
    sockets: &[LinkStats],
) -> Result<VehicleSummary, SitlError> {
    let links = shell
        .names
        .into_iter()
        .zip(&shell.sockets)
        .map(|(name, &s)| (name, sockets.get(s).cloned().unwrap_or_default()))
        .collect();
    let tlog_result = shell.tlog.map(|t| t.lock().unwrap_or_else(|p| p.into_inner()).flush());
    if let Some(r) = persisted {
        persist::writer::log_report(&r);
        if let Some((path, source)) = r.errors.into_iter().next() {
            return Err(SitlError::Io { path, source });
        }
    }
    let dir = shell.log_dir.as_deref();
    if let (Some(Err(source)), Some(dir)) = (report.csv, dir) {
        return Err(SitlError::Io { path: dir.join("flight.csv"), source });
    }
    if let (Some(Err(source)), Some(dir)) = (report.ulog, dir) {
        return Err(SitlError::Io { path: dir.join("flight.ulg"), source });
    }
    if let (Some(Err(source)), Some(dir)) = (tlog_result, dir) {
        return Err(SitlError::Io { path: dir.join("mavlink.tlog"), source });
    }
    if let (Some(m), Some(dir)) = (&report.mission, dir) {
        write_json(&dir.join("metrics.json"), m)?;
    }
    Ok(VehicleSummary {
        system_id: spec.system_id,
        links,
        outbound_dropped: dropped,
        protocol: report.protocol,
        signing: report.signing,
        mission: report.mission,
        collided: false,
    })
}

/// "1 collision", "0 collisions", "3 collisions": how the swarm's summary line and figure count them.
pub fn collisions_text(n: u64) -> String {
    if n == 1 { "1 collision".into() } else { format!("{n} collisions") }
}

/// Writes `value` as pretty JSON to `path`, through a temporary file renamed over it.
///
/// # Errors
///
/// The file cannot be written or renamed.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), SitlError> {
    let tmp = path.with_file_name(format!(".{}.partial", path.file_name().and_then(|f| f.to_str()).unwrap_or("json")));
    let mut text = serde_json::to_string_pretty(value).expect("metrics serialise");
    text.push('\n');
    fs::write(&tmp, text)
        .and_then(|()| fs::rename(&tmp, path))
        .map_err(|source| SitlError::Io { path: path.to_path_buf(), source })
}

fn log_summary(s: &Summary) {
    tracing::info!(
        "stopped after {:.3} s simulated in {:.3} s wall ({:.2}x real time, {} ticks; worst start {:.2} ms after \
         its deadline, {} ticks more than {} ms late)",
        s.sim_time_s,
        s.wall_s,
        s.real_time_factor(),
        s.ticks,
        s.max_late_s * 1e3,
        s.late_ticks,
        BEHIND_WARN.as_millis()
    );
    for (name, stats, dropped) in &s.links {
        tracing::info!("link {name}: {stats}; {dropped} dropped on a full queue");
    }
    let swarm = s.vehicles.len() > 1;
    if swarm {
        let sep = s.separation;
        tracing::info!(
            "swarm of {}: {}, minimum separation {}",
            s.vehicles.len(),
            collisions_text(sep.collisions),
            sep.min_separation_m.map_or("- (never two in the air)".into(), |d| format!("{d:.2} m"))
        );
    }
    for v in &s.vehicles {
        let who = if swarm { format!("vehicle {}: ", v.system_id) } else { String::new() };
        let dropped: u64 = v.outbound_dropped.iter().sum();
        let p = v.protocol;
        let g = v.signing;
        // A swarm says only what went wrong for a vehicle; a lone vehicle says everything.
        let quiet = swarm
            && dropped == 0
            && p.unhandled == 0
            && p.commands_refused == 0
            && p.setpoints_refused == 0
            && g.rejected() == 0;
        if quiet {
            continue;
        }
        if swarm {
            tracing::info!("{who}{dropped} messages dropped on a full queue");
        }
        tracing::info!(
            "{who}protocol: {} not for us, {} unhandled, {} commands refused, {} setpoints refused",
            p.not_for_us,
            p.unhandled,
            p.commands_refused,
            p.setpoints_refused
        );
        tracing::info!(
            "{who}signing: {} signed frames accepted; rejected {}: {} unsigned, {} bad signature, {} replay, {} too \
             old, {} future, {} with the stream table full; SETUP_SIGNING {} accepted, {} refused",
            g.signed,
            g.rejected(),
            g.unsigned,
            g.bad_signature,
            g.replay,
            g.too_old,
            g.future,
            g.streams_full,
            g.setup_accepted,
            g.setup_refused
        );
    }
}

/// A node on the simulation thread, with its links' queues.
struct Running {
    node: Node,
    inbound: Vec<mpsc::Receiver<Inbound>>,
    /// For each of its links, its port on the hub.
    ports: Vec<usize>,
    dropped: Vec<u64>,
    /// Which link's queue is read next.
    turn: usize,
    /// The hub has queued a message for one of its links since its last tick ([`HubSender::take_arrivals`]).
    arrived: bool,
    /// The node stops the run when it is done (`--exit-on-land`).
    exits: bool,
    /// Its home in the swarm's frame (NWU, m) and its rotor disc's radius (m).
    offset: Vector3<f64>,
    radius_m: f64,
    collided: bool,
    /// The messages of its tick, tagged with its link.
    out: Vec<(LinkId, MavMessage)>,
}

impl Running {
    /// One tick: the messages that came in, handled in turn across its links, then the node's step.
    fn step(&mut self, now: Now) {
        if std::mem::take(&mut self.arrived) {
            while let Some(m) = next_inbound(&mut self.inbound, &mut self.turn) {
                self.node.handle(&m, now, &mut self.out);
            }
        }
        self.node.tick(now, &mut self.out);
    }
}

/// The simulation thread's loop: one control tick of every node per iteration until `stop`, or until every node
/// that exits on landing is done; then the swarm's separation check.
fn sim_loop(
    members: Vec<Member>,
    sender: HubSender,
    control_dt: f64,
    speed: Speed,
    tracked: bool,
    threads: usize,
    stop: &AtomicBool,
) -> SimReport {
    let mut nodes: Vec<Running> = members
        .into_iter()
        .map(|m| {
            let exits = m.spec.exit_on_land;
            let [n, e] = m.spec.offset_ne_m;
            let radius_m = m.spec.disc_radius_m();
            let node = Node::new(&m.spec, &m.sets, m.logs, m.submitter, m.signing);
            let dropped = vec![0; m.ports.len()];
            Running {
                node,
                inbound: m.inbound,
                ports: m.ports,
                dropped,
                turn: 0,
                arrived: false,
                exits,
                offset: Vector3::new(n, -e, 0.0),
                radius_m,
                collided: false,
                out: Vec::new(),
            }
        })
        .collect();
    // More than one thread: the vehicles of a tick are stepped on a pool, the simulation thread waiting for them.
    let pool = (threads > 1)
        .then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("sim{i}"))
                .build()
                .map_err(|e| tracing::warn!("cannot start {threads} simulation threads ({e}); stepping on one"))
                .ok()
        })
        .flatten();
    // Which (vehicle, link) each port is, for the drops the sender reports and the arrivals the reader rings.
    let owners: std::collections::HashMap<usize, (usize, usize)> = (nodes.iter().enumerate())
        .flat_map(|(v, r)| r.ports.iter().enumerate().map(move |(l, &p)| (p, (v, l))))
        .collect();
    let swarm = nodes.len() > 1;
    let any_exits = nodes.iter().any(|n| n.exits);
    let mut separation = Separation::new();
    let mut bodies: Vec<Body> = Vec::with_capacity(nodes.len());
    let mut hits = Vec::new();
    let mut pacer = Pacer::new(control_dt, speed);
    let mut k: u64 = 0;
    let mut rate = RateReport::new(true);
    // Tracks at 10 Hz of simulated time (thinned as they grow).
    let mut sampler = Sampler::new((0.1 / control_dt).round().max(1.0) as u64);
    let mut tracks: Vec<Track> = if tracked {
        nodes.iter().map(|r| Track { system_id: r.node.system_id(), ..Track::default() }).collect()
    } else {
        Vec::new()
    };
    while !stop.load(Ordering::Relaxed) {
        pacer.wait(k, k as f64 * control_dt, stop);
        let now = Now { wall_us: pacer.wall_us(), unix_us: link::unix_time_us() };
        let mut batch: Batch = Vec::new();
        sender.take_arrivals(|port| {
            if let Some(&(v, _)) = owners.get(&port) {
                nodes[v].arrived = true;
            }
        });
        match &pool {
            Some(p) => p.install(|| nodes.par_iter_mut().for_each(|r| r.step(now))),
            None => nodes.iter_mut().for_each(|r| r.step(now)),
        }
        // The tick's messages in vehicle order, however the vehicles were stepped.
        for r in &mut nodes {
            for (link, msg) in r.out.drain(..) {
                match r.ports.get(link) {
                    Some(&port) => batch.push((port, msg)),
                    None => tracing::warn!("protocol produced a message for link {link}, which does not exist"),
                }
            }
        }
        sender.send(batch, |port| {
            if let Some(&(v, l)) = owners.get(&port) {
                nodes[v].dropped[l] += 1;
            }
        });
        if swarm {
            bodies.clear();
            bodies.extend(nodes.iter().map(|r| {
                let v = r.node.vehicle();
                Body {
                    position: r.offset + v.sim().state().position,
                    radius_m: r.radius_m,
                    airborne: v.landed() != LandedState::OnGround,
                }
            }));
            separation.check(&bodies, &mut hits);
            if tracked && sampler.due() {
                let at = bodies.iter().map(|b| [-b.position.y as f32, b.position.x as f32]);
                sampler.push(&mut tracks, at);
            }
            for (i, j) in hits.drain(..) {
                let (si, sj) = (nodes[i].node.system_id(), nodes[j].node.system_id());
                tracing::warn!("vehicles {si} and {sj} collided at t = {:.3} s", k as f64 * control_dt);
                nodes[i].node.collide(sj);
                nodes[j].node.collide(si);
                nodes[i].collided = true;
                nodes[j].collided = true;
            }
        }
        k += 1;
        rate.tick(k, control_dt, &pacer);
        if any_exits && nodes.iter().filter(|n| n.exits).all(|n| n.node.done()) {
            stop.store(true, Ordering::Relaxed);
        }
    }
    // The writer sends what is queued and stops.
    drop(sender);
    let wall_s = pacer.wall_s();
    let (ticks, sim_time_s) =
        nodes.first().map_or((k, k as f64 * control_dt), |n| (n.node.vehicle().ticks(), n.node.vehicle().time_s()));
    let now = Now { wall_us: pacer.wall_us(), unix_us: link::unix_time_us() };
    let ids: Vec<u8> = nodes.iter().map(|r| r.node.system_id()).collect();
    let separation = SwarmSeparation {
        collisions: separation.collisions(),
        min_separation_m: separation.min_separation().map(|m| m.0),
        min_separation_pair: separation.min_separation().map(|(_, i, j)| (ids[i], ids[j])),
    };
    let real_time_factor = if wall_s > 0.0 { sim_time_s / wall_s } else { 0.0 };
    let collided: Vec<bool> = nodes.iter().map(|r| r.collided).collect();
    SimReport {
        ticks,
        sim_time_s,
        wall_s,
        max_late_s: pacer.max_late().as_secs_f64(),
        late_ticks: pacer.late_ticks(),
        nodes: nodes
            .into_iter()
            .map(|r| (r.node.finish(wall_s, now, real_time_factor), r.dropped, r.collided))
            .collect(),
        separation,
        tracks: tracks.into_iter().zip(&collided).map(|(t, &c)| Track { collided: c, ..t }).collect(),
    }
}

/// A line on stderr every [`RATE_REPORT`] (wall time): simulated time, the real-time factor since the last line,
/// and the ticks that started late.
struct RateReport {
    on: bool,
    last: Instant,
    last_k: u64,
}

impl RateReport {
    fn new(on: bool) -> RateReport {
        RateReport { on, last: Instant::now(), last_k: 0 }
    }

    fn tick(&mut self, k: u64, control_dt: f64, pacer: &Pacer) {
        // The clock is read once every 64 ticks.
        if !self.on || !k.is_multiple_of(64) {
            return;
        }
        let wall = self.last.elapsed();
        if wall < RATE_REPORT {
            return;
        }
        let sim = (k - self.last_k) as f64 * control_dt;
        tracing::info!(
            "t = {:.1} s simulated: {:.2}x real time over the last {:.0} s; {} ticks late so far",
            k as f64 * control_dt,
            sim / wall.as_secs_f64(),
            wall.as_secs_f64(),
            pacer.late_ticks()
        );
        self.last = Instant::now();
        self.last_k = k;
    }
}

/// The next message from the links' queues, one link after the other in turn, so that a busy link cannot hold
/// back the others' messages within a tick.
fn next_inbound(queues: &mut [mpsc::Receiver<Inbound>], turn: &mut usize) -> Option<Inbound> {
    if queues.is_empty() {
        return None;
    }
    for _ in 0..queues.len() {
        let i = *turn % queues.len();
        *turn = turn.wrapping_add(1);
        if let Ok(m) = queues[i].try_recv() {
            return Some(m);
        }
    }
    None
}

#[cfg(test)]
mod tests;
