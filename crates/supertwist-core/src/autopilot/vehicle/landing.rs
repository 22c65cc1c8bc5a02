//! Ground and air: the descent of AUTO.LAND and the return's last phase, the take-off trigger with its spool-up, the
//! idle of a vehicle armed on the ground, PX4's land detector and auto-disarm (COM_DISARM_LAND, COM_DISARM_PRFLT),
//! on the state the vehicle knows.
//!
//! Nothing leaves the ground that was not told to. As PX4's multicopter position controller does
//! (`src/modules/mc_pos_control/Takeoff/Takeoff.cpp`, `TakeoffHandling::updateTakeoffState`), a vehicle armed on the
//! ground spools up for COM_SPOOLUP_TIME and then waits, ready for take-off, with its motors at idle and its
//! controller's integrators held, until the flight mode asks to climb. The request to climb is PX4's
//! `FlightTask::_checkTakeoff` (`src/modules/flight_mode_manager/tasks/FlightTask/FlightTask.cpp`): a position
//! setpoint more than 0.2 m above the vehicle or a velocity setpoint upwards faster than 0.3 m/s. Until then the
//! reference follows the vehicle, so an estimate that wanders while the vehicle sits still cannot become a climb.
//!
//! The take-off itself is PX4's ramp and ground contact. PX4 (`TakeoffHandling::updateRamp` in `Takeoff.cpp`)
//! ramps the upward velocity limit over MPC_TKO_RAMP_T from a value that asks for idle thrust to the climb rate, so
//! the thrust grows from idle until the vehicle lifts, whatever it weighs; here the reference's climb-rate limit
//! ramps from 0 to MPC_Z_VEL_MAX_UP over MPC_TKO_RAMP_T ([`Vehicle::takeoff_ceiling`]), and the thrust grows
//! from the model's hover through the controller's integral terms while the reference, on a leash of
//! TAKEOFF_LEASH_M, climbs ahead of a vehicle too heavy to follow it. While the vehicle has
//! not yet left the ground (PX4's land detector, `MulticopterLandDetector::_get_ground_contact_state` and
//! `_get_maybe_landed_state`: no vertical movement, no rotation), PX4 freezes the rate integrators
//! (`RateControl::update(..., landed)` in `src/lib/rate_control/rate_control.cpp`, called with
//! `_maybe_landed || _landed` from `src/modules/mc_rate_control/MulticopterRateControl.cpp`) and empties the
//! horizontal setpoints (`MulticopterPositionControl::Run`): nothing pulls the vehicle sideways and no torque
//! winds up against the ground, which holds the attitude. Here, during that ground contact, the horizontal reference
//! and the yaw reference follow the vehicle, and the controller flies landed ([`crate::control::Controller::set_landed`]): its
//! collective thrust without torques, its attitude integrators held. The torques a law asks for on the ground (a
//! sliding-mode law's switching term on estimate noise, a centre-of-gravity offset the ground still cancels) would
//! only take thrust away through the allocator's priorities and keep a heavy vehicle on the ground. The ground contact ends at lift-off, as
//! PX4's detector sees it ([`crate::sim::lifted_off`]: the estimate climbs faster than LNDMC_Z_VEL_MAX, rotates
//! faster than LNDMC_ROT_MAX, or rises 0.2 m above where it left); from then on every torque flies.

use nalgebra::Vector3;

use super::{Event, FlightMode, GROUND_PRESS_M, LandedState, RtlPhase, Shaper, Vehicle, YawShaper};
use crate::control::{ControlOutput, ControllerKind};
use crate::sim::lifted_off;

/// How far above the vehicle a position setpoint must be to start a take-off (m; PX4 `_checkTakeoff`).
const TAKEOFF_POSITION_M: f64 = 0.2;

/// How fast upwards a velocity setpoint must be to start a take-off (m/s; PX4 `_checkTakeoff`).
const TAKEOFF_VELOCITY_M_S: f64 = 0.3;

/// A take-off is over, and the land detector watches again, once the vehicle has climbed this far above where it
/// left the ground (m)…
const TAKEOFF_CLIMB_M: f64 = 0.5;

/// …or once its ramp (MPC_TKO_RAMP_T) is over, as PX4's take-off state goes from `rampup` to `flight`.
///
/// A vehicle that lifted off ([`lifted_off`]) is back in ground contact once it has looked on the ground again for
/// this long (s; PX4's ground-contact hysteresis, LNDMC_TRIG_TIME / 3 with LNDMC_TRIG_TIME's default 1 s).
const GROUND_CONTACT_S: f64 = 1.0 / 3.0;

/// During a take-off the reference stays at most this far above the vehicle (m).
const TAKEOFF_LEASH_M: f64 = 0.5;

impl Vehicle {
    /// Lowers the target at MPC_LAND_SPEED down to a little below the ground, so the vehicle settles on it.
    pub(super) fn descend(&mut self) {
        let speed = f64::from(self.params.get("MPC_LAND_SPEED"));
        self.target_vel =
            if self.target.z > GROUND_PRESS_M { Vector3::new(0.0, 0.0, -speed) } else { Vector3::zeros() };
    }

    /// True when the flight mode's target asks to leave the ground (PX4 `FlightTask::_checkTakeoff`). The height
    /// is measured from the ground as the vehicle came to it (the higher of the estimate and the target then: see
    /// [`Vehicle::grounded`]) or the highest the estimate has been since, not from the estimate now: a barometer's
    /// drift on the ground (tenths of a metre in the realistic world) is no climb.
    ///
    /// Attitude setpoints (OFFBOARD attitude or body rates) bypass the position loop in PX4 too: there the thrust
    /// given is the request, and any thrust above the idle's starts the flight.
    fn takeoff_wanted(&self) -> bool {
        let ground = self.ground_z.max(self.sim.estimate().position.z);
        let climb = self.target.z > ground + TAKEOFF_POSITION_M || self.target_vel.z > TAKEOFF_VELOCITY_M_S;
        climb || self.thrust_wanted().is_some_and(|t| t > self.idle_thrust_fraction())
    }

    /// The normalised collective thrust a mode that flies attitude and thrust asks for now, if it does.
    fn thrust_wanted(&self) -> Option<f64> {
        match self.mode {
            FlightMode::Offboard => self.att_stream.thrust(),
            FlightMode::Stabilized => self.stabilized_thrust_wanted(),
            _ => None,
        }
    }

    /// The idle's collective thrust as a fraction of the largest (MOT_SPIN_ARM², thrust growing with ω²).
    fn idle_thrust_fraction(&self) -> f64 {
        self.every_tick.spin_arm.powi(2)
    }

    /// True once the motors have spooled up after arming (COM_SPOOLUP_TIME).
    pub(super) fn spooled_up(&self, t: f64) -> bool {
        t - self.armed_at >= self.every_tick.spoolup_s
    }

    /// Notes where the ground is as the vehicle comes to rest on it armed (at arming, at touchdown): a later target
    /// must climb above both the estimate and the target of that moment to take off.
    pub(super) fn grounded(&mut self) {
        self.ground_z = self.sim.estimate().position.z.max(self.target.z);
    }

    /// True while the vehicle is armed on the ground and not taking off: its motors idle and its controller waits.
    pub(super) fn idle_on_ground(&self) -> bool {
        self.armed && self.landed == LandedState::OnGround
    }

    /// Before the controller acts: starts a take-off when the mode asks to climb and the motors have spooled up;
    /// otherwise, while armed on the ground, holds the reference (and a hold's target) at the vehicle.
    pub(super) fn ground_logic(&mut self, t: f64) {
        if !self.idle_on_ground() {
            self.ground_z = f64::NEG_INFINITY;
            return;
        }
        self.ground_z = self.ground_z.max(self.sim.estimate().position.z);
        if self.spooled_up(t) && self.takeoff_wanted() {
            self.landed = LandedState::TakingOff;
            self.landed_since = None;
            self.taken_off = true;
            let z = self.sim.estimate().position.z;
            self.takeoff_from = (t, self.ground_z.max(z), z);
            self.ground_contact = Some(z);
            self.resting_since = None;
            return;
        }
        // The mode's own target (a hold, a take-off altitude, a setpoint, a go-to) stays; the reference starts from
        // here when the take-off begins.
        self.sim.controller_mut().reset();
        self.shaper = Shaper::at(self.sim.estimate().position);
        self.yaw = YawShaper { yaw: self.sim.estimate().euler.z, rate: 0.0, acc: 0.0 };
    }

    /// During a take-off, PX4's ground-contact state (`MulticopterLandDetector::_get_ground_contact_state` and
    /// `_get_maybe_landed_state`): it ends at lift-off, when the estimate has left the ground it left from
    /// ([`lifted_off`]); it comes back when the estimate has looked on the ground again for GROUND_CONTACT_S (a
    /// vehicle that lifted a little and sat down again). While it lasts, the horizontal and yaw references are held at the vehicle, as PX4 empties its horizontal setpoints
    /// before flight.
    pub(super) fn ground_contact_logic(&mut self, t: f64) {
        if !self.armed || self.landed != LandedState::TakingOff {
            self.ground_contact = None;
            self.resting_since = None;
            return;
        }
        let e = *self.sim.estimate();
        let z0 = self.ground_contact.unwrap_or(self.takeoff_height());
        if lifted_off(&e, z0) {
            self.ground_contact = None;
            self.resting_since = None;
            return;
        }
        if self.ground_contact.is_none() {
            let since = *self.resting_since.get_or_insert(t);
            if t - since < GROUND_CONTACT_S {
                return;
            }
            self.ground_contact = Some(z0);
        }
        self.shaper.p.x = e.position.x;
        self.shaper.p.y = e.position.y;
        self.shaper.v.x = 0.0;
        self.shaper.v.y = 0.0;
        self.shaper.a.x = 0.0;
        self.shaper.a.y = 0.0;
        self.yaw = YawShaper { yaw: e.euler.z, rate: 0.0, acc: 0.0 };
    }

    /// The estimated height the current take-off left from (m).
    fn takeoff_height(&self) -> f64 {
        self.takeoff_from.2
    }

    /// During a take-off, the highest the shaper's target may be, with its climb rate and acceleration (m, m/s,
    /// m/s²): a carrot rising from where the vehicle left at a climb rate that ramps from 0 to MPC_Z_VEL_MAX_UP over
    /// MPC_TKO_RAMP_T, then stays there. PX4 (`TakeoffHandling::updateRamp`) ramps the upward limit of its velocity
    /// setpoint the same way, from the value that asks for idle thrust; here the reference follows the carrot (its
    /// rate and acceleration fed forward to the shaper) while it is below the mode's target, and a reference that
    /// does not climb asks a vehicle on the ground for no more than the model's hover. `None` outside a take-off.
    pub(super) fn takeoff_ceiling(&self, t: f64) -> Option<[f64; 3]> {
        if self.landed != LandedState::TakingOff {
            return None;
        }
        let at = self.takeoff_from.0;
        let z0 = self.takeoff_height();
        let ramp = f64::from(self.params.get("MPC_TKO_RAMP_T"));
        let z_up = self.limits().z_up;
        let tau = (t - at).max(0.0);
        let [p, v, a] = if tau < ramp {
            [z0 + 0.5 * z_up * tau * tau / ramp, z_up * tau / ramp, z_up / ramp]
        } else {
            [z0 + z_up * (tau - 0.5 * ramp), z_up, 0.0]
        };
        // A vehicle too heavy to follow keeps the carrot within the leash: its thrust grows by the integral terms
        // on a bounded error, as PX4's velocity integrator grows on the ramp's bounded velocity setpoint, not by an
        // error that grew while it sat.
        let leash = self.sim.estimate().position.z + TAKEOFF_LEASH_M;
        Some(if p > leash { [leash, v, 0.0] } else { [p, v, a] })
    }

    /// The motors' command while armed on the ground: idle at MOT_SPIN_ARM of the maximum rotor speed, reached
    /// linearly over COM_SPOOLUP_TIME after arming, with no torque.
    pub(super) fn idle_output(&self, t: f64) -> ControlOutput {
        let af = &self.airframe.airframe;
        let omega_max = af.omega_max().unwrap_or_else(|| 2.0 * af.hover_rotor_speed());
        let spool = self.every_tick.spoolup_s;
        let ramp = if spool > 0.0 { ((t - self.armed_at) / spool).clamp(0.0, 1.0) } else { 1.0 };
        let omega = ramp * self.every_tick.spin_arm * omega_max;
        // Each law as it reports itself at rest: the PID has no sliding variables nor integrals of W.
        let rest = if self.kind == ControllerKind::Pid { f64::NAN } else { 0.0 };
        ControlOutput {
            u: [4.0 * af.k_f * omega * omega, 0.0, 0.0, 0.0],
            sliding: [rest; 6],
            integrals: [rest; 6],
            // The controller does not fly while idle: its adapted gains are those of its last tick.
            gains: self.sim.output().gains,
            attitude_target: Vector3::new(0.0, 0.0, self.sim.estimate().euler.z),
        }
    }

    /// After the plant moved: the land detector, and the auto-disarm on the ground.
    pub(super) fn landing_logic(&mut self, t: f64) {
        let on_ground = self.sim.estimate().position.z <= 0.02 && self.sim.estimate().velocity.norm() < 0.2;
        let descending = matches!(self.mode, FlightMode::Land)
            || (self.mode == FlightMode::Rtl && self.rtl == RtlPhase::Descend)
            || self.mission_descending();
        match self.landed {
            LandedState::OnGround => {}
            LandedState::TakingOff => {
                let (at, z, _) = self.takeoff_from;
                let ramp = f64::from(self.params.get("MPC_TKO_RAMP_T"));
                let ramped = t - at >= ramp && self.ground_contact.is_none();
                if self.sim.estimate().position.z > z + TAKEOFF_CLIMB_M || ramped {
                    self.landed = LandedState::InAir;
                }
            }
            LandedState::InAir | LandedState::Landing => {
                self.landed = if descending { LandedState::Landing } else { LandedState::InAir };
                if on_ground && (descending || self.target.z <= 0.05) {
                    self.landed = LandedState::OnGround;
                    self.landed_since = Some(t);
                    self.events.push(Event::Landed);
                    if descending {
                        self.hold_here();
                    }
                    self.grounded();
                }
            }
        }
        if !self.idle_on_ground() {
            return;
        }
        // PX4 commander: COM_DISARM_LAND after a landing, COM_DISARM_PRFLT when no take-off followed the arming.
        let since = self.landed_since.unwrap_or(t).max(self.armed_at);
        let (delay, why) = if self.taken_off {
            (self.params.get("COM_DISARM_LAND"), "landed")
        } else {
            (self.params.get("COM_DISARM_PRFLT"), "no take-off after arming")
        };
        let delay = f64::from(delay);
        if delay > 0.0 && t - since >= delay {
            self.do_disarm(why);
        }
    }
}
