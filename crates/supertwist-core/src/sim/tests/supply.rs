//! The battery's supply reaches the controller: [`Sim`] tells it the sagging pack's highest-speed factor whenever
//! the factor changes, and tells every controller it is given.

use std::sync::{Arc, Mutex};

use crate::config::load_scenario;
use crate::control::{AttitudeTarget, ControlOutput, Controller, ControllerKind, Gains};
use crate::model::{Airframe, State};
use crate::reference::Sample;
use crate::sim::{OnCrash, Sim};
use crate::world::{WorldSpec, plant_for};

/// A controller that flies `inner` and writes down every supply it is told (ST-SMC in hover uses neither the gyro
/// chain's angular acceleration nor a hover-thrust estimate, so those are not passed on).
struct Recording {
    inner: Box<dyn Controller>,
    told: Arc<Mutex<Vec<f64>>>,
}

impl Controller for Recording {
    fn kind(&self) -> ControllerKind {
        self.inner.kind()
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn set_landed(&mut self, landed: bool) {
        self.inner.set_landed(landed);
    }
    fn retune(&mut self, airframe: &Airframe, gains: &Gains) {
        self.inner.retune(airframe, gains);
    }
    fn update(&mut self, state: &State, reference: &Sample, dt: f64) -> ControlOutput {
        self.inner.update(state, reference, dt)
    }
    fn update_attitude(&mut self, state: &State, target: &AttitudeTarget, dt: f64) -> ControlOutput {
        self.inner.update_attitude(state, target, dt)
    }
    fn set_supply(&mut self, omega_max_factor: f64) {
        self.told.lock().unwrap().push(omega_max_factor);
        self.inner.set_supply(omega_max_factor);
    }
}

/// Hovering 5 s on the realistic world's battery (stepped at 100 Hz): the controller is told the factor at the
/// first tick and at each change, never the same value twice running, far fewer times than there are ticks, and
/// last what the world had when the tick began; a controller set in flight is told the present factor at its first tick.
#[test]
fn the_controller_is_told_the_supply_when_it_changes_and_every_new_controller_at_once() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = load_scenario(&root.join("mission/hover.toml"), None).expect("the hover scenario loads");
    let world = WorldSpec::realistic();
    assert!(world.battery.is_some(), "the realistic world flies a battery");
    let plant = plant_for(&world, &sc.airframe.airframe);
    let recording = |told: &Arc<Mutex<Vec<f64>>>| -> Box<dyn Controller> {
        let inner = ControllerKind::StSmc.build(&sc.airframe.airframe, &sc.airframe.gains);
        Box::new(Recording { inner, told: Arc::clone(told) })
    };
    let first = Arc::new(Mutex::new(Vec::new()));
    let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
    let mut sim = Sim::new(plant, &world, 3, recording(&first), sc.rates, sc.initial_state(), on_crash);
    let mut ticks = 0u32;
    sim.fly(&sc.reference, 5.0, |_| ticks += 1);
    // The battery steps at the end of a tick; the controller hears of it at the next.
    let now = sim.world().env().omega_max_factor;
    sim.step(&sc.reference.sample(sim.time_s()));
    ticks += 1;
    let told = first.lock().unwrap().clone();
    assert!(now < 1.0, "the pack did not sag in hover: factor {now}");
    assert!(told.len() >= 2 && told.len() <= ticks as usize / 10 + 1, "{} calls in {ticks} ticks", told.len());
    assert!(told.windows(2).all(|w| w[0] != w[1]), "the same supply told twice running");
    assert_eq!(told.last().copied(), Some(now));

    let second = Arc::new(Mutex::new(Vec::new()));
    sim.set_controller(recording(&second));
    sim.step(&sc.reference.sample(sim.time_s()));
    assert_eq!(*second.lock().unwrap(), vec![sim.world().env().omega_max_factor], "the new controller was not told");
}
