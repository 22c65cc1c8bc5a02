//! Commands and what they answer: arming and disarming, take-off, the flight modes (and SET_MODE), messages for
//! another system, requested messages and health, the version messages (AUTOPILOT_VERSION, PROTOCOL_VERSION) and
//! home.

use super::*;

#[test]
fn unknown_command_is_unsupported() {
    let mut sim = Sim::new(1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r), Some((MavCmd::MAV_CMD_DO_SET_SERVO, MavResult::MAV_RESULT_UNSUPPORTED)));
    assert_eq!(sim.proto.counters().commands_refused, 1);
    let r = sim.send(0, cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [12345.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_UNSUPPORTED);
}

/// A COMMAND_ACK is addressed to the command's sender (PX4's `MavlinkReceiver::acknowledge`): two ground stations
/// on one link each know their own.
#[test]
fn a_command_ack_is_addressed_to_its_sender() {
    let mut sim = Sim::new(1);
    for (system_id, component_id) in [(255, 190), (42, 7)] {
        let from = MavHeader { system_id, component_id, sequence: 0 };
        let r = sim.send_as(0, &from, cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        let a = r.iter().find_map(|(_, m)| if let MavMessage::COMMAND_ACK(a) = m { Some(a.clone()) } else { None });
        let a = a.expect("an ACK");
        assert_eq!((u32::from(a.target_system), a.target_component), (system_id, component_id));
    }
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
    // No sensor this vehicle does not have: the extended bits (a recovery system is the first of them) stay clear.
    assert!(s.onboard_control_sensors_present_extended.is_empty(), "{s:?}");
    assert!(
        s.onboard_control_sensors_enabled_extended.is_empty() && s.onboard_control_sensors_health_extended.is_empty()
    );
    let gps = sim
        .last(0, |m| match m {
            MavMessage::GPS_RAW_INT(g) => Some(g.fix_type),
            _ => None,
        })
        .unwrap();
    assert_eq!(gps, GpsFixType::GPS_FIX_TYPE_3D_FIX);
}

/// The MAV_PROTOCOL_CAPABILITY bits of the spec (common.xml), by value, for what this vehicle implements.
const CAPABILITIES: [(u64, &str); 12] = [
    (1, "MISSION_FLOAT"),
    (2, "PARAM_FLOAT"),
    (4, "MISSION_INT"),
    (8, "COMMAND_INT"),
    (16, "PARAM_ENCODE_BYTEWISE"),
    (32, "FTP"),
    (64, "SET_ATTITUDE_TARGET"),
    (128, "SET_POSITION_TARGET_LOCAL_NED"),
    (256, "SET_POSITION_TARGET_GLOBAL_INT"),
    (8192, "MAVLINK2"),
    (16384, "MISSION_FENCE"),
    (32768, "MISSION_RALLY"),
];

#[test]
fn autopilot_version_announces_what_is_implemented_and_the_crate_version() {
    let mut sim = Sim::new(1);
    for request in [
        cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        cmd(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ] {
        let r = sim.send(0, request);
        assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
        let v = r
            .iter()
            .find_map(|(_, m)| match m {
                MavMessage::AUTOPILOT_VERSION(v) => Some(v.clone()),
                _ => None,
            })
            .expect("AUTOPILOT_VERSION after the ACK");
        let want: u64 = CAPABILITIES.iter().map(|(bit, _)| bit).sum();
        assert_eq!(v.capabilities.bits(), want, "capabilities {:#x}, expected {want:#x}", v.capabilities.bits());
        let [major, minor, patch, kind] = v.flight_sw_version.to_be_bytes();
        let crate_version: Vec<u8> =
            env!("CARGO_PKG_VERSION").split(['.', '-']).take(3).map(|s| s.parse().unwrap()).collect();
        assert_eq!(vec![major, minor, patch], crate_version);
        if env!("CARGO_PKG_VERSION_PRE").is_empty() {
            assert_eq!(kind, 255, "FIRMWARE_VERSION_TYPE_OFFICIAL for a release");
        }
        assert_eq!(v.uid, 0x5354_0000_0000_0001);
    }
    // Another instance, another uid.
    let mut other = Sim { proto: Protocol::new(3, 1, GeoHome::default()), ..Sim::new(1) };
    let mut request = cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    if let MavMessage::COMMAND_LONG(d) = &mut request {
        d.target_system = 3;
    }
    let r = other.send(0, request);
    let uid = r.iter().find_map(|(_, m)| match m {
        MavMessage::AUTOPILOT_VERSION(v) => Some(v.uid),
        _ => None,
    });
    assert_eq!(uid, Some(0x5354_0000_0000_0003));
}

#[test]
fn flight_sw_version_is_packed_as_px4_packs_it() {
    use crate::protocol::commands::pack_version;
    assert_eq!(pack_version("1", "15", "4", ""), 0x010f_04ff);
    assert_eq!(pack_version("0", "1", "0", ""), 0x0001_00ff);
    assert_eq!(pack_version("2", "0", "1", "rc.1"), 0x0200_01c0);
    assert_eq!(pack_version("2", "0", "1", "beta2"), 0x0200_0180);
    assert_eq!(pack_version("2", "0", "1", "alpha"), 0x0200_0140);
    assert_eq!(pack_version("2", "0", "1", "dev"), 0x0200_0100);
    assert_eq!(pack_version("300", "0", "0", ""), 0xff00_00ff);
}

#[test]
#[allow(deprecated)] // PROTOCOL_VERSION, deprecated in common.xml and still asked for.
fn protocol_version_is_answered_as_px4_answers_it() {
    let mut sim = Sim::new(1);
    for request in [
        cmd(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, [300.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ] {
        let r = sim.send(0, request);
        let ack_at = r.iter().position(|(_, m)| matches!(m, MavMessage::COMMAND_ACK(_))).expect("an ACK");
        assert_eq!(ack(&r).unwrap().1, MavResult::MAV_RESULT_ACCEPTED);
        let (at, v) = r
            .iter()
            .enumerate()
            .find_map(|(i, (_, m))| match m {
                MavMessage::PROTOCOL_VERSION(v) => Some((i, v.clone())),
                _ => None,
            })
            .expect("PROTOCOL_VERSION");
        assert!(at > ack_at, "PROTOCOL_VERSION follows the ACK");
        assert_eq!((v.version, v.min_version, v.max_version), (200, 100, 200));
    }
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
