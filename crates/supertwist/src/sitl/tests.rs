//! The SITL shell and its nodes, stepped without sockets or threads where they can be.

use super::node::log_statustexts;
use super::*;
use crate::autopilot::Vehicle;
use crate::report::ulog_topics::{FlightLog, LogVehicle};

#[test]
fn a_statustext_sent_to_every_link_is_logged_once() {
    let vehicle = Vehicle::new(VehicleConfig {
        airframe: crate::config::load_airframe(Path::new(concat!(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../.."),
            "/sitl/x500.toml"
        )))
        .unwrap(),
        controller: crate::control::ControllerKind::StSmc,
        rates: crate::run::MISSION_RATES,
        world: crate::world::WorldSpec::ideal(),
    });
    let v =
        LogVehicle { system_id: 1, thrust_max: 1.0, omega_max: 1.0, geo: GeoHome::default(), params: vehicle.params() };
    let mut log = FlightLog::new(Vec::new(), &v).unwrap();
    let text = |severity, s: &str| {
        MavMessage::STATUSTEXT(mavlink::dialects::common::STATUSTEXT_DATA {
            severity,
            text: s.into(),
            id: 0,
            chunk_seq: 0,
        })
    };
    use mavlink::dialects::common::MavSeverity::{MAV_SEVERITY_INFO as INFO, MAV_SEVERITY_WARNING as WARNING};
    let mut out = vec![(0, text(INFO, "Armed")), (1, text(INFO, "Armed")), (1, text(WARNING, "refused"))];
    // A long text goes out in chunks, to each link: logged once, whole.
    let long = "a text longer than one STATUSTEXT can carry, so it is sent in chunks";
    crate::protocol::statustext::push(0, WARNING, long, &mut out);
    crate::protocol::statustext::push(1, WARNING, long, &mut out);
    log_statustexts(&mut log, 7_000, &out).unwrap();
    let bytes = log.finish().unwrap();
    // The logged strings: type 'L', level, timestamp, text.
    let mut logged = Vec::new();
    let mut at = 16;
    while at < bytes.len() {
        let size = usize::from(u16::from_le_bytes([bytes[at], bytes[at + 1]]));
        let body = &bytes[at + 3..at + 3 + size];
        if bytes[at + 2] == b'L' {
            let t = u64::from_le_bytes(body[1..9].try_into().unwrap());
            logged.push((body[0], t, String::from_utf8(body[9..].to_vec()).unwrap()));
        }
        at += 3 + size;
    }
    assert_eq!(
        logged,
        [(b'6', 7_000, "Armed".to_string()), (b'4', 7_000, "refused".to_string()), (b'4', 7_000, long.to_string())]
    );
}

#[test]
fn speeds_parse() {
    assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
    assert_eq!("20".parse::<Speed>(), Ok(Speed::Factor(20.0)));
    assert_eq!("0.5".parse::<Speed>(), Ok(Speed::Factor(0.5)));
    for bad in ["0", "-1", "inf", "NaN", "fast", ""] {
        assert!(bad.parse::<Speed>().is_err(), "{bad}");
    }
}

mod node {
    //! A [`Node`] stepped by hand: messages handed in, messages taken out, no socket, no thread, no clock.

    use mavlink::MavHeader;
    use mavlink::dialects::common::{
        COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavLandedState, MavMessage, MavModeFlag, MavResult,
        MavState, MavType,
    };

    use super::super::{Node, NodeLogs, Now, VehicleSpec};
    use crate::autopilot::{FlightMode, VehicleConfig};
    use crate::link::{Inbound, Received};
    use crate::protocol::modes::from_custom_mode;
    use crate::protocol::telemetry::StreamSet;
    use crate::signing::{SigningState, SimSigning};

    const GCS: MavHeader = MavHeader { system_id: 255, component_id: 190, sequence: 0 };

    /// What the vehicle last said about itself, read off the messages it sent.
    #[derive(Debug, Default)]
    struct Seen {
        armed: bool,
        mode: Option<FlightMode>,
        landed: Option<MavLandedState>,
        /// GLOBAL_POSITION_INT's height above home (m).
        height_m: f64,
        acks: Vec<(MavCmd, MavResult)>,
    }

    /// A node of the x500 in the ideal world on one GCS link, and a simulated wall clock that runs with it.
    struct Bench {
        node: Node,
        out: Vec<(usize, MavMessage)>,
        seen: Seen,
        wall_us: u64,
    }

    impl Bench {
        fn new() -> Bench {
            let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
            let spec = VehicleSpec {
                vehicle: VehicleConfig {
                    airframe: crate::config::load_airframe(&root.join("sitl/x500.toml")).unwrap(),
                    controller: crate::control::ControllerKind::StSmc,
                    rates: crate::run::MISSION_RATES,
                    world: crate::world::WorldSpec::ideal(),
                },
                system_id: 1,
                home: crate::geo::GeoHome::default(),
                offset_ne_m: [0.0, 0.0],
                log_dir: None,
                mission: None,
                fence: Default::default(),
                rally: Default::default(),
                auto_start: false,
                exit_on_land: false,
                data: None,
                signing: Default::default(),
            };
            let signing = SimSigning::new(SigningState::shared(None, 0, 0), None, 1);
            let node = Node::new(&spec, &[StreamSet::Normal], NodeLogs::default(), None, signing);
            Bench { node, out: Vec::new(), seen: Seen::default(), wall_us: 0 }
        }

        fn now(&self) -> Now {
            Now { wall_us: self.wall_us, unix_us: 1_700_000_000_000_000 + self.wall_us }
        }

        fn send(&mut self, msg: MavMessage) {
            let m = Inbound { link: 0, header: GCS, message: Received::Message(msg), signed: false };
            self.node.handle(&m, self.now(), &mut self.out);
            self.take();
        }

        fn command(&mut self, command: MavCmd, p: [f32; 7]) -> MavResult {
            self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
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
            }));
            let (c, r) = self.seen.acks.pop().expect("the command is answered at once");
            assert_eq!(c, command);
            r
        }

        /// Steps `seconds` of simulated time, the ground station's heartbeat once a second, the wall clock in step.
        fn fly(&mut self, seconds: f64) {
            let dt_us = 1_000_000 / u64::from(crate::run::MISSION_RATES.control_hz);
            for k in 0..(seconds * 1e6 / dt_us as f64).round() as u64 {
                if k % 1000 == 0 {
                    self.send(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                        custom_mode: 0,
                        mavtype: MavType::MAV_TYPE_GCS,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                        base_mode: MavModeFlag::empty(),
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    }));
                }
                self.node.tick(self.now(), &mut self.out);
                self.take();
                self.wall_us += dt_us;
            }
        }

        /// Reads what came out, for link 0 only (the one link there is).
        fn take(&mut self) {
            for (link, msg) in self.out.drain(..) {
                assert_eq!(link, 0, "the node has one link");
                match msg {
                    MavMessage::HEARTBEAT(h) => {
                        self.seen.armed = h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                        self.seen.mode = from_custom_mode(h.custom_mode).ok();
                    }
                    MavMessage::EXTENDED_SYS_STATE(e) => self.seen.landed = Some(e.landed_state),
                    MavMessage::GLOBAL_POSITION_INT(g) => self.seen.height_m = f64::from(g.relative_alt) / 1e3,
                    MavMessage::COMMAND_ACK(a) => self.seen.acks.push((a.command, a.result)),
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn a_node_arms_takes_off_holds_and_lands_from_messages_alone() {
        let mut b = Bench::new();
        b.fly(1.0);
        assert!(!b.seen.armed);
        assert_eq!(b.seen.landed, Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND));

        let ok = MavResult::MAV_RESULT_ACCEPTED;
        assert_eq!(b.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), ok);
        b.fly(1.5);
        assert!(b.seen.armed, "armed, on the heartbeat");
        let nan = f32::NAN;
        assert_eq!(b.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, nan, nan, nan, nan]), ok);
        b.fly(12.0);
        assert_eq!(b.seen.mode, Some(FlightMode::Loiter), "the take-off settles into AUTO.LOITER");
        assert_eq!(b.seen.landed, Some(MavLandedState::MAV_LANDED_STATE_IN_AIR));
        let takeoff_alt = f64::from(b.node.vehicle().params().get("MIS_TAKEOFF_ALT"));
        assert!((b.seen.height_m - takeoff_alt).abs() < 0.2, "holds {} m, asked {takeoff_alt} m", b.seen.height_m);

        // The hold: 10 s more, still there.
        let held = b.seen.height_m;
        b.fly(10.0);
        assert!((b.seen.height_m - held).abs() < 0.1, "{held} m, then {} m", b.seen.height_m);

        assert_eq!(b.command(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]), ok);
        b.fly(15.0);
        assert_eq!(b.seen.landed, Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND));
        assert!(b.seen.height_m.abs() < 0.1, "on the ground at {} m", b.seen.height_m);
        assert!(!b.seen.armed, "disarmed by itself after the landing");
        assert_eq!(b.node.vehicle().ticks(), 39_500, "the node ticked once per tick it was asked");
    }
}

#[test]
fn the_summary_counts_one_collision_in_the_singular() {
    assert_eq!(super::collisions_text(0), "0 collisions");
    assert_eq!(super::collisions_text(1), "1 collision");
    assert_eq!(super::collisions_text(3), "3 collisions");
}
