//! MAVLink ⇄ autopilot: the pure mapping between MAVLink messages and the [`crate::autopilot::Vehicle`] — commands
//! and their COMMAND_ACKs, PX4 mode encoding, OFFBOARD setpoints in every frame (NED ⇄ the local NWU frame), the
//! parameter protocol, the mission protocol, telemetry streams scheduled in simulated time per link, STATUSTEXT for
//! events. It never touches a socket nor reads a clock: the link layer hands it decoded messages and sends what it
//! returns, and the caller passes the wall time that the mission protocol's timeouts run on.
//!
//! # Layout
//!
//! - [`frames`]: headings in centidegrees (the frames themselves are [`crate::geo::frames`]).
//! - [`modes`]: PX4's `custom_mode` / `base_mode` encoding.
//! - [`telemetry`]: the streams, the per-link schedule and the message builders; `telemetry::world` builds the
//!   world's messages (SIM_STATE's ground truth, BATTERY_STATUS, GPS_RAW_INT from the receiver model) and the
//!   estimator's (ESTIMATOR_STATUS, ODOMETRY, the position messages' validity), `telemetry::sensors` the sensors'
//!   (HIGHRES_IMU, SCALED_PRESSURE, ALTITUDE), `telemetry::global` the reference, the orbit and the origin on the
//!   planet (POSITION_TARGET_GLOBAL_INT, ORBIT_EXECUTION_STATUS, GPS_GLOBAL_ORIGIN);
//!   [`telemetry::stream_sets`]: the streams each link starts with, PX4's `normal` and `onboard` sets and the
//!   contract's table, at their rates.
//! - [`setpoints`]: SET_POSITION_TARGET_* → [`crate::autopilot::Setpoint`].
//! - [`params`]: PARAM_VALUE and PX4's bytewise INT32 encoding.
//! - [`mod@statustext`]: STATUSTEXT, long texts in MAVLink 2 chunks, and the per-link ids of those.
//! - [`mission`]: the mission protocol (upload, download, clear, current item) and its wall-clock timeouts.
//! - `commands`: COMMAND_LONG / COMMAND_INT.
//! - `guided`: DO_REPOSITION, DO_ORBIT and FOLLOW_TARGET into the autopilot's frame.
//! - [`files`]: the files served, read-only (the shell's [`FileStore`] under `/log`, the generated metadata under
//!   `/etc/extras`), to `logs` (LOG_REQUEST_LIST / LOG_REQUEST_DATA / LOG_ERASE, PX4's log handler) and `ftp`
//!   (MAVLink FTP), paced per link by `served`; [`files::metadata`]: the component metadata files, COMPONENT_METADATA
//!   and COMPONENT_INFORMATION.
//!
//! # Choices where PX4 leaves room
//!
//! - Replies (COMMAND_ACK, the message a command asked for, refusal STATUSTEXTs, PARAM_VALUE of a read or a refused
//!   set) go to the link the request came from; events, accepted PARAM_SETs and home changes go to every link.
//! - A refused setpoint's STATUSTEXT is said at most once per second of simulated time per link and reason, so a
//!   50 Hz stream of bad setpoints does not flood the ground station; each refusal is counted.
//! - An integer PARAM_SET is decoded bytewise (PX4) unless its float is a normal number, then C-cast.
//! - NAMED_VALUE_FLOAT carries the sliding variables and inputs in the paper's frame (NWU), not NED.
//! - The mission protocol's own choices (one transfer at a time, retries, legacy float items) are listed in
//!   [`mission`].

// The messages, frames and commands that PX4-era tools still send (SET_MODE, BODY_NED, GLOBAL_RELATIVE_ALT_INT,
// GET_HOME_POSITION, …) are deprecated in the current dialect; they are handled on purpose.
#![allow(deprecated)]

mod commands;
pub mod files;
pub mod frames;
mod ftp;
mod guided;
mod logs;
pub mod mission;
pub mod modes;
pub mod params;
mod served;
pub mod setpoints;
pub mod statustext;
pub mod telemetry;

#[cfg(test)]
mod tests;

use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message};

use crate::autopilot::{Event, ManualInput, Reject, Vehicle};
use mission::{Arrived, MissionState, Partner, Request, plan_type, set_plan_type};
use telemetry::{Schedule, Snapshot, Stream};

use crate::geo::GeoHome;
pub use commands::{RawCommandAck, ack_for_undecodable};
pub use files::{FileStore, MemStore, Metadata};

/// Index of a link (an endpoint with its peers) in the daemon.
pub type LinkId = usize;

/// Our component id (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;

/// Parameters sent per tick while answering PARAM_REQUEST_LIST (paced in simulated time, kind to UDP).
const PARAMS_PER_TICK: usize = 4;

/// The shortest gap between two identical setpoint-refusal STATUSTEXTs on a link (µs, simulated).
const REFUSAL_TEXT_GAP_US: u64 = 1_000_000;

/// Counters of what the protocol refused or could not use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Messages addressed to another system or component, dropped.
    pub not_for_us: u64,
    /// Messages this vehicle does not handle, dropped.
    pub unhandled: u64,
    /// Commands answered with something other than ACCEPTED.
    pub commands_refused: u64,
    /// Setpoints refused.
    pub setpoints_refused: u64,
    /// Mission transfers answered with an error (a refused upload, a busy refusal, a request past the end).
    pub mission_refused: u64,
    /// Mission transfers given up: timed out on the wall clock, cancelled, or dropped by their partner.
    pub mission_abandoned: u64,
}

/// What one link has asked for.
#[derive(Debug, Clone, Default)]
struct LinkState {
    schedule: Schedule,
    /// What this link was last sent of the streams that say only what is new.
    sent: telemetry::stream_sets::Sent,
    /// Next parameter index to send in answer to PARAM_REQUEST_LIST.
    param_cursor: Option<usize>,
    /// Parameters still owed from `param_cursor` on (wrapping past the end to index 0). A request while a list is
    /// going out makes the list go on from where it is, once round: every requester gets every parameter, and a
    /// peer repeating PARAM_REQUEST_LIST cannot keep restarting the list before the others have it all (PX4
    /// restarts at index 0, which a flood of requests turns into a list that never gets past its first values).
    param_left: usize,
    /// The last setpoint refusal said, and when (µs).
    last_refusal: Option<(String, u64)>,
}

/// The protocol state: per-link stream schedules, parameter streaming, and what has been said.
#[derive(Debug)]
pub struct Protocol {
    system_id: u8,
    home: GeoHome,
    counters: Counters,
    links: Vec<LinkState>,
    /// A failsafe acted and no command has taken over since: HEARTBEAT says CRITICAL.
    failsafe: bool,
    /// Home as last reported (local frame, m): a change (arming, DO_SET_HOME) is sent at once, as PX4 does.
    last_home: Option<nalgebra::Vector3<f64>>,
    /// The mission transfer in progress.
    mission: MissionState,
    /// The files served (logs, FTP, component metadata) and the transfers from them.
    served: served::Served,
    /// The streams due on each link in the current tick.
    due_per_link: Vec<Vec<Stream>>,
    scratch: Vec<MavMessage>,
}

impl Protocol {
    /// A protocol for system `system_id` (component 1) over `links` links, with the local origin at `home`.
    pub fn new(system_id: u8, links: usize, home: GeoHome) -> Self {
        Protocol {
            system_id,
            home,
            counters: Counters::default(),
            links: vec![LinkState::default(); links],
            failsafe: false,
            last_home: None,
            mission: MissionState::default(),
            served: served::Served::default(),
            due_per_link: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// Serves `store` as the log directory (`/log` over FTP, the logs of LOG_REQUEST_LIST); without one the list
    /// is empty.
    pub fn set_file_store(&mut self, store: Box<dyn FileStore>) {
        self.served.set_store(store);
    }

    /// Serves `metadata` as the component metadata. Without it, the metadata is made from the vehicle when first
    /// asked for, without parameter defaults (the values then may already differ from them).
    pub fn set_metadata(&mut self, metadata: Metadata) {
        self.served.set_metadata(metadata);
    }

    /// Our system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// The local origin on the planet.
    pub fn home(&self) -> GeoHome {
        self.home
    }

    /// What was refused so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Starts `link` over with the streams of `set` at its rates (PX4's `mavlink start -m`): the GCS link PX4's
    /// `normal` set, the API link its `onboard` set; a link not set carries the contract's table.
    pub fn set_stream_set(&mut self, link: LinkId, set: telemetry::StreamSet) {
        let state = self.link_mut(link);
        state.schedule = Schedule::for_set(set);
        state.sent = telemetry::stream_sets::Sent::default();
    }

    /// The interval (µs) of the stream carrying message `message_id` on `link`; `None` when off or not streamed.
    pub fn stream_interval_us(&self, link: LinkId, message_id: u32) -> Option<u64> {
        let s = Stream::from_message_id(message_id)?;
        self.links.get(link)?.schedule.interval_us(s)
    }

    fn link_mut(&mut self, link: LinkId) -> &mut LinkState {
        if link >= self.links.len() {
            self.links.resize_with(link + 1, LinkState::default);
        }
        &mut self.links[link]
    }

    fn is_for_us(&self, msg: &MavMessage) -> bool {
        let system_ok = msg.target_system_id().is_none_or(|s| s == 0 || s == self.system_id);
        // PX4 takes mission messages addressed to the mission planner component as its own.
        let mission_planner = matches!(
            msg,
            MavMessage::MISSION_COUNT(_)
                | MavMessage::MISSION_ITEM(_)
                | MavMessage::MISSION_ITEM_INT(_)
                | MavMessage::MISSION_REQUEST(_)
                | MavMessage::MISSION_REQUEST_INT(_)
                | MavMessage::MISSION_REQUEST_LIST(_)
                | MavMessage::MISSION_ACK(_)
                | MavMessage::MISSION_CLEAR_ALL(_)
                | MavMessage::MISSION_SET_CURRENT(_)
        );
        let component_ok = msg.target_component_id().is_none_or(|c| {
            c == 0 || c == COMPONENT_ID || (mission_planner && c == mission::MISSION_PLANNER_COMPONENT)
        });
        system_ok && component_ok
    }

    /// Handles one message received on `link` at wall time `wall_us` (µs, monotonic, any fixed origin: the mission
    /// protocol's timeouts run on it); replies are pushed to `out` as (link, message).
    pub fn handle(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        header: &MavHeader,
        msg: &MavMessage,
        wall_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        if !self.is_for_us(msg) {
            self.counters.not_for_us += 1;
            return;
        }
        self.link_mut(link);
        let first = out.len();
        match msg {
            MavMessage::HEARTBEAT(d) => {
                if d.mavtype == MavType::MAV_TYPE_GCS {
                    vehicle.gcs_heartbeat();
                }
            }
            MavMessage::COMMAND_LONG(d) => self.command(vehicle, link, header, &commands::Cmd::from_long(d), out),
            MavMessage::COMMAND_INT(d) => self.command(vehicle, link, header, &commands::Cmd::from_int(d), out),
            MavMessage::SET_MODE(d) => {
                // Legacy SET_MODE has no acknowledgement of its own; PX4 answers it with a COMMAND_ACK for
                // DO_SET_MODE, which pymavlink and QGroundControl accept.
                let cmd = commands::Cmd::set_mode(d.base_mode, d.custom_mode);
                self.command(vehicle, link, header, &cmd, out);
            }
            MavMessage::MANUAL_CONTROL(d) => {
                // PX4 takes sticks addressed to it or to every system (mavlink_receiver.cpp).
                if d.target == 0 || d.target == self.system_id {
                    vehicle.set_manual_control(ManualInput::from_mavlink(d.x, d.y, d.z, d.r));
                } else {
                    self.counters.not_for_us += 1;
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => {
                let state = vehicle.telemetry().state;
                let sp = setpoints::from_local_ned(d, &state);
                self.setpoint(vehicle, link, sp, out);
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => {
                let home_z = vehicle.telemetry().home.z;
                let sp = setpoints::from_global_int(d, &self.home, home_z);
                self.setpoint(vehicle, link, sp, out);
            }
            MavMessage::SET_ATTITUDE_TARGET(d) => {
                let taken = setpoints::from_attitude_target(d).map(|sp| vehicle.set_offboard_attitude(sp));
                self.setpoint_taken(vehicle, link, taken, out);
            }
            MavMessage::PARAM_REQUEST_LIST(_) => {
                let n = vehicle.params().len();
                let state = self.link_mut(link);
                state.param_cursor = Some(state.param_cursor.unwrap_or(0));
                state.param_left = n;
            }
            MavMessage::PARAM_REQUEST_READ(d) => {
                let store = vehicle.params();
                let found = if d.param_index >= 0 {
                    store.at(d.param_index as usize).map(|p| (d.param_index as usize, p))
                } else {
                    d.param_id.to_str().ok().and_then(|name| store.find(name))
                };
                match found {
                    Some((i, p)) => out.push((link, params::param_value(i, store.len(), p))),
                    None => self.counters.unhandled += 1,
                }
            }
            MavMessage::PARAM_SET(d) => self.param_set(vehicle, link, d, out),
            MavMessage::MISSION_COUNT(d) => {
                let p = Partner::of(link, header);
                self.mission_count(vehicle, p, d.count, plan_type(msg), wall_us, out);
            }
            MavMessage::MISSION_ITEM_INT(d) => {
                self.mission_item(vehicle, Partner::of(link, header), Arrived::from_int(d), wall_us, out);
            }
            MavMessage::MISSION_ITEM(d) => {
                self.mission_item(vehicle, Partner::of(link, header), Arrived::from_float(d), wall_us, out);
            }
            MavMessage::MISSION_REQUEST_LIST(_) => {
                self.mission_request_list(vehicle, Partner::of(link, header), plan_type(msg), wall_us, out);
            }
            MavMessage::MISSION_REQUEST_INT(d) => {
                let req = Request { seq: d.seq, plan: plan_type(msg), int: true };
                self.mission_request(vehicle, Partner::of(link, header), req, wall_us, out);
            }
            MavMessage::MISSION_REQUEST(d) => {
                let req = Request { seq: d.seq, plan: plan_type(msg), int: false };
                self.mission_request(vehicle, Partner::of(link, header), req, wall_us, out);
            }
            MavMessage::MISSION_ACK(d) => self.mission_ack(Partner::of(link, header), d.mavtype, wall_us, out),
            MavMessage::MISSION_CLEAR_ALL(_) => {
                self.mission_clear_all(vehicle, Partner::of(link, header), plan_type(msg), out);
            }
            MavMessage::MISSION_SET_CURRENT(d) => self.mission_set_current(vehicle, d.seq, out),
            MavMessage::FOLLOW_TARGET(d) => self.follow_target_message(vehicle, link, d, out),
            MavMessage::LOG_REQUEST_LIST(_)
            | MavMessage::LOG_REQUEST_DATA(_)
            | MavMessage::LOG_REQUEST_END(_)
            | MavMessage::LOG_ERASE(_)
            | MavMessage::FILE_TRANSFER_PROTOCOL(_) => {
                if !self.served.handle(vehicle, link, header, msg, wall_us, out) {
                    self.counters.unhandled += 1;
                }
            }
            _ => self.counters.unhandled += 1,
        }
        let plan = plan_type(msg);
        if plan != MavMissionType::MAV_MISSION_TYPE_MISSION {
            for (_, m) in &mut out[first..] {
                set_plan_type(m, plan);
            }
        }
    }

    /// Handles a frame received on `link` that the dialect could not decode, `raw` = (message id, payload bytes):
    /// a mission item with a command or frame the dialect does not know is answered by the upload it belongs to
    /// (MISSION_ITEM_INT and MISSION_ITEM carry these). Anything else is counted as unhandled.
    pub fn handle_undecodable(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        header: &MavHeader,
        raw: (u32, &[u8]),
        wall_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let Some((system, component, arrived)) = mission::raw_item(raw.0, raw.1) else {
            self.counters.unhandled += 1;
            return;
        };
        let for_us = (system == 0 || system == self.system_id) && matches!(component, 0 | COMPONENT_ID | 190);
        if !for_us {
            self.counters.not_for_us += 1;
            return;
        }
        self.link_mut(link);
        self.mission_item(vehicle, Partner::of(link, header), arrived, wall_us, out);
    }

    fn setpoint(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        sp: Result<crate::autopilot::Setpoint, String>,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let taken = sp.map(|sp| vehicle.set_offboard_setpoint(sp));
        self.setpoint_taken(vehicle, link, taken, out);
    }

    /// The outcome of a setpoint: converted (or not) and taken by the vehicle (or refused); a refusal is counted
    /// and said in a STATUSTEXT, at most once a second per link and reason.
    fn setpoint_taken(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        taken: Result<Result<(), crate::autopilot::Reject>, String>,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let why = match taken {
            Ok(Ok(())) => return,
            Ok(Err(r)) => reject_text(&r).to_string(),
            Err(e) => format!("setpoint refused: {e}"),
        };
        self.counters.setpoints_refused += 1;
        let now = vehicle.time_us();
        let state = self.link_mut(link);
        let repeat = state.last_refusal.as_ref().is_some_and(|(t, at)| *t == why && now < at + REFUSAL_TEXT_GAP_US);
        if !repeat {
            statustext(link, MavSeverity::MAV_SEVERITY_WARNING, &why, out);
            state.last_refusal = Some((why, now));
        }
    }

    fn param_set(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        d: &PARAM_SET_DATA,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let Ok(name) = d.param_id.to_str() else {
            statustext(link, MavSeverity::MAV_SEVERITY_WARNING, "parameter name is not valid UTF-8", out);
            return;
        };
        let Some((index, p)) = vehicle.params().find(name) else {
            statustext(link, MavSeverity::MAV_SEVERITY_WARNING, &format!("unknown parameter {name}"), out);
            return;
        };
        let p = p.clone();
        let value = params::decode_set(p.kind, d.param_type, d.param_value);
        let count = vehicle.params().len();
        match vehicle.set_param(name, value) {
            Ok(v) => {
                let msg = params::param_value_with(index, count, &p, v);
                for l in 0..self.links.len() {
                    out.push((l, msg.clone()));
                }
            }
            Err((why, in_force)) => {
                let in_force = if in_force.is_finite() { in_force } else { p.value };
                out.push((link, params::param_value_with(index, count, &p, in_force)));
                statustext(link, MavSeverity::MAV_SEVERITY_WARNING, reject_text(&why), out);
            }
        }
    }

    /// Builds the message(s) of one stream now, for `link` (a request: sent even with nothing new).
    fn build_now(&mut self, vehicle: &Vehicle, link: LinkId, stream: Stream) -> Vec<MavMessage> {
        let tm = vehicle.telemetry();
        let mut msgs = Vec::new();
        let home = self.home;
        let snap = snapshot(&home, self.failsafe, vehicle, &tm);
        let sent = &mut self.link_mut(link).sent;
        telemetry::stream_sets::build_for_link(stream, &snap, sent, true, &mut msgs);
        msgs
    }

    /// Called after every vehicle step: pushes the telemetry due at the vehicle's simulated time on each link, a
    /// STATUSTEXT (or MISSION_CURRENT, MISSION_ITEM_REACHED) for each new event, and what a mission transfer sends
    /// again once its timeout has passed at wall time `wall_us` (µs, the clock [`Protocol::handle`] is given).
    pub fn tick(&mut self, vehicle: &mut Vehicle, wall_us: u64, out: &mut Vec<(LinkId, MavMessage)>) {
        for event in vehicle.take_events() {
            let (severity, text) = match &event {
                Event::Mode(m) => (MavSeverity::MAV_SEVERITY_INFO, format!("Mode: {}", m.name())),
                Event::Armed => (MavSeverity::MAV_SEVERITY_INFO, "Armed".to_string()),
                Event::Disarmed(why) => {
                    self.failsafe = false;
                    (MavSeverity::MAV_SEVERITY_INFO, format!("Disarmed ({why})"))
                }
                Event::TakeoffComplete => (MavSeverity::MAV_SEVERITY_INFO, "Takeoff complete".to_string()),
                Event::Landed => (MavSeverity::MAV_SEVERITY_INFO, "Landing detected".to_string()),
                Event::Failsafe(what) => {
                    self.failsafe = true;
                    (MavSeverity::MAV_SEVERITY_CRITICAL, format!("Failsafe: {what}"))
                }
                Event::Controller(k) => (MavSeverity::MAV_SEVERITY_NOTICE, format!("Controller: {}", k.name())),
                // MISSION_CURRENT and MISSION_ITEM_REACHED say these, to every link; no STATUSTEXT of their own.
                Event::MissionCurrent(seq) => {
                    let tm = vehicle.telemetry();
                    let snap = Snapshot { mission_current: *seq, ..snapshot(&self.home, self.failsafe, vehicle, &tm) };
                    let msg = telemetry::mission_current(&snap);
                    out.extend((0..self.links.len()).map(|l| (l, msg.clone())));
                    continue;
                }
                Event::MissionItemReached(seq) => {
                    let msg = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: *seq });
                    out.extend((0..self.links.len()).map(|l| (l, msg.clone())));
                    continue;
                }
                Event::MissionFinished => (MavSeverity::MAV_SEVERITY_INFO, "Mission finished".to_string()),
                Event::Warning(text) => (MavSeverity::MAV_SEVERITY_WARNING, text.clone()),
                Event::Critical(text) => (MavSeverity::MAV_SEVERITY_CRITICAL, text.clone()),
            };
            for l in 0..self.links.len() {
                statustext(l, severity, &text, out);
            }
        }

        self.mission_timeouts(wall_us, out);

        // What is due on each link first: the telemetry is read and its snapshot built only in a tick that sends
        // some of it (at 1 kHz most ticks send none, and a swarm pays for every one that does).
        let t_us = vehicle.time_us();
        let home = vehicle.home();
        let home_moved = self.last_home.is_some_and(|h| h != home);
        self.last_home = Some(home);
        self.due_per_link.resize_with(self.links.len(), Vec::new);
        let mut sends = false;
        for (state, due) in self.links.iter_mut().zip(&mut self.due_per_link) {
            due.clear();
            state.schedule.due(t_us, wall_us, due);
            sends |= !due.is_empty() || (home_moved && state.schedule.interval_us(Stream::HomePosition).is_some());
        }
        let tm = sends.then(|| vehicle.telemetry());
        let snap = tm.as_ref().map(|tm| snapshot(&self.home, self.failsafe, vehicle, tm));
        let store = vehicle.params();
        for (l, (state, due)) in self.links.iter_mut().zip(&self.due_per_link).enumerate() {
            if let Some(snap) = &snap {
                if home_moved && state.schedule.interval_us(Stream::HomePosition).is_some() {
                    out.push((l, telemetry::home_position(snap)));
                }
                for s in due {
                    self.scratch.clear();
                    telemetry::stream_sets::build_for_link(*s, snap, &mut state.sent, false, &mut self.scratch);
                    out.extend(self.scratch.drain(..).map(|m| (l, m)));
                }
            }
            if let Some(mut i) = state.param_cursor {
                let n = store.len();
                for _ in 0..PARAMS_PER_TICK.min(state.param_left) {
                    i = if i < n { i } else { 0 };
                    if let Some(p) = store.at(i) {
                        out.push((l, params::param_value(i, n, p)));
                    }
                    i += 1;
                    state.param_left -= 1;
                }
                state.param_cursor = (state.param_left > 0 && n > 0).then_some(i);
            }
        }
        // File data last, within each link's budget: after the telemetry it must not crowd out.
        self.served.tick(self.links.len(), wall_us, out);
    }
}

/// What telemetry is built from now: the vehicle's state with the protocol's origin on the planet and failsafe flag.
fn snapshot<'a>(
    geo: &'a GeoHome,
    failsafe: bool,
    vehicle: &Vehicle,
    tm: &'a crate::autopilot::Telemetry,
) -> Snapshot<'a> {
    Snapshot {
        tm,
        geo,
        thrust_max: vehicle.airframe().airframe.thrust_max(),
        gravity_m_s2: vehicle.airframe().airframe.gravity_m_s2,
        battery: vehicle
            .world()
            .battery()
            .map(|b| telemetry::BatteryView { report: b.reported(), warning: vehicle.battery_warning() }),
        gps: vehicle.world().sensors().map(|s| telemetry::GpsView {
            fix: vehicle.world().gps_fix(),
            off: s.fault(crate::world::sensors::SensorKind::Gps) == crate::world::sensors::SensorFault::Off,
        }),
        sensors: vehicle.world().sensors().map(|s| {
            let est = vehicle.sim().estimator();
            telemetry::SensorsView {
                imu: s.last_imu().copied(),
                mag: s.last_mag().copied(),
                baro: s.last_baro().copied(),
                accel_bias: est.map_or_else(nalgebra::Vector3::zeros, |e| e.accel_bias()),
                gyro_bias: est.map_or_else(nalgebra::Vector3::zeros, |e| e.gyro_bias()),
            }
        }),
        estimator: vehicle.sim().estimator_status(),
        armable: vehicle.armable() && vehicle.position_ok_for_arming(),
        failsafe,
        mission_current: vehicle.mission_current(),
        mission_total: vehicle.mission().len() as u16,
        mission_state: telemetry::mission_state(vehicle),
        orbit: vehicle.orbit_status(),
    }
}

/// The reason inside a [`Reject`], for a STATUSTEXT.
fn reject_text(r: &Reject) -> &str {
    match r {
        Reject::Denied(s) | Reject::TemporarilyRejected(s) | Reject::Unsupported(s) | Reject::Param(s) => s,
    }
}

/// The MAV_RESULT of a [`Reject`].
fn reject_result(r: &Reject) -> MavResult {
    match r {
        Reject::Denied(_) | Reject::Param(_) => MavResult::MAV_RESULT_DENIED,
        Reject::TemporarilyRejected(_) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        Reject::Unsupported(_) => MavResult::MAV_RESULT_UNSUPPORTED,
    }
}

/// A STATUSTEXT to `link`: one message, or the MAVLink 2 chunks of a text longer than 50 bytes ([`mod@statustext`]).
pub(crate) fn statustext(link: LinkId, severity: MavSeverity, text: &str, out: &mut Vec<(LinkId, MavMessage)>) {
    statustext::push(link, severity, text, out);
}
