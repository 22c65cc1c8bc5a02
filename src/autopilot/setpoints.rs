//! OFFBOARD setpoints as the vehicle takes them: checked, added to the stream (`super::super::offboard`), and
//! turned into the shaper's target each tick while OFFBOARD follows them.

use nalgebra::Vector3;

use super::{FlightMode, Reject, Setpoint, Vehicle};

impl Vehicle {
    /// An OFFBOARD setpoint arrived. It is checked (finite, inside the flyable space) and, in OFFBOARD, becomes the
    /// target on the next tick.
    pub fn set_offboard_setpoint(&mut self, sp: Setpoint) -> Result<(), Reject> {
        let finite = |v: &Option<Vector3<f64>>| v.is_none_or(|v| v.iter().all(|x| x.is_finite()));
        if !finite(&sp.position)
            || !finite(&sp.velocity)
            || !finite(&sp.acceleration)
            || !sp.yaw.is_none_or(f64::is_finite)
            || !sp.yaw_rate.is_none_or(f64::is_finite)
        {
            return Err(Reject::Denied("setpoint refused: NaN or infinite value in an unmasked field".into()));
        }
        if sp.position.is_none() {
            return Err(Reject::Unsupported("setpoint refused: a position is required".into()));
        }
        if let Some(p) = sp.position {
            let rel = p - self.home;
            if rel.z < -0.5 || rel.z > 150.0 || rel.xy().norm() > 1000.0 {
                return Err(Reject::Denied(format!(
                    "setpoint refused: outside the flyable space (1 km around home, 0-150 m up), got {:.1} {:.1} {:.1}",
                    p.x, p.y, p.z
                )));
            }
        }
        let lim = self.limits();
        self.stream.receive(self.time_s(), sp, lim.acc_xy, lim.jerk);
        if self.mode == FlightMode::Offboard {
            self.apply_setpoint_target();
        }
        Ok(())
    }

    pub(super) fn setpoint_fresh(&self) -> bool {
        let timeout = f64::from(self.params.get("COM_OF_LOSS_T"));
        self.stream.last().is_some_and(|r| self.time_s() - r.t <= timeout.max(self.control_dt()))
    }

    /// The stream's target now becomes the shaper's, with its velocity and acceleration as feed-forward; a new
    /// setpoint's yaw (or yaw rate) becomes the yaw target.
    pub(super) fn apply_setpoint_target(&mut self) {
        let Some(r) = self.stream.last().copied() else {
            return;
        };
        self.follow_stream();
        if let Some(y) = r.setpoint.yaw {
            self.target_yaw = y;
            self.target_yaw_rate = 0.0;
        } else if let Some(rate) = r.setpoint.yaw_rate {
            self.target_yaw_rate = rate;
        }
    }

    /// The stream's target at this instant (see [`super::offboard`]).
    pub(super) fn follow_stream(&mut self) {
        if let Some(t) = self.stream.target_at(self.time_s()) {
            self.target = Vector3::new(t.p.x, t.p.y, t.p.z.max(0.0));
            self.target_vel = t.v;
            self.target_acc = t.a;
            self.target_jerk = t.j;
        }
    }
}
