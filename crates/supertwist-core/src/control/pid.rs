//! The cascade PX4's multicopter controllers fly, the practitioner's baseline: position P → velocity PID → thrust
//! vector → attitude P → body-rate PID.
//!
//! # Loops
//!
//! Inertial frame NWU (z up), body frame FLU, Z-Y-X Euler angles, as in [`crate::model`]. Every error is reference
//! minus measurement. Units: position gains 1/s; velocity P 1/s, I 1/s², D dimensionless, velocity `i_max` m/s²;
//! attitude gains 1/s; rate P 1/s, I 1/s², D dimensionless, rate `i_max` rad/s².
//!
//! 1. **Position P** (PX4 MPC_XY_P, MPC_Z_P): `v_sp = v_d + K_p (p_d − p)` with the reference velocity as
//!    feed-forward; the horizontal part is clamped in magnitude to `xy_vel_max` (MPC_XY_VEL_MAX), the vertical part
//!    to ±`z_vel_max` (MPC_Z_VEL_MAX_UP / MPC_Z_VEL_MAX_DN, here symmetric).
//! 2. **Velocity PID** (MPC_XY_VEL_{P,I,D}_ACC, MPC_Z_VEL_{P,I,D}_ACC, which PX4 already expresses as acceleration
//!    per velocity error): `a_sp = a_d + P (v_sp − v) + I ∫(v_sp − v) dt + D (a_d − a_meas)`. The D term acts on
//!    the derivative of the error to the *reference* velocity, d/dt (v_d − v) = a_d − a_meas, with the analytic
//!    a_d and the measured a_meas: the finite difference of the velocity over the control period, through a
//!    first-order low-pass at `VEL_D_CUTOFF_HZ` (MPC_VELD_LP). Holding a point (a_d = 0) this is exactly PX4's
//!    `−D·a_meas`, with no derivative kick on setpoint steps; on a trajectory it does not, unlike PX4's form, cancel
//!    a fraction D of the acceleration feed-forward. The integral term is clamped to `i_max` (horizontally in
//!    magnitude) and frozen while the thrust vector is saturated in the direction the error pushes.
//! 3. **Thrust vector**: `F = m (a_sp + g e_z) + k_d ⊙ v`, the last term compensating the plant's translational
//!    drag (the model information the sliding-mode controllers use too). The vertical component has priority, as in
//!    PX4: it is kept within `MIN_THRUST_FRACTION`·T_max (MPC_THR_MIN) … T_max, and below
//!    √(T_max² − min(|F_xy|, m T_max)²) with m = `thrust_xy_margin` (MPC_THR_XY_MARG, [`vertical_force_kept`]), then
//!    the horizontal component is shortened until the tilt is within `tilt_max_deg` (MPC_TILTMAX_AIR) and |F| within
//!    T_max. `U_z = |F|`, and the correction block of eq. (8) turns the direction F/|F| at ψ_d = ψ_ref into
//!    (φ_d, θ_d).
//! 4. **Attitude P** (MC_ROLL_P, MC_PITCH_P, MC_YAW_P) on Euler-angle errors: `φ̇_sp = K_att (φ_d − φ)` and
//!    `θ̇_sp = K_att (θ_d − θ)`, clamped to ±`rate_max` (MC_ROLLRATE_MAX, MC_PITCHRATE_MAX), and
//!    `ψ̇_sp = ψ̇_ref + K_yaw wrap(ψ_d − ψ)`. The Euler-rate setpoint becomes a body-rate setpoint through the
//!    kinematics of eq. (2), `Ω_sp = R_r η̇_sp`, `R_r = [[1, 0, −sθ], [0, cφ, cθ sφ], [0, −sφ, cφ cθ]]`.
//! 5. **Rate PID** (MC_ROLLRATE_*, MC_PITCHRATE_*, MC_YAWRATE_*; roll and pitch share `rate`, yaw has `yaw_rate`):
//!    `α_sp = P (Ω_sp − Ω) + I ∫(Ω_sp − Ω) dt − D Ω̇_meas`, D on the measurement as in PX4: Ω̇_meas is the finite
//!    difference of the body rates over the control period, through a first-order low-pass at `RATE_D_CUTOFF_HZ`;
//!    when the gyro filter chain runs (sensors not ideal) it is the chain's angular acceleration instead
//!    ([`super::GyroFilter`], IMU_DGYRO_CUTOFF), as PX4's. The torque is `τ = I_body ⊙ α_sp`, without `Ω × IΩ` compensation, as in PX4 (the term is
//!    second order in the rates; the integrator takes what is left). The integral term is clamped to ±`i_max` and
//!    frozen while the actuators saturate that axis in the direction the error pushes.
//! 6. **Actuators**: the command goes through [`saturate_inputs`] (with rotors, the shared mixer desaturation: yaw
//!    given up first, then roll and pitch, thrust last) and the saturated command is the output; the difference
//!    between the two is what the anti-windup sees.
//!
//! # Rate gains
//!
//! PX4's rate gains (MC_ROLLRATE_P = 0.15, I = 0.2, D = 0.003) are normalised torque per rad/s. Multiplied by the
//! airframe's largest torque over its inertia (for the x500, l k_F ω_max² / I_x ≈ 97 rad/s² per unit) they become
//! the angular-acceleration gains used here (≈ 15, 19, 0.3 for the x500). Expressed this way the same gains fly
//! airframes of very different inertia; what limits them is the motor lag.

use nalgebra::Vector3;

use crate::model::{Airframe, State};
use crate::reference::Sample;

use super::common::{
    CorrectionYaw, Limits, correction_block, saturate_inputs_at, sign, thrust_max_at, valid_supply,
    vertical_force_kept, wrap_angle,
};
use super::gains::{Gains, PidAxis, PidGains};
use super::{AttitudeTarget, ControlOutput, Controller, ControllerKind};

/// Cut-off of the low-pass on the measured acceleration for the velocity D term (Hz), PX4 MPC_VELD_LP.
const VEL_D_CUTOFF_HZ: f64 = 5.0;

/// Cut-off of the low-pass on the measured angular acceleration for the rate D term (Hz), PX4 IMU_DGYRO_CUTOFF.
const RATE_D_CUTOFF_HZ: f64 = 30.0;

/// The smallest vertical thrust component, as a fraction of the airframe's largest thrust, PX4 MPC_THR_MIN. It
/// keeps the thrust direction defined (and the vehicle controllable) when the velocity loop asks for a descent
/// faster than free fall.
const MIN_THRUST_FRACTION: f64 = 0.12;

/// PX4-style cascaded PID: position P → velocity PID → thrust vector → attitude P → rate PID, with the gains of
/// [`PidGains`]. Its state is the integral terms and the low-passed finite differences for the D terms.
#[derive(Debug, Clone)]
pub struct Pid {
    airframe: Airframe,
    g: PidGains,
    sin_tilt_max: f64,
    /// The yaw the correction block is evaluated at.
    correction_yaw: CorrectionYaw,
    tan_tilt_max: f64,
    /// [`Limits::thrust_xy_margin`].
    thrust_xy_margin: f64,
    inertia: Vector3<f64>,
    drag: Vector3<f64>,
    /// Velocity integral term (m/s²), inertial.
    vel_int: Vector3<f64>,
    /// Low-passed measured acceleration (m/s²), inertial.
    acc_meas: Vector3<f64>,
    /// Body-rate integral term (rad/s²).
    rate_int: Vector3<f64>,
    /// Low-passed measured angular acceleration (rad/s²), body.
    rate_dot_meas: Vector3<f64>,
    /// Velocity and body rates of the previous tick, for the finite differences; `None` before the first tick.
    previous: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The gyro filter chain's angular acceleration for this tick, when it runs
    /// ([`Controller::set_angular_acceleration`]); taken by the next tick's D term instead of the difference.
    chain_rate_dot: Option<Vector3<f64>>,
    /// The mass the thrust feed-forward flies (kg): the airframe's, or the hover-thrust estimate's
    /// ([`Controller::set_hover_thrust`]).
    thrust_mass_kg: f64,
    /// In ground contact ([`Controller::set_landed`]).
    landed: bool,
    /// The share of the highest rotor speed the supply allows ([`Controller::set_supply`]).
    supply: f64,
}

impl Pid {
    /// The controller for `airframe` with validated gains `g` and the shared `limits`.
    pub fn new(airframe: &Airframe, g: &PidGains, limits: &Limits) -> Self {
        let tilt = limits.tilt_max_deg.to_radians();
        let [ix, iy, iz] = airframe.inertia_kg_m2;
        let [dx, dy, dz] = airframe.drag_kg_s;
        Pid {
            airframe: airframe.clone(),
            g: *g,
            sin_tilt_max: tilt.sin(),
            correction_yaw: limits.correction_yaw,
            tan_tilt_max: tilt.tan(),
            thrust_xy_margin: limits.thrust_xy_margin,
            inertia: Vector3::new(ix, iy, iz),
            drag: Vector3::new(dx, dy, dz),
            vel_int: Vector3::zeros(),
            acc_meas: Vector3::zeros(),
            rate_int: Vector3::zeros(),
            rate_dot_meas: Vector3::zeros(),
            previous: None,
            chain_rate_dot: None,
            thrust_mass_kg: airframe.mass_kg,
            landed: false,
            supply: 1.0,
        }
    }

    /// Takes new gains, keeping the integral terms, the low-passed measured accelerations and the previous tick's
    /// velocity and rates.
    pub fn retune_pid(&mut self, airframe: &Airframe, g: &PidGains, limits: &Limits) {
        *self = Pid {
            vel_int: self.vel_int,
            acc_meas: self.acc_meas,
            rate_int: self.rate_int,
            rate_dot_meas: self.rate_dot_meas,
            previous: self.previous,
            chain_rate_dot: self.chain_rate_dot,
            thrust_mass_kg: self.thrust_mass_kg,
            landed: self.landed,
            supply: self.supply,
            ..Pid::new(airframe, g, limits)
        };
    }

    /// The integral terms: velocity loop (x, y, z) (m/s²) and rate loop (roll, pitch, yaw) (rad/s²), for tests and
    /// telemetry.
    pub fn integrals(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.vel_int, self.rate_int)
    }
}

/// The PID's output: the saturated command and the attitude it tracks; it has no sliding variables, no
/// super-twisting W and no adaptive gains.
fn pid_output(u_sat: [f64; 4], attitude_target: Vector3<f64>) -> ControlOutput {
    ControlOutput { u: u_sat, sliding: [f64::NAN; 6], integrals: [f64::NAN; 6], gains: [f64::NAN; 6], attitude_target }
}

/// Smoothing factor of a first-order low-pass with cut-off `hz` sampled every `dt` seconds.
fn low_pass_alpha(hz: f64, dt: f64) -> f64 {
    let rc = 1.0 / (std::f64::consts::TAU * hz);
    dt / (dt + rc)
}

/// One conditional-integration step of a scalar integral term: `int += i·e·dt` unless the actuator is saturated
/// (`blocked` = ±1) in the direction the error pushes, then clamped to ±i_max.
fn integrate(int: f64, axis: &PidAxis, e: f64, dt: f64, blocked: f64) -> f64 {
    let next = if sign(e) * blocked > 0.0 { int } else { int + axis.i * e * dt };
    next.clamp(-axis.i_max, axis.i_max)
}

impl Controller for Pid {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }

    fn retune(&mut self, airframe: &Airframe, gains: &Gains) {
        self.retune_pid(airframe, &gains.pid, &gains.limits);
    }

    fn reset(&mut self) {
        self.vel_int = Vector3::zeros();
        self.acc_meas = Vector3::zeros();
        self.rate_int = Vector3::zeros();
        self.rate_dot_meas = Vector3::zeros();
        self.previous = None;
        self.chain_rate_dot = None;
    }

    fn set_angular_acceleration(&mut self, angular_acceleration: &Vector3<f64>) {
        self.chain_rate_dot = Some(*angular_acceleration);
    }

    fn set_hover_thrust(&mut self, hover_thrust_n: f64) {
        let g = self.airframe.gravity_m_s2;
        if let Some((m, w)) = super::hover_mass(hover_thrust_n, g, self.thrust_mass_kg, self.vel_int.z) {
            self.thrust_mass_kg = m;
            self.vel_int.z = w.clamp(-self.g.z_vel.i_max, self.g.z_vel.i_max);
        }
    }

    fn set_landed(&mut self, landed: bool) {
        self.landed = landed;
    }

    fn set_supply(&mut self, omega_max_factor: f64) {
        self.supply = valid_supply(omega_max_factor);
    }

    fn update(&mut self, x: &State, r: &Sample, dt: f64) -> ControlOutput {
        self.measure(x, dt);
        let g = self.g;
        let af = &self.airframe;
        let m = self.thrust_mass_kg;
        let gravity = af.gravity_m_s2;
        let thrust_max = thrust_max_at(af, self.supply);

        // 1. Position P with reference velocity feed-forward; horizontal magnitude and vertical speed clamped.
        let e_p = r.position - x.position;
        let mut v_sp = r.velocity + Vector3::new(g.xy_p * e_p.x, g.xy_p * e_p.y, g.z_p * e_p.z);
        let v_xy = v_sp.x.hypot(v_sp.y);
        if v_xy > g.xy_vel_max {
            let k = g.xy_vel_max / v_xy;
            v_sp.x *= k;
            v_sp.y *= k;
        }
        v_sp.z = v_sp.z.clamp(-g.z_vel_max, g.z_vel_max);

        // 2. Velocity PID with reference acceleration feed-forward; D on d/dt (v_d − v) = a_d − a_meas.
        let e_v = v_sp - x.velocity;
        let de_v = r.acceleration - self.acc_meas;
        let a_sp = r.acceleration
            + Vector3::new(g.xy_vel.p * e_v.x, g.xy_vel.p * e_v.y, g.z_vel.p * e_v.z)
            + self.vel_int
            + Vector3::new(g.xy_vel.d * de_v.x, g.xy_vel.d * de_v.y, g.z_vel.d * de_v.z);

        // 3. Thrust vector with drag compensation; vertical priority, then tilt and magnitude limits.
        let f_req = m * (a_sp + Vector3::new(0.0, 0.0, gravity)) + self.drag.component_mul(&x.velocity);
        let fz_min = MIN_THRUST_FRACTION * thrust_max;
        let fz = f_req.z.clamp(fz_min, thrust_max);
        let z_blocked = if f_req.z > thrust_max {
            1.0
        } else if f_req.z < fz_min {
            -1.0
        } else {
            0.0
        };
        let fxy_req = f_req.x.hypot(f_req.y);
        let fz = vertical_force_kept(fz, fxy_req, thrust_max, self.thrust_xy_margin);
        let fxy_max = (fz * self.tan_tilt_max).min((thrust_max * thrust_max - fz * fz).max(0.0).sqrt());
        let (fx, fy, xy_limited) = if fxy_req > fxy_max {
            let k = fxy_max / fxy_req;
            (f_req.x * k, f_req.y * k, true)
        } else {
            (f_req.x, f_req.y, false)
        };
        let f_norm = (fx * fx + fy * fy + fz * fz).sqrt();
        let uz = f_norm.clamp(0.0, thrust_max);
        let psi_d = r.yaw;
        let (phi_d, theta_d, _) =
            correction_block(fx / f_norm, fy / f_norm, self.correction_yaw.pick(psi_d, x.euler.z), self.sin_tilt_max);

        // 4. Attitude P on Euler-angle errors.
        let (phi, theta, psi) = (x.euler.x, x.euler.y, x.euler.z);
        let dphi_sp = (g.attitude_p * (phi_d - phi)).clamp(-g.rate_max, g.rate_max);
        let dtheta_sp = (g.attitude_p * (theta_d - theta)).clamp(-g.rate_max, g.rate_max);
        let dpsi_sp = r.yaw_rate + g.yaw_p * wrap_angle(psi_d - psi);

        // 5. Rate PID.
        let (tau, e_w) = self.rate_loop(x, Vector3::new(dphi_sp, dtheta_sp, dpsi_sp));
        let tau = if self.landed { Vector3::zeros() } else { tau };

        // 6. What the actuators can do.
        let u = [uz, tau.x, tau.y, tau.z];
        let u_sat = saturate_inputs_at(&self.airframe, &u, self.supply);

        // Anti-windup: integrate only where the actuators are not saturated in the direction the error pushes.
        if dt > 0.0 {
            let z_block = if z_blocked != 0.0 { z_blocked } else { blocked(&u, &u_sat, 0) };
            // Horizontally the integral is a vector: frozen while the tilt or thrust limit cut the request and the
            // error points outwards, then clamped in magnitude.
            let outward = e_v.x * f_req.x + e_v.y * f_req.y > 0.0;
            if !(xy_limited && outward) {
                self.vel_int.x += g.xy_vel.i * e_v.x * dt;
                self.vel_int.y += g.xy_vel.i * e_v.y * dt;
            }
            let n = self.vel_int.x.hypot(self.vel_int.y);
            if n > g.xy_vel.i_max {
                let k = g.xy_vel.i_max / n;
                self.vel_int.x *= k;
                self.vel_int.y *= k;
            }
            self.vel_int.z = integrate(self.vel_int.z, &g.z_vel, e_v.z, dt, z_block);
        }
        if !self.landed {
            self.integrate_rates(&u, &u_sat, &e_w, dt);
        }

        pid_output(u_sat, Vector3::new(phi_d, theta_d, psi_d))
    }

    fn update_attitude(&mut self, x: &State, t: &AttitudeTarget, dt: f64) -> ControlOutput {
        let g = self.g;
        self.measure(x, dt);
        // 4. Attitude P on the Euler-angle errors, with the target's own rates as feed-forward (PX4's attitude
        // controller adds the setpoint's yaw rate the same way).
        let e = t.attitude - x.euler;
        let dphi_sp = (t.rate.x + g.attitude_p * e.x).clamp(-g.rate_max, g.rate_max);
        let dtheta_sp = (t.rate.y + g.attitude_p * e.y).clamp(-g.rate_max, g.rate_max);
        let dpsi_sp = t.rate.z + g.yaw_p * wrap_angle(t.attitude.z - x.euler.z);
        // 5. and 6.: the rate PID and the actuators, as in position control.
        let (tau, e_w) = self.rate_loop(x, Vector3::new(dphi_sp, dtheta_sp, dpsi_sp));
        let tau = if self.landed { Vector3::zeros() } else { tau };
        let u = [t.thrust_n.clamp(0.0, thrust_max_at(&self.airframe, self.supply)), tau.x, tau.y, tau.z];
        let u_sat = saturate_inputs_at(&self.airframe, &u, self.supply);
        if !self.landed {
            self.integrate_rates(&u, &u_sat, &e_w, dt);
        }
        pid_output(u_sat, t.attitude)
    }
}

/// +1 (−1) when the actuators cut input `i` of `u` down (up), 0 when they produced it.
fn blocked(u: &[f64; 4], u_sat: &[f64; 4], i: usize) -> f64 {
    let d = u[i] - u_sat[i];
    if d.abs() > 1e-9 * (1.0 + u[i].abs()) { sign(d) } else { 0.0 }
}

impl Pid {
    /// Measured accelerations for the D terms: finite differences over the control period, low-passed.
    fn measure(&mut self, x: &State, dt: f64) {
        // With the gyro filter chain running, its angular acceleration is the D term's input, as PX4's rate
        // controller takes `vehicle_angular_acceleration` (the chain's IMU_DGYRO_CUTOFF replaces
        // RATE_D_CUTOFF_HZ), and the controller's own difference of the rates is not needed.
        let chain = self.chain_rate_dot.take();
        if let Some((v_prev, w_prev)) = self.previous
            && dt > 0.0
        {
            let a_v = low_pass_alpha(VEL_D_CUTOFF_HZ, dt);
            self.acc_meas += a_v * ((x.velocity - v_prev) / dt - self.acc_meas);
            if chain.is_none() {
                let a_w = low_pass_alpha(RATE_D_CUTOFF_HZ, dt);
                self.rate_dot_meas += a_w * ((x.body_rates - w_prev) / dt - self.rate_dot_meas);
            }
        }
        if let Some(a) = chain {
            self.rate_dot_meas = a;
        }
        self.previous = Some((x.velocity, x.body_rates));
    }

    /// Steps 4 (its last part) and 5: the Euler-rate setpoint `eta_dot_sp` (rad/s) becomes a body-rate setpoint
    /// through the kinematics of eq. (2), `Ω_sp = R_r η̇_sp`, and the rate PID turns it into torques (N m). Returns
    /// the torques and the body-rate error (rad/s) for the integrators.
    fn rate_loop(&self, x: &State, eta_dot_sp: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let g = &self.g;
        let (dphi_sp, dtheta_sp, dpsi_sp) = (eta_dot_sp.x, eta_dot_sp.y, eta_dot_sp.z);
        let (sf, cf) = x.euler.x.sin_cos();
        let (st, ct) = x.euler.y.sin_cos();
        let omega_sp = Vector3::new(
            dphi_sp - st * dpsi_sp,
            cf * dtheta_sp + ct * sf * dpsi_sp,
            -sf * dtheta_sp + cf * ct * dpsi_sp,
        );

        // Rate PID, D on the measured angular acceleration; torque = inertia × angular acceleration.
        let e_w = omega_sp - x.body_rates;
        let rd = &self.rate_dot_meas;
        let alpha_sp = Vector3::new(
            g.rate.p * e_w.x + self.rate_int.x - g.rate.d * rd.x,
            g.rate.p * e_w.y + self.rate_int.y - g.rate.d * rd.y,
            g.yaw_rate.p * e_w.z + self.rate_int.z - g.yaw_rate.d * rd.z,
        );
        (self.inertia.component_mul(&alpha_sp), e_w)
    }

    /// The rate integrators' step (conditional integration against the actuators' saturation, see [`integrate`]).
    fn integrate_rates(&mut self, u: &[f64; 4], u_sat: &[f64; 4], e_w: &Vector3<f64>, dt: f64) {
        if dt > 0.0 {
            let g = self.g;
            self.rate_int.x = integrate(self.rate_int.x, &g.rate, e_w.x, dt, blocked(u, u_sat, 1));
            self.rate_int.y = integrate(self.rate_int.y, &g.rate, e_w.y, dt, blocked(u, u_sat, 2));
            self.rate_int.z = integrate(self.rate_int.z, &g.yaw_rate, e_w.z, dt, blocked(u, u_sat, 3));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::tests::{paper, x500};
    use crate::model::Plant;

    fn limits() -> Limits {
        Limits { tilt_max_deg: 35.0, ..Limits::default() }
    }

    fn axis(p: f64, i: f64, d: f64, i_max: f64) -> PidAxis {
        PidAxis { p, i, d, i_max }
    }

    /// PX4's defaults translated to these units; the rate loop near what PX4's defaults map to on the x500
    /// (P ≈ 15, I ≈ 19, D ≈ 0.3).
    fn px4_defaults() -> PidGains {
        PidGains {
            xy_p: 0.95,
            z_p: 1.0,
            xy_vel: axis(1.8, 0.4, 0.2, 3.0),
            z_vel: axis(4.0, 2.0, 0.0, 5.0),
            xy_vel_max: 5.0,
            z_vel_max: 3.0,
            attitude_p: 6.5,
            yaw_p: 2.8,
            rate: axis(20.0, 10.0, 0.3, 20.0),
            yaw_rate: axis(10.0, 5.0, 0.0, 5.0),
            rate_max: 220f64.to_radians(),
        }
    }

    /// The tuned set for the x500: a stiffer velocity loop without D, and a rate loop damped against the motor lag.
    fn x500_gains() -> PidGains {
        PidGains { xy_vel: axis(2.5, 0.8, 0.0, 3.0), rate: axis(60.0, 30.0, 0.6, 20.0), ..px4_defaults() }
    }

    /// The tuned set for the paper's airframe: as the x500's, without rate D (no motor lag to damp).
    fn paper_gains() -> PidGains {
        PidGains { rate: axis(60.0, 30.0, 0.0, 20.0), ..x500_gains() }
    }

    struct Flight {
        state: State,
        max_tilt: f64,
        finite: bool,
    }

    /// Flies `seconds` from rest on the ground at the origin towards `reference`, controller at 1 kHz, plant step 1 ms.
    fn fly(af: &Airframe, g: &PidGains, reference: &Sample, seconds: f64) -> Flight {
        let plant = Plant::new(af.clone());
        let mut pid = Pid::new(af, g, &limits());
        let mut state = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let mut max_tilt: f64 = 0.0;
        let dt = 0.001;
        for _ in 0..(seconds / dt).round() as usize {
            let out = pid.update(&state, reference, dt);
            if !(out.u.iter().all(|v| v.is_finite()) && out.attitude_target.iter().all(|v| v.is_finite())) {
                return Flight { state, max_tilt, finite: false };
            }
            plant.step(&mut state, &out.u, dt);
            if !state.is_finite() {
                return Flight { state, max_tilt, finite: false };
            }
            max_tilt = max_tilt.max(state.tilt());
        }
        Flight { state, max_tilt, finite: true }
    }

    fn assert_holds(af: &Airframe, g: &PidGains) {
        let r = Sample::hold(Vector3::new(1.0, -0.5, 2.0), 0.3);
        let f = fly(af, g, &r, 20.0);
        assert!(f.finite, "{}: non-finite state or command", af.name);
        let e_p = (r.position - f.state.position).norm();
        let e_psi = wrap_angle(r.yaw - f.state.euler.z).abs();
        let tilt = f.max_tilt.to_degrees();
        assert!(e_p < 0.05, "{}: position error {e_p} m", af.name);
        assert!(e_psi < 0.02, "{}: yaw error {e_psi} rad", af.name);
        assert!(tilt < limits().tilt_max_deg + 5.0, "{}: tilt {tilt} deg", af.name);
    }

    #[test]
    fn kind_is_pid() {
        assert_eq!(Pid::new(&x500(), &x500_gains(), &limits()).kind(), ControllerKind::Pid);
    }

    #[test]
    fn hover_equilibrium_gives_weight_and_no_torque() {
        for (af, g) in [(x500(), x500_gains()), (paper(), paper_gains())] {
            let r = Sample::hold(Vector3::new(1.0, -0.5, 2.0), 0.3);
            let x = State::at_rest(r.position, r.yaw, af.hover_rotor_speed());
            let mut pid = Pid::new(&af, &g, &limits());
            let weight = af.mass_kg * af.gravity_m_s2;
            for _ in 0..100 {
                let out = pid.update(&x, &r, 0.001);
                assert!((out.u[0] - weight).abs() < 1e-9 * weight, "{}: U_z {} vs {weight}", af.name, out.u[0]);
                assert!(out.u[1..].iter().all(|t| t.abs() < 1e-12), "{}: torques {:?}", af.name, &out.u[1..]);
                assert!(out.sliding.iter().all(|s| s.is_nan()));
                assert!((out.attitude_target - Vector3::new(0.0, 0.0, r.yaw)).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn position_errors_tilt_the_thrust_towards_the_reference() {
        let af = x500();
        let x = State::at_rest(Vector3::new(0.0, 0.0, 2.0), 0.0, af.hover_rotor_speed());
        let target = |p: Vector3<f64>| {
            let mut pid = Pid::new(&af, &x500_gains(), &limits());
            pid.update(&x, &Sample::hold(p, 0.0), 0.001).attitude_target
        };
        // +x: positive pitch tilts the thrust towards +x in this frame.
        let t = target(Vector3::new(1.0, 0.0, 2.0));
        assert!(t.y > 0.0 && t.x.abs() < 1e-12, "{t:?}");
        // +y: a negative roll tilts the thrust towards +y.
        let t = target(Vector3::new(0.0, 1.0, 2.0));
        assert!(t.x < 0.0 && t.y.abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn tilt_target_never_exceeds_the_limit_and_integrals_stay_bounded() {
        // Pinned on the ground, far from the reference: every loop saturates for 10 s.
        let af = x500();
        let g = x500_gains();
        let x = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let r = Sample::hold(Vector3::new(100.0, -60.0, 50.0), 3.0);
        let mut pid = Pid::new(&af, &g, &limits());
        for _ in 0..10_000 {
            let out = pid.update(&x, &r, 0.001);
            let (phi, theta) = (out.attitude_target.x, out.attitude_target.y);
            let tilt = (phi.cos() * theta.cos()).acos().to_degrees();
            assert!(tilt <= limits().tilt_max_deg + 1e-9, "tilt target {tilt}");
            assert!(out.u[0] <= af.thrust_max() + 1e-9 && out.u[0] >= 0.0);
        }
        let (vel, rate) = pid.integrals();
        assert!(vel.x.hypot(vel.y) <= g.xy_vel.i_max + 1e-12 && vel.z.abs() <= g.z_vel.i_max + 1e-12, "{vel:?}");
        assert!(rate.x.abs() <= g.rate.i_max && rate.y.abs() <= g.rate.i_max && rate.z.abs() <= g.yaw_rate.i_max);
    }

    #[test]
    fn reset_restores_the_power_up_state() {
        let af = x500();
        let r = Sample::hold(Vector3::new(1.0, -0.5, 2.0), 0.3);
        let x0 = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let mut x1 = x0;
        x1.velocity = Vector3::new(0.3, -0.2, 1.0);
        x1.body_rates = Vector3::new(0.1, 0.2, -0.3);
        let mut fresh = Pid::new(&af, &x500_gains(), &limits());
        let mut used = fresh.clone();
        for _ in 0..500 {
            used.update(&x1, &r, 0.001);
        }
        used.reset();
        for x in [x0, x1, x0] {
            assert_eq!(used.update(&x, &r, 0.001).u, fresh.update(&x, &r, 0.001).u);
        }
    }

    #[test]
    fn x500_holds_a_point_from_the_ground() {
        assert_holds(&x500(), &x500_gains());
    }

    #[test]
    fn x500_holds_a_point_with_px4_default_gains() {
        assert_holds(&x500(), &px4_defaults());
    }

    #[test]
    fn paper_airframe_holds_a_point_from_the_ground() {
        assert_holds(&paper(), &paper_gains());
    }
}
