//! The flight controllers, behind one trait so that the simulation, the daemon and the comparison fly any of them.
//!
//! - [`StSmc`]: the paper's two-loop super-twisting controller with the correction block (eqs. (6)–(8), (18)–(24)).
//! - [`Smc`]: classical first-order sliding mode, `U = U_eq + k·sign(s)`, on the same surfaces.
//! - [`It2Fuzzy`]: an interval type-2 fuzzy PD controller per axis in the same two-loop structure.
//! - [`Pid`]: the cascade PX4 flies (position P → velocity PID → attitude P → rate PID).
//! - [`AstSmc`]: the ST-SMC's two loops with the adaptive-gain super-twisting law of Shtessel, Taleb & Plestan
//!   (Automatica 2012) on every axis.
//!
//! All of them see the same [`State`] and reference [`Sample`], and return the same [`ControlOutput`]. Each also
//! flies an [`AttitudeTarget`] (attitude and collective thrust) with its own inner loops alone
//! ([`Controller::update_attitude`]): OFFBOARD attitude and body-rate setpoints, and a pilot's stabilised sticks.

pub mod chattering;
mod common;
mod differentiator;
mod fuzzy;
pub(crate) mod gains;
mod gyro_filter;
mod pid;
mod smc;
pub mod table;
mod tilt;

#[cfg(test)]
pub(crate) mod tests;

pub use common::{
    AttitudeModel, CorrectionYaw, DEFAULT_THRUST_XY_MARGIN, GainError, Limits, VerticalPriority, correction_block,
    saturate_inputs, saturate_inputs_at, sin_tilt_vertical_priority, thrust_max_at, vertical_force_kept, wrap_angle,
};
pub use differentiator::{CommandFilter, Differentiator, DifferentiatorKind, ImplicitRed, Levant};
pub use fuzzy::It2Fuzzy;
pub use gains::{
    AstSmcGains, AxisAst, AxisSt, Discretization, FuzzyAxis, FuzzyGains, Gains, PidGains, SmcAxis, SmcGains, StSmcGains,
};
pub use gyro_filter::GyroFilter;
pub use pid::Pid;
pub use smc::{AdaptiveTwist, AstSmc, HardSign, SlidingGains, SlidingMode, Smc, StSmc, SuperTwist, Switching};
pub use table::{CONTROLLERS, ControllerInfo, UnknownController};

use std::fmt;
use std::str::FromStr;

use nalgebra::Vector3;

use crate::model::{Airframe, State};
use crate::reference::Sample;

/// What a controller decides in one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// (U_z (N), U_φ, U_θ, U_ψ (N m)) as commanded, after the controller's own limits.
    pub u: [f64; 4],
    /// Sliding variables (s_x, s_y, s_z, s_φ, s_θ, s_ψ); NaN for controllers that have none.
    pub sliding: [f64; 6],
    /// The super-twisting integral terms W of the same six axes after this tick's integration (in units of ṡ, as
    /// `U_st·g = c₁|s|^½ sign(s) + W`); NaN for controllers that have none, so that a log can show them.
    pub integrals: [f64; 6],
    /// The adapted gains of the same six axes after this tick (α of the adaptive super-twisting law, in units of
    /// c₁); NaN for controllers whose gains are fixed.
    pub gains: [f64; 6],
    /// (φ_d, θ_d, ψ_d) (rad): the attitude the inner loop is tracking.
    pub attitude_target: Vector3<f64>,
}

/// An attitude and a collective thrust for a controller's inner loops to fly directly, bypassing the position loop
/// (x, y) and the altitude loop (z): what PX4's OFFBOARD attitude and body-rate modes and its STABILIZED mode hand
/// to the attitude controller (`vehicle_attitude_setpoint`).
///
/// Angles are the plant's Z-Y-X Euler angles in the local NWU frame, body FLU (see [`crate::model`]); the rates and
/// accelerations are of the Euler angles themselves (not body rates) and are feed-forward: zero is a valid choice
/// for a target that does not move, and a target that moves without them is tracked with a lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTarget {
    /// (φ_d, θ_d, ψ_d) (rad); ψ_d is not wrapped (the yaw error is).
    pub attitude: Vector3<f64>,
    /// (φ̇_d, θ̇_d, ψ̇_d) (rad/s).
    pub rate: Vector3<f64>,
    /// (φ̈_d, θ̈_d, ψ̈_d) (rad/s²).
    pub acceleration: Vector3<f64>,
    /// The collective thrust U_z (N), along the body's z axis; the controller clamps it to [0, thrust_max].
    pub thrust_n: f64,
}

impl AttitudeTarget {
    /// Holding the attitude `attitude` (rad) at the collective thrust `thrust_n` (N), with no motion of the target.
    pub fn hold(attitude: Vector3<f64>, thrust_n: f64) -> Self {
        AttitudeTarget { attitude, rate: Vector3::zeros(), acceleration: Vector3::zeros(), thrust_n }
    }
}

/// One flight controller. `update` is called once per control period with the measured state and the reference;
/// it must be deterministic and must not allocate.
pub trait Controller: Send {
    /// The controller's name as the command line spells it.
    fn kind(&self) -> ControllerKind;
    /// Forgets all internal state (integrators, differentiators), as at power-up.
    fn reset(&mut self);
    /// Tells whether the vehicle is in ground contact, PX4's `landed` argument of `RateControl::update`
    /// (`src/lib/rate_control/rate_control.cpp`, from `MulticopterRateControl::Run`): while it is, the ground holds
    /// the attitude, so the attitude loops command no torque (none that the allocation would make room for by
    /// lowering the thrust) and their integral terms hold; the position and altitude loops fly on.
    fn set_landed(&mut self, landed: bool);
    /// Takes new gains (its own `[gains.*]` table and the shared limits) for `airframe`, keeping its state —
    /// integral terms, super-twisting W, differentiator and filter states — where [`ControllerKind::build`] would
    /// start from rest: what a gain changed in flight (PARAM_SET) does. Everything the controller derives from its
    /// gains is derived again, so that retuned with the gains it has it is unchanged, and retuned at rest it is the
    /// controller built with the new gains. A differentiator whose kind changes starts afresh.
    fn retune(&mut self, airframe: &Airframe, gains: &Gains);
    /// One control tick of `dt` seconds tracking a position reference: every loop flies.
    fn update(&mut self, state: &State, reference: &Sample, dt: f64) -> ControlOutput;
    /// One control tick of `dt` seconds flying `target` directly with the controller's own attitude law: the
    /// x/y and z loops are bypassed and keep their internal state (integral terms) frozen until `update` is
    /// called again, so that a return to position control starts from what they had learned. The output's
    /// `attitude_target` is `target.attitude`; the x, y, z sliding variables are NaN.
    fn update_attitude(&mut self, state: &State, target: &AttitudeTarget, dt: f64) -> ControlOutput;
    /// The gyro filter chain's angular acceleration (rad/s², body FLU) for the tick about to be decided
    /// ([`GyroFilter`]: the difference of the filtered rate through the `IMU_DGYRO_CUTOFF` low-pass, PX4's
    /// `vehicle_angular_acceleration`). Called before `update` / `update_attitude` on every tick the chain runs
    /// (sensors not ideal); a controller with a D term on the measured rate uses it instead of its own difference.
    /// The others ignore it.
    fn set_angular_acceleration(&mut self, _angular_acceleration: &Vector3<f64>) {}
    /// The collective thrust (N) that holds the vehicle in hover, as the autopilot's hover-thrust estimator has it
    /// (PX4 `hover_thrust_estimate`, used by `mc_pos_control` when `MPC_USE_HTE` is 1): from now on the thrust
    /// feed-forward of the altitude and position loops flies the mass `hover_thrust_n / g` in place of the
    /// airframe's, and the altitude loop's integral term is shifted so that the commanded thrust does not jump
    /// (PX4 `PositionControl::updateHoverThrust`). A value that is not finite and positive is ignored. The
    /// attitude loops keep the airframe's inertia. Never called, a controller flies the airframe's mass exactly.
    fn set_hover_thrust(&mut self, _hover_thrust_n: f64) {}
    /// The share of its highest rotor speed the supply allows now: the battery's loaded voltage over its full
    /// voltage ([`omega_max_factor`](crate::world::battery::Battery::omega_max_factor), 1 with no battery). The
    /// controller's thrust limit and its allocation's saturation are taken at it from now on, as PX4's are: PX4
    /// commands normalised throttle, whose full scale is whatever speed the sagging pack gives, so its position
    /// controller's MPC_THR_MAX and its allocator's saturation are always the motors' real limit. Without it a
    /// controller that believes in the full pack's thrust asks for more than the motors can give; the plant's
    /// allocation takes the difference out of the thrust (roll and pitch first), and neither the altitude loop's
    /// anti-windup nor a vertical priority knows. A value that is not finite and positive counts as 1; above 1 it
    /// is 1. [`Sim`](crate::sim::Sim) calls it whenever the factor changes and once for every controller it is given.
    fn set_supply(&mut self, _omega_max_factor: f64) {}
}

/// The mass the thrust feed-forward flies after [`Controller::set_hover_thrust`] asked for `hover_thrust_n` (N), and
/// the altitude integral term `w` (m/s², in units of acceleration: U_z = m (g + w + …)) shifted so that the hover
/// thrust m·(g + w) is unchanged from the mass `m_old`: `w' = (m_old/m_new)(g + w) − g`. `None` when the value
/// cannot be flown.
pub(crate) fn hover_mass(hover_thrust_n: f64, gravity: f64, m_old: f64, w: f64) -> Option<(f64, f64)> {
    if !(hover_thrust_n.is_finite() && hover_thrust_n > 0.0 && gravity > 0.0) {
        return None;
    }
    let m_new = hover_thrust_n / gravity;
    let w_new = if w.is_finite() { m_old / m_new * (gravity + w) - gravity } else { w };
    Some((m_new, w_new))
}

/// The controllers this crate flies. Everything else about each — its name, its `CTRL_TYPE` code, its gains, how it
/// is built — is its row of [`CONTROLLERS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ControllerKind {
    /// `st-smc`
    StSmc,
    /// `smc`
    Smc,
    /// `it2-fuzzy`
    It2Fuzzy,
    /// `pid`
    Pid,
    /// `ast-smc`
    AstSmc,
}

impl ControllerKind {
    /// Every controller, in the order of [`CONTROLLERS`] (the order the comparison shows them).
    pub const ALL: [ControllerKind; CONTROLLERS.len()] = {
        let mut all = [ControllerKind::StSmc; CONTROLLERS.len()];
        let mut i = 0;
        while i < all.len() {
            all[i] = CONTROLLERS[i].kind;
            i += 1;
        }
        all
    };

    /// This controller's row of [`CONTROLLERS`].
    pub fn info(self) -> &'static ControllerInfo {
        &CONTROLLERS[self as usize]
    }

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        self.info().name
    }

    /// The code of this controller in the `CTRL_TYPE` parameter and the ULog `controller_status` topic.
    pub fn ctrl_type(self) -> u8 {
        self.info().ctrl_type
    }

    /// The controller whose `CTRL_TYPE` code is `code`, if any.
    pub fn from_ctrl_type(code: u8) -> Option<ControllerKind> {
        CONTROLLERS.iter().find(|c| c.ctrl_type == code).map(|c| c.kind)
    }

    /// Builds this controller for an airframe with its gains.
    pub fn build(self, airframe: &Airframe, gains: &Gains) -> Box<dyn Controller> {
        (self.info().build)(airframe, gains)
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        CONTROLLERS.iter().find(|c| c.name == s).map(|c| c.kind).ok_or_else(|| UnknownController { name: s.into() })
    }
}
