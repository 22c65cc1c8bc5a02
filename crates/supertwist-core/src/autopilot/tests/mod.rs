//! The flight logic, flown: arming rules, take-off, hold, land and auto-disarm, return-to-launch, OFFBOARD and its
//! setpoint-loss failsafe, parameters.

use std::path::Path;

use nalgebra::Vector3;

use super::*;

mod fence;
mod guided;
mod mission;
mod offboard_mode;
mod stream;
mod takeoff;
use crate::config::load_airframe;
use crate::control::ControllerKind;
use crate::sim::Rates;

/// An x500 flying ST-SMC at 1 kHz, on the ground at home.
pub(super) fn vehicle() -> Vehicle {
    vehicle_with(ControllerKind::StSmc)
}

/// An x500 flying `controller` at 1 kHz in the ideal world, on the ground at home.
pub(super) fn vehicle_with(controller: ControllerKind) -> Vehicle {
    let airframe =
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap();
    Vehicle::new(VehicleConfig {
        airframe,
        controller,
        rates: Rates { physics_hz: 1000, control_hz: 1000 },
        world: crate::world::WorldSpec::ideal(),
    })
}

/// Steps until `cond` holds or `max_s` of simulated time pass; returns whether it held.
pub(super) fn fly_until(v: &mut Vehicle, max_s: f64, mut cond: impl FnMut(&mut Vehicle) -> bool) -> bool {
    let end = v.time_s() + max_s;
    while v.time_s() < end {
        v.step();
        if cond(v) {
            return true;
        }
    }
    false
}

fn offboard_to(v: &mut Vehicle, p: Vector3<f64>, yaw: Option<f64>) {
    v.set_offboard_setpoint(Setpoint { position: Some(p), yaw, ..Setpoint::default() }).unwrap();
}

#[test]
fn takeoff_needs_arming_then_climbs_and_holds() {
    let mut v = vehicle();
    assert!(matches!(v.takeoff(None), Err(Reject::TemporarilyRejected(_))));
    v.arm(false).unwrap();
    v.takeoff(Some(3.0)).unwrap();
    assert_eq!(v.mode(), FlightMode::Takeoff);
    assert!(fly_until(&mut v, 20.0, |v| v.mode() == FlightMode::Loiter), "take-off never completed");
    let t = v.telemetry();
    assert!((t.state.position.z - 3.0).abs() < 0.2, "altitude {}", t.state.position.z);
    assert_eq!(t.landed, LandedState::InAir);
    let events = v.take_events();
    assert!(events.contains(&Event::Armed) && events.contains(&Event::TakeoffComplete));
    // Holding: after 5 s the vehicle is still there.
    fly_until(&mut v, 5.0, |_| false);
    assert!((v.telemetry().state.position - Vector3::new(0.0, 0.0, 3.0)).norm() < 0.1);
}

#[test]
fn disarm_in_the_air_is_refused_unless_forced() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    v.takeoff(Some(2.0)).unwrap();
    fly_until(&mut v, 20.0, |v| v.mode() == FlightMode::Loiter);
    assert!(matches!(v.disarm(false), Err(Reject::Denied(_))));
    assert!(v.telemetry().armed);
    v.disarm(true).unwrap();
    assert!(!v.telemetry().armed);
}

#[test]
fn land_touches_down_and_disarms_after_the_delay() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    v.takeoff(Some(2.0)).unwrap();
    fly_until(&mut v, 20.0, |v| v.mode() == FlightMode::Loiter);
    v.land().unwrap();
    assert!(fly_until(&mut v, 1.0, |v| v.telemetry().landed == LandedState::Landing));
    assert!(fly_until(&mut v, 20.0, |v| v.telemetry().landed == LandedState::OnGround), "never landed");
    let landed_at = v.time_s();
    assert!(v.telemetry().armed, "disarmed at touchdown, before the delay");
    assert!(fly_until(&mut v, 5.0, |v| !v.telemetry().armed), "never auto-disarmed");
    let delay = v.time_s() - landed_at;
    assert!((delay - 2.0).abs() < 0.05, "auto-disarm after {delay} s, COM_DISARM_LAND is 2 s");
    assert!(v.telemetry().state.position.z.abs() < 1e-9);
}

#[test]
fn arming_without_take_off_disarms_after_the_preflight_timeout() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    assert!(fly_until(&mut v, 12.0, |v| !v.telemetry().armed));
    assert!((v.time_s() - 10.0).abs() < 0.05);
}

#[test]
fn offboard_needs_a_setpoint_stream_and_flies_it() {
    let mut v = vehicle();
    assert!(matches!(v.set_mode(FlightMode::Offboard), Err(Reject::TemporarilyRejected(_))));
    // A setpoint 5 m north, 2 m up, facing east (NWU yaw −π/2).
    let target = Vector3::new(5.0, 0.0, 2.0);
    offboard_to(&mut v, target, Some(-std::f64::consts::FRAC_PI_2));
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    let ok = fly_until(&mut v, 30.0, |v| {
        // Keep streaming, as a ground station would, at 20 Hz.
        if v.ticks() % 50 == 0 {
            offboard_to(v, target, Some(-std::f64::consts::FRAC_PI_2));
        }
        (v.telemetry().state.position - target).norm() < 0.05
    });
    assert!(ok, "never reached the setpoint: {:?}", v.telemetry().state.position);
    assert!((v.telemetry().state.euler.z + std::f64::consts::FRAC_PI_2).abs() < 0.05);
    assert_eq!(v.mode(), FlightMode::Offboard);
}

#[test]
fn losing_the_setpoint_stream_in_offboard_holds_position() {
    let mut v = vehicle();
    let target = Vector3::new(1.0, 1.0, 2.0);
    offboard_to(&mut v, target, None);
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    fly_until(&mut v, 10.0, |v| {
        if v.ticks() % 50 == 0 {
            offboard_to(v, target, None);
        }
        false
    });
    let last = v.time_s();
    // The stream stops: after COM_OF_LOSS_T (1 s) the vehicle switches to hold, and stays near where it was.
    assert!(fly_until(&mut v, 2.0, |v| v.mode() == FlightMode::Loiter));
    let lost_after = v.time_s() - last;
    assert!(lost_after > 0.95 && lost_after < 1.1, "failsafe after {lost_after} s");
    assert!(v.take_events().iter().any(|e| matches!(e, Event::Failsafe(_))));
    fly_until(&mut v, 5.0, |_| false);
    assert!((v.telemetry().state.position - target).norm() < 0.2);
}

#[test]
fn bad_setpoints_never_reach_the_controller() {
    let mut v = vehicle();
    let nan = Setpoint { position: Some(Vector3::new(f64::NAN, 0.0, 2.0)), ..Setpoint::default() };
    assert!(matches!(v.set_offboard_setpoint(nan), Err(Reject::Denied(_))));
    let far = Setpoint { position: Some(Vector3::new(5000.0, 0.0, 2.0)), ..Setpoint::default() };
    assert!(matches!(v.set_offboard_setpoint(far), Err(Reject::Denied(_))));
    let inf_yaw =
        Setpoint { position: Some(Vector3::new(1.0, 0.0, 2.0)), yaw: Some(f64::INFINITY), ..Setpoint::default() };
    assert!(v.set_offboard_setpoint(inf_yaw).is_err());
    // None of them counts as a setpoint stream.
    assert!(v.set_mode(FlightMode::Offboard).is_err());
}

#[test]
fn return_to_launch_climbs_flies_home_and_lands() {
    let mut v = vehicle();
    v.set_param("RTL_RETURN_ALT", 4.0).unwrap();
    let away = Vector3::new(6.0, -3.0, 2.0);
    offboard_to(&mut v, away, None);
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    fly_until(&mut v, 15.0, |v| {
        if v.ticks() % 50 == 0 {
            offboard_to(v, away, None);
        }
        false
    });
    v.rtl().unwrap();
    let mut top: f64 = 0.0;
    assert!(
        fly_until(&mut v, 60.0, |v| {
            top = top.max(v.telemetry().state.position.z);
            !v.telemetry().armed
        }),
        "never landed and disarmed"
    );
    assert!(top > 3.8, "did not climb to the return altitude: {top}");
    assert!(v.telemetry().state.position.xy().norm() < 0.3, "landed at {:?}", v.telemetry().state.position);
}

#[test]
fn parameters_are_range_checked_and_switch_the_controller() {
    let mut v = vehicle();
    let before = v.params().find("COM_OF_LOSS_T").unwrap().1.value;
    let (err, in_force) = v.set_param("COM_OF_LOSS_T", -5.0).unwrap_err();
    assert!(matches!(err, Reject::Param(_)));
    assert_eq!(in_force, before);
    assert_eq!(v.params().get("COM_OF_LOSS_T"), before);
    assert_eq!(v.set_param("MIS_TAKEOFF_ALT", 3.5).unwrap(), 3.5);
    // A gain that breaks eq. (17) is refused and the old one kept.
    let c1 = v.params().get("ST_ROLL_C1");
    assert!(v.set_param("ST_ROLL_C1", 0.01).is_err());
    assert_eq!(v.params().get("ST_ROLL_C1"), c1);
    // The vertical priority's margin: the airframe's (0.15 on the x500), set live within PX4's range [0, 0.5].
    assert_eq!(v.params().get("MPC_THR_XY_MARG"), 0.15);
    assert_eq!(v.set_param("MPC_THR_XY_MARG", 0.3).unwrap(), 0.3);
    assert!(v.set_param("MPC_THR_XY_MARG", 0.8).is_err());
    assert_eq!(v.params().get("MPC_THR_XY_MARG"), 0.3);
    // CTRL_TYPE 3 flies the PID.
    assert_eq!(v.set_param("CTRL_TYPE", 3.0).unwrap(), 3.0);
    assert_eq!(v.telemetry().controller, ControllerKind::Pid);
    assert!(v.take_events().contains(&Event::Controller(ControllerKind::Pid)));
    assert!(v.set_param("NO_SUCH_PARAM", 1.0).is_err());
    for p in v.params().iter() {
        assert!(p.name.len() <= 16, "{} is longer than 16 characters", p.name);
        assert!(p.value >= p.min && p.value <= p.max, "{} = {} outside its range", p.name, p.value);
    }
}

/// A gain set in flight retunes the flying controller: set to the value it has, the flight goes on bit for bit (a
/// rebuilt controller would start its W and differentiators from zero); set to another, W goes on from where it
/// was.
#[test]
fn a_gain_set_in_flight_keeps_the_controllers_state() {
    let climb = || {
        // 15 % heavier than the controller thinks, so that W_z has something to learn.
        let mut world = crate::world::WorldSpec::ideal();
        world.model.mass = 1.15;
        let airframe =
            load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap();
        let rates = Rates { physics_hz: 1000, control_hz: 1000 };
        let mut v = Vehicle::new(VehicleConfig { airframe, controller: ControllerKind::StSmc, rates, world });
        // The hover-thrust estimator off, so that the weight is W_z's to learn.
        v.set_param("MPC_USE_HTE", 0.0).unwrap();
        v.arm(false).unwrap();
        v.takeoff(Some(3.0)).unwrap();
        fly_until(&mut v, 6.0, |_| false);
        v
    };
    let bits = |v: &Vehicle| {
        let o = v.telemetry().output;
        o.u.iter().chain(&o.integrals).map(|x| x.to_bits()).collect::<Vec<_>>()
    };
    let (mut kept, mut set) = (climb(), climb());
    let c1 = set.params().get("ST_Z_C1");
    set.set_param("ST_Z_C1", c1).unwrap();
    for _ in 0..2000 {
        kept.step();
        set.step();
        assert_eq!(bits(&kept), bits(&set));
    }
    let w_z = set.telemetry().output.integrals[2];
    assert!(w_z > 1.0, "W_z has learned the extra weight: {w_z}");
    set.set_param("ST_Z_C1", 1.25 * c1).unwrap();
    set.step();
    let c2 = f64::from(set.params().get("ST_Z_C2"));
    let next = set.telemetry().output.integrals[2];
    assert!((next - w_z).abs() <= c2 * 1e-3 + 1e-12, "W_z went on from {w_z}, not from zero: {next}");
}

/// CTRL_TYPE is the controller table's: its range is the table's codes, each code flies its row's controller, and
/// its description lists them.
#[test]
fn ctrl_type_is_the_controller_table() {
    let mut v = vehicle();
    let p = v.params().find("CTRL_TYPE").unwrap().1.clone();
    let (lo, hi) = crate::control::table::ctrl_type_range();
    assert_eq!((p.min, p.max, p.kind), (f32::from(lo), f32::from(hi), ParamKind::Int32));
    assert_eq!(p.doc, "flying controller: 0 st-smc, 1 smc, 2 it2-fuzzy, 3 pid, 4 ast-smc");
    for c in crate::control::CONTROLLERS {
        v.set_param("CTRL_TYPE", f32::from(c.ctrl_type)).unwrap();
        assert_eq!(v.telemetry().controller, c.kind);
    }
    assert!(v.set_param("CTRL_TYPE", f32::from(hi) + 1.0).is_err());
}

#[test]
fn switching_controllers_in_flight_keeps_flying() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    v.takeoff(Some(2.0)).unwrap();
    fly_until(&mut v, 20.0, |v| v.mode() == FlightMode::Loiter);
    for code in [1.0, 2.0, 3.0, 0.0] {
        v.set_param("CTRL_TYPE", code).unwrap();
        fly_until(&mut v, 5.0, |_| false);
        let p = v.telemetry().state.position;
        assert!((p - Vector3::new(0.0, 0.0, 2.0)).norm() < 0.15, "controller {code}: at {p:?}");
    }
}

/// Takes off to 3 m and hovers (AUTO.LOITER), hearing a ground station's heartbeat once a second.
fn airborne_with_gcs(v: &mut Vehicle) {
    v.gcs_heartbeat();
    v.arm(false).unwrap();
    v.takeoff(Some(3.0)).unwrap();
    assert!(fly_until(v, 20.0, |v| {
        if v.ticks().is_multiple_of(1000) {
            v.gcs_heartbeat();
        }
        v.mode() == FlightMode::Loiter
    }));
}

#[test]
fn data_link_loss_acts_per_nav_dll_act_once_and_does_not_switch_back() {
    let mut v = vehicle();
    v.set_param("NAV_DLL_ACT", 2.0).unwrap();
    airborne_with_gcs(&mut v);
    v.take_events();
    v.gcs_heartbeat();
    let last = v.time_s();
    // Silence: COM_DL_LOSS_T (10 s) later the vehicle returns.
    assert!(fly_until(&mut v, 12.0, |v| v.mode() == FlightMode::Rtl), "no return after the link was lost");
    let after = v.time_s() - last;
    assert!(after > 9.99 && after < 10.1, "acted after {after} s");
    assert!(v.datalink_lost());
    let events = v.take_events();
    assert!(events.contains(&Event::Failsafe("data link lost: return".into())), "{events:?}");
    // The link comes back: said, but the vehicle keeps returning (PX4 does not switch back).
    v.gcs_heartbeat();
    fly_until(&mut v, 1.0, |_| false);
    assert!(!v.datalink_lost());
    assert_eq!(v.mode(), FlightMode::Rtl);
    assert!(v.take_events().contains(&Event::Failsafe("data link regained".into())));
}

#[test]
fn data_link_loss_is_only_reported_by_default_and_needs_a_link_first() {
    // Never heard a ground station: nothing to lose (a headless flight goes on).
    let mut v = vehicle();
    v.arm(false).unwrap();
    v.takeoff(Some(3.0)).unwrap();
    fly_until(&mut v, 30.0, |_| false);
    assert!(!v.datalink_lost());
    assert_eq!(v.mode(), FlightMode::Loiter);
    // NAV_DLL_ACT 0 (PX4's default): the loss is said, the mode stays.
    let mut v = vehicle();
    airborne_with_gcs(&mut v);
    v.take_events();
    fly_until(&mut v, 11.0, |_| false);
    assert!(v.datalink_lost());
    assert_eq!(v.mode(), FlightMode::Loiter);
    assert!(v.take_events().iter().any(|e| matches!(e, Event::Failsafe(s) if s.contains("no action"))));
    // Hold and land, and PX4's terminate/disarm actions refused by the parameter.
    for (act, mode) in [(1.0, FlightMode::Loiter), (3.0, FlightMode::Land)] {
        let mut v = vehicle();
        v.set_param("NAV_DLL_ACT", act).unwrap();
        v.set_param("COM_DL_LOSS_T", 5.0).unwrap();
        airborne_with_gcs(&mut v);
        v.set_mode(FlightMode::Position).unwrap();
        assert!(fly_until(&mut v, 6.0, |v| v.mode() == mode), "NAV_DLL_ACT {act}: mode {:?}", v.mode());
    }
    let mut v = vehicle();
    assert!(v.set_param("NAV_DLL_ACT", 5.0).is_err());
    assert!(v.set_param("COM_DL_LOSS_T", 1.0).is_err());
}

/// An x500 flying ST-SMC in the realistic world (wind, sensors through the estimator, model error), seed 0.
fn realistic_vehicle() -> Vehicle {
    let airframe =
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap();
    Vehicle::new(VehicleConfig {
        airframe,
        controller: ControllerKind::StSmc,
        rates: Rates { physics_hz: 1000, control_hz: 1000 },
        world: crate::world::WorldSpec::realistic(),
    })
}

/// Armed and left alone on the ground, in each mode that arms there, the vehicle stays on the ground at idle for
/// 60 s (COM_DISARM_PRFLT off), then, with COM_DISARM_PRFLT back at its default, disarms after it.
#[test]
fn armed_on_the_ground_the_vehicle_idles_and_never_leaves_it() {
    for world in ["ideal", "realistic"] {
        for mode in [FlightMode::Position, FlightMode::Loiter, FlightMode::Land, FlightMode::Rtl] {
            let mut v = if world == "ideal" { vehicle() } else { realistic_vehicle() };
            v.set_param("COM_DISARM_PRFLT", 0.0).unwrap();
            v.set_mode(FlightMode::Loiter).unwrap();
            v.arm(false).unwrap();
            if mode != FlightMode::Loiter {
                v.set_mode(mode).unwrap();
            }
            let omega_max = v.telemetry().omega_max;
            let mut highest: f64 = 0.0;
            let mut fastest: f64 = 0.0;
            fly_until(&mut v, 60.0, |v| {
                let t = v.telemetry();
                highest = highest.max(t.truth.position.z);
                if t.t > 1.5 {
                    fastest = fastest.max(t.truth.rotor_speeds.iter().copied().fold(0.0, f64::max));
                }
                false
            });
            let t = v.telemetry();
            assert!(t.armed, "{world} {mode:?}: disarmed with COM_DISARM_PRFLT off");
            assert_eq!(t.landed, LandedState::OnGround, "{world} {mode:?}");
            assert!(highest < 0.05, "{world} {mode:?}: left the ground, up to {highest:.3} m");
            assert!(
                (fastest / omega_max - 0.1).abs() < 0.01,
                "{world} {mode:?}: rotors at {:.3} of the maximum, idle is MOT_SPIN_ARM 0.1",
                fastest / omega_max
            );
            v.set_param("COM_DISARM_PRFLT", 10.0).unwrap();
            let start = v.time_s();
            assert!(fly_until(&mut v, 12.0, |v| !v.telemetry().armed), "{world} {mode:?}: never auto-disarmed");
            assert!(v.time_s() - start < 0.05, "{world} {mode:?}: armed for 60 s, so disarmed at once");
        }
    }
}

/// The motors spool up for COM_SPOOLUP_TIME before a take-off begins, then the take-off climbs.
#[test]
fn a_takeoff_waits_for_the_spool_up_then_climbs() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    v.takeoff(Some(2.0)).unwrap();
    let mut left_at = None;
    fly_until(&mut v, 3.0, |v| {
        if left_at.is_none() && v.telemetry().truth.position.z > 0.01 {
            left_at = Some(v.time_s());
        }
        false
    });
    let left_at = left_at.expect("never took off");
    assert!((1.0..1.5).contains(&left_at), "left the ground at {left_at:.3} s; COM_SPOOLUP_TIME is 1 s");
}

/// An OFFBOARD setpoint at ground level keeps the vehicle on the ground; one above it takes off.
#[test]
fn offboard_takes_off_only_for_a_setpoint_above_the_ground() {
    let mut v = vehicle();
    v.set_param("COM_DISARM_PRFLT", 0.0).unwrap();
    let ground = Vector3::new(0.0, 0.0, 0.0);
    offboard_to(&mut v, ground, None);
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    fly_until(&mut v, 5.0, |v| {
        if v.ticks() % 50 == 0 {
            offboard_to(v, ground, None);
        }
        false
    });
    assert_eq!(v.telemetry().landed, LandedState::OnGround);
    assert!(v.telemetry().truth.position.z < 0.01);
    let up = Vector3::new(0.0, 0.0, 2.0);
    let climbed = fly_until(&mut v, 10.0, |v| {
        if v.ticks() % 50 == 0 {
            offboard_to(v, up, None);
        }
        v.telemetry().truth.position.z > 1.9
    });
    assert!(climbed, "the setpoint 2 m up never took off");
}

/// POSCTL with sticks: throttle up takes off and climbs, pitch forward flies along the heading, centred sticks
/// hold where the vehicle stops, the yaw stick turns clockwise.
#[test]
fn posctl_sticks_climb_fly_forward_hold_and_turn() {
    let mut v = vehicle();
    v.arm(false).unwrap();
    let sticks = |pitch: f64, roll: f64, throttle: f64, yaw: f64| ManualInput { pitch, roll, yaw, throttle };
    // Centred sticks: the vehicle stays on the ground.
    fly_until(&mut v, 2.0, |v| {
        v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.0));
        false
    });
    assert_eq!(v.telemetry().landed, LandedState::OnGround);
    // Full throttle for 2 s: a climb at up to MPC_Z_VEL_MAX_UP (3 m/s).
    fly_until(&mut v, 2.0, |v| {
        v.set_manual_control(sticks(0.0, 0.0, 1.0, 0.0));
        false
    });
    let z = v.telemetry().truth.position.z;
    assert!(z > 2.0 && z < 6.5, "climbed to {z:.2} m");
    // Half pitch forward (heading north, yaw 0) for 3 s, then release.
    fly_until(&mut v, 3.0, |v| {
        v.set_manual_control(sticks(0.5, 0.0, 0.0, 0.0));
        false
    });
    let t = v.telemetry().truth;
    assert!(t.velocity.x > 2.0, "forward speed {:.2} m/s", t.velocity.x);
    assert!(t.position.y.abs() < 0.5, "drifted sideways {:.2} m", t.position.y);
    fly_until(&mut v, 6.0, |v| {
        v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.0));
        false
    });
    let stop = v.telemetry().truth.position;
    fly_until(&mut v, 3.0, |v| {
        v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.0));
        false
    });
    let t = v.telemetry().truth;
    assert!((t.position - stop).norm() < 0.2, "did not hold: moved {:.2} m", (t.position - stop).norm());
    assert!(t.velocity.norm() < 0.1);
    // Yaw stick right: the heading turns clockwise (NWU yaw decreases).
    let yaw0 = t.euler.z;
    fly_until(&mut v, 1.0, |v| {
        v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.5));
        false
    });
    let dyaw = v.telemetry().truth.euler.z - yaw0;
    assert!(dyaw < -0.3, "yaw changed by {dyaw:.2} rad");
    // Sticks lost: after COM_RC_LOSS_T they count as centred and the vehicle holds.
    fly_until(&mut v, 3.0, |_| false);
    assert!(v.telemetry().truth.velocity.norm() < 0.1);
    assert_eq!(v.mode(), FlightMode::Position);
}

/// ALTCTL and STABILIZED need sticks to start; with them every controller tilts the vehicle as the sticks say, ALTCTL
/// holds its altitude with the throttle centred, STABILIZED climbs with the throttle up, and losing the sticks in
/// the air returns (NAV_RCL_ACT 2).
#[test]
fn altctl_and_stabilized_fly_the_sticks() {
    let sticks = |pitch: f64, roll: f64, throttle: f64, yaw: f64| ManualInput { pitch, roll, yaw, throttle };
    for kind in ControllerKind::ALL {
        let mut v = vehicle();
        v.set_param("CTRL_TYPE", crate::autopilot::param_table::controller_code(kind)).unwrap();
        assert!(matches!(v.set_mode(FlightMode::Altitude), Err(Reject::TemporarilyRejected(_))), "{kind:?}");
        v.arm(false).unwrap();
        v.takeoff(Some(5.0)).unwrap();
        assert!(fly_until(&mut v, 20.0, |v| v.mode() == FlightMode::Loiter), "{kind:?}: no take-off");
        v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.0));
        v.set_mode(FlightMode::Altitude).unwrap();
        // ALTCTL, centred sticks: the altitude holds.
        let z0 = v.telemetry().truth.position.z;
        fly_until(&mut v, 5.0, |v| {
            v.set_manual_control(sticks(0.0, 0.0, 0.0, 0.0));
            false
        });
        let t = v.telemetry().truth;
        assert!((t.position.z - z0).abs() < 0.3, "{kind:?}: ALTCTL drifted from {z0:.2} to {:.2} m", t.position.z);
        // Half pitch forward: the vehicle tilts nose down and speeds up along its heading (north), at its altitude.
        let x0 = t.position.x;
        fly_until(&mut v, 2.0, |v| {
            v.set_manual_control(sticks(0.5, 0.0, 0.0, 0.0));
            false
        });
        let t = v.telemetry().truth;
        assert!(t.velocity.x > 1.0 && t.position.x > x0 + 0.5, "{kind:?}: forward stick, v_x {:.2}", t.velocity.x);
        assert!((t.position.z - z0).abs() < 0.5, "{kind:?}: ALTCTL lost its altitude: {:.2} m", t.position.z);
        // Half roll right: the vehicle moves east (NWU y decreases).
        v.set_manual_control(sticks(0.0, 0.5, 0.0, 0.0));
        v.set_mode(FlightMode::Stabilized).unwrap();
        let y0 = v.telemetry().truth.position.y;
        fly_until(&mut v, 1.5, |v| {
            v.set_manual_control(sticks(0.0, 0.5, 0.2, 0.0));
            false
        });
        let t = v.telemetry().truth;
        assert!(t.velocity.y < -0.5 && t.position.y < y0, "{kind:?}: right stick, v_y {:.2}", t.velocity.y);
        // STABILIZED, throttle up: a climb.
        let z1 = t.position.z;
        fly_until(&mut v, 1.5, |v| {
            v.set_manual_control(sticks(0.0, 0.0, 0.6, 0.0));
            false
        });
        assert!(v.telemetry().truth.position.z > z1 + 0.3, "{kind:?}: throttle up did not climb");
        // The sticks stop: after COM_RC_LOSS_T the vehicle returns.
        assert!(fly_until(&mut v, 1.0, |v| v.mode() == FlightMode::Rtl), "{kind:?}: no RC-loss failsafe");
    }
}

/// STABILIZED armed on the ground idles with the throttle at the bottom and takes off when it is raised.
#[test]
fn stabilized_takes_off_with_the_throttle() {
    let mut v = vehicle();
    let sticks = |throttle: f64| ManualInput { pitch: 0.0, roll: 0.0, yaw: 0.0, throttle };
    v.set_manual_control(sticks(-1.0));
    v.set_mode(FlightMode::Stabilized).unwrap();
    v.arm(false).unwrap();
    fly_until(&mut v, 3.0, |v| {
        v.set_manual_control(sticks(-1.0));
        false
    });
    assert_eq!(v.telemetry().landed, LandedState::OnGround);
    assert!(v.telemetry().truth.position.z < 0.01);
    let up = fly_until(&mut v, 5.0, |v| {
        v.set_manual_control(sticks(0.4));
        v.telemetry().truth.position.z > 1.0
    });
    assert!(up, "raising the throttle never took off");
}

/// A vehicle 15 % heavier than its model, for every controller: once in the air the hover-thrust estimator learns
/// the hover thrust (1.15 of the model's within 2 %) and the controllers' thrust feed-forward flies it, so the
/// altitude holds for the controllers without an integral term too (classical SMC, whose switching gain alone
/// cannot carry 15 % of the weight, sinks to the ground without it); with MPC_USE_HTE 0 the estimate is learned but
/// not flown (checked with the ST-SMC and the PID, whose integral terms carry the weight then).
#[test]
fn the_hover_thrust_estimator_learns_a_heavier_vehicle_and_the_feed_forward_flies_it() {
    let airframe =
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap();
    let model = {
        let af = &airframe.airframe;
        af.mass_kg * af.gravity_m_s2 / af.thrust_max()
    };
    for kind in ControllerKind::ALL {
        for use_hte in [true, false] {
            if !use_hte && !matches!(kind, ControllerKind::StSmc | ControllerKind::Pid) {
                continue;
            }
            let mut world = crate::world::WorldSpec::ideal();
            world.model.mass = 1.15;
            let rates = Rates { physics_hz: 1000, control_hz: 1000 };
            let mut v = Vehicle::new(VehicleConfig { airframe: airframe.clone(), controller: kind, rates, world });
            assert_eq!(v.hover_thrust_in_force(), (model, false), "{kind}: the model's before any flight");
            if !use_hte {
                v.set_param("MPC_USE_HTE", 0.0).unwrap();
            }
            v.arm(false).unwrap();
            v.takeoff(Some(5.0)).unwrap();
            fly_until(&mut v, 25.0, |_| false);
            let est = v.hover_thrust_estimator().estimate().expect("valid after 20 s in the air");
            assert!((est / (1.15 * model) - 1.0).abs() < 0.02, "{kind}: estimate {est}, model {model}");
            let (flown, from_estimator) = v.hover_thrust_in_force();
            assert!(from_estimator, "{kind}");
            if use_hte {
                assert_eq!(flown, est, "{kind}");
            } else {
                assert_eq!(flown, model, "{kind}: MPC_USE_HTE 0 flies the model");
            }
            let z = v.telemetry().state.position.z;
            assert!((z - 5.0).abs() < 0.2, "{kind}: holding at {z} m");
            if kind == ControllerKind::StSmc {
                // The missing acceleration is g·0.15 = 1.47 m/s²: W_z carries it without the estimator only.
                let w_z = v.telemetry().output.integrals[2];
                assert!(if use_hte { w_z.abs() < 0.3 } else { w_z > 1.2 }, "W_z {w_z} with MPC_USE_HTE {use_hte}");
            }
        }
    }
}
