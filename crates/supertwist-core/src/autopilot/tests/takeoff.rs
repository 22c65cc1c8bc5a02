//! PX4's take-off, flown: a plant heavier than the controllers' model leaves the ground behind the MPC_TKO_RAMP_T
//! ramp and reaches its take-off altitude level, with no torque fought against the ground on the way.

use std::path::Path;

use super::fly_until;
use crate::autopilot::param_table::controller_code;
use crate::autopilot::*;
use crate::config::load_airframe;
use crate::control::ControllerKind;
use crate::sim::Rates;
use crate::world::WorldSpec;

/// An x500 flying `kind` in the realistic world (sensors through the estimator) with the plant `mass` times the
/// model's, on the ground at home.
fn heavy(kind: ControllerKind, mass: f64) -> Vehicle {
    heavy_off_centre(kind, mass, 0.0)
}

/// [`heavy`] with the centre of gravity `cg` m off in x and y.
fn heavy_off_centre(kind: ControllerKind, mass: f64, cg: f64) -> Vehicle {
    let airframe =
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap();
    let mut world = WorldSpec::realistic();
    world.model.mass = mass;
    world.model.cg_offset_m = [cg, cg, 0.0];
    let mut v = Vehicle::new(VehicleConfig {
        airframe,
        controller: kind,
        rates: Rates { physics_hz: 1000, control_hz: 1000 },
        world,
    });
    v.set_param("CTRL_TYPE", controller_code(kind)).unwrap();
    v
}

/// At 1.2 and 1.35 times the model's mass (hover at 71 % and 80 % of full thrust instead of 59 %), and with the
/// centre of gravity 3 cm off in x and y, every controller takes off to 2.5 m and holds it: the thrust grows from
/// the model's hover on the ramp until the vehicle lifts, the torques wait for the lift-off, and nothing tips over.
/// Classical SMC with the hard sign stayed on the ground from 1.2 times the mass (its switching torques took the
/// thrust's room); its boundary layers and z gain (`sitl/x500.toml`) lift it.
#[test]
fn a_heavy_vehicle_takes_off_level() {
    let cases = ControllerKind::ALL.into_iter().flat_map(|k| [(k, 1.2, 0.0), (k, 1.35, 0.0), (k, 1.0, 0.03)]);
    for (kind, mass, cg) in cases {
        let mut v = heavy_off_centre(kind, mass, cg);
        v.arm(false).unwrap();
        v.takeoff(Some(2.5)).unwrap();
        let mut tilt: f64 = 0.0;
        let mut landed_states = Vec::new();
        fly_until(&mut v, 15.0, |v| {
            let tm = v.telemetry();
            tilt = tilt.max(tm.truth.tilt());
            if landed_states.last() != Some(&tm.landed) {
                landed_states.push(tm.landed);
            }
            false
        });
        let tm = v.telemetry();
        assert!(tilt < 0.2, "{kind} × {mass}, cg {cg}: tilted {tilt:.3} rad on the take-off");
        let z = tm.truth.position.z;
        assert!((z - 2.5).abs() < 0.3, "{kind} × {mass}, cg {cg}: at {z:.2} m after 15 s");
        assert!(tm.truth.position.xy().norm() < 0.5, "{kind} × {mass}, cg {cg}: drifted to {:?}", tm.truth.position);
        let expect = [LandedState::OnGround, LandedState::TakingOff, LandedState::InAir];
        assert_eq!(landed_states[..3], expect, "{kind} × {mass}, cg {cg}");
        assert_eq!(tm.mode, FlightMode::Loiter, "{kind} × {mass}, cg {cg}: the take-off completed");
    }
}

/// MPC_TKO_RAMP_T sets how fast the reference may climb: with a longer ramp a nominal vehicle is lower one second
/// into the take-off.
#[test]
fn the_take_off_ramp_follows_mpc_tko_ramp_t() {
    let height_after = |ramp: f32| {
        let mut v = heavy(ControllerKind::Pid, 1.0);
        v.set_param("MPC_TKO_RAMP_T", ramp).unwrap();
        v.arm(false).unwrap();
        v.takeoff(Some(10.0)).unwrap();
        // COM_SPOOLUP_TIME (1 s), then 2 s of the take-off.
        fly_until(&mut v, 3.0, |_| false);
        v.telemetry().reference.position.z
    };
    let (short, long) = (height_after(1.0), height_after(6.0));
    assert!(short > 1.5 * long && long > 0.05, "reference at {short:.2} m with a 1 s ramp, {long:.2} m with 6 s");
}
