//! A pilot's sticks (MANUAL_CONTROL): POSCTL flown as PX4's position mode flies them.
//!
//! The sticks are PX4's `manual_control_setpoint` (`src/modules/mavlink/mavlink_receiver.cpp`,
//! `handle_message_manual_control`): pitch = x/1000 (forward +), roll = y/1000 (right +), yaw = r/1000 (clockwise +),
//! throttle = 2·z/1000 − 1 (z in 0…1000, 500 the centre). In POSCTL (PX4's `FlightTaskManualPosition`) the pitch
//! and roll sticks ask for a horizontal velocity in the heading's frame up to MPC_VEL_MANUAL, the throttle for a
//! climb up to MPC_Z_VEL_MAX_UP or a descent up to MPC_Z_VEL_MAX_DN, the yaw stick for a yaw rate up to
//! MPC_MAN_Y_MAX, each outside the dead zone MPC_HOLD_DZ; centred sticks lock the position where the vehicle comes to
//! rest. Sticks older than COM_RC_LOSS_T count as centred: POSCTL is also this vehicle's boot mode, a hold for a
//! vehicle flown without a pilot.

use nalgebra::Vector3;

use super::{FlightMode, Vehicle};

/// One MANUAL_CONTROL, normalised as PX4 normalises it: every axis in −1…1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ManualInput {
    /// Pitch stick: forward +.
    pub pitch: f64,
    /// Roll stick: right +.
    pub roll: f64,
    /// Yaw stick: clockwise (seen from above) +.
    pub yaw: f64,
    /// Throttle stick: −1 bottom, 0 centre, 1 top.
    pub throttle: f64,
}

impl ManualInput {
    /// The sticks of a MANUAL_CONTROL's x, y, z, r fields (PX4's scaling; z in 0…1000). Values outside the range
    /// are clamped; a non-finite one counts as centred.
    pub fn from_mavlink(x: i16, y: i16, z: i16, r: i16) -> ManualInput {
        let axis = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        ManualInput {
            pitch: axis(f64::from(x) / 1000.0),
            roll: axis(f64::from(y) / 1000.0),
            yaw: axis(f64::from(r) / 1000.0),
            throttle: axis(f64::from(z) / 1000.0 * 2.0 - 1.0),
        }
    }

    /// True when every stick is inside the dead zone.
    fn centred(&self, dead_zone: f64) -> bool {
        [self.pitch, self.roll, self.yaw, self.throttle].iter().all(|v| v.abs() <= dead_zone)
    }
}

/// A stick past the dead zone, rescaled so that it starts from 0 at the zone's edge (PX4 `math::deadzone`).
fn past_dead_zone(v: f64, dz: f64) -> f64 {
    if v.abs() <= dz || dz >= 1.0 { 0.0 } else { (v - dz * v.signum()) / (1.0 - dz) }
}

/// The sticks last received, with the simulated time they arrived at.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Sticks {
    last: Option<(ManualInput, f64)>,
    /// The sticks were out of the dead zone on the last tick (a release locks the position once).
    moving: bool,
}

impl Vehicle {
    /// Takes a pilot's sticks (MANUAL_CONTROL).
    pub fn set_manual_control(&mut self, input: ManualInput) {
        self.sticks.last = Some((input, self.time_s()));
    }

    /// The sticks, if fresh (younger than COM_RC_LOSS_T).
    pub(super) fn fresh_sticks(&self) -> Option<ManualInput> {
        let timeout = f64::from(self.params.get("COM_RC_LOSS_T"));
        self.sticks.last.filter(|(_, at)| self.time_s() - at <= timeout).map(|(s, _)| s)
    }

    /// POSCTL: fresh sticks outside the dead zone move the target; centred (or stale) sticks hold.
    pub(super) fn position_sticks(&mut self, dt: f64) {
        let dz = f64::from(self.params.get("MPC_HOLD_DZ"));
        let sticks = self.fresh_sticks().filter(|s| !s.centred(dz));
        let Some(s) = sticks else {
            if self.sticks.moving {
                self.sticks.moving = false;
                self.hold_here();
            }
            return;
        };
        if !self.sticks.moving {
            self.sticks.moving = true;
            self.target = self.nav.position;
            self.target_yaw = self.nav.euler.z;
        }
        let lim = self.limits();
        let v_max = f64::from(self.params.get("MPC_VEL_MANUAL")).min(lim.xy_vel);
        let forward = past_dead_zone(s.pitch, dz) * v_max;
        let right = past_dead_zone(s.roll, dz) * v_max;
        // The paper's frame is NWU (z up, yaw counter-clockwise): forward at yaw ψ is (cos ψ, sin ψ), right is
        // (sin ψ, −cos ψ).
        let psi = self.nav.euler.z;
        let mut v = Vector3::new(forward * psi.cos() + right * psi.sin(), forward * psi.sin() - right * psi.cos(), 0.0);
        let norm = v.xy().norm();
        if norm > v_max {
            v *= v_max / norm;
        }
        let climb = past_dead_zone(s.throttle, dz);
        v.z = if climb >= 0.0 { climb * lim.z_up } else { climb * lim.z_down };
        self.target_vel = v;
        self.target_acc = Vector3::zeros();
        // The target runs ahead of the vehicle by at most what it brakes from, so releasing the sticks stops it.
        let lead = self.target - self.nav.position;
        let lead_max = Vector3::new(2.0 * v_max, 2.0 * v_max, 2.0 * lim.z_up);
        self.target = self.nav.position + lead.zip_map(&lead_max, |d, m| d.clamp(-m, m));
        let yaw_rate = -past_dead_zone(s.yaw, dz) * f64::from(self.params.get("MPC_MAN_Y_MAX")).to_radians();
        self.target_yaw += yaw_rate * dt;
        self.target_yaw_rate = yaw_rate;
    }

    /// The manual modes' logic for one tick.
    pub(super) fn manual_logic(&mut self, dt: f64) {
        if self.mode == FlightMode::Position && self.armed {
            self.position_sticks(dt);
        }
    }
}
