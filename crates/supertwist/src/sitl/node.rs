//! [`Node`]: one MAVLink vehicle as an owned value — a [`Vehicle`] (a [`crate::sim::Sim`] under the autopilot), its
//! [`Protocol`] state (streams, parameter, mission and file transfers), its signing, its logs and its verdict.
//!
//! A node knows no clock and no socket: messages are handed in ([`Node::handle`]), each control tick is stepped
//! ([`Node::tick`]) and the messages it produces are taken out of `out`, tagged with the node's link they are for.
//! The wall clock comes in as an argument ([`Now`]) for what runs on it (the mission protocol's timeouts, signing
//! timestamps). The `sitl` shell paces nodes against the wall clock and moves their messages to and from UDP; a test
//! steps one by hand.

use std::fs;
use std::io;

use mavlink::dialects::common::MavMessage;

use super::VehicleSpec;
use crate::autopilot::{LandedState, Vehicle};
use crate::link::{Inbound, Received};
use crate::log_dir::LogDir;
use crate::persist::{self, Submitter};
use crate::protocol::telemetry::StreamSet;
use crate::protocol::{self, LinkId, Protocol};
use crate::report::csv::{CsvLogger, CsvWriter};
use crate::report::ulog_topics::{FlightLog, LogVehicle, Status};
use crate::score::metrics::MetricsAccumulator;
use crate::score::mission::{MissionAccumulator, MissionMetrics};
use crate::signing::{self, SigningCounters, SimSigning};
use crate::sim::Record;

/// The wall clock, as a node is told it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Now {
    /// Wall time since the run started (µs): the mission protocol's timeouts run on it, since at `--speed max`
    /// simulated time outruns any ground station.
    pub wall_us: u64,
    /// Wall time since the Unix epoch (µs): MAVLink 2 signing's timestamps.
    pub unix_us: u64,
}

/// Where a node's `flight.csv` rows go.
pub enum CsvSink {
    /// Formatted on a logging thread of its own ([`CsvLogger`]): a lone vehicle's.
    Threaded(CsvLogger<fs::File>),
    /// Formatted on the simulation thread, buffered: a swarm's vehicles', none of which owns a thread.
    Inline(CsvWriter<io::BufWriter<fs::File>>),
}

impl CsvSink {
    fn write(&mut self, r: &Record) -> io::Result<()> {
        match self {
            CsvSink::Threaded(w) => w.write(r),
            CsvSink::Inline(w) => w.write(r),
        }
    }

    fn finish(self) -> io::Result<()> {
        match self {
            CsvSink::Threaded(w) => w.finish().map(|_| ()),
            CsvSink::Inline(w) => w.finish().map(|_| ()),
        }
    }
}

/// A node's record files, opened by the shell: `flight.csv`, and `flight.ulg` (the log starts once the vehicle
/// exists).
#[derive(Default)]
pub struct NodeLogs {
    /// `flight.csv`'s writer.
    pub csv: Option<CsvSink>,
    /// `flight.ulg`, opened.
    pub ulog: Option<fs::File>,
}

/// What a node hands back when it stops.
#[derive(Debug)]
pub struct NodeReport {
    /// Control ticks stepped.
    pub ticks: u64,
    /// Simulated time reached (s).
    pub sim_time_s: f64,
    /// What the protocol refused.
    pub protocol: protocol::Counters,
    /// What signing accepted and rejected.
    pub signing: SigningCounters,
    /// `flight.csv`: written whole, or the error that stopped it (`None`: not written).
    pub csv: Option<io::Result<()>>,
    /// `flight.ulg`: written whole, or the error that stopped it (`None`: not written).
    pub ulog: Option<io::Result<()>>,
    /// With `--exit-on-land`: the mission's metrics.
    pub mission: Option<MissionMetrics>,
}

/// With `--exit-on-land`: the mission's metrics, the flight's against its reference, and whether it has flown.
struct Verdict {
    mission: MissionAccumulator,
    flight: MetricsAccumulator,
    flew: bool,
}

/// One MAVLink vehicle: its autopilot and physics, its protocol, signing and logs.
pub struct Node {
    system_id: u8,
    /// The controller the node started with: what the mission's metrics name.
    controller: crate::control::ControllerKind,
    vehicle: Vehicle,
    protocol: Protocol,
    signing: SimSigning,
    /// With a data directory: what changed, handed to the persistence thread.
    tracker: Option<persist::writer::Tracker>,
    csv: Option<CsvSink>,
    csv_error: Option<io::Error>,
    ulog: Option<FlightLog<fs::File>>,
    ulog_error: Option<io::Error>,
    verdict: Option<Verdict>,
    /// A message was handled since the last tick (it may have changed parameters, which the ULog records).
    heard: bool,
    /// The mission is over (`--exit-on-land`): the node asks to stop.
    done: bool,
}

impl Node {
    /// The vehicle `spec` describes, ready for its first tick: the stored state of its data directory applied (with
    /// `submitter`, the persistence thread's), its mission, fence and rally loaded, started with `--auto-start`.
    /// `links` are the stream sets its links start with, in link order; `signing` is its signing state, shared with
    /// its links.
    pub fn new(
        spec: &VehicleSpec,
        links: &[StreamSet],
        logs: NodeLogs,
        submitter: Option<Submitter>,
        signing: SimSigning,
    ) -> Node {
        let mut vehicle = Vehicle::new(spec.vehicle.clone());
        vehicle.set_geo_origin(spec.home);
        // The parameters' defaults, before the data directory's values replace them.
        let metadata = protocol::Metadata::new(&vehicle.airframe().airframe.name, vehicle.params(), true);
        let tracker = spec.data.as_ref().zip(submitter).map(|(d, s)| persist::writer::restore(&mut vehicle, d, s));
        let mut protocol = Protocol::new(spec.system_id, links.len(), spec.home);
        protocol.set_metadata(metadata);
        if let Some(dir) = &spec.log_dir {
            let written = ["flight.ulg", "flight.csv", "mavlink.tlog"].map(|f| dir.join(f));
            match LogDir::new(dir, &written) {
                Ok(d) => protocol.set_file_store(Box::new(d)),
                Err(e) => tracing::warn!("{}: {e}; no logs are served", dir.display()),
            }
        }
        for (link, set) in links.iter().enumerate() {
            protocol.set_stream_set(link, *set);
        }
        if let Some(m) = &spec.mission {
            match vehicle.set_mission(m.clone()) {
                Ok(()) => tracing::info!("mission loaded: {} items", m.len()),
                Err(e) => tracing::error!("mission refused: {e}"),
            }
        }
        // With a data directory, a plan without a fence or rally points keeps the stored ones.
        if (spec.data.is_none() || !spec.fence.is_empty())
            && let Err(e) = vehicle.set_fence(spec.fence.clone())
        {
            tracing::error!("geofence refused: {e}");
        }
        if spec.data.is_none() || !spec.rally.is_empty() {
            vehicle.set_rally(spec.rally.clone());
        }
        if spec.auto_start {
            let started = vehicle.start_mission(None).and_then(|()| vehicle.arm(false));
            match started {
                Ok(()) => tracing::info!("mission started"),
                Err(e) => tracing::error!("mission not started: {e}"),
            }
        }
        let mut ulog_error = None;
        let ulog = logs.ulog.and_then(|file| {
            let v = LogVehicle {
                system_id: spec.system_id,
                thrust_max: vehicle.airframe().airframe.thrust_max(),
                omega_max: vehicle.telemetry().omega_max,
                geo: spec.home,
                params: vehicle.params(),
            };
            FlightLog::new(file, &v).map_err(|e| ulog_failed(&mut ulog_error, e)).ok()
        });
        let verdict = spec.exit_on_land.then(|| Verdict {
            mission: MissionAccumulator::for_vehicle(&vehicle),
            flight: MetricsAccumulator::new(0.0, vehicle.control_dt()),
            flew: false,
        });
        Node {
            system_id: spec.system_id,
            controller: spec.vehicle.controller,
            vehicle,
            protocol,
            signing,
            tracker,
            csv: logs.csv,
            csv_error: None,
            ulog,
            ulog_error,
            verdict,
            heard: false,
            done: false,
        }
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// Our MAVLink system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// The mission is over and the node asks to stop (`--exit-on-land`).
    pub fn done(&self) -> bool {
        self.done
    }

    /// Crashes the vehicle: it collided with the vehicle of system id `other` (a critical failure, said as a
    /// STATUSTEXT at the next tick, unless it had crashed already).
    pub fn collide(&mut self, other: u8) {
        self.vehicle.collide(other);
    }

    /// Handles one message from one of the node's links; answers go to `out`.
    pub fn handle(&mut self, m: &Inbound, now: Now, out: &mut Vec<(LinkId, MavMessage)>) {
        self.heard = true;
        match &m.message {
            // SETUP_SIGNING needs the vehicle's arming state: it is answered here, not by the protocol.
            Received::Message(MavMessage::SETUP_SIGNING(d)) => {
                let stamp = signing::timestamp_of_unix_us(now.unix_us);
                let armed = self.vehicle.telemetry().armed;
                self.signing.handle_setup(d, self.system_id, m.signed, armed, stamp, now.wall_us, out);
            }
            Received::Message(msg) => self.protocol.handle(&mut self.vehicle, m.link, &m.header, msg, now.wall_us, out),
            Received::Undecodable { message_id, payload } => {
                let raw = (*message_id, payload.as_slice());
                self.protocol.handle_undecodable(&mut self.vehicle, m.link, &m.header, raw, now.wall_us, out)
            }
        }
    }

    /// One control tick: what the messages changed is handed on to be kept, the vehicle steps, the tick is logged
    /// and judged, and the protocol's and signing's messages of the tick go to `out`.
    pub fn tick(&mut self, now: Now, out: &mut Vec<(LinkId, MavMessage)>) {
        if let Some(t) = self.tracker.as_mut() {
            t.observe(&self.vehicle);
        }
        // A message may have changed parameters: PX4's logger writes a change as it happens.
        if std::mem::take(&mut self.heard)
            && let Some(w) = self.ulog.as_mut()
            && let Err(e) = w.params_changed(self.vehicle.params())
        {
            self.ulog = None;
            ulog_failed(&mut self.ulog_error, e);
        }
        let tick_us = self.vehicle.time_us();
        let logging = self.csv.is_some() || self.ulog.is_some() || self.verdict.is_some();
        let before = logging.then(|| self.vehicle.telemetry());
        self.vehicle.step();
        if let Some(b) = before {
            self.record(&b);
        }
        self.protocol.tick(&mut self.vehicle, now.wall_us, out);
        self.signing.tick(now.wall_us, out);
        if let Some(w) = self.ulog.as_mut()
            && let Err(e) = log_statustexts(w, tick_us, out)
        {
            self.ulog = None;
            ulog_failed(&mut self.ulog_error, e);
        }
    }

    /// The tick just stepped, from the telemetry `before` it: a row of `flight.csv` and `flight.ulg`, and the
    /// verdict's judgement.
    fn record(&mut self, before: &crate::autopilot::Telemetry) {
        let after = self.vehicle.telemetry();
        let rec = Record {
            t: before.t,
            state: before.truth,
            estimate: before.state,
            reference: after.reference,
            output: after.output,
        };
        if let Some(w) = self.csv.as_mut()
            && self.csv_error.is_none()
            && let Err(e) = w.write(&rec)
        {
            tracing::error!("flight.csv: {e}; no more rows are written");
            self.csv_error = Some(e);
        }
        if let Some(w) = self.ulog.as_mut()
            && let Err(e) = w.write(&rec, Status::of(&after))
        {
            self.ulog = None;
            ulog_failed(&mut self.ulog_error, e);
        }
        if let Some(v) = self.verdict.as_mut() {
            v.flight.push(&rec);
            v.mission.push(&after, self.vehicle.mission_finished());
            v.flew |= after.landed == LandedState::InAir;
            let down = v.flew && !after.armed && after.landed == LandedState::OnGround;
            if (v.mission.ended() || down) && !self.done {
                tracing::info!("landed and disarmed at t = {:.3} s: stopping (--exit-on-land)", after.t);
                self.done = true;
            }
        }
    }

    /// Stops the node: flushes its logs and returns what it did. `wall_s` is how long it ran; `now` the wall clock;
    /// `real_time_factor` the run's simulated seconds per wall second, for the mission's metrics.
    pub fn finish(mut self, wall_s: f64, now: Now, real_time_factor: f64) -> NodeReport {
        let mission = self.verdict.map(|v| {
            let substeps = u64::from(self.vehicle.sim().rates().substeps());
            let airframe = &self.vehicle.airframe().airframe.name;
            let f = v.flight.finish(
                self.controller.name(),
                airframe,
                "sitl",
                self.vehicle.ticks() * substeps,
                None,
                wall_s,
            );
            let mut m = v.mission.finish(f, self.vehicle.mission_reached());
            m.real_time_factor = Some(real_time_factor);
            m
        });
        let csv = self.csv.map(|w| match self.csv_error {
            Some(e) => Err(e),
            None => w.finish(),
        });
        let ulog = match (self.ulog, self.ulog_error) {
            (_, Some(e)) => Some(Err(e)),
            (Some(w), None) => Some(w.finish().map(|_| ())),
            (None, None) => None,
        };
        NodeReport {
            ticks: self.vehicle.ticks(),
            sim_time_s: self.vehicle.time_s(),
            protocol: self.protocol.counters(),
            signing: self.signing.finish(now.wall_us),
            csv,
            ulog,
            mission,
        }
    }
}

/// Notes the error that stopped `flight.ulg`.
fn ulog_failed(error: &mut Option<io::Error>, e: io::Error) {
    tracing::error!("flight.ulg: {e}; nothing more is written");
    *error = Some(e);
}

/// Logs each STATUSTEXT among `out` (this tick's messages) as a logged string at `t_us`, once, a long text's chunks
/// joined: an event goes to every link, and the same text to two links in one tick is one event.
pub(super) fn log_statustexts<W: io::Write>(
    log: &mut FlightLog<W>,
    t_us: u64,
    out: &[(LinkId, MavMessage)],
) -> io::Result<()> {
    let mut seen: Vec<(u8, String)> = Vec::new();
    for (severity, text) in crate::protocol::statustext::texts(out.iter().map(|(_, m)| m)) {
        let said = (severity as u8, text);
        if !seen.contains(&said) {
            log.statustext(said.0, t_us, &said.1)?;
            seen.push(said);
        }
    }
    Ok(())
}
