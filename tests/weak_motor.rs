//! A motor at half efficiency in cruise (`mission/worlds/weak-motor.toml`: motor 2 "wrong" at 25 s, the realistic
//! world) on the helix. The airmode-off allocation keeps roll and pitch, and once they cost thrust it gives yaw up
//! to win the thrust back (`model/allocation.rs`, `raise_free_pair`): the vehicle spins about itself (12 rad/s
//! measured), keeps its altitude, and with the correction block at the flown yaw keeps its track. Spinning, the
//! roll and pitch targets turn at the spin rate: the x500's inner loops take their rates by the chain rule
//! (`control::tilt::tilt_reference`) and the sliding-mode ones invert the exact rigid body
//! (`AttitudeModel::RigidBody`). Measured after the fault: ST-SMC never below 4.25 m (the helix flies at
//! 4.4–7.8 m), tilted up to 0.53 rad, 0.53 m RMS; the adaptive ST-SMC, whose gains rise only once the fault
//! strikes, 3.17 m, 0.85 rad, 0.62 m; the PID 4.09 m, 0.14 rad, 0.17 m. Since the sliding-mode controllers' command
//! filter on the tilt references, and the adaptive ST-SMC's flying ST-SMC's outer bands, the adaptive ST-SMC keeps
//! 4.15 m and 0.61 rad (`supertwist fly mission/helix.toml --controller ast-smc --world
//! mission/worlds/weak-motor.toml`). Since their faster roll and pitch band (T 0.4 → 0.125 s, C 20 → 100), which
//! catches the fault's torque step before it tilts the vehicle, both fly it better than the PID: ST-SMC 4.34 m,
//! 0.16 rad, 0.08 m RMS; the adaptive ST-SMC 4.29 m, 0.13 rad, 0.09 m; the PID 4.18 m, 0.14 rad, 0.11 m; the
//! bounds below keep that. Before the rigid-body model and the
//! chain rule ST-SMC flew 0.75 m RMS and the adaptive ST-SMC touched the ground; before yaw was given up, holding
//! it out of PX4's 15 % headroom took the thrust and every controller sank to the ground at 4 m/s.

use std::path::{Path, PathBuf};

use supertwist::config::{AirframeSource, load_scenario, load_world};
use supertwist::control::ControllerKind;
use supertwist::run::fly_mission_scored;
use supertwist::sim::{OnCrash, Sim};

fn repo(p: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(p)
}

#[test]
fn a_weak_motor_costs_yaw_not_altitude() {
    for (kind, tilt_max, rms_max) in
        [(ControllerKind::StSmc, 0.25, 0.15), (ControllerKind::AstSmc, 0.25, 0.15), (ControllerKind::Pid, 0.2, 0.3)]
    {
        let sc = load_scenario(&repo("mission/helix.toml"), None).unwrap();
        let world = load_world(&repo("mission/worlds/weak-motor.toml")).unwrap();
        let plant = supertwist::world::plant_for(&world, &sc.airframe.airframe);
        let ctrl = kind.build(&sc.airframe.airframe, &sc.airframe.gains);
        let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
        let mut sim = Sim::new(plant, &world, 0, ctrl, sc.rates, sc.initial_state(), on_crash);
        let (mut tilt_after, mut z_min, mut yaw_rate): (f64, f64, f64) = (0.0, f64::INFINITY, 0.0);
        let (mut e2, mut n) = (0.0, 0u32);
        let out = sim.fly(&sc.reference, sc.duration_s, |r| {
            if r.t >= 25.0 {
                tilt_after = tilt_after.max(r.state.tilt());
                z_min = z_min.min(r.state.position.z);
                yaw_rate = yaw_rate.max(r.state.body_rates.z.abs());
                e2 += r.position_error().norm_squared();
                n += 1;
            }
        });
        assert!(sim.diverged().is_none(), "{kind}: diverged ({:?})", sim.diverged());
        assert!(tilt_after < tilt_max, "{kind}: tilted {tilt_after:.3} rad after the fault");
        assert!(z_min > 3.0, "{kind}: sank to {z_min:.2} m");
        assert!(yaw_rate > 5.0, "{kind}: yaw was held ({yaw_rate:.1} rad/s at most): the thrust must have paid for it");
        let rms = (e2 / f64::from(n)).sqrt();
        assert!(rms < rms_max, "{kind}: {rms:.3} m RMS after the fault");
        let end = out.final_state.position.z;
        assert!(end > 7.0, "{kind}: ended at {end:.2} m, where the helix ends at 7.8 m");
    }
}

/// The survey mission with the same fault: ST-SMC, the adaptive ST-SMC, the PID and the fuzzy PD complete it, yaw
/// lost, and land without a crash. The spinning vehicle's roll and pitch targets turn at the spin rate; the x500's
/// inner loops invert the exact rigid body and take those targets' rates by the chain rule
/// (`AttitudeModel::RigidBody`, `control::tilt::tilt_reference`), and the adaptive law raises its roll and pitch
/// gains within a fraction of a second when the fault strikes (ω₁ = 90/s). ST-SMC flies it on its slower outer bands
/// (x, y λ = 2, T = 0.75 s; z T = 0.2 s); with the bands of before it crashed every such survey (docs/world.md,
/// "Allocation with priorities, and a weak motor").
#[test]
fn a_weak_motor_on_the_survey_is_flown_to_the_end() {
    let file = supertwist::mission::load(&repo("mission/survey.plan")).unwrap();
    let airframe = AirframeSource::BuiltIn.load().unwrap();
    let world = load_world(&repo("mission/worlds/weak-motor.toml")).unwrap();
    for kind in [ControllerKind::StSmc, ControllerKind::AstSmc, ControllerKind::Pid, ControllerKind::It2Fuzzy] {
        let score = fly_mission_scored("survey", &file, &airframe, kind, &world, 600.0, None).unwrap();
        let m = &score.metrics;
        assert!(
            !score.crashed && m.flight.divergence.is_none(),
            "{kind}: crashed or diverged ({:?})",
            m.flight.divergence
        );
        assert!(m.completed, "{kind}: {} of {} items reached", m.items_reached.len(), m.items_total);
        assert!(m.path_rms_error_m < 2.0, "{kind}: path error RMS {:.3} m", m.path_rms_error_m);
    }
}
