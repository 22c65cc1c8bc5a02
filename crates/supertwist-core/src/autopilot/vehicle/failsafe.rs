//! The world's failsafes, as PX4's commander runs them: the battery warning and COM_LOW_BAT_ACT, the loss of
//! horizontal position when the estimator dead-reckons, and the failure detector's attitude check (FD_FAIL_*) that
//! cuts the motors of a vehicle that has tipped over. Each acts once per occurrence and says so in a STATUSTEXT.
//!
//! - **Battery** (PX4 `commander/HealthAndArmingChecks/checks/batteryCheck.cpp`, `commander/failsafe/failsafe.cpp`
//!   `fromBatteryWarningActParam`): the warning is graded from the reported state of charge against BAT_LOW_THR,
//!   BAT_CRIT_THR and BAT_EMERGEN_THR; while armed it only worsens. Each new level is said once (PX4 repeats its
//!   "Low battery level" at every check; once is enough for a ground station here), severity CRITICAL. The action
//!   (armed and in the air only): LOW warns; CRITICAL returns with COM_LOW_BAT_ACT 1 or 3, lands with 2; EMERGENCY
//!   returns with 1, lands with 2 or 3; 0 only warns. A level already reached when the vehicle armed only warns
//!   (PX4: the action is Warn when the warning at arming was as bad). A pack that stops reporting (FAILURE_TYPE OFF)
//!   is said as PX4 says it, "Battery 1 disconnected", with no action.
//! - **Navigation loss** (PX4 `failsafe.cpp` `checkModeFallback`, `HealthAndArmingChecks/checks/modeCheck.cpp`):
//!   the estimator's own validity decides ([`crate::estimate::EstimatorStatus::xy_valid`], EKF2's `xy_valid`:
//!   nothing has aided the horizontal position for EKF2_NOAID_TOUT). Without it a mode that needs a position
//!   (POSCTL, LOITER, MISSION, RTL, TAKEOFF, OFFBOARD) cannot run, and with no pilot to take over (PX4's
//!   COM_POSCTL_NAVL 1 case) the vehicle lands. PX4 descends blind ("Descend") when even the local position is gone;
//!   here AUTO.LAND holds the estimate's position, which the estimator's fake-position fusion keeps at the last known
//!   one, the same as descending level without a position. Said once per loss. Arming in such a mode is refused
//!   while the position is invalid ("No valid local position estimate", PX4's arming check). Each tick the estimator
//!   is told what the land detector says (landed, at rest: disarmed on the ground), as EKF2 is.
//! - **Failure detector** (PX4 `commander/failure_detector/FailureDetector.cpp`, `failure_detector_params.c`): roll
//!   beyond FD_FAIL_R for FD_FAIL_R_TTRI, or pitch beyond FD_FAIL_P for FD_FAIL_P_TTRI (both angles of the
//!   estimate, 0 disables each), or an estimate or true state that is no longer finite, is a critical failure: the
//!   motors are cut and the vehicle disarms ("Critical failure detected: lockdown"). PX4 locks down like this only
//!   within COM_SPOOLUP_TIME + 3 s of arming and later terminates only when CBRK_FLIGHTTERM enables termination
//!   (its default only warns); here the motors are cut at any time, PX4's behaviour with termination enabled, so
//!   that a tumbling vehicle falls instead of fighting on. The body then falls (the world's crash); once it lies
//!   on the ground the landed state is ON_GROUND and a new arm clears the crash and rights the vehicle.

use std::f64::consts::PI;

use nalgebra::Vector3;

use super::Vehicle;
use super::{Event, FlightMode, LandedState, Reject};
use crate::autopilot::BatteryWarning;
use crate::autopilot::ParamStore;
use crate::model::State;

/// The failsafes' memory between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Failsafes {
    /// The battery warning in force.
    battery: BatteryWarning,
    /// The warning when the vehicle last armed: levels up to it only warn.
    battery_at_arm: BatteryWarning,
    /// The pack stopped reporting and it has been said.
    battery_lost: bool,
    /// The navigation-loss failsafe acted, and dead reckoning has not ended since.
    nav_lost: bool,
    /// Simulated time since which roll and pitch exceed their limits (s).
    roll_since: Option<f64>,
    pitch_since: Option<f64>,
    /// The vehicle crashed: motors cut, falling or lying on the ground until a new arm.
    crashed: bool,
    /// The crashed vehicle's touchdown has been said.
    crash_grounded: bool,
    /// The parameters these failsafes read every tick, as last set (a lookup by name every tick would cost more
    /// than the checks).
    params: FailsafeParams,
}

/// BAT_*_THR, COM_LOW_BAT_ACT and FD_FAIL_*, read when a parameter is set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct FailsafeParams {
    bat_low: f64,
    bat_crit: f64,
    bat_emergen: f64,
    low_bat_act: i32,
    fd_roll_deg: f32,
    fd_pitch_deg: f32,
    fd_roll_s: f64,
    fd_pitch_s: f64,
}

impl FailsafeParams {
    fn read(p: &ParamStore) -> Self {
        FailsafeParams {
            bat_low: f64::from(p.get("BAT_LOW_THR")),
            bat_crit: f64::from(p.get("BAT_CRIT_THR")),
            bat_emergen: f64::from(p.get("BAT_EMERGEN_THR")),
            low_bat_act: p.get("COM_LOW_BAT_ACT") as i32,
            fd_roll_deg: p.get("FD_FAIL_R"),
            fd_pitch_deg: p.get("FD_FAIL_P"),
            fd_roll_s: f64::from(p.get("FD_FAIL_R_TTRI")),
            fd_pitch_s: f64::from(p.get("FD_FAIL_P_TTRI")),
        }
    }
}

/// How slow the true body must be, on the ground, for a crashed vehicle to count as lying there (m/s).
const CRASH_REST_SPEED_M_S: f64 = 0.5;

impl Vehicle {
    /// The battery warning in force (None without a modelled battery).
    pub fn battery_warning(&self) -> BatteryWarning {
        self.failsafes.battery
    }

    /// True after a critical failure cut the motors, until a new arm on the ground.
    pub fn crashed(&self) -> bool {
        self.failsafes.crashed
    }

    /// Once per control tick at `t` (s), before the mode logic: the battery, navigation and failure-detector
    /// failsafes.
    /// Reads the failsafes' parameters again (after a PARAM_SET, and at start).
    pub(super) fn failsafe_params_changed(&mut self) {
        self.failsafes.params = FailsafeParams::read(&self.params);
    }

    pub(super) fn failsafe_logic(&mut self, t: f64) {
        let landed = self.landed == LandedState::OnGround;
        self.sim.set_landed(landed, landed && !self.armed);
        self.battery_failsafe();
        self.navigation_failsafe();
        self.failure_detector(t);
    }

    /// At arming: refused while a crashed vehicle is not yet on the ground; otherwise clears a crash (the world
    /// rights the vehicle where it lies) and notes the battery warning the flight starts with.
    pub(super) fn failsafe_arming(&mut self) -> Result<(), Reject> {
        if self.failsafes.crashed {
            if self.landed != LandedState::OnGround {
                return Err(Reject::Denied("arming refused: crashed, not yet on the ground".into()));
            }
            self.sim.world_mut().set_crashed(false);
            let s = self.sim.state();
            let (p, yaw) = (s.position, s.euler.z);
            let mut righted = State::at_rest(Vector3::new(p.x, p.y, p.z.max(0.0)), yaw, 0.0);
            if !righted.is_finite() {
                righted = State::at_rest(Vector3::zeros(), 0.0, 0.0);
            }
            // The wreck's estimate is meaningless: the estimator starts again where the righted vehicle lies, as
            // at power-up.
            self.sim.place(righted);
            self.failsafes.crashed = false;
            self.failsafes.crash_grounded = false;
            self.events.push(Event::Warning("Crash cleared: vehicle righted for a new flight".into()));
        }
        if !self.position_ok_for_arming() {
            return Err(Reject::Denied("Arming denied: no valid local position estimate".into()));
        }
        self.failsafes.battery_at_arm = self.failsafes.battery;
        self.failsafes.roll_since = None;
        self.failsafes.pitch_since = None;
        Ok(())
    }

    /// True unless the mode needs a position and the estimate's horizontal position is invalid: arming would be
    /// refused (PX4 `modeCheck.cpp`, "No valid local position estimate").
    pub fn position_ok_for_arming(&self) -> bool {
        !needs_position(self.mode) || self.sim.position_valid()
    }

    fn battery_failsafe(&mut self) {
        let Some(battery) = self.sim.world().battery() else { return };
        let Some(report) = battery.reported() else {
            if !self.failsafes.battery_lost {
                self.failsafes.battery_lost = true;
                self.events.push(Event::Critical("Battery 1 disconnected".into()));
            }
            return;
        };
        self.failsafes.battery_lost = false;
        let p = self.failsafes.params;
        let remaining = report.remaining;
        let level = if !remaining.is_finite() || remaining < p.bat_emergen {
            BatteryWarning::Emergency
        } else if remaining < p.bat_crit {
            BatteryWarning::Critical
        } else if remaining < p.bat_low {
            BatteryWarning::Low
        } else {
            BatteryWarning::None
        };
        let was = self.failsafes.battery;
        if !self.armed {
            self.failsafes.battery = level;
            if level > was {
                self.events.push(Event::Critical(low_battery_text(level, remaining)));
            }
            return;
        }
        if level <= was {
            return;
        }
        self.failsafes.battery = level;
        self.events.push(Event::Critical(low_battery_text(level, remaining)));
        if self.landed == LandedState::OnGround || level <= self.failsafes.battery_at_arm {
            return;
        }
        let act = self.failsafes.params.low_bat_act;
        let action = match (level, act) {
            (BatteryWarning::Critical, 1 | 3) | (BatteryWarning::Emergency, 1) => Some(FlightMode::Rtl),
            (BatteryWarning::Critical, 2) | (BatteryWarning::Emergency, 2 | 3) => Some(FlightMode::Land),
            _ => None,
        };
        let why = format!("battery {}", level.name());
        match action {
            // A return never replaces a landing already under way.
            Some(FlightMode::Rtl) if !matches!(self.mode, FlightMode::Rtl | FlightMode::Land) => {
                self.failsafe_mode(FlightMode::Rtl, &why)
            }
            Some(FlightMode::Land) if self.mode != FlightMode::Land => self.failsafe_mode(FlightMode::Land, &why),
            _ => {}
        }
    }

    /// The horizontal position lost (the estimator's `xy_valid`, never with ideal sensors): a mode that needs it
    /// lands, once per loss.
    fn navigation_failsafe(&mut self) {
        if self.sim.position_valid() {
            self.failsafes.nav_lost = false;
            return;
        }
        if self.failsafes.nav_lost || !self.armed || self.landed == LandedState::OnGround {
            return;
        }
        self.failsafes.nav_lost = true;
        if needs_position(self.mode) {
            self.failsafe_mode(FlightMode::Land, "no GPS, position lost (dead reckoning)");
        }
    }

    /// Switches to AUTO.RTL or AUTO.LAND for a failsafe and says so.
    pub(super) fn failsafe_mode(&mut self, mode: FlightMode, why: &str) {
        let (r, what) = match mode {
            FlightMode::Rtl => (self.rtl(), "return"),
            _ => (self.land(), "land"),
        };
        match r {
            Ok(()) => self.events.push(Event::Failsafe(format!("{why}: {what}"))),
            Err(e) => self.events.push(Event::Failsafe(format!("{why}: {what} refused ({e})"))),
        }
    }

    fn failure_detector(&mut self, t: f64) {
        if self.failsafes.crashed || self.sim.world().crashed() {
            self.crash_fall(t);
            return;
        }
        if !self.armed {
            self.failsafes.roll_since = None;
            self.failsafes.pitch_since = None;
            return;
        }
        if !(self.sim.estimate().is_finite() && self.sim.state().is_finite()) {
            self.crash(t, "the state is not finite".into());
            return;
        }
        let p = self.failsafes.params;
        let (max_roll, max_pitch) = (p.fd_roll_deg, p.fd_pitch_deg);
        let (t_roll, t_pitch) = (p.fd_roll_s, p.fd_pitch_s);
        // |angle| wrapped into [0°, 180°]; the estimate's angles are already within (−180°, 180°].
        let wrap = |a: f64| {
            let a = if a.abs() <= PI { a } else { (a + PI).rem_euclid(2.0 * PI) - PI };
            a.abs().to_degrees()
        };
        let (roll, pitch) = (wrap(self.sim.estimate().euler.x), wrap(self.sim.estimate().euler.y));
        let over = |limit: f32, angle: f64, since: Option<f64>| {
            (limit > 0.0 && angle > f64::from(limit)).then(|| since.unwrap_or(t))
        };
        self.failsafes.roll_since = over(max_roll, roll, self.failsafes.roll_since);
        self.failsafes.pitch_since = over(max_pitch, pitch, self.failsafes.pitch_since);
        let held = |since: Option<f64>, limit: f64| since.is_some_and(|s| t - s >= limit);
        if held(self.failsafes.roll_since, t_roll) || held(self.failsafes.pitch_since, t_pitch) {
            self.crash(t, format!("roll {roll:.0} deg, pitch {pitch:.0} deg"));
        }
    }

    /// A collision with the vehicle of system id `other` (a swarm's vehicles whose rotor discs overlapped): a
    /// critical failure, said as one, unless the vehicle has crashed already.
    pub fn collide(&mut self, other: u8) {
        if !self.failsafes.crashed {
            let t = self.sim.time_s();
            self.crash(t, format!("collision with vehicle {other}"));
        }
    }

    /// A critical failure: the motors are cut (the world's body falls) and the vehicle disarms.
    fn crash(&mut self, t: f64, why: String) {
        self.failsafes.crashed = true;
        self.failsafes.crash_grounded = false;
        self.sim.world_mut().set_crashed(true);
        self.events.push(Event::Critical(format!("Critical failure detected: lockdown ({why})")));
        if self.armed {
            self.do_disarm("critical failure");
        }
        self.crash_fall(t);
    }

    /// A crashed vehicle: disarmed (a crash the world found by itself, a plant that diverged, disarms here), and on
    /// the ground once the true body has come to rest there — what the land detector of a wreck reads from its
    /// still accelerometer. A true state that is no longer finite counts as on the ground.
    fn crash_fall(&mut self, t: f64) {
        // A crash the world found by itself (the plant diverged) was said where it happened.
        self.failsafes.crashed = true;
        if self.armed {
            self.do_disarm("critical failure");
        }
        if self.failsafes.crash_grounded {
            return;
        }
        let s = self.sim.state();
        let resting = !s.is_finite() || (s.position.z <= 0.05 && s.velocity.norm() < CRASH_REST_SPEED_M_S);
        if resting {
            self.failsafes.crash_grounded = true;
            if self.landed != LandedState::OnGround {
                self.landed = LandedState::OnGround;
                self.landed_since = Some(t);
                self.events.push(Event::Landed);
            }
            self.events.push(Event::Critical("Crashed: on the ground, arm to reset".into()));
        }
    }
}

/// The modes that fly to a position and cannot run without one (PX4's `mode_req_local_position`).
fn needs_position(mode: FlightMode) -> bool {
    matches!(
        mode,
        FlightMode::Position
            | FlightMode::Loiter
            | FlightMode::Mission
            | FlightMode::Rtl
            | FlightMode::Takeoff
            | FlightMode::Offboard
            | FlightMode::Orbit
            | FlightMode::FollowTarget
    )
}

/// PX4's "Low battery level", with the level and the charge.
fn low_battery_text(level: BatteryWarning, remaining: f64) -> String {
    format!("Low battery level: {}, {:.0} % remaining", level.name(), (remaining * 100.0).clamp(0.0, 100.0))
}
