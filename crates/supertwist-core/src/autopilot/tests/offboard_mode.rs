//! OFFBOARD without a position, flown: velocity and acceleration setpoints, attitude and body-rate setpoints, each
//! by every controller, and what happens when their stream stops.

use nalgebra::Vector3;

use super::vehicle;
use crate::autopilot::offboard::LEASH_M;
use crate::autopilot::param_table::controller_code;
use crate::autopilot::*;
use crate::control::ControllerKind;

/// A vehicle flying `kind`, hovering in OFFBOARD at 3 m above home after a position setpoint stream.
fn hovering(kind: ControllerKind) -> Vehicle {
    let mut v = vehicle();
    v.set_param("CTRL_TYPE", controller_code(kind)).unwrap();
    let hover = Setpoint { position: Some(Vector3::new(0.0, 0.0, 3.0)), yaw: Some(0.0), ..Setpoint::default() };
    v.set_offboard_setpoint(hover).unwrap();
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    for k in 0..8000u64 {
        if k.is_multiple_of(50) {
            v.set_offboard_setpoint(hover).unwrap();
        }
        v.step();
    }
    let z = v.telemetry().state.position.z;
    assert!((z - 3.0).abs() < 0.1, "{kind}: hovering at {z} m");
    v
}

fn velocity(v: Vector3<f64>, yaw_rate: Option<f64>) -> Setpoint {
    Setpoint { position: None, velocity: Some(v), acceleration: None, yaw: None, yaw_rate }
}

/// Streams `sp` at 20 Hz for `seconds`; returns the largest deviation of the vehicle's velocity from `expect` over
/// the last `settle` seconds.
fn stream(v: &mut Vehicle, seconds: f64, settle: f64, sp: Setpoint, expect: Vector3<f64>) -> f64 {
    let end = v.time_s() + seconds;
    let mut worst: f64 = 0.0;
    let mut k = 0u64;
    while v.time_s() < end {
        if k.is_multiple_of(50) {
            v.set_offboard_setpoint(sp).unwrap();
        }
        v.step();
        k += 1;
        if v.time_s() > end - settle {
            worst = worst.max((v.telemetry().state.velocity - expect).norm());
        }
    }
    worst
}

/// A velocity stream is flown by every controller at the commanded velocity, the reference's position moving with
/// it; when the stream stops, the vehicle brakes, holds, and the setpoint-loss failsafe switches to hold.
#[test]
fn velocity_setpoints_are_tracked_by_every_controller() {
    for kind in ControllerKind::ALL {
        let mut v = hovering(kind);
        let cmd = Vector3::new(1.5, -1.0, 0.5);
        let worst = stream(&mut v, 8.0, 3.0, velocity(cmd, None), cmd);
        // The classical SMC's attitude switching gain is halved to fit the airmode-off allocation (sitl/x500.toml),
        // and its velocity wanders more: 0.115 m/s measured, 0.161 m/s since the correction block takes the flown
        // yaw, which carries the SMC's yaw chatter into its tilt targets.
        let tol = if kind == ControllerKind::Smc { 0.2 } else { 0.1 };
        assert!(worst < tol, "{kind}: velocity off by {worst} m/s");
        let tm = v.telemetry();
        assert!((tm.reference.velocity - cmd).norm() < 1e-3, "{kind}: reference velocity {}", tm.reference.velocity);
        assert!((tm.reference.position - tm.state.position).norm() < 0.3, "{kind}: reference far from the vehicle");
        // The stream stops: the target stops after STREAM_GAP_S, then COM_OF_LOSS_T (1 s) later the vehicle holds.
        let stopped = v.telemetry().state.position;
        for _ in 0..6000 {
            v.step();
        }
        let tm = v.telemetry();
        assert_eq!(tm.mode, FlightMode::Loiter, "{kind}");
        // The classical SMC's hold keeps moving by its chattering (0.075 m/s measured 6 s after the stream stopped,
        // its thrust feed-forward flying the hover-thrust estimate).
        let still = if kind == ControllerKind::Smc { 0.1 } else { 0.05 };
        assert!(tm.state.velocity.norm() < still, "{kind}: still moving at {}", tm.state.velocity);
        let run_on = (tm.state.position - stopped).norm();
        assert!(run_on < 3.5, "{kind}: ran on {run_on} m after the stream stopped");
    }
}

/// MAVSDK's offboard_velocity_ned from the ground: armed in OFFBOARD with a zero velocity, then climbing at 1 m/s;
/// a velocity down while on the ground leaves the vehicle there.
#[test]
fn a_velocity_stream_climbs_from_the_ground_and_never_digs_in() {
    let mut v = vehicle();
    v.set_offboard_setpoint(velocity(Vector3::zeros(), None)).unwrap();
    v.set_mode(FlightMode::Offboard).unwrap();
    v.arm(false).unwrap();
    let worst = stream(&mut v, 2.0, 1.0, velocity(Vector3::new(0.0, 0.0, -1.0), None), Vector3::zeros());
    assert!(worst < 0.05 && v.telemetry().state.position.z < 0.05, "moved on the ground: {worst}");
    assert!(v.telemetry().reference.position.z >= 0.0);
    let up = Vector3::new(0.0, 0.0, 1.0);
    let worst = stream(&mut v, 6.0, 2.0, velocity(up, None), up);
    let z = v.telemetry().state.position.z;
    assert!(worst < 0.1 && z > 3.5, "climbing: velocity off by {worst}, at {z} m");
    assert_eq!(v.telemetry().landed, LandedState::InAir);
}

/// A yaw rate with a velocity turns the vehicle while it flies; an acceleration alone is flown too, within the
/// velocity limit MPC_XY_VEL_MAX, with the reference kept on its leash.
#[test]
fn yaw_rate_and_acceleration_setpoints() {
    let mut v = hovering(ControllerKind::StSmc);
    let cmd = Vector3::new(1.0, 0.0, 0.0);
    stream(&mut v, 4.0, 1.0, velocity(cmd, Some(0.3)), cmd);
    let yaw = v.telemetry().state.euler.z;
    assert!((0.9..1.3).contains(&yaw), "yaw {yaw} rad after 4 s at 0.3 rad/s");

    v.set_param("MPC_XY_VEL_MAX", 4.0).unwrap();
    let acc = Setpoint {
        position: None,
        velocity: None,
        acceleration: Some(Vector3::new(0.0, 1.0, 0.0)),
        yaw: None,
        yaw_rate: None,
    };
    let mut lead: f64 = 0.0;
    for k in 0..8000u64 {
        if k.is_multiple_of(50) {
            v.set_offboard_setpoint(acc).unwrap();
        }
        v.step();
        let tm = v.telemetry();
        lead = lead.max((tm.reference.position - tm.state.position).norm());
    }
    let vel = v.telemetry().state.velocity;
    assert!(vel.y > 3.7 && vel.y.hypot(vel.x) < 4.2, "velocity {vel} under a 1 m/s² acceleration for 8 s");
    assert!(lead <= LEASH_M + 1e-9, "the reference led by {lead} m");
}

fn attitude(roll: f64, pitch: f64, yaw: f64, thrust: f64) -> AttitudeSetpoint {
    AttitudeSetpoint {
        attitude: Some(Vector3::new(roll, pitch, yaw)),
        body_rates: None,
        yaw_rate: None,
        thrust: Some(thrust),
    }
}

/// Streams `sp` at 20 Hz for `seconds`.
fn stream_attitude(v: &mut Vehicle, seconds: f64, sp: AttitudeSetpoint) {
    let end = v.time_s() + seconds;
    let mut k = 0u64;
    while v.time_s() < end {
        if k.is_multiple_of(50) {
            v.set_offboard_attitude(sp).unwrap();
        }
        v.step();
        k += 1;
    }
}

/// Every controller flies an attitude setpoint with its own inner loops: a 10° roll (right side down) at the thrust
/// that keeps the altitude accelerates the vehicle to the right (west is +y in NWU, so facing north: −y), the
/// attitude is held, and the altitude stays within a few decimetres although no altitude loop flies.
#[test]
fn attitude_setpoints_are_flown_by_every_controller() {
    for kind in ControllerKind::ALL {
        let mut v = hovering(kind);
        let af = v.airframe().airframe.clone();
        let hover = af.mass_kg * af.gravity_m_s2 / af.thrust_max();
        let roll = 10f64.to_radians();
        let sp = attitude(roll, 0.0, 0.0, hover / roll.cos());
        stream_attitude(&mut v, 3.0, sp);
        let tm = v.telemetry();
        assert!((tm.state.euler.x - roll).abs() < 0.01, "{kind}: roll {} rad", tm.state.euler.x);
        // The classical SMC's yaw, with its small switching gain, wanders by up to 0.02 rad.
        assert!(tm.state.euler.y.abs() < 0.01 && tm.state.euler.z.abs() < 0.03, "{kind}: {}", tm.state.euler);
        assert!(tm.state.velocity.y < -2.5, "{kind}: velocity {}", tm.state.velocity);
        // The classical SMC's chattering torques make the rotors' speeds chatter, and with the motors' faster
        // spin-up than spin-down (tau_up < tau_down) and thrust ∝ ω² they give more than the commanded thrust on
        // average (measured: 22.7 N for 20.6 N commanded at 10° of roll): without an altitude loop, the vehicle
        // climbs at the thrust that holds the others level.
        let z_tol = if kind == ControllerKind::Smc { 6.0 } else { 0.5 };
        assert!((tm.state.position.z - 3.0).abs() < z_tol, "{kind}: at {} m", tm.state.position.z);
        assert_eq!(tm.output.attitude_target.x, tm.output.attitude_target.x.clamp(0.0, roll), "{kind}");
        // The position reference follows the vehicle while the attitude is flown (a tick behind).
        assert!((tm.reference.position - tm.state.position).norm() < 0.01, "{kind}");

        // Level again, then the stream stops: COM_OF_LOSS_T later the vehicle holds position.
        stream_attitude(&mut v, 1.0, attitude(0.0, 0.0, 0.0, hover));
        for _ in 0..8000 {
            v.step();
        }
        let tm = v.telemetry();
        assert_eq!(tm.mode, FlightMode::Loiter, "{kind}: {:?}", v.take_events());
        // The classical SMC as in the velocity test above (0.106 m/s measured).
        let still = if kind == ControllerKind::Smc { 0.15 } else { 0.1 };
        assert!(tm.state.velocity.norm() < still && tm.state.position.z > 1.5, "{kind}: {tm:?}");
    }
}

/// Body rates are integrated into the attitude target: a yaw rate of 0.5 rad/s for 2 s turns the vehicle by 1 rad,
/// a roll rate rolls it, and a zero rate holds the attitude reached.
#[test]
fn body_rate_setpoints_turn_the_vehicle() {
    for kind in ControllerKind::ALL {
        let mut v = hovering(kind);
        let af = v.airframe().airframe.clone();
        let hover = af.mass_kg * af.gravity_m_s2 / af.thrust_max();
        let rates = |p: f64, r: f64| AttitudeSetpoint {
            attitude: None,
            body_rates: Some(Vector3::new(p, 0.0, r)),
            yaw_rate: None,
            thrust: Some(hover),
        };
        stream_attitude(&mut v, 2.0, rates(0.0, 0.5));
        stream_attitude(&mut v, 1.0, rates(0.0, 0.0));
        let yaw = v.telemetry().state.euler.z;
        assert!((yaw - 1.0).abs() < 0.05, "{kind}: yaw {yaw} rad");
        stream_attitude(&mut v, 0.2, rates(0.5, 0.0));
        stream_attitude(&mut v, 1.0, rates(0.0, 0.0));
        let roll = v.telemetry().state.euler.x;
        assert!((roll - 0.1).abs() < 0.02, "{kind}: roll {roll} rad");
    }
}

/// A thrust is needed once; a masked one keeps the last; non-finite values and out-of-range thrusts are refused.
#[test]
fn attitude_setpoints_are_checked() {
    let mut v = vehicle();
    let mut sp = attitude(0.0, 0.0, 0.0, 0.5);
    sp.thrust = None;
    assert!(v.set_offboard_attitude(sp).is_err());
    assert!(v.set_offboard_attitude(attitude(f64::NAN, 0.0, 0.0, 0.5)).is_err());
    assert!(v.set_offboard_attitude(attitude(0.0, 0.0, 0.0, f64::INFINITY)).is_err());
    assert!(v.set_offboard_attitude(attitude(0.0, 0.0, 0.0, -0.1)).is_err());
    assert!(v.set_mode(FlightMode::Offboard).is_err(), "no stream yet");
    v.set_offboard_attitude(attitude(0.0, 0.0, 0.0, 0.5)).unwrap();
    v.set_offboard_attitude(sp).unwrap();
    v.set_mode(FlightMode::Offboard).unwrap();
    // A position setpoint takes OFFBOARD back: the vehicle climbs to it, where the attitude stream's thrust (below
    // hover) would have kept it on the ground.
    let up = Setpoint { position: Some(Vector3::new(0.0, 0.0, 1.0)), ..Setpoint::default() };
    v.set_offboard_setpoint(up).unwrap();
    v.arm(false).unwrap();
    for k in 0..8000u64 {
        if k.is_multiple_of(50) {
            v.set_offboard_setpoint(up).unwrap();
        }
        v.step();
    }
    assert!((v.telemetry().state.position.z - 1.0).abs() < 0.1, "at {} m", v.telemetry().state.position.z);
}

/// MAVSDK's offboard_velocity_ned ends with `offboard.stop()` and a switch to HOLD at 2 m/s: in the realistic world
/// the reference brakes ahead and never turns back (it overshot its hold point by 0.6 m and came back at 0.2 m/s
/// for 4 s when the hold point was a prediction), and the vehicle is still within 3 s (0.07 m/s measured, against
/// 0.03 RMS and 0.06 at most over two minutes of hover).
#[test]
fn a_hold_from_a_velocity_stream_brakes_ahead_and_stays() {
    for kind in [ControllerKind::StSmc, ControllerKind::Pid] {
        let airframe = crate::config::load_airframe(
            &std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml"),
        )
        .unwrap();
        let mut v = Vehicle::new(VehicleConfig {
            airframe,
            controller: kind,
            rates: crate::sim::Rates { physics_hz: 1000, control_hz: 1000 },
            world: crate::world::WorldSpec::realistic(),
        });
        v.set_offboard_setpoint(velocity(Vector3::zeros(), None)).unwrap();
        v.set_mode(FlightMode::Offboard).unwrap();
        v.arm(false).unwrap();
        let up = Vector3::new(0.0, 0.0, 1.0);
        stream(&mut v, 5.0, 1.0, velocity(up, None), up);
        let north = Vector3::new(2.0, 0.0, 0.0);
        let facing_east = Setpoint { yaw: Some(-std::f64::consts::FRAC_PI_2), ..velocity(north, None) };
        let worst = stream(&mut v, 5.0, 1.0, facing_east, north);
        assert!(worst < 0.15, "{kind}: cruising off by {worst} m/s");
        v.set_mode(FlightMode::Loiter).unwrap();
        let (entry, t0) = (v.telemetry().state.position, v.time_s());
        let (mut back, mut ahead, mut moving, mut seen): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
        while v.time_s() < t0 + 8.0 {
            v.step();
            let tm = v.telemetry();
            back = back.min(tm.reference.velocity.x);
            ahead = ahead.max(tm.reference.position.x - entry.x);
            if v.time_s() > t0 + 3.0 {
                moving = moving.max(tm.truth.velocity.xy().norm());
            }
            if v.time_s() > t0 + 4.0 {
                seen = seen.max(tm.state.velocity.xy().norm());
            }
        }
        assert!(back > -0.02, "{kind}: the reference turned back at {back} m/s");
        assert!((1.0..2.0).contains(&ahead), "{kind}: stopped {ahead} m ahead");
        assert!(moving < 0.1, "{kind}: still moving at {moving} m/s after 3 s");
        // What MAVSDK's example reads 4 s after HOLD: the estimate, whose velocity is up to 0.1 m/s off the
        // truth for some seconds after the brake.
        assert!(seen < 0.08, "{kind}: the estimate moves at {seen} m/s after 4 s");
    }
}
