//! COMMAND_LONG and COMMAND_INT: each answered with a COMMAND_ACK on the link it came from.

use mavlink::MavlinkVersion;
use mavlink::MessageData;
use mavlink::dialects::common::*;
use mavlink::error::ParserError;
use nalgebra::Vector3;

use super::telemetry::Stream;
use super::{LinkId, Protocol, modes, reject_result, reject_text, statustext};
use crate::autopilot::{FlightMode, Reject, Vehicle};

/// MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming or disarming.
const FORCE_MAGIC: f32 = 21196.0;

/// A command from either message, with COMMAND_INT's coordinates unpacked.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cmd {
    command: MavCmd,
    /// param1…param7; for COMMAND_INT, param5/6 are x/y as floats and param7 is z.
    p: [f32; 7],
    /// Latitude and longitude (deg) of param5/param6 (COMMAND_LONG) or x/y in degE7 (COMMAND_INT).
    lat_lon: (f64, f64),
    /// The altitude frame: GLOBAL (AMSL) for COMMAND_LONG.
    frame: MavFrame,
}

impl Cmd {
    pub(super) fn from_long(d: &COMMAND_LONG_DATA) -> Cmd {
        Cmd {
            command: d.command,
            p: [d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7],
            lat_lon: (f64::from(d.param5), f64::from(d.param6)),
            frame: MavFrame::MAV_FRAME_GLOBAL,
        }
    }

    pub(super) fn from_int(d: &COMMAND_INT_DATA) -> Cmd {
        // INT32_MAX in both x and y means "no position", as NaN does in COMMAND_LONG (PX4's mavlink_receiver.cpp).
        let lat_lon = if d.x == i32::MAX && d.y == i32::MAX {
            (f64::NAN, f64::NAN)
        } else {
            (f64::from(d.x) * 1e-7, f64::from(d.y) * 1e-7)
        };
        Cmd {
            command: d.command,
            p: [d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z],
            lat_lon,
            frame: d.frame,
        }
    }

    /// The legacy SET_MODE message as the DO_SET_MODE it means.
    pub(super) fn set_mode(base_mode: MavModeFlag, custom_mode: u32) -> Cmd {
        let main = ((custom_mode >> 16) & 0xff) as f32;
        let sub = ((custom_mode >> 24) & 0xff) as f32;
        Cmd {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            p: [f32::from(base_mode.bits()), main, sub, 0.0, 0.0, 0.0, 0.0],
            lat_lon: (0.0, 0.0),
            frame: MavFrame::MAV_FRAME_GLOBAL,
        }
    }

    pub(super) fn relative_alt(&self) -> bool {
        matches!(self.frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    }

    /// param1…param7 (COMMAND_INT's x and y as floats in param5/6).
    pub(super) fn params(&self) -> &[f32; 7] {
        &self.p
    }

    /// Latitude and longitude (deg), NaN when the command gave none.
    pub(super) fn lat_lon(&self) -> (f64, f64) {
        self.lat_lon
    }

    /// The frame of the position: COMMAND_INT's, GLOBAL for COMMAND_LONG.
    pub(super) fn frame(&self) -> MavFrame {
        self.frame
    }
}

/// What a command handler decided.
enum Outcome {
    Accepted,
    Refused(MavResult, String),
}

impl From<Result<(), Reject>> for Outcome {
    fn from(r: Result<(), Reject>) -> Self {
        match r {
            Ok(()) => Outcome::Accepted,
            Err(e) => Outcome::Refused(reject_result(&e), reject_text(&e).to_string()),
        }
    }
}

fn refused(result: MavResult, why: impl Into<String>) -> Outcome {
    Outcome::Refused(result, why.into())
}

/// The capabilities AUTOPILOT_VERSION announces: what is implemented, as PX4's `send_autopilot_capabilities`
/// (`src/modules/mavlink/mavlink_main.cpp`) announces its own, less SET_ACTUATOR_TARGET and FLIGHT_TERMINATION,
/// which this vehicle does not honour. SET_ATTITUDE_TARGET: OFFBOARD attitude and body rates
/// (`crate::autopilot` `attitude`). MISSION_FLOAT and MISSION_INT: the float and the int
/// item protocol (`super::mission`); MISSION_FENCE and MISSION_RALLY: fence and rally points over the same protocol
/// (mission_type FENCE and RALLY); PARAM_FLOAT and PARAM_ENCODE_BYTEWISE: parameter values are floats, and the
/// integer parameters are sent as their bytes, as PX4 does (`super::params`).
/// FTP: MAVLink FTP, read-only (`super::ftp`).
fn capabilities() -> MavProtocolCapability {
    #[allow(deprecated)]
    let (param_float, mission_float) = (
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    );
    MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mission_float
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | param_float
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP
}

const fn starts_with(s: &[u8], prefix: &[u8]) -> bool {
    if s.len() < prefix.len() {
        return false;
    }
    let mut i = 0;
    while i < prefix.len() {
        if s[i] != prefix[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// FIRMWARE_VERSION_TYPE of a semantic-version pre-release tag: `alpha…`, `beta…`, `rc…`, anything else is DEV,
/// and no tag is OFFICIAL.
const fn version_type(pre: &str) -> FirmwareVersionType {
    let b = pre.as_bytes();
    if b.is_empty() {
        FirmwareVersionType::FIRMWARE_VERSION_TYPE_OFFICIAL
    } else if starts_with(b, b"alpha") {
        FirmwareVersionType::FIRMWARE_VERSION_TYPE_ALPHA
    } else if starts_with(b, b"beta") {
        FirmwareVersionType::FIRMWARE_VERSION_TYPE_BETA
    } else if starts_with(b, b"rc") {
        FirmwareVersionType::FIRMWARE_VERSION_TYPE_RC
    } else {
        FirmwareVersionType::FIRMWARE_VERSION_TYPE_DEV
    }
}

/// A decimal version component, saturated to a byte.
const fn version_byte(s: &str) -> u32 {
    let b = s.as_bytes();
    let mut v: u32 = 0;
    let mut i = 0;
    while i < b.len() {
        v = v * 10 + (b[i] - b'0') as u32;
        if v > 255 {
            return 255;
        }
        i += 1;
    }
    v
}

/// A semantic version packed as AUTOPILOT_VERSION.flight_sw_version wants it and PX4 fills it
/// (`px4_firmware_version()`): major in bits 24–31, minor 16–23, patch 8–15, FIRMWARE_VERSION_TYPE in 0–7.
pub(super) const fn pack_version(major: &str, minor: &str, patch: &str, pre: &str) -> u32 {
    (version_byte(major) << 24) | (version_byte(minor) << 16) | (version_byte(patch) << 8) | version_type(pre) as u32
}

/// This crate's version (Cargo.toml), packed PX4-style.
const FLIGHT_SW_VERSION: u32 = pack_version(
    env!("CARGO_PKG_VERSION_MAJOR"),
    env!("CARGO_PKG_VERSION_MINOR"),
    env!("CARGO_PKG_VERSION_PATCH"),
    env!("CARGO_PKG_VERSION_PRE"),
);

/// AUTOPILOT_VERSION, answering REQUEST_MESSAGE 148 and REQUEST_AUTOPILOT_CAPABILITIES. `flight_sw_version` is this
/// crate's version; the custom version fields, which PX4 fills with git hashes, are zero (no hash is compiled in).
/// `uid` is stable per instance, as PX4 SITL makes its own (the board's id plus system id − 1): a fixed prefix
/// ("ST") with the system id in the low byte, so vehicles started side by side with `--instance` stay distinct;
/// `uid2` is zero, which tells a reader (MAVSDK's info plugin) to use `uid`.
fn autopilot_version(system_id: u8) -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        uid: 0x5354_0000_0000_0000 | u64::from(system_id),
        flight_sw_version: FLIGHT_SW_VERSION,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

/// PROTOCOL_VERSION, answering MAV_CMD_REQUEST_PROTOCOL_VERSION (519) and REQUEST_MESSAGE 300, with what PX4's
/// `Mavlink::send_protocol_version` sends on a MAVLink 2 link: version 200, min_version 100 (MAVLink 1 is read),
/// max_version 200. The hashes, the first 8 bytes of the spec's and the library's git commits, are zero: PX4 leaves
/// the spec hash zero too, and rust-mavlink does not expose the commit its dialect was generated from. The message
/// (deprecated in common.xml since 2025-11, "support is being removed from flight stacks") is still requested by
/// QGroundControl on every connect; it exists only in MAVLink 2, the only version sent.
#[allow(deprecated)]
pub(super) fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: 200,
        min_version: 100,
        max_version: 200,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

impl Protocol {
    /// Runs a command from the sender of `header` and answers it with a COMMAND_ACK addressed back to that sender
    /// (PX4's `MavlinkReceiver::acknowledge`), so that several ground stations on one link each know their own.
    pub(super) fn command(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        header: &mavlink::MavHeader,
        cmd: &Cmd,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) {
        // Messages a command asks for go out after its ACK.
        let mut follow: Vec<MavMessage> = Vec::new();
        let outcome = self.run(vehicle, link, cmd, &mut follow, out);
        let result = match &outcome {
            Outcome::Accepted => MavResult::MAV_RESULT_ACCEPTED,
            Outcome::Refused(r, _) => *r,
        };
        out.push((
            link,
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: cmd.command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: u8::try_from(header.system_id).unwrap_or(0),
                target_component: header.component_id,
            }),
        ));
        if let Outcome::Refused(_, why) = outcome {
            self.counters.commands_refused += 1;
            if !why.is_empty() {
                statustext(link, MavSeverity::MAV_SEVERITY_WARNING, &why, out);
            }
        }
        out.extend(follow.into_iter().map(|m| (link, m)));
    }

    fn run(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        cmd: &Cmd,
        follow: &mut Vec<MavMessage>,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) -> Outcome {
        let p = &cmd.p;
        match cmd.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == FORCE_MAGIC;
                if p[0] == 1.0 {
                    vehicle.arm(force).into()
                } else if p[0] == 0.0 {
                    vehicle.disarm(force).into()
                } else {
                    refused(MavResult::MAV_RESULT_DENIED, format!("arm/disarm: param1 must be 0 or 1, got {}", p[0]))
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                let tm = vehicle.telemetry();
                let alt = f64::from(p[6]);
                let relative = if !alt.is_finite() || alt == 0.0 {
                    None
                } else if cmd.relative_alt() {
                    Some(alt)
                } else {
                    let rel = alt - self.home.amsl(&tm.home);
                    if rel <= 0.0 {
                        let text = format!("takeoff: {alt:.1} m AMSL is not above home, using MIS_TAKEOFF_ALT");
                        statustext(link, MavSeverity::MAV_SEVERITY_WARNING, &text, out);
                        None
                    } else {
                        Some(rel)
                    }
                };
                let r: Outcome = vehicle.takeoff(relative).into();
                if matches!(r, Outcome::Accepted) {
                    self.failsafe = false;
                }
                r
            }
            MavCmd::MAV_CMD_NAV_LAND => self.mode_command(vehicle.land()),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.mode_command(vehicle.rtl()),
            MavCmd::MAV_CMD_NAV_LOITER_UNLIM => self.mode_command(vehicle.hold()),
            MavCmd::MAV_CMD_MISSION_START => self.mission_start(vehicle, link, p, out),
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                // param2 (reset) restores jump counters and a completed mission's state; there are none here.
                let seq = p[0];
                if seq == -1.0 {
                    return Outcome::Accepted;
                }
                if !(seq.is_finite() && seq >= 0.0 && seq.fract() == 0.0 && seq <= f32::from(u16::MAX)) {
                    return refused(
                        MavResult::MAV_RESULT_DENIED,
                        format!("set mission current: {seq} is not an item number"),
                    );
                }
                vehicle.set_mission_current(seq as u16).into()
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let base = MavModeFlag::from_bits_retain(p[0] as u8);
                if !base.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
                    return refused(
                        MavResult::MAV_RESULT_UNSUPPORTED,
                        "set mode: only PX4 custom modes (base mode with CUSTOM_MODE_ENABLED)",
                    );
                }
                match modes::from_main_sub(p[1] as u8, p[2] as u8) {
                    // PX4's commander answers a mode it cannot enter now (AUTO.MISSION without a mission)
                    // TEMPORARILY_REJECTED: it may be possible once a mission is uploaded.
                    Ok(FlightMode::Mission) => match vehicle.set_mode(FlightMode::Mission) {
                        Err(Reject::Denied(why)) => refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, why),
                        r => self.mode_command(r),
                    },
                    Ok(mode) => self.mode_command(vehicle.set_mode(mode)),
                    Err(e) => refused(MavResult::MAV_RESULT_UNSUPPORTED, e.text()),
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0];
                let Some(stream) = (id >= 0.0).then(|| Stream::from_message_id(id as u32)).flatten() else {
                    return refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("message {id} is not streamed"));
                };
                let interval = p[1];
                let interval_us = if interval == -1.0 {
                    None
                } else if interval == 0.0 {
                    self.link_mut(link).schedule.default_interval_us(stream)
                } else if interval > 0.0 && interval.is_finite() {
                    Some(interval as u64)
                } else {
                    return refused(MavResult::MAV_RESULT_DENIED, format!("message interval {interval} us is invalid"));
                };
                let now = vehicle.time_us();
                self.link_mut(link).schedule.set_interval(stream, interval_us, now);
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
                let id = p[0];
                let stream = (id >= 0.0).then(|| Stream::from_message_id(id as u32)).flatten();
                let interval_us = match stream {
                    None => 0,
                    Some(s) => {
                        self.link_mut(link).schedule.interval_us(s).map_or(-1, |i| i.min(i32::MAX as u64) as i32)
                    }
                };
                follow.push(MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                    interval_us,
                    message_id: id.clamp(0.0, 65_535.0) as u16,
                }));
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = p[0];
                match id as i64 {
                    148 => follow.push(autopilot_version(self.system_id)),
                    300 => follow.push(protocol_version()),
                    395 => follow.push(self.served.component_information(vehicle)),
                    397 => follow.push(self.served.component_metadata(vehicle)),
                    i if i >= 0 && Stream::from_message_id(i as u32).is_some() => {
                        let s = Stream::from_message_id(i as u32).expect("checked");
                        let msgs = self.build_now(vehicle, link, s);
                        // PX4's `handle_request_message_command`: DENIED when the stream has nothing to send (no
                        // battery, a sensor off), so that an ACCEPTED is always followed by the message.
                        if msgs.is_empty() {
                            return refused(MavResult::MAV_RESULT_DENIED, format!("message {id}: nothing to send now"));
                        }
                        follow.extend(msgs);
                    }
                    _ => {
                        return refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("message {id} cannot be requested"));
                    }
                }
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                follow.push(autopilot_version(self.system_id));
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => {
                follow.push(protocol_version());
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_GET_HOME_POSITION => {
                follow.extend(self.build_now(vehicle, link, Stream::HomePosition));
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_DO_SET_HOME => {
                let here = vehicle.telemetry().state.position;
                let home = if p[0] == 1.0 {
                    here
                } else {
                    let (lat, lon) = cmd.lat_lon;
                    let alt = f64::from(p[6]);
                    if !(lat.is_finite() && lon.is_finite() && alt.is_finite()) || lat.abs() > 90.0 || lon.abs() > 180.0
                    {
                        return refused(MavResult::MAV_RESULT_DENIED, "set home: invalid latitude/longitude/altitude");
                    }
                    let mut h = self.home.to_local(lat, lon);
                    h.z = if cmd.relative_alt() { vehicle.telemetry().home.z + alt } else { alt - self.home.alt_m };
                    h
                };
                if (home - Vector3::new(here.x, here.y, home.z)).xy().norm() > 10_000.0 {
                    return refused(MavResult::MAV_RESULT_DENIED, "set home: more than 10 km away");
                }
                vehicle.set_home(home);
                self.last_home = Some(home);
                let msgs = self.build_now(vehicle, link, Stream::HomePosition);
                for l in 0..self.links.len() {
                    out.extend(msgs.iter().cloned().map(|m| (l, m)));
                }
                Outcome::Accepted
            }
            MavCmd::MAV_CMD_INJECT_FAILURE => inject_failure(vehicle, p),
            MavCmd::MAV_CMD_DO_REPOSITION => match self.reposition(vehicle, cmd) {
                Ok(()) => self.mode_command(Ok(())),
                Err((result, why)) => Outcome::Refused(result, why),
            },
            MavCmd::MAV_CMD_DO_ORBIT => match self.orbit(vehicle, cmd) {
                Ok(()) => self.mode_command(Ok(())),
                Err((result, why)) => Outcome::Refused(result, why),
            },
            other => refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("command {} is not supported", other as u32)),
        }
    }

    /// MAV_CMD_MISSION_START as PX4 runs it: AUTO.MISSION from item param1 (−1 or NaN: the current item), then arm.
    /// DENIED without a mission or for a first item past its end; TEMPORARILY_REJECTED when arming is refused.
    /// param2 (the last item) is not honoured: the mission runs to its end, and a STATUSTEXT says so when param2
    /// asks to stop early.
    fn mission_start(
        &mut self,
        vehicle: &mut Vehicle,
        link: LinkId,
        p: &[f32; 7],
        out: &mut Vec<(LinkId, MavMessage)>,
    ) -> Outcome {
        let count = vehicle.mission().len();
        let first = if count > 0 && p[0].is_finite() && p[0] >= 0.0 {
            if p[0].fract() != 0.0 || p[0] as usize >= count {
                return refused(
                    MavResult::MAV_RESULT_DENIED,
                    format!("mission start: first item {} does not exist (the mission has {count} items)", p[0]),
                );
            }
            Some(p[0] as u16)
        } else {
            None
        };
        if let Err(r) = vehicle.start_mission(first) {
            return Err(r).into();
        }
        self.failsafe = false;
        let last = p[1];
        if last.is_finite() && last > 0.0 && (last as usize) < count.saturating_sub(1) {
            let text = format!("mission start: last item {last} is not honoured; flying to the end");
            statustext(link, MavSeverity::MAV_SEVERITY_NOTICE, &text, out);
        }
        match vehicle.arm(false) {
            Ok(()) => Outcome::Accepted,
            Err(r) => refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, reject_text(&r)),
        }
    }

    /// A mode-changing command: success clears the failsafe state.
    fn mode_command(&mut self, r: Result<(), Reject>) -> Outcome {
        if r.is_ok() {
            self.failsafe = false;
        }
        r.into()
    }
}

/// MAV_CMD_INJECT_FAILURE (420) as PX4 answers it (`mavlink_receiver.cpp`, the simulators' failure handlers):
/// DENIED while SYS_FAILURE_EN is 0; with 1, param1 (FAILURE_UNIT) and param2 (FAILURE_TYPE) are rounded as PX4
/// rounds them (`(int)(x + 0.5)`), param3 is the instance (0 = all, N = the N-th, 1-based) and, when param3 is NaN,
/// param4 is the instance bitmask (bit 0 = the first). ACCEPTED once the world has the failure, and a STATUSTEXT
/// says what failed; UNSUPPORTED, with a STATUSTEXT saying why, for a combination the world does not simulate
/// ([`crate::world::faults::supported`]) or an instance that does not exist (as PX4's battery simulator answers an
/// instance other than 0).
///
/// Where this differs from PX4: PX4 leaves a unit that no module handles unanswered (the ground station times out);
/// here every unit is answered, UNSUPPORTED when it is not simulated. With a bitmask, the instances are injected
/// in order and the first refused one ends the command: those before it stay injected, each announced.
fn inject_failure(vehicle: &mut Vehicle, p: &[f32; 7]) -> Outcome {
    use crate::world::{FailureType, FailureUnit};
    if vehicle.params().get("SYS_FAILURE_EN") < 0.5 {
        return refused(MavResult::MAV_RESULT_DENIED, "failure injection is disabled (SYS_FAILURE_EN is 0)");
    }
    let number = |x: f32| (x.is_finite() && x > -0.5).then_some((x + 0.5) as u32);
    let Some(unit) = number(p[0]).and_then(FailureUnit::from_mavlink) else {
        return refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("failure unit {} is not simulated", p[0]));
    };
    let Some(kind) = number(p[1]).and_then(FailureType::from_mavlink) else {
        return refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("failure type {} is not simulated", p[1]));
    };
    let instances: Vec<u8> = if p[2].is_nan() {
        let mask = number(p[3]).unwrap_or(0);
        (0..8u8).filter(|b| mask & (1 << b) != 0).map(|b| b + 1).collect()
    } else {
        match number(p[2]).and_then(|i| u8::try_from(i).ok()) {
            Some(i) => vec![i],
            None => Vec::new(),
        }
    };
    if instances.is_empty() {
        return refused(MavResult::MAV_RESULT_UNSUPPORTED, format!("{}: no such instance", unit.name()));
    }
    for instance in instances {
        if let Err(r) = vehicle.inject_failure(unit, kind, instance) {
            return Err(r).into();
        }
    }
    Outcome::Accepted
}

/// A COMMAND_ACK for a command id the dialect's `MavCmd` does not know. rust-mavlink cannot decode a COMMAND_LONG
/// or COMMAND_INT carrying such an id (the whole message fails with `InvalidEnum`), nor encode a COMMAND_ACK
/// with it; the link layer can still answer it with this, serialised with
/// `MAVLinkV2MessageRaw::serialize_message_data`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawCommandAck {
    /// The command id, as received.
    pub command: u16,
    /// MAV_RESULT.
    pub result: u8,
}

impl MessageData for RawCommandAck {
    type Message = MavMessage;
    const ID: u32 = COMMAND_ACK_DATA::ID;
    const NAME: &'static str = COMMAND_ACK_DATA::NAME;
    const EXTRA_CRC: u8 = COMMAND_ACK_DATA::EXTRA_CRC;
    const ENCODED_LEN: usize = COMMAND_ACK_DATA::ENCODED_LEN;

    fn ser(&self, version: MavlinkVersion, payload: &mut [u8]) -> usize {
        let [lo, hi] = self.command.to_le_bytes();
        payload[..3].copy_from_slice(&[lo, hi, self.result]);
        match version {
            // MAVLink 2 drops trailing zero bytes (keeping at least one).
            MavlinkVersion::V2 => payload[..3].iter().rposition(|b| *b != 0).map_or(1, |i| i + 1),
            MavlinkVersion::V1 => 3,
        }
    }

    fn deser(_version: MavlinkVersion, payload: &[u8]) -> Result<Self, ParserError> {
        let mut b = [0u8; 3];
        let n = payload.len().min(3);
        b[..n].copy_from_slice(&payload[..n]);
        Ok(RawCommandAck { command: u16::from_le_bytes([b[0], b[1]]), result: b[2] })
    }
}

/// For a frame the dialect could not decode: if it is a COMMAND_LONG (76) or COMMAND_INT (75) addressed to
/// `system_id` (or 0) and component 1 (or 0), the UNSUPPORTED acknowledgement it is owed. `payload` is the frame's
/// payload as received (MAVLink 2 may have truncated trailing zeros).
pub fn ack_for_undecodable(system_id: u8, message_id: u32, payload: &[u8]) -> Option<RawCommandAck> {
    if message_id != COMMAND_LONG_DATA::ID && message_id != COMMAND_INT_DATA::ID {
        return None;
    }
    // Both messages put the command at bytes 28–29 and the target system and component at 30 and 31.
    let byte = |i: usize| payload.get(i).copied().unwrap_or(0);
    let command = u16::from_le_bytes([byte(28), byte(29)]);
    let (ts, tc) = (byte(30), byte(31));
    let for_us = (ts == 0 || ts == system_id) && (tc == 0 || tc == super::COMPONENT_ID);
    for_us.then_some(RawCommandAck { command, result: MavResult::MAV_RESULT_UNSUPPORTED as u8 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undecodable_commands_get_unsupported() {
        let mut payload = vec![0u8; 33];
        payload[28..30].copy_from_slice(&54_321u16.to_le_bytes());
        payload[30] = 1;
        payload[31] = 1;
        let ack = ack_for_undecodable(1, 76, &payload).unwrap();
        assert_eq!(ack, RawCommandAck { command: 54_321, result: 3 });
        // The rust-mavlink frame round-trips through the real COMMAND_ACK layout.
        let mut buf = [0u8; 3];
        let n = ack.ser(MavlinkVersion::V2, &mut buf);
        assert_eq!(&buf[..n], &[0x31, 0xd4, 3]);
        payload[30] = 7;
        assert_eq!(ack_for_undecodable(1, 76, &payload), None);
        assert_eq!(ack_for_undecodable(1, 0, &payload), None);
        // Truncated payloads read as zeros: target 0 (everyone).
        assert!(ack_for_undecodable(1, 75, &payload[..30]).is_some());
    }
}
