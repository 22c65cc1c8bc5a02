//! The gyro filter chain in the tick: it runs when the sensors are real, every controller flies its output, and
//! the PID's D term takes its angular acceleration.

use crate::config::load_scenario;
use crate::control::ControllerKind;
use crate::model::measure::GyroFilterSpec;
use crate::sim::{OnCrash, Sim};
use crate::world::{WorldSpec, plant_for};

/// The x500 holding its point for 20 s with `kind` in `world`; returns the total variation per second of U_φ and
/// U_θ over the last 10 s (N m/s), the chattering measure of `metrics.json`.
fn hover_torque_variation(kind: ControllerKind, world: &WorldSpec) -> (f64, bool) {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = load_scenario(&root.join("mission/hover.toml"), None).expect("the hover scenario loads");
    let plant = plant_for(world, &sc.airframe.airframe);
    let controller = kind.build(&sc.airframe.airframe, &sc.airframe.gains);
    let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
    let mut sim = Sim::new(plant, world, 3, controller, sc.rates, sc.initial_state(), on_crash);
    let has_filter = sim.gyro_filter().is_some();
    let (mut variation, mut last): (f64, Option<[f64; 4]>) = (0.0, None);
    sim.fly(&sc.reference, 20.0, |r| {
        if r.t >= 10.0 {
            if let Some(l) = last {
                variation += (r.output.u[1] - l[1]).abs() + (r.output.u[2] - l[2]).abs();
            }
            last = Some(r.output.u);
        }
    });
    assert!(sim.diverged().is_none(), "{kind} diverged");
    (variation / 10.0, has_filter)
}

/// In the realistic world every controller flies the filtered rates: with PX4's defaults (40 Hz, 20 Hz) the PID's
/// torques move far less than with the chain off (every frequency 0; its D term differentiates the rate: measured
/// 3.1 against 535 N m/s), and the ST-SMC's, whose linear band (T = 0.125 s) passes rate noise with gain 2/T, by
/// a seventh (1.7 against 11.8). In the ideal world there is no chain at all: the controllers fly the true state.
#[test]
fn the_chain_runs_on_real_sensors_and_calms_the_torques() {
    assert!(!hover_torque_variation(ControllerKind::Pid, &WorldSpec::ideal()).1);
    let on = WorldSpec::realistic();
    let mut off = WorldSpec::realistic();
    off.gyro_filter = GyroFilterSpec { cutoff_hz: 0.0, d_cutoff_hz: 0.0, notch_hz: 0.0, notch_bandwidth_hz: 20.0 };
    for (kind, at_most) in [(ControllerKind::Pid, 0.1), (ControllerKind::StSmc, 0.3)] {
        let (filtered, has) = hover_torque_variation(kind, &on);
        let (raw, _) = hover_torque_variation(kind, &off);
        assert!(has);
        eprintln!("{kind}: U_φ + U_θ variation {filtered:.2} N m/s filtered, {raw:.2} raw");
        assert!(filtered < at_most * raw, "{kind}: {filtered} filtered against {raw} raw");
    }
}

/// A chain set live keeps flying without a jump: the spec is taken and the vehicle holds its point.
#[test]
fn the_chain_can_be_set_live() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = load_scenario(&root.join("mission/hover.toml"), None).expect("the hover scenario loads");
    let world = WorldSpec::realistic();
    let plant = plant_for(&world, &sc.airframe.airframe);
    let controller = ControllerKind::Pid.build(&sc.airframe.airframe, &sc.airframe.gains);
    let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
    let mut sim = Sim::new(plant, &world, 3, controller, sc.rates, sc.initial_state(), on_crash);
    sim.fly(&sc.reference, 5.0, |_| {});
    let spec = GyroFilterSpec { cutoff_hz: 80.0, d_cutoff_hz: 30.0, notch_hz: 120.0, notch_bandwidth_hz: 30.0 };
    sim.set_gyro_filter(&spec);
    assert_eq!(sim.gyro_filter().map(|g| g.spec().clone()), Some(spec));
    let outcome = sim.fly(&sc.reference, 10.0, |_| {});
    assert!(outcome.diverged.is_none());
    let target = sc.reference.sample(15.0).position;
    assert!((sim.state().position - target).norm() < 0.3, "{}", sim.state().position);
}
