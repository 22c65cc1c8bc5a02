//! The protocol driven directly, message by message, against a real vehicle stepped at 1 kHz.

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use mavlink::MavHeader;
use mavlink::dialects::common::*;

use super::{GeoHome, LinkId, Protocol};
use crate::autopilot::{Vehicle, VehicleConfig};
use crate::config::load_airframe;
use crate::control::ControllerKind;
use crate::sim::Rates;

const GCS: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

/// pymavlink's usual position-only type_mask: velocity, acceleration, yaw and yaw rate ignored.
const POS_ONLY: u16 = 0b1101_1111_1000;
/// Position and yaw; velocity, acceleration and yaw rate ignored.
const POS_YAW: u16 = 0b1001_1111_1000;

struct Sim {
    vehicle: Vehicle,
    proto: Protocol,
    out: Vec<(LinkId, MavMessage)>,
}

impl Sim {
    fn new(links: usize) -> Sim {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sitl/x500.toml");
        let airframe = load_airframe(&path).expect("x500 loads");
        let vehicle = Vehicle::new(VehicleConfig {
            airframe,
            controller: ControllerKind::StSmc,
            rates: Rates { physics_hz: 1000, control_hz: 1000 },
        });
        Sim { vehicle, proto: Protocol::new(1, links, GeoHome::default()), out: Vec::new() }
    }

    /// Hands `msg` to the protocol on `link`; returns what it answered at once.
    fn send(&mut self, link: LinkId, msg: MavMessage) -> Vec<(LinkId, MavMessage)> {
        let mut out = Vec::new();
        self.proto.handle(&mut self.vehicle, link, &GCS, &msg, &mut out);
        out
    }

    /// One tick of the protocol without stepping the vehicle.
    fn tick(&mut self) -> Vec<(LinkId, MavMessage)> {
        let mut out = Vec::new();
        self.proto.tick(&mut self.vehicle, &mut out);
        out
    }

    /// Flies `seconds` of simulated time, sending `setpoint` (if any) at 20 Hz on link 0, and keeps everything the
    /// protocol said in `self.out`.
    fn fly(&mut self, seconds: f64, setpoint: Option<&MavMessage>) {
        self.out.clear();
        let steps = (seconds * 1000.0).round() as u64;
        for i in 0..steps {
            if let Some(sp) = setpoint
                && i % 50 == 0
            {
                let replies = self.send(0, sp.clone());
                self.out.extend(replies);
            }
            self.vehicle.step();
            self.proto.tick(&mut self.vehicle, &mut self.out);
        }
    }

    /// The last message on `link` that `pick` accepts, from the last [`Sim::fly`].
    fn last<T>(&self, link: LinkId, pick: impl Fn(&MavMessage) -> Option<T>) -> Option<T> {
        self.out.iter().rev().filter(|(l, _)| *l == link).find_map(|(_, m)| pick(m))
    }

    fn count(&self, link: LinkId, id: u32) -> usize {
        self.out.iter().filter(|(l, m)| *l == link && mavlink::Message::message_id(m) == id).count()
    }

    fn arm(&mut self) {
        let r = self.send(0, cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED)));
    }

    /// Arms and climbs to 2 m above home, AUTO.TAKEOFF then AUTO.LOITER.
    fn take_off_to_2m(&mut self) {
        self.arm();
        let r = self.send(0, cmd(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, 490.0]));
        assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_ACCEPTED)));
        self.fly(12.0, None);
    }
}

fn cmd(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn setpoint(frame: MavFrame, mask: u16, xyz: [f32; 3], yaw: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: xyz[0],
        y: xyz[1],
        z: xyz[2],
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
    })
}

fn param_set(name: &str, value: f32, param_type: MavParamType) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type,
    })
}

fn set_mode_offboard() -> MavMessage {
    cmd(MavCmd::MAV_CMD_DO_SET_MODE, [f32::from(1u8 | 4 | 8 | 16), 6.0, 0.0, 0.0, 0.0, 0.0, 0.0])
}

fn ack(out: &[(LinkId, MavMessage)]) -> Option<(MavCmd, MavResult)> {
    out.iter().find_map(|(_, m)| match m {
        MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
        _ => None,
    })
}

fn texts(out: &[(LinkId, MavMessage)]) -> Vec<String> {
    out.iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

fn heartbeat(m: &MavMessage) -> Option<HEARTBEAT_DATA> {
    match m {
        MavMessage::HEARTBEAT(h) => Some(h.clone()),
        _ => None,
    }
}

fn local_position(m: &MavMessage) -> Option<LOCAL_POSITION_NED_DATA> {
    match m {
        MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
        _ => None,
    }
}

#[test]
fn heartbeat_is_px4_encoded_at_1hz() {
    let mut sim = Sim::new(2);
    let first = sim.tick();
    let hb = first.iter().find_map(|(l, m)| (*l == 0).then(|| heartbeat(m)).flatten()).expect("heartbeat at t = 0");
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.custom_mode, 3 << 16, "POSCTL");
    // CUSTOM_MODE_ENABLED | STABILIZE | GUIDED | MANUAL_INPUT (PX4's flags for POSCTL), not armed.
    assert_eq!(hb.base_mode.bits(), 1 | 8 | 16 | 64);
    assert_eq!(hb.system_status, MavState::MAV_STATE_STANDBY);
    assert_eq!(hb.mavlink_version, 3);
    sim.fly(10.0, None);
    // Due at 1, 2, …, 10 s (the one at 0 went out above).
    assert_eq!(sim.count(0, 0), 10);
    assert_eq!(sim.count(1, 0), 10);
}

#[test]
fn attitude_streams_at_50hz_in_sim_time() {
    let mut sim = Sim::new(2);
    sim.tick();
    sim.fly(2.0, None);
    assert_eq!(sim.count(0, 30), 100);
    assert_eq!(sim.count(1, 30), 100);
    assert_eq!(sim.count(0, 32), 100);
    assert_eq!(sim.count(0, 24), 10, "GPS_RAW_INT at 5 Hz");
    assert_eq!(sim.count(0, 74), 8, "VFR_HUD at 4 Hz");
    assert_eq!(sim.count(0, 242), 1, "HOME_POSITION at 0.5 Hz");
    assert_eq!(sim.count(0, 251), 0, "NAMED_VALUE_FLOAT off by default");
    let att = sim.last(0, |m| match m {
        MavMessage::ATTITUDE(a) => Some(a.clone()),
        _ => None,
    });
    assert_eq!(att.unwrap().time_boot_ms, 2000);
}

#[test]
fn set_message_interval_changes_one_link() {
    let mut sim = Sim::new(2);
    sim.tick();
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, MavResult::MAV_RESULT_ACCEPTED)));
    sim.send(0, cmd(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [251.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    sim.send(0, cmd(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [32.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    sim.fly(2.0, None);
    // A new interval starts at once (the first at 1 ms), then every 100 ms: 0.001, 0.1, …, 2.0 s.
    assert_eq!(sim.count(0, 30), 21, "ATTITUDE at 10 Hz on link 0");
    assert_eq!(sim.count(1, 30), 100, "link 1 keeps 50 Hz");
    assert_eq!(sim.count(0, 32), 0, "LOCAL_POSITION_NED off");
    // Ten named values every 20 ms (disarmed, the sliding variables are zero, not NaN).
    assert_eq!(sim.count(0, 251), 101 * 10);
    assert_eq!(sim.proto.stream_interval_us(0, 30), Some(100_000));
    // 0 restores the default.
    sim.send(0, cmd(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(sim.proto.stream_interval_us(0, 30), Some(20_000));
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [9999.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
    let r = sim.send(1, cmd(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(r.iter().any(|(l, m)| *l == 1
        && matches!(m, MavMessage::MESSAGE_INTERVAL(i) if i.interval_us == 20_000 && i.message_id == 30)));
}

#[test]
fn unknown_command_is_unsupported() {
    let mut sim = Sim::new(1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_DO_SET_SERVO, MavResult::MAV_RESULT_UNSUPPORTED)));
    assert_eq!(sim.proto.counters().commands_refused, 1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [12345.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
}

#[test]
fn arm_is_accepted_and_heartbeat_says_armed() {
    let mut sim = Sim::new(1);
    sim.arm();
    sim.fly(1.0, None);
    let hb = sim.last(0, heartbeat).expect("a heartbeat within 1 s");
    assert!(hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
    assert!(texts(&sim.out).iter().any(|t| t == "Armed"), "{:?}", texts(&sim.out));
}

#[test]
fn disarm_is_refused_in_the_air_unless_forced() {
    let mut sim = Sim::new(1);
    sim.take_off_to_2m();
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]));
    assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_DENIED)));
    assert!(texts(&r).iter().any(|t| t.contains("in the air")), "{:?}", texts(&r));
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
}

#[test]
fn takeoff_to_2m_reads_back_in_local_and_global_position() {
    let mut sim = Sim::new(1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 490.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "disarmed");
    sim.take_off_to_2m();
    let p = sim.last(0, local_position).unwrap();
    assert!((p.z + 2.0).abs() < 0.15, "z = {}", p.z);
    assert!(p.x.abs() < 0.1 && p.y.abs() < 0.1);
    let g = sim
        .last(0, |m| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(g.clone()),
            _ => None,
        })
        .unwrap();
    assert!((g.relative_alt - 2000).abs() < 150, "{}", g.relative_alt);
    assert!((g.alt - 490_000).abs() < 150);
    assert!((f64::from(g.lat) * 1e-7 - 47.397742).abs() < 1e-6);
    // Take-off complete: AUTO.LOITER.
    assert_eq!(sim.last(0, heartbeat).unwrap().custom_mode, (4 << 16) | (3 << 24));
    let t = texts(&sim.out);
    assert!(t.iter().any(|t| t == "Takeoff complete"), "{t:?}");
    let landed = sim.last(0, |m| match m {
        MavMessage::EXTENDED_SYS_STATE(e) => Some(e.landed_state),
        _ => None,
    });
    assert_eq!(landed, Some(MavLandedState::MAV_LANDED_STATE_IN_AIR));
}

#[test]
fn offboard_setpoint_5m_north_is_flown() {
    let mut sim = Sim::new(1);
    sim.take_off_to_2m();
    let sp = setpoint(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [5.0, 0.0, -2.0], 0.0);
    let r = sim.send(0, set_mode_offboard());
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "no setpoint stream yet");
    sim.fly(0.5, Some(&sp));
    let r = sim.send(0, set_mode_offboard());
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    sim.fly(12.0, Some(&sp));
    assert_eq!(sim.last(0, heartbeat).unwrap().custom_mode, 6 << 16, "OFFBOARD");
    let p = sim.last(0, local_position).unwrap();
    assert!((p.x - 5.0).abs() < 0.2 && p.y.abs() < 0.2 && (p.z + 2.0).abs() < 0.2, "{p:?}");
    let target = sim
        .last(0, |m| match m {
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
            _ => None,
        })
        .unwrap();
    assert!((target.x - 5.0).abs() < 0.05 && (target.z + 2.0).abs() < 0.05);
    assert_eq!(sim.proto.counters().setpoints_refused, 0);
}

#[test]
fn yaw_setpoint_east_reads_plus_half_pi() {
    let mut sim = Sim::new(1);
    sim.take_off_to_2m();
    let sp = setpoint(MavFrame::MAV_FRAME_LOCAL_NED, POS_YAW, [0.0, 0.0, -2.0], FRAC_PI_2 as f32);
    sim.fly(0.5, Some(&sp));
    assert_eq!(ack(&sim.send(0, set_mode_offboard())).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    sim.fly(10.0, Some(&sp));
    let att = sim
        .last(0, |m| match m {
            MavMessage::ATTITUDE(a) => Some(a.clone()),
            _ => None,
        })
        .unwrap();
    assert!((f64::from(att.yaw) - FRAC_PI_2).abs() < 0.05, "yaw = {}", att.yaw);
    let g = sim
        .last(0, |m| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(g.hdg),
            _ => None,
        })
        .unwrap();
    assert!((i32::from(g) - 9000).abs() < 300, "hdg = {g}");
}

#[test]
fn nan_setpoint_is_refused_with_a_statustext() {
    let mut sim = Sim::new(1);
    let before = sim.vehicle.telemetry().reference;
    let r = sim.send(0, setpoint(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [f32::NAN, 0.0, -2.0], 0.0));
    assert!(texts(&r).iter().any(|t| t.contains("NaN")), "{:?}", texts(&r));
    let r2 = sim.send(0, setpoint(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [f32::INFINITY, 0.0, -2.0], 0.0));
    assert!(texts(&r2).is_empty(), "the same refusal is not repeated within a second");
    assert_eq!(sim.proto.counters().setpoints_refused, 2);
    // It never became a target: OFFBOARD still has no setpoint stream.
    assert_eq!(ack(&sim.send(0, set_mode_offboard())).unwrap().1, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert_eq!(sim.vehicle.telemetry().reference, before);
    // A mask the controller cannot fly is refused too.
    let r = sim.send(0, setpoint(MavFrame::MAV_FRAME_LOCAL_NED, 0b1101_1100_0111, [0.0, 0.0, 0.0], 0.0));
    assert!(texts(&r).join(" ").contains("a position is required"), "{:?}", texts(&r));
}

#[test]
fn param_set_out_of_range_answers_the_value_in_force() {
    let mut sim = Sim::new(2);
    let r = sim.send(0, param_set("MIS_TAKEOFF_ALT", 1000.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    let pv = r
        .iter()
        .find_map(|(l, m)| match m {
            MavMessage::PARAM_VALUE(p) => Some((*l, p.clone())),
            _ => None,
        })
        .unwrap();
    assert_eq!(pv.0, 0);
    assert_eq!(pv.1.param_value, 2.5);
    assert_eq!(pv.1.param_id.to_str().unwrap(), "MIS_TAKEOFF_ALT");
    assert!(!texts(&r).is_empty());
    // Accepted: every link hears it.
    let r = sim.send(0, param_set("MIS_TAKEOFF_ALT", 3.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    assert_eq!(r.iter().filter(|(_, m)| matches!(m, MavMessage::PARAM_VALUE(p) if p.param_value == 3.0)).count(), 2);
    // INT32 bytewise, as PX4.
    let r = sim.send(0, param_set("CTRL_TYPE", f32::from_bits(1), MavParamType::MAV_PARAM_TYPE_INT32));
    let v = r.iter().find_map(|(_, m)| match m {
        MavMessage::PARAM_VALUE(p) => Some(p.clone()),
        _ => None,
    });
    let v = v.unwrap();
    assert_eq!((v.param_value.to_bits(), v.param_type), (1, MavParamType::MAV_PARAM_TYPE_INT32));
    sim.fly(0.01, None);
    assert!(texts(&sim.out).iter().any(|t| t.starts_with("Controller:")));
    let r = sim.send(0, param_set("NO_SUCH_PARAM", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32));
    assert!(texts(&r).iter().any(|t| t.contains("unknown parameter")));
}

#[test]
fn param_list_is_paced_and_complete() {
    let mut sim = Sim::new(1);
    sim.send(0, MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 0 }));
    sim.fly(0.2, None);
    let values: Vec<PARAM_VALUE_DATA> = sim
        .out
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::PARAM_VALUE(p) => Some(p.clone()),
            _ => None,
        })
        .collect();
    let n = sim.vehicle.params().len();
    assert_eq!(values.len(), n);
    for (i, v) in values.iter().enumerate() {
        assert_eq!((usize::from(v.param_index), usize::from(v.param_count)), (i, n));
    }
    let r = sim.send(
        0,
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "COM_OF_LOSS_T".into(),
        }),
    );
    assert!(matches!(&r[0].1, MavMessage::PARAM_VALUE(p) if p.param_value == 1.0));
}

#[test]
fn messages_for_another_system_are_ignored() {
    let mut sim = Sim::new(1);
    let mut m = cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_system = 42;
    }
    assert!(sim.send(0, m.clone()).is_empty());
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_system = 1;
        c.target_component = 100;
    }
    assert!(sim.send(0, m).is_empty());
    assert_eq!(sim.proto.counters().not_for_us, 2);
    assert!(!sim.vehicle.telemetry().armed);
}

#[test]
fn stick_modes_are_refused_and_legacy_set_mode_works() {
    let mut sim = Sim::new(1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
    assert!(texts(&r).iter().any(|t| t.contains("MANUAL")));
    let r = sim.send(
        0,
        MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: (4 << 16) | (3 << 24),
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }),
    );
    assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED)));
    sim.fly(1.0, None);
    assert_eq!(sim.last(0, heartbeat).unwrap().custom_mode, (4 << 16) | (3 << 24));
    assert!(texts(&sim.out).iter().any(|t| t == "Mode: AUTO.LOITER"));
}

#[test]
fn requested_messages_and_health() {
    let mut sim = Sim::new(1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    let caps = r.iter().find_map(|(_, m)| match m {
        MavMessage::AUTOPILOT_VERSION(v) => Some(v.capabilities.bits()),
        _ => None,
    });
    let caps = caps.expect("AUTOPILOT_VERSION");
    for bit in [8192u64, 4, 8, 2, 128] {
        assert_ne!(caps & bit, 0, "capability {bit}");
    }
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(r.iter().any(|(_, m)| matches!(m, MavMessage::AUTOPILOT_VERSION(_))));
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let home = r.iter().find_map(|(_, m)| match m {
        MavMessage::HOME_POSITION(h) => Some(h.clone()),
        _ => None,
    });
    assert_eq!(home.unwrap().altitude, 488_000);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]));
    assert!(r.iter().any(|(_, m)| matches!(m, MavMessage::HOME_POSITION(_))));
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_DENIED);

    sim.fly(1.0, None);
    let s = sim
        .last(0, |m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.clone()),
            _ => None,
        })
        .unwrap();
    let (present, health) = (s.onboard_control_sensors_present.bits(), s.onboard_control_sensors_health.bits());
    assert_ne!(present & health & 0x20, 0, "GPS present and healthy");
    assert_ne!(present & health & 0x1000_0000, 0, "pre-arm checks pass");
    let gps = sim
        .last(0, |m| match m {
            MavMessage::GPS_RAW_INT(g) => Some(g.fix_type),
            _ => None,
        })
        .unwrap();
    assert_eq!(gps, GpsFixType::GPS_FIX_TYPE_3D_FIX);
}

#[test]
fn set_home_moves_home_position() {
    let mut sim = Sim::new(2);
    let geo = GeoHome::default();
    let (lat, lon) = geo.to_geo(&nalgebra::Vector3::new(10.0, -20.0, 0.0));
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_DO_SET_HOME, [0.0, 0.0, 0.0, 0.0, lat as f32, lon as f32, 490.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
    let home = r.iter().find_map(|(l, m)| match m {
        MavMessage::HOME_POSITION(h) if *l == 1 => Some(h.clone()),
        _ => None,
    });
    let home = home.expect("HOME_POSITION on every link");
    // f32 degrees carry about 0.5 m of resolution.
    assert!((home.x - 10.0).abs() < 1.0 && (home.y - 20.0).abs() < 1.0 && (home.z + 2.0).abs() < 1e-3, "{home:?}");
}
