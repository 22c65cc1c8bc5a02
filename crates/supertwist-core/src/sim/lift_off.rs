//! The land detector of a flight without an autopilot: a scenario that starts on the ground has nobody to tell its
//! controller about the ground.

use nalgebra::Vector3;

use crate::control::{AttitudeTarget, ControlOutput, Controller, ControllerKind, Gains};
use crate::model::{Actuators, Airframe, State};
use crate::reference::Sample;

/// The vehicle climbs faster than this once it has left the ground (m/s; PX4's LNDMC_Z_VEL_MAX default,
/// `land_detector_params_mc.c`)…
pub const LIFTOFF_CLIMB_M_S: f64 = 0.25;

/// …or its roll and pitch rate exceed this (rad/s; PX4's LNDMC_ROT_MAX default, 20°/s)…
pub const LIFTOFF_ROTATION_RAD_S: f64 = 20.0 * std::f64::consts::PI / 180.0;

/// …or it is this far above the ground it sat on (m).
pub const LIFTOFF_HEIGHT_M: f64 = 0.2;

/// True when the state `x` has left the ground it sat on at height `ground_z` (m), as PX4's land detector sees it
/// (`src/modules/land_detector/MulticopterLandDetector.cpp`, `_get_ground_contact_state` and
/// `_get_maybe_landed_state`): climbing faster than [`LIFTOFF_CLIMB_M_S`], rotating faster than
/// [`LIFTOFF_ROTATION_RAD_S`] or [`LIFTOFF_HEIGHT_M`] up. The headless [`LiftOff`] and the autopilot's take-off
/// both ask it.
pub fn lifted_off(x: &State, ground_z: f64) -> bool {
    x.velocity.z > LIFTOFF_CLIMB_M_S
        || x.body_rates.x.hypot(x.body_rates.y) > LIFTOFF_ROTATION_RAD_S
        || x.position.z > ground_z + LIFTOFF_HEIGHT_M
}

/// A controller that flies landed ([`Controller::set_landed`]: its collective thrust, no torque against the ground,
/// its attitude integrators held) until the state it flies leaves the ground ([`lifted_off`] from z = 0), then flies
/// on for good. Everything else passes to the controller inside.
pub struct LiftOff {
    inner: Box<dyn Controller>,
    landed: bool,
}

impl LiftOff {
    /// `controller` wrapped when the flight starts on the ground (`initial` at or below z = 0) with rotors; as it
    /// is otherwise. With ideal actuators no allocation trades thrust for torque, and the paper's flights stay the
    /// paper's.
    pub fn for_start(controller: Box<dyn Controller>, airframe: &Airframe, initial: &State) -> Box<dyn Controller> {
        let rotors = matches!(airframe.actuators, Actuators::Rotors { .. });
        if rotors && initial.position.z <= 0.0 {
            Box::new(LiftOff { inner: controller, landed: true })
        } else {
            controller
        }
    }

    fn watch(&mut self, x: &State) {
        if self.landed && lifted_off(x, 0.0) {
            self.landed = false;
        }
        self.inner.set_landed(self.landed);
    }
}

impl Controller for LiftOff {
    fn kind(&self) -> ControllerKind {
        self.inner.kind()
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn set_landed(&mut self, landed: bool) {
        self.landed = landed;
        self.inner.set_landed(landed);
    }
    fn set_angular_acceleration(&mut self, angular_acceleration: &Vector3<f64>) {
        self.inner.set_angular_acceleration(angular_acceleration);
    }
    fn set_hover_thrust(&mut self, hover_thrust_n: f64) {
        self.inner.set_hover_thrust(hover_thrust_n);
    }
    fn set_supply(&mut self, omega_max_factor: f64) {
        self.inner.set_supply(omega_max_factor);
    }
    fn retune(&mut self, airframe: &Airframe, gains: &Gains) {
        self.inner.retune(airframe, gains);
    }
    fn update(&mut self, x: &State, r: &Sample, dt: f64) -> ControlOutput {
        self.watch(x);
        self.inner.update(x, r, dt)
    }
    fn update_attitude(&mut self, x: &State, t: &AttitudeTarget, dt: f64) -> ControlOutput {
        self.watch(x);
        self.inner.update_attitude(x, t, dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::load_airframe;

    /// What the wrapper passes on: every call of the trait reaches the controller inside (a forgotten one is a
    /// default no-op that silently drops the gyro chain's D input or the hover thrust).
    #[test]
    fn the_wrapper_passes_every_input_on() {
        let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let file = load_airframe(&root.join("sitl/x500.toml")).expect("the x500 loads");
        let af = &file.airframe;
        let start = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        for kind in ControllerKind::ALL {
            let mut wrapped = LiftOff::for_start(kind.build(af, &file.gains), af, &start);
            let mut plain = kind.build(af, &file.gains);
            let r = Sample::hold(Vector3::new(0.0, 0.0, 2.0), 0.0);
            for c in [&mut wrapped, &mut plain] {
                c.set_landed(false);
                c.set_hover_thrust(1.2 * af.mass_kg * af.gravity_m_s2);
                c.set_angular_acceleration(&Vector3::new(3.0, -2.0, 1.0));
            }
            let (a, b) = (wrapped.update(&start, &r, 1e-3), plain.update(&start, &r, 1e-3));
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{kind}");
        }
    }
}
