//! The mission protocol (<https://mavlink.io/en/services/mission.html>) as PX4 speaks it: upload (MISSION_COUNT →
//! MISSION_REQUEST_INT ⇄ MISSION_ITEM_INT … → MISSION_ACK), download (MISSION_REQUEST_LIST → MISSION_COUNT →
//! MISSION_REQUEST_INT ⇄ MISSION_ITEM_INT … → the ground station's MISSION_ACK), MISSION_CLEAR_ALL and
//! MISSION_SET_CURRENT. MISSION_CURRENT and MISSION_ITEM_REACHED go out from [`Protocol::tick`] on the vehicle's
//! events; MISSION_CURRENT is also a telemetry stream.
//!
//! # Transfers
//!
//! One transfer at a time, with one partner: the (link, system id, component id) that started it. An upload is
//! kept aside until its last item has arrived and the whole mission validates; only then does it replace the stored
//! one ([`Vehicle::set_mission`]). Every failure, cancellation or timeout leaves the stored mission as it was. Each
//! item is checked as it arrives ([`MissionItem::validate`]) and the first problem ends the upload with the
//! MAV_MISSION_RESULT that names it (UNSUPPORTED, UNSUPPORTED_FRAME, INVALID_PARAM1 … INVALID_PARAM7, NO_SPACE),
//! and a STATUSTEXT saying what was expected.
//!
//! # Time
//!
//! Timeouts run on the wall clock: the caller passes a monotonic wall time (µs since any fixed origin) with every
//! message and tick. Simulated time would not do: at `--speed max` it runs thousands of times faster than a ground
//! station can answer. The values are the mission protocol's recommendations:
//!
//! - waiting for a requested item: [`ITEM_TIMEOUT_US`] (250 ms, "Timeout (mission items)"; also PX4's
//!   `MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT`), then the request is sent again;
//! - waiting for the next request of a download: [`REPLY_TIMEOUT_US`] (1500 ms, "Timeout (default)"), then the
//!   last message (MISSION_COUNT or the last item) is sent again;
//! - [`MAX_RETRIES`] (5, "Retries (max)") repeats, then the transfer is abandoned with MISSION_ACK
//!   MAV_MISSION_OPERATION_CANCELLED and a STATUSTEXT (PX4 says "Operation timeout").
//!
//! # Choices where PX4 and the protocol leave room
//!
//! - A second party that starts an upload or a clear while a transfer is in progress gets MAV_MISSION_DENIED; its
//!   download request is ignored with a STATUSTEXT (as PX4), so that its own retry gets through once the transfer
//!   ends. Items from anyone but the partner are ignored (and counted as unhandled).
//! - The partner itself may start over at any time: a new MISSION_COUNT restarts its upload, a MISSION_REQUEST_LIST
//!   turns its upload into a download of the stored mission. (PX4 answers "busy" once an item has arrived, which
//!   strands a script that was killed and restarted.)
//! - An item with the wrong sequence number: a repeat of the previous item is dropped and the expected one asked for
//!   again; any other number ends the upload with MAV_MISSION_INVALID_SEQUENCE.
//! - The vehicle asks with MISSION_REQUEST_INT; once the partner answers with a legacy float MISSION_ITEM it asks
//!   with MISSION_REQUEST (PX4), and a MISSION_ACK UNSUPPORTED in answer to a request switches the kind (PX4).
//!   MISSION_ITEM carries degrees as floats and so only the non-INT global frames: an `_INT` frame in it is
//!   UNSUPPORTED_FRAME (PX4). In MISSION_ITEM_INT the plain GLOBAL and GLOBAL_RELATIVE_ALT frames carry degE7 too
//!   (PX4).
//! - Downloads answer MISSION_REQUEST_INT with MISSION_ITEM_INT in the `_INT` frames and MISSION_REQUEST with
//!   MISSION_ITEM in the plain ones (PX4). A request for an existing item is answered even outside a download (it
//!   changes nothing); one past the end gets MAV_MISSION_INVALID_SEQUENCE.
//! - MISSION_ITEM_INT.current in an upload is not used: a new mission starts at its first item.
//! - If the partner's final MISSION_ACK of a download is lost, the download ends quietly at the first timeout once
//!   the last item has gone out; a last item sent again after an accepted upload is answered ACCEPTED again (PX4).
//! - Geofence and rally points are not flown here: their downloads count 0 items, an upload of 0 is ACCEPTED and an
//!   upload with items is MAV_MISSION_UNSUPPORTED. MISSION_CLEAR_ALL of MAV_MISSION_TYPE_ALL clears the mission.
//!
//! # The plan type
//!
//! `mission_type` is a MAVLink 2 extension field: [`plan_type`] reads it (a MAVLink 1 peer's messages carry none and
//! read as MAV_MISSION_TYPE_MISSION), the handlers take it as an argument, and every reply to a message about a
//! geofence or rally plan carries that plan's type ([`set_plan_type`]).

use mavlink::MavHeader;
use mavlink::dialects::common::*;

use super::{LinkId, Protocol, reject_text, statustext};
use crate::autopilot::Vehicle;
use crate::mission::{MAX_ITEMS, Mission, MissionError, MissionItem};

mod items;

pub(in crate::protocol) use items::raw_item;
pub use items::{item_from_float, item_from_int, item_to_float, item_to_int, result_of};

/// How long the vehicle waits for an item it asked for before asking again (µs, wall clock).
pub const ITEM_TIMEOUT_US: u64 = 250_000;

/// How long the vehicle waits for the next request (or the final MISSION_ACK) of a download before sending its last
/// message again (µs, wall clock).
pub const REPLY_TIMEOUT_US: u64 = 1_500_000;

/// How many times a message of a transfer is sent again before the transfer is abandoned.
pub const MAX_RETRIES: u32 = 5;

/// MAV_COMP_ID_MISSIONPLANNER: PX4 takes mission messages addressed to it as addressed to the autopilot.
pub const MISSION_PLANNER_COMPONENT: u8 = 190;

/// The other end of a transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Partner {
    /// The link the transfer runs on.
    pub link: LinkId,
    /// The partner's system id.
    pub system: u32,
    /// The partner's component id.
    pub component: u8,
}

impl Partner {
    /// The sender of a message with `header`, on `link`.
    pub fn of(link: LinkId, header: &MavHeader) -> Partner {
        Partner { link, system: header.system_id, component: header.component_id }
    }

    fn target_system(&self) -> u8 {
        u8::try_from(self.system).unwrap_or(0)
    }
}

/// The mission protocol's state: the transfer in progress, if any.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionState {
    transfer: Option<Transfer>,
    /// The last accepted upload: its partner and last sequence number. That item arriving again means the partner
    /// did not hear the ACK.
    accepted: Option<(Partner, u16)>,
}

#[derive(Debug, Clone)]
enum Transfer {
    Upload(Upload),
    Download(Download),
}

impl Transfer {
    fn partner(&self) -> Partner {
        match self {
            Transfer::Upload(u) => u.partner,
            Transfer::Download(d) => d.partner,
        }
    }

    fn what(&self) -> &'static str {
        match self {
            Transfer::Upload(_) => "upload",
            Transfer::Download(_) => "download",
        }
    }
}

/// A mission arriving: the items so far, kept aside from the stored mission.
#[derive(Debug, Clone)]
struct Upload {
    partner: Partner,
    count: u16,
    items: Vec<MissionItem>,
    /// Ask with MISSION_REQUEST_INT (else the legacy MISSION_REQUEST).
    int_mode: bool,
    /// When the last request went out (µs, wall clock).
    sent_at_us: u64,
    /// Requests for the current item sent again so far.
    retries: u32,
}

/// The stored mission going out.
#[derive(Debug, Clone)]
struct Download {
    partner: Partner,
    count: u16,
    /// The last message sent to the partner (MISSION_COUNT or an item), sent again on a timeout.
    last: Box<MavMessage>,
    /// The last item has gone out.
    complete: bool,
    /// When `last` went out (µs, wall clock).
    sent_at_us: u64,
    /// Times `last` was sent again.
    retries: u32,
}

/// The plan type (`mission_type`, a MAVLink 2 extension field) `msg` is about: MAV_MISSION_TYPE_MISSION for a
/// MAVLink 1 peer, whose messages carry none, and for any other message.
pub fn plan_type(msg: &MavMessage) -> MavMissionType {
    match msg {
        MavMessage::MISSION_COUNT(d) => d.mission_type,
        MavMessage::MISSION_REQUEST_LIST(d) => d.mission_type,
        MavMessage::MISSION_REQUEST_INT(d) => d.mission_type,
        MavMessage::MISSION_REQUEST(d) => d.mission_type,
        MavMessage::MISSION_ITEM_INT(d) => d.mission_type,
        MavMessage::MISSION_ITEM(d) => d.mission_type,
        MavMessage::MISSION_ACK(d) => d.mission_type,
        MavMessage::MISSION_CLEAR_ALL(d) => d.mission_type,
        _ => MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

/// Sets the plan type of a mission-protocol reply (a no-op for other messages), so that an answer about a
/// geofence or rally plan says so.
pub fn set_plan_type(msg: &mut MavMessage, plan: MavMissionType) {
    match msg {
        MavMessage::MISSION_COUNT(d) => d.mission_type = plan,
        MavMessage::MISSION_REQUEST_INT(d) => d.mission_type = plan,
        MavMessage::MISSION_REQUEST(d) => d.mission_type = plan,
        MavMessage::MISSION_ITEM_INT(d) => d.mission_type = plan,
        MavMessage::MISSION_ITEM(d) => d.mission_type = plan,
        MavMessage::MISSION_ACK(d) => d.mission_type = plan,
        _ => {}
    }
}

/// MISSION_ACK to `to`.
fn ack(to: Partner, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.target_system(),
        target_component: to.component,
        mavtype: result,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })
}

/// MISSION_COUNT to `to`.
fn count_message(to: Partner, count: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: to.target_system(),
        target_component: to.component,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })
}

/// The request for item `seq`: MISSION_REQUEST_INT, or MISSION_REQUEST for a partner that speaks floats.
fn request(to: Partner, seq: u16, int_mode: bool) -> MavMessage {
    let (target_system, target_component) = (to.target_system(), to.component);
    if int_mode {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system,
            target_component,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    } else {
        MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq,
            target_system,
            target_component,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }
}

/// A request for an item: MISSION_REQUEST_INT or MISSION_REQUEST.
#[derive(Debug, Clone, Copy)]
pub(super) struct Request {
    pub seq: u16,
    /// The plan it is about.
    pub plan: MavMissionType,
    /// MISSION_REQUEST_INT (else the legacy MISSION_REQUEST).
    pub int: bool,
}

/// An item as it arrived: its sequence number, the message kind, and the item (or why it cannot be one).
#[derive(Debug, Clone)]
pub(super) struct Arrived {
    pub seq: u16,
    /// MISSION_ITEM_INT (else the legacy MISSION_ITEM).
    pub int: bool,
    pub item: Result<MissionItem, MissionError>,
}

impl Arrived {
    pub fn from_int(d: &MISSION_ITEM_INT_DATA) -> Arrived {
        Arrived { seq: d.seq, int: true, item: Ok(item_from_int(d)) }
    }

    pub fn from_float(d: &MISSION_ITEM_DATA) -> Arrived {
        Arrived { seq: d.seq, int: false, item: item_from_float(d) }
    }
}

impl Protocol {
    /// What the transfer in progress is, when it belongs to someone other than `p`.
    fn mission_busy(&self, p: Partner) -> Option<&'static str> {
        let t = self.mission.transfer.as_ref()?;
        (t.partner() != p).then(|| t.what())
    }

    /// Ends the upload in progress (if any) with `result` and a STATUSTEXT saying `why`; the stored mission stays.
    fn refuse_upload(&mut self, p: Partner, result: MavMissionResult, why: &str, out: &mut Vec<(LinkId, MavMessage)>) {
        if matches!(&self.mission.transfer, Some(Transfer::Upload(u)) if u.partner == p) {
            self.mission.transfer = None;
        }
        self.counters.mission_refused += 1;
        out.push((p.link, ack(p, result)));
        statustext(p.link, MavSeverity::MAV_SEVERITY_WARNING, why, out);
    }

    /// MISSION_COUNT: starts an upload of `count` items (0 clears the plan).
    pub(super) fn mission_count(
        &mut self,
        vehicle: &mut Vehicle,
        p: Partner,
        count: u16,
        plan: MavMissionType,
        now_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        if let Some(what) = self.mission_busy(p) {
            let why = format!("mission upload denied: a mission {what} is in progress");
            self.refuse_upload(p, MavMissionResult::MAV_MISSION_DENIED, &why, out);
            return;
        }
        // The partner starting over ends whatever it had in progress; the stored mission is untouched.
        if matches!(self.mission.transfer.take(), Some(Transfer::Upload(_))) {
            self.counters.mission_abandoned += 1;
        }
        self.mission.accepted = None;
        match plan {
            MavMissionType::MAV_MISSION_TYPE_MISSION => {}
            MavMissionType::MAV_MISSION_TYPE_FENCE | MavMissionType::MAV_MISSION_TYPE_RALLY if count == 0 => {
                out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
                return;
            }
            MavMissionType::MAV_MISSION_TYPE_FENCE | MavMissionType::MAV_MISSION_TYPE_RALLY => {
                let why = "geofence and rally points are not supported";
                self.refuse_upload(p, MavMissionResult::MAV_MISSION_UNSUPPORTED, why, out);
                return;
            }
            MavMissionType::MAV_MISSION_TYPE_ALL if count == 0 => {
                vehicle.clear_mission();
                out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
                return;
            }
            MavMissionType::MAV_MISSION_TYPE_ALL => {
                let why = "mission upload refused: MISSION_COUNT of type ALL";
                self.refuse_upload(p, MavMissionResult::MAV_MISSION_INVALID, why, out);
                return;
            }
        }
        if usize::from(count) > MAX_ITEMS {
            let why = format!("mission upload refused: {count} items, at most {MAX_ITEMS}");
            self.refuse_upload(p, MavMissionResult::MAV_MISSION_NO_SPACE, &why, out);
            return;
        }
        if count == 0 {
            vehicle.clear_mission();
            out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
            return;
        }
        self.mission.transfer = Some(Transfer::Upload(Upload {
            partner: p,
            count,
            items: Vec::with_capacity(usize::from(count)),
            int_mode: true,
            sent_at_us: now_us,
            retries: 0,
        }));
        out.push((p.link, request(p, 0, true)));
    }

    /// MISSION_ITEM_INT or MISSION_ITEM.
    pub(super) fn mission_item(
        &mut self,
        vehicle: &mut Vehicle,
        p: Partner,
        arrived: Arrived,
        now_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let mut up = match self.mission.transfer.take() {
            Some(Transfer::Upload(up)) if up.partner == p => up,
            Some(t @ Transfer::Upload(_)) => {
                // Someone else's item in the middle of an upload: not ours to answer.
                self.mission.transfer = Some(t);
                self.counters.unhandled += 1;
                return;
            }
            other => {
                self.mission.transfer = other;
                if self.mission.accepted == Some((p, arrived.seq)) {
                    // The partner did not hear that its upload was accepted.
                    out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
                } else {
                    self.counters.mission_refused += 1;
                    out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ERROR)));
                    let why = format!("mission item {} ignored: no upload in progress", arrived.seq);
                    statustext(p.link, MavSeverity::MAV_SEVERITY_WARNING, &why, out);
                }
                return;
            }
        };
        // Ask in the kind of message the partner answers in (PX4).
        up.int_mode = arrived.int;
        let expected = up.items.len() as u16;
        if arrived.seq != expected {
            if expected > 0 && arrived.seq == expected - 1 {
                // A repeat of the previous item: our request for the next one was lost.
                up.sent_at_us = now_us;
                out.push((p.link, request(p, expected, up.int_mode)));
                self.mission.transfer = Some(Transfer::Upload(up));
            } else {
                let why = format!("mission upload refused: item {} arrived, {expected} expected", arrived.seq);
                self.refuse_upload(p, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, &why, out);
            }
            return;
        }
        let checked = arrived.item.and_then(|item| item.validate(usize::from(arrived.seq)).map(|_| item));
        let item = match checked {
            Ok(item) => item,
            Err(e) => {
                self.refuse_upload(p, result_of(&e), &format!("mission refused: {e}"), out);
                return;
            }
        };
        up.items.push(item);
        if up.items.len() < usize::from(up.count) {
            up.sent_at_us = now_us;
            up.retries = 0;
            out.push((p.link, request(p, up.items.len() as u16, up.int_mode)));
            self.mission.transfer = Some(Transfer::Upload(up));
            return;
        }
        match vehicle.set_mission(Mission { items: up.items }) {
            Ok(()) => {
                self.mission.accepted = Some((p, up.count - 1));
                out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
            }
            Err(e) => self.refuse_upload(p, result_of(&e), &format!("mission refused: {e}"), out),
        }
    }

    /// MISSION_REQUEST_LIST: starts a download.
    pub(super) fn mission_request_list(
        &mut self,
        vehicle: &Vehicle,
        p: Partner,
        plan: MavMissionType,
        now_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        if let Some(what) = self.mission_busy(p) {
            // Silence makes the ground station ask again, and by then the transfer is likely over.
            self.counters.mission_refused += 1;
            let why = format!("mission download ignored: a mission {what} is in progress");
            statustext(p.link, MavSeverity::MAV_SEVERITY_INFO, &why, out);
            return;
        }
        if matches!(&self.mission.transfer, Some(Transfer::Upload(_))) {
            // The partner gave up on its upload; the stored mission is untouched.
            self.counters.mission_abandoned += 1;
        }
        self.mission.transfer = None;
        let count = match plan {
            MavMissionType::MAV_MISSION_TYPE_MISSION => vehicle.mission().len() as u16,
            _ => 0,
        };
        let msg = count_message(p, count);
        out.push((p.link, msg.clone()));
        if count > 0 {
            self.mission.transfer = Some(Transfer::Download(Download {
                partner: p,
                count,
                last: Box::new(msg),
                complete: false,
                sent_at_us: now_us,
                retries: 0,
            }));
        }
    }

    /// MISSION_REQUEST_INT or MISSION_REQUEST.
    pub(super) fn mission_request(
        &mut self,
        vehicle: &Vehicle,
        p: Partner,
        req: Request,
        now_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        let Request { seq, plan, int } = req;
        let mission = vehicle.mission();
        let stored = match plan {
            MavMissionType::MAV_MISSION_TYPE_MISSION => mission.items.get(usize::from(seq)),
            _ => None,
        };
        let ours = matches!(&self.mission.transfer, Some(Transfer::Download(d)) if d.partner == p);
        let Some(item) = stored else {
            if ours {
                self.mission.transfer = None;
            }
            self.counters.mission_refused += 1;
            out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)));
            let why = format!("mission item {seq} requested: the mission has {} items", mission.len());
            statustext(p.link, MavSeverity::MAV_SEVERITY_WARNING, &why, out);
            return;
        };
        let current = vehicle.mission_current() == seq;
        let msg = if int { item_to_int(seq, item, current, p) } else { item_to_float(seq, item, current, p) };
        let Some(msg) = msg else {
            if ours {
                self.mission.transfer = None;
            }
            self.counters.mission_refused += 1;
            out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ERROR)));
            return;
        };
        out.push((p.link, msg.clone()));
        if let Some(Transfer::Download(d)) = &mut self.mission.transfer
            && d.partner == p
        {
            d.complete |= seq + 1 == d.count;
            *d.last = msg;
            d.sent_at_us = now_us;
            d.retries = 0;
        }
    }

    /// A MISSION_ACK from a ground station: ends its download, cancels its upload, or switches the request kind.
    pub(super) fn mission_ack(
        &mut self,
        p: Partner,
        result: MavMissionResult,
        now_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        match &mut self.mission.transfer {
            Some(Transfer::Download(d)) if d.partner == p => self.mission.transfer = None,
            Some(Transfer::Upload(up)) if up.partner == p => match result {
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED => {
                    self.mission.transfer = None;
                    self.counters.mission_abandoned += 1;
                }
                MavMissionResult::MAV_MISSION_UNSUPPORTED => {
                    // It does not speak this kind of request: ask with the other (PX4).
                    up.int_mode = !up.int_mode;
                    up.sent_at_us = now_us;
                    out.push((p.link, request(p, up.items.len() as u16, up.int_mode)));
                }
                _ => {}
            },
            _ => {}
        }
    }

    /// MISSION_CLEAR_ALL.
    pub(super) fn mission_clear_all(
        &mut self,
        vehicle: &mut Vehicle,
        p: Partner,
        plan: MavMissionType,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        if let Some(what) = self.mission_busy(p) {
            let why = format!("mission clear denied: a mission {what} is in progress");
            self.refuse_upload(p, MavMissionResult::MAV_MISSION_DENIED, &why, out);
            return;
        }
        if matches!(&self.mission.transfer, Some(Transfer::Upload(_))) {
            self.counters.mission_abandoned += 1;
        }
        self.mission.transfer = None;
        if matches!(plan, MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL) {
            vehicle.clear_mission();
            self.mission.accepted = None;
        }
        out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_ACCEPTED)));
    }

    /// MISSION_SET_CURRENT: the new current item goes out as MISSION_CURRENT with the vehicle's event; a sequence
    /// number past the end is told to every link in a STATUSTEXT (the message has no acknowledgement).
    pub(super) fn mission_set_current(&mut self, vehicle: &mut Vehicle, seq: u16, out: &mut Vec<(LinkId, MavMessage)>) {
        if let Err(r) = vehicle.set_mission_current(seq) {
            for l in 0..self.links.len() {
                statustext(l, MavSeverity::MAV_SEVERITY_WARNING, reject_text(&r), out);
            }
        }
    }

    /// Sends again what a transfer waits an answer for, once its timeout has passed on the wall clock
    /// (`now_us`), and abandons the transfer after [`MAX_RETRIES`].
    pub(super) fn mission_timeouts(&mut self, now_us: u64, out: &mut Vec<(LinkId, MavMessage)>) {
        let Some(t) = &mut self.mission.transfer else { return };
        let (p, give_up) = match t {
            Transfer::Upload(up) => {
                if now_us.saturating_sub(up.sent_at_us) < ITEM_TIMEOUT_US {
                    return;
                }
                if up.retries < MAX_RETRIES {
                    up.retries += 1;
                    up.sent_at_us = now_us;
                    out.push((up.partner.link, request(up.partner, up.items.len() as u16, up.int_mode)));
                    return;
                }
                (up.partner, format!("mission upload abandoned: no answer for item {}", up.items.len()))
            }
            Transfer::Download(d) => {
                if now_us.saturating_sub(d.sent_at_us) < REPLY_TIMEOUT_US {
                    return;
                }
                if d.complete {
                    // Every item went out; only the partner's ACK is missing.
                    self.mission.transfer = None;
                    return;
                }
                if d.retries < MAX_RETRIES {
                    d.retries += 1;
                    d.sent_at_us = now_us;
                    out.push((d.partner.link, (*d.last).clone()));
                    return;
                }
                (d.partner, "mission download abandoned: no request from the ground station".to_string())
            }
        };
        self.mission.transfer = None;
        self.counters.mission_abandoned += 1;
        out.push((p.link, ack(p, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)));
        statustext(p.link, MavSeverity::MAV_SEVERITY_WARNING, &give_up, out);
    }

    /// True while a mission upload or download is in progress.
    pub fn mission_transfer_in_progress(&self) -> bool {
        self.mission.transfer.is_some()
    }
}
