//! One vehicle stepping: [`Sim`] owns the plant, its world, the estimator and a controller, and advances them one
//! control tick at a time in the project's one tick order — the world's events due, the controller on the
//! estimate, the plant's substeps under the held output (zero-order hold), the sensors read, the estimator fed.
//! The controller flies the estimator's state (the true state when the sensors are ideal). Headless flights
//! ([`Sim::fly`]), campaigns and the SITL vehicle ([`crate::autopilot::Vehicle`]) all step a `Sim`. Pure and
//! deterministic: simulated time is the step count times the step, never read from a clock; nothing here touches
//! a file.

mod lift_off;
pub mod separation;
#[cfg(test)]
mod tests;
mod tick;

pub use lift_off::{LIFTOFF_CLIMB_M_S, LIFTOFF_HEIGHT_M, LIFTOFF_ROTATION_RAD_S, LiftOff, lifted_off};
pub use tick::{Control, OnCrash, Sim};

use crate::control::ControlOutput;
use crate::model::State;
use crate::reference::Sample;

/// Fixed simulation rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    /// Plant integration rate (Hz).
    pub physics_hz: u32,
    /// Controller rate (Hz); must divide `physics_hz`.
    pub control_hz: u32,
}

impl Rates {
    /// Plant steps per control tick.
    pub fn substeps(&self) -> u32 {
        self.physics_hz / self.control_hz
    }

    /// Control period (s).
    pub fn control_dt(&self) -> f64 {
        1.0 / f64::from(self.control_hz)
    }

    /// Plant step (s).
    pub fn physics_dt(&self) -> f64 {
        1.0 / f64::from(self.physics_hz)
    }
}

/// What one control tick saw and decided: the row of the flight record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// Simulated time (s).
    pub t: f64,
    /// The true state of the plant.
    pub state: State,
    /// The state the controller acted on: the estimator's, or the true state when the sensors are ideal.
    pub estimate: State,
    /// The reference at `t`.
    pub reference: Sample,
    /// The controller's decision, held until the next tick.
    pub output: ControlOutput,
}

impl Record {
    /// Position error ξ_d − ξ (m).
    pub fn position_error(&self) -> nalgebra::Vector3<f64> {
        self.reference.position - self.state.position
    }
}

/// Why a flight stopped early.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// A state component became NaN or infinite.
    NonFinite,
    /// The vehicle tilted past 90°.
    Tilt,
    /// The vehicle left the flyable box.
    OutOfBounds,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Divergence::NonFinite => "the state became non-finite",
            Divergence::Tilt => "the vehicle tilted past 90 degrees",
            Divergence::OutOfBounds => "the vehicle left the flyable box",
        })
    }
}

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Control ticks flown.
    pub ticks: u64,
    /// Plant steps integrated.
    pub plant_steps: u64,
    /// Set when the flight stopped early.
    pub diverged: Option<Divergence>,
    /// The state at the end.
    pub final_state: State,
}

/// `x.cos() <= 0.0`, decided without the cosine for |x| ≤ π, where it is |x| > π/2 exactly: the double nearest π/2
/// lies below it (its cosine is +6.1e-17) and the next one above (−1.6e-16), and a cosine is never exactly 0. The
/// tilt test multiplies two such cosines; their product is never small enough to round to 0 (|cos| ≥ 6e-17 each), so
/// it is ≤ 0 exactly when one of them is. The divergence check runs every tick of every headless flight.
fn cos_nonpositive(x: f64) -> bool {
    let a = x.abs();
    if a <= std::f64::consts::PI { a > std::f64::consts::FRAC_PI_2 } else { x.cos() <= 0.0 }
}

/// Checks a state for divergence.
pub fn divergence(state: &State, bound: f64) -> Option<Divergence> {
    if !state.is_finite() {
        return Some(Divergence::NonFinite);
    }
    // cos φ cos θ ≤ 0: the body z axis points at or below the horizon.
    if cos_nonpositive(state.euler.x) != cos_nonpositive(state.euler.y) {
        return Some(Divergence::Tilt);
    }
    if state.position.iter().any(|p| p.abs() > bound) {
        return Some(Divergence::OutOfBounds);
    }
    None
}
