//! The straight-line carrot that a go-to (`reposition`) and an orbit's approach (`orbit`) fly, the jerk-limited
//! speed ramp of an orbit's circle, and the brake a hold flies to its stopping point: shared by the guided modes
//! and the hold, below them.

use nalgebra::{Vector2, Vector3};

use super::ShapeLimits;

/// The fraction of MPC_ACC_HOR a carrot accelerates and brakes with, leaving the shaper room to follow it without
/// lag (as a mission's carrot, `auto.rs`).
pub(super) const CARROT_ACC_FRACTION: f64 = 0.5;

/// Closer than this to its goal a line's carrot is put there (m).
const ARRIVED_M: f64 = 1e-3;

/// A straight line flown at a cruise speed: a carrot whose speed along the line ramps ([`Ramp`]) at
/// [`CARROT_ACC_FRACTION`] of MPC_ACC_HOR and of MPC_JERK_AUTO to the cruise speed horizontally (MPC_Z_VEL_MAX_UP/DN
/// vertically) and brakes to arrive at rest. Its position, velocity, acceleration and jerk are consistent, so the
/// shaper fed all four follows it without lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Line {
    /// The carrot (local NWU, m).
    pub(super) p: Vector3<f64>,
    /// Where the line ends (m).
    pub(super) goal: Vector3<f64>,
    /// The carrot's speed along the line (m/s) and its derivative.
    pub(super) ramp: Ramp,
}

/// The carrot's state after a step: position, velocity, acceleration and jerk (local NWU).
pub(super) type Carrot = (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>);

impl Line {
    /// A line from `from` to `goal`, the carrot at rest at its start.
    pub(super) fn new(from: Vector3<f64>, goal: Vector3<f64>) -> Line {
        Line { p: from, goal, ramp: Ramp::default() }
    }

    /// A line from `from` to `goal` whose carrot starts with the part of velocity `v` (m/s) that points along it,
    /// so that a new goal given in flight does not first brake the reference.
    pub(super) fn moving(from: Vector3<f64>, v: Vector3<f64>, goal: Vector3<f64>) -> Line {
        let d = goal - from;
        let speed = if d.norm() > 1e-9 { v.dot(&(d / d.norm())).max(0.0) } else { 0.0 };
        Line { p: from, goal, ramp: Ramp { v: speed, a: 0.0 } }
    }

    /// True once the carrot is at rest at the goal.
    pub(super) fn arrived(&self) -> bool {
        self.p == self.goal && self.ramp.v == 0.0
    }

    /// One step of `dt` s at `cruise` m/s within `lim`.
    pub(super) fn step(&mut self, cruise: f64, lim: &ShapeLimits, dt: f64) -> Carrot {
        let (acc, jerk) = (CARROT_ACC_FRACTION * lim.acc_xy, CARROT_ACC_FRACTION * lim.jerk);
        let to_goal = self.goal - self.p;
        let d = to_goal.norm();
        let zero = Vector3::zeros();
        if d < ARRIVED_M || d <= self.ramp.v.max(0.0) * dt {
            self.p = self.goal;
            self.ramp = Ramp::default();
            return (self.p, zero, zero, zero);
        }
        let dir = to_goal / d;
        // The fastest the carrot may go to stop at the goal braking at half the ramp's acceleration, counting the
        // distance the jerk limit adds while the braking fades out: v²/(2a) + v·a/(2j) = d. Near the goal this is
        // v = d·2j/a, an exponential approach, so the carrot is put at the goal within ARRIVED_M (at a centimetre
        // per second or so).
        let a_b = 0.5 * acc;
        let lead = a_b / (2.0 * jerk);
        let v_brake = a_b * (-lead + (lead * lead + 2.0 * d / a_b).sqrt());
        let goal_speed = super::auto::segment_speed_cap(&dir, cruise, lim).min(v_brake);
        let j = self.ramp.step(goal_speed, acc, jerk, dt);
        self.ramp.v = self.ramp.v.max(0.0);
        self.p += dir * (self.ramp.v * dt).min(d);
        (self.p, dir * self.ramp.v, dir * self.ramp.a, dir * j)
    }
}

/// A rate (a speed along a circle, an angular rate) ramped to its goal with bounded change and bounded change of
/// change: the time-optimal law a = sign(e)·min(a_max, √(2 j_max |e|)), reached at j_max, so the rate, its
/// derivative and (piecewise) its second derivative are continuous and analytic for the reference's feed-forward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Ramp {
    /// The rate.
    pub(super) v: f64,
    /// Its derivative.
    pub(super) a: f64,
}

impl Ramp {
    /// One step of `dt` towards `goal`; returns the second derivative applied over the step.
    pub(super) fn step(&mut self, goal: f64, a_max: f64, j_max: f64, dt: f64) -> f64 {
        let e = goal - self.v;
        if e.abs() < 1e-6 && self.a.abs() <= j_max * dt {
            self.v = goal;
            self.a = 0.0;
            return 0.0;
        }
        let a_goal = e.signum() * a_max.min((2.0 * j_max * e.abs()).sqrt());
        let j = ((a_goal - self.a) / dt).clamp(-j_max, j_max);
        self.a += j * dt;
        self.v += self.a * dt;
        j
    }
}

/// A hold's brake: from the reference's velocity and acceleration to rest, horizontally along the direction of
/// travel and vertically, each a [`Ramp`] to zero (time-optimal, so it never turns back) at MPC_ACC_HOR
/// (MPC_ACC_UP_MAX vertically), as PX4's hold brakes, and at a carrot's jerk, [`CARROT_ACC_FRACTION`] of
/// MPC_JERK_AUTO (with the defaults, PX4's own 3 m/s² and 4 m/s³). From 2 m/s it stops in 1.4 s and 1.4 m, from
/// 5 m/s in 2.4 s and 6.0 m, where PX4's prediction with its defaults says 1.9 m and 7.2 m. Its position, velocity, acceleration and jerk are consistent, so
/// the shaper fed all four follows it without lag, and [`Brake::new`] works out, by flying it once, where it comes
/// to rest: the hold's point.
///
/// PX4 holds at the point `Navigator::calculate_breaking_stop` predicts (src/modules/navigator/navigator_main.cpp,
/// `computeBrakingDistanceFromVelocity` of src/lib/mathlib/math/TrajMath.hpp: v·(v/(2·MPC_ACC_HOR) + 0.6), "otherwise
/// the vehicle will overshoot and go back") and lets its jerk-limited trajectory brake to it. The shaper here is a
/// linear filter: a target nearer than 2v/ω (3.3 m from 2 m/s) makes its reference overshoot and come back, which a
/// prediction cannot undo, so the reference flies the brake itself and the hold is where the brake ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Brake {
    /// The braking target (local NWU, m).
    p: Vector3<f64>,
    /// The horizontal direction of travel.
    dir: Vector2<f64>,
    /// The horizontal speed along `dir` and the vertical velocity, each ramped to zero.
    xy: Ramp,
    z: Ramp,
    /// Where the brake comes to rest (m).
    pub(super) stop: Vector3<f64>,
}

/// Slower than this (m/s) on an axis, with less acceleration than [`AT_REST_M_S2`], a hold needs no brake there.
const AT_REST_M_S: f64 = 1e-3;

/// See [`AT_REST_M_S`] (m/s²).
const AT_REST_M_S2: f64 = 1e-3;

impl Brake {
    /// The brake from `p` at velocity `v` and acceleration `a` (local NWU), stepped at `dt`; `None` when already at
    /// rest.
    pub(super) fn new(p: Vector3<f64>, v: Vector3<f64>, a: Vector3<f64>, lim: &ShapeLimits, dt: f64) -> Option<Brake> {
        if !(p.iter().chain(v.iter()).chain(a.iter()).all(|x| x.is_finite()) && dt > 0.0) {
            // Nothing to fly a brake from (a reference gone to NaN would never come to rest): hold where it is.
            return None;
        }
        let speed = v.xy().norm();
        let dir = if speed > 0.0 { v.xy() / speed } else { Vector2::zeros() };
        let at_rest = |r: Ramp| if r.v.abs() < AT_REST_M_S && r.a.abs() < AT_REST_M_S2 { Ramp::default() } else { r };
        let xy = at_rest(Ramp { v: speed, a: if speed > 0.0 { a.xy().dot(&dir) } else { 0.0 } });
        let z = at_rest(Ramp { v: v.z, a: a.z });
        let mut b = Brake { p, dir, xy, z, stop: p };
        if b.done() {
            return None;
        }
        // The stopping point, by flying the brake once with the same arithmetic as the flight (at most the time to
        // stop from MPC_XY_VEL_MAX, some thousands of steps, once a hold).
        let mut ahead = b;
        while !ahead.done() {
            ahead.step(lim, dt);
        }
        b.stop = ahead.p;
        Some(b)
    }

    /// True once both axes are at rest.
    pub(super) fn done(&self) -> bool {
        self.xy.v == 0.0 && self.xy.a == 0.0 && self.z.v == 0.0 && self.z.a == 0.0
    }

    /// One step of `dt` s within `lim`: the braking target's position, velocity, acceleration and jerk.
    pub(super) fn step(&mut self, lim: &ShapeLimits, dt: f64) -> Carrot {
        let (acc, jerk) = (lim.acc_xy, CARROT_ACC_FRACTION * lim.jerk);
        let jx = Brake::ramp(&mut self.xy, acc, jerk, dt, true);
        let jz = Brake::ramp(&mut self.z, lim.acc_z, jerk, dt, false);
        let v = Vector3::new(self.dir.x * self.xy.v, self.dir.y * self.xy.v, self.z.v);
        self.p += v * dt;
        let a = Vector3::new(self.dir.x * self.xy.a, self.dir.y * self.xy.a, self.z.a);
        let j = Vector3::new(self.dir.x * jx, self.dir.y * jx, jz);
        (self.p, v, a, j)
    }

    /// One step of `r` to rest; a speed (`non_negative`) or velocity that would cross zero stops at it, so the
    /// brake never turns back. Returns the jerk applied.
    fn ramp(r: &mut Ramp, a_max: f64, j_max: f64, dt: f64, non_negative: bool) -> f64 {
        if r.v == 0.0 && r.a == 0.0 {
            return 0.0;
        }
        let before = r.v;
        let j = r.step(0.0, a_max, j_max, dt);
        let crossed = if non_negative { r.v <= 0.0 } else { r.v * before <= 0.0 };
        if crossed || (r.v.abs() < AT_REST_M_S && r.a.abs() <= j_max * dt) {
            // The last millimetre per second: put at rest (the shaper smooths what is left).
            *r = Ramp::default();
            return 0.0;
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ShapeLimits {
        ShapeLimits { xy_vel: 12.0, z_up: 3.0, z_down: 1.5, acc_xy: 3.0, acc_z: 4.0, jerk: 8.0 }
    }

    #[test]
    fn a_line_cruises_and_arrives_at_rest() {
        let mut line = Line::new(Vector3::zeros(), Vector3::new(50.0, 0.0, 0.0));
        let (mut top, mut t, mut last_v) = (0.0f64, 0.0, 0.0);
        while !line.arrived() {
            let (p, v, a, j) = line.step(5.0, &limits(), 0.001);
            top = top.max(v.norm());
            assert!(a.norm() <= 1.5 + 1e-9 && j.norm() <= 4.0 + 1e-9, "acceleration {a}, jerk {j}");
            assert!(p.x <= 50.0 && v.x >= 0.0, "past the goal or backwards");
            last_v = if line.arrived() { last_v } else { v.norm() };
            t += 0.001;
            assert!(t < 20.0, "never arrived");
        }
        assert!((top - 5.0).abs() < 1e-3, "cruise {top}");
        assert!(last_v < 0.1, "arrived at {last_v} m/s (the shaper smooths the rest)");
        // 50 m at 5 m/s, ramps of 1.5 m/s² and 4 m/s³ up and of 0.75 m/s² down, and the slow last centimetres:
        // about 15 s.
        assert!((14.0..16.0).contains(&t), "{t} s");
        // A climb keeps to MPC_Z_VEL_MAX_UP.
        let mut up = Line::new(Vector3::zeros(), Vector3::new(0.0, 0.0, 30.0));
        let mut vz = 0.0f64;
        for _ in 0..10_000 {
            vz = vz.max(up.step(5.0, &limits(), 0.001).1.z);
        }
        assert!((vz - 3.0).abs() < 1e-3, "climb {vz}");
    }

    #[test]
    fn a_ramp_reaches_its_goal_within_its_limits() {
        let mut r = Ramp::default();
        let (dt, mut prev_a) = (0.001, 0.0);
        for _ in 0..10_000 {
            let j = r.step(2.0, 1.5, 4.0, dt);
            assert!(j.abs() <= 4.0 + 1e-9 && r.a.abs() <= 1.5 + 1e-9);
            assert!((r.a - prev_a).abs() <= 4.0 * dt + 1e-9, "the derivative jumped");
            prev_a = r.a;
        }
        assert!((r.v - 2.0).abs() < 1e-3 && r.a.abs() < 1e-2, "{r:?}");
        // Reversing passes through zero smoothly and settles.
        for _ in 0..10_000 {
            r.step(-1.0, 1.5, 4.0, dt);
        }
        assert!((r.v + 1.0).abs() < 1e-3, "{r:?}");
    }

    #[test]
    fn a_brake_stops_ahead_within_its_limits_and_never_turns_back() {
        let lim = limits();
        let dt = 0.001;
        // Diagonally at 4 m/s while still accelerating, and climbing at 2 m/s.
        let v0 = Vector3::new(4.0 * 0.6, 4.0 * 0.8, 2.0);
        let a0 = Vector3::new(0.3, 0.4, 0.5);
        let mut b = Brake::new(Vector3::new(1.0, 2.0, 3.0), v0, a0, &lim, dt).unwrap();
        let stop = b.stop;
        let (mut t, mut p_prev, mut a_prev) = (0.0, Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.3, 0.4, 0.5));
        while !b.done() {
            let (p, v, a, j) = b.step(&lim, dt);
            assert!(v.xy().dot(&v0.xy()) >= 0.0 && v.z >= 0.0, "turned back: {v}");
            assert!(a.xy().norm() <= lim.acc_xy + 1e-9 && a.z.abs() <= lim.acc_z + 1e-9, "acceleration {a}");
            assert!(j.norm() <= CARROT_ACC_FRACTION * lim.jerk * 2f64.sqrt() + 1e-9, "jerk {j}");
            // Consistent: the position moves with the velocity, the acceleration with the jerk (but for the step
            // that puts an axis at rest, crossing zero with a tenth of a m/s² left).
            assert!((p - p_prev - v * dt).norm() < 1e-12);
            let jump = (a - a_prev - j * dt).norm();
            assert!(
                jump < 1e-9 || (jump < 0.15 && (a.z == 0.0 || a.xy() == Vector2::zeros())),
                "jumped: {a} after {a_prev}"
            );
            (p_prev, a_prev) = (p, a);
            t += dt;
            assert!(t < 10.0, "never stopped");
        }
        assert_eq!(b.p, stop, "the stop point is where the brake ends");
        // Along the line of travel, and no farther than a stop at the limits after the jerk's delay.
        let d = stop - Vector3::new(1.0, 2.0, 3.0);
        assert!((d.x * 0.8 - d.y * 0.6).abs() < 1e-9, "off the line of travel: {d}");
        let (acc, jerk) = (lim.acc_xy, CARROT_ACC_FRACTION * lim.jerk);
        let bound = 4.0 * (4.0 / (2.0 * acc) + (acc + 0.5) / jerk);
        assert!(d.xy().norm() > 4.0 * 4.0 / (2.0 * acc) && d.xy().norm() < bound, "{} m", d.xy().norm());
        // At rest there is nothing to brake, nor from a velocity that is not a number.
        assert!(Brake::new(Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), &lim, dt).is_none());
        let nan = Vector3::new(f64::NAN, 1.0, 0.0);
        assert!(Brake::new(Vector3::zeros(), nan, Vector3::zeros(), &lim, dt).is_none());
    }
}
