//! The paper's controller (super-twisting, eqs. (15), (18)–(24)) and classical sliding mode, which share everything
//! but the switching law: the surfaces, the equivalent control U_eq from the model (4), the correction block (8) and
//! the differentiators for the inner-loop references.
//!
//! # Sign convention (errata 4)
//!
//! For every axis `e = x_d − x`, `s = ė + λe`, so `ṡ = ẍ_d − f − gU + λė`. `U = U_eq + U_sw` with
//! `U_eq = (ẍ_d − f + λė)/g` leaves `ṡ = −g·U_sw + δ` (δ: what the model misses). The switching law is written
//! normalised by g, `U_sw = v/g`, so that `ṡ = −v + δ`:
//!
//! - super-twisting: `v = c₁|s|^½ sign(s) + W`, `Ẇ = c₂ sign(s)`: with `w = −W` this is the standard closed loop
//!   `ṡ = −c₁|s|^½ sign(s) + w + δ`, `ẇ = −c₂ sign(s)`. The paper's printed (15)/(24) has both signs flipped, which
//!   is positive feedback for e = x_d − x; a test keeps that as a documented negative result.
//! - classical: `v = k sign(s)`, or with a boundary layer φ > 0 `v = k sat(s/φ)` ([`HardSign`]).
//!
//! # Discretisation
//!
//! W is integrated by explicit Euler at the control rate (1 kHz in the shipped scenarios), which keeps the numerical
//! chattering of the discrete sign() well below the chattering of the classical law.

use crate::model::{Airframe, State};
use crate::reference::Sample;

use super::common::{
    AttitudeModel, CorrectionYaw, Limits, VerticalPriority, saturate_inputs_at, sign, thrust_max_at, valid_supply,
    wrap_angle,
};
use super::differentiator::{Differentiator, DifferentiatorKind};
use super::gains::{AxisSt, Discretization, Gains, SmcGains, StSmcGains};
use super::tilt::{tilt_reference, tilt_reference_follow};
use super::{AttitudeTarget, ControlOutput, Controller, ControllerKind};

mod adaptive;

pub use adaptive::{AdaptiveTwist, AstSmc};

/// A switching law in normalised form: it returns `v` with `U_sw = v/g`.
pub trait Switching: Send + Copy {
    /// The switching term `v` for this tick, for surface value `s` and control period `dt`.
    fn control(&mut self, s: f64, dt: f64) -> f64;
    /// Advances internal state to the next tick after `control` gave `v`. `v_applied` is the part of `v` the
    /// actuator could produce (v itself when nothing saturated); `blocked` is +1 (−1) when the actuator is
    /// saturated high (low) on this axis, 0 otherwise.
    fn commit(&mut self, dt: f64, blocked: f64, v_applied: f64);
    /// Forgets internal state.
    fn reset(&mut self);
    /// The integral term W (NaN for a law without one).
    fn integral(&self) -> f64;
    /// Sets the integral term W (clamped to the law's bound), when the law has one.
    fn set_integral(&mut self, _w: f64) {}
    /// The adapted gain (α of [`AdaptiveTwist`]); NaN for a law whose gains are fixed.
    fn gain(&self) -> f64 {
        f64::NAN
    }
}

/// The super-twisting law of one axis.
///
/// # The implicit discretisation
///
/// Seeber & Andritsch, "Proper implicit discretization of the super-twisting controller — without and with actuator
/// saturation", Automatica 173 (2025) 112027 (arXiv:2406.16094), for ẋ = u + w under zero-order hold with
/// |ẇ| ≤ L. Their law is implicit in the modified sliding variable z_{k+1} = x_k + T(u_k − v_{k+1}) (eq. (12)) and
/// has the closed form (13). In this module's variables (x = s, u = −v, their v = −W, k₁ = c₁, k₂ = c₂, L = C; the
/// law is odd, so the signs carry over), with λ = c₂ − c₁²/4:
///
/// ```text
/// Φ(s) = 2s/T                                if |s| ≤ c₂T²      (the "sliding" branch: z_{k+1} = 0)
///      = (2λT + c₁ √(|s| − λT²)) sign(s)     otherwise
/// v_k  = W_k + Φ(s_k)
/// W_{k+1} = W_k + h c₂ sat((v_applied − W_k) / (2 T c₂))                    (18c, the conditioned variant)
/// ```
///
/// Φ is continuous and Lipschitz (2/T), so the input is a continuous function of the sample: no discretisation
/// chattering. Without disturbance s reaches exactly 0 in finite time; under |δ̇| ≤ C it stays within |s| ≤ C T²
/// (the best possible worst case), for c₂ > C and c₁ > √(c₂ + C) (eq. (15)). The W update uses the input the
/// actuator actually produced (v_applied = g (U_saturated − U_eq)), which is the conditioning technique of the
/// paper's second part (eqs. (17)–(18)): W stays between its last value and the applied input, so it cannot wind
/// up; without saturation it is exactly (13)'s update.
///
/// # The design period T
///
/// The paper's T is the sampling period h. In its sliding branch the law is the linear PI v = W + 2s/T,
/// Ẇ = s/T² (for T = h: dead-beat, both closed-loop poles at z = 0), a loop of bandwidth 1/T. A loop whose input
/// reaches ṡ through a lag τ (the motors, for the inner loop; the attitude loop, for the outer one) cannot be
/// dead-beat at 1/h ≫ 1/τ: it settles into the lag-driven cycle of Boiko & Fridman (IEEE TAC 50(9), 2005). Here T
/// is the axis's `period_s` (the control period when that is shorter), and W integrates at the real rate
/// h c₂ per tick, so that outside the band |s| ≤ c₂T² the law is the super-twisting law at any T, and inside it
/// a PI with a double pole at −1/T: chosen a few lags long, the band swallows the cycle. This is the bandwidth
/// separation rule (Slotine & Li, Applied Nonlinear Control, 1991, §7.2: the loop's bandwidth below a third of
/// the actuator's) applied to the linear branch of the implicit law; with T = h it is exactly the paper's law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuperTwist {
    /// c₁ (see [`AxisSt`]).
    pub c1: f64,
    /// c₂.
    pub c2: f64,
    /// |W| ≤ w_max.
    pub w_max: f64,
    /// The integral term W.
    pub w: f64,
    /// How the law is sampled.
    pub discretization: Discretization,
    /// The design period T of the implicit law (s); the control period when shorter.
    pub period: f64,
    /// The implicit law's period this tick (s).
    t: f64,
    /// sign(s_k), for the explicit law's integration.
    dir: f64,
}

impl SuperTwist {
    /// A law with W = 0.
    pub fn new(g: &AxisSt, discretization: Discretization) -> Self {
        SuperTwist { c1: g.c1, c2: g.c2, w_max: g.w_max, w: 0.0, discretization, period: g.period_s, t: 0.0, dir: 0.0 }
    }

    /// The law with the gains of `fresh` and the state (W, the last tick's sign and period) of `self`.
    fn retuned(&self, fresh: SuperTwist) -> SuperTwist {
        SuperTwist { w: self.w, t: self.t, dir: self.dir, ..fresh }
    }

    /// Φ(s) of eq. (13) for the design period `t`.
    #[inline]
    fn phi(&self, s: f64, t: f64) -> f64 {
        let band = self.c2 * t * t;
        if s.abs() <= band {
            2.0 * s / t
        } else {
            let lambda = self.c2 - 0.25 * self.c1 * self.c1;
            // |s| − λT² ≥ c₂T² − λT² = c₁²T²/4 > 0 here.
            (2.0 * lambda * t + self.c1 * (s.abs() - lambda * t * t).sqrt()) * sign(s)
        }
    }
}

impl Switching for SuperTwist {
    #[inline]
    fn control(&mut self, s: f64, dt: f64) -> f64 {
        match self.discretization {
            Discretization::Explicit => {
                self.dir = sign(s);
                self.c1 * s.abs().sqrt() * self.dir + self.w
            }
            Discretization::Implicit => {
                self.t = self.period.max(dt);
                if self.t.is_nan() || self.t <= 0.0 {
                    return self.w;
                }
                self.w + self.phi(s, self.t)
            }
        }
    }

    #[inline]
    fn commit(&mut self, dt: f64, blocked: f64, v_applied: f64) {
        match self.discretization {
            Discretization::Explicit => {
                // Anti-windup: W stops growing into a saturated actuator (conditional integration) and is clamped.
                if self.dir * blocked > 0.0 {
                    return;
                }
                self.w = (self.w + self.c2 * self.dir * dt).clamp(-self.w_max, self.w_max);
            }
            Discretization::Implicit => {
                if !(self.t > 0.0 && v_applied.is_finite()) {
                    return;
                }
                let step = self.c2 * self.t * 2.0;
                let xi = if step > 0.0 { ((v_applied - self.w) / step).clamp(-1.0, 1.0) } else { 0.0 };
                self.w = (self.w + dt * self.c2 * xi).clamp(-self.w_max, self.w_max);
            }
        }
    }

    fn reset(&mut self) {
        self.w = 0.0;
        self.dir = 0.0;
    }

    fn integral(&self) -> f64 {
        self.w
    }

    fn set_integral(&mut self, w: f64) {
        self.w = w.clamp(-self.w_max, self.w_max);
    }
}

/// The classical law `v = k sign(s)`: the hard sign that chatters in the paper's Fig. 8; with a boundary layer
/// φ > 0, `v = k sat(s/φ)`, the sign made linear (gain k/φ) within |s| ≤ φ, as practice flies it (Slotine and Li,
/// *Applied Nonlinear Control*, Prentice Hall 1991, §7.3: "Continuous Approximations of Switching Control Laws").
/// Outside the layer it is the hard sign and the reaching condition holds as before; inside, s is held within
/// φ·δ/k of zero instead of exactly on it, and the input no longer switches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardSign {
    /// k, in units of ṡ.
    pub k: f64,
    /// φ, in units of s; 0: the hard sign.
    pub boundary: f64,
}

impl Switching for HardSign {
    #[inline]
    fn control(&mut self, s: f64, _dt: f64) -> f64 {
        if self.boundary > 0.0 { self.k * (s / self.boundary).clamp(-1.0, 1.0) } else { self.k * sign(s) }
    }
    fn commit(&mut self, _dt: f64, _blocked: f64, _v_applied: f64) {}
    fn reset(&mut self) {}
    fn integral(&self) -> f64 {
        f64::NAN
    }
}

/// A two-loop sliding-mode controller with the switching law `S` on all six axes (x, y, z, φ, θ, ψ).
#[derive(Debug, Clone)]
pub struct SlidingMode<S: Switching> {
    kind: ControllerKind,
    airframe: Airframe,
    /// The outer loop's tilt under PX4's vertical priority, with [`Limits::thrust_xy_margin`].
    vertical: VerticalPriority,
    /// The yaw the correction block is evaluated at.
    correction_yaw: CorrectionYaw,
    /// The rotational model the inner loops invert.
    attitude_model: AttitudeModel,
    lambda: [f64; 6],
    law: [S; 6],
    /// The differentiators of the roll and pitch references ([`tilt_reference`]: of φ_d and θ_d at ψ_d, of the
    /// outer loop's (U_x, U_y) at the flown ψ).
    diff_phi: Differentiator,
    diff_theta: Differentiator,
    /// The mass the thrust feed-forward flies (kg): the airframe's, or the hover-thrust estimate's
    /// ([`Controller::set_hover_thrust`]).
    thrust_mass_kg: f64,
    /// In ground contact ([`Controller::set_landed`]).
    landed: bool,
    /// The share of the highest rotor speed the supply allows ([`Controller::set_supply`]).
    supply: f64,
}

/// The paper's super-twisting controller.
pub type StSmc = SlidingMode<SuperTwist>;
/// Classical sliding mode on the same surfaces.
pub type Smc = SlidingMode<HardSign>;

impl StSmc {
    /// The controller for `airframe` with validated gains.
    pub fn new(airframe: &Airframe, g: &StSmcGains, limits: &Limits) -> Self {
        let axes = [g.x, g.y, g.z, g.roll, g.pitch, g.yaw];
        let diff = Differentiator::new(g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        SlidingMode {
            kind: ControllerKind::StSmc,
            airframe: airframe.clone(),
            vertical: VerticalPriority::new(limits.thrust_xy_margin, limits.sin_tilt_max()),
            correction_yaw: limits.correction_yaw,
            attitude_model: limits.attitude_model,
            lambda: axes.map(|a| a.lambda),
            law: axes.map(|a| SuperTwist::new(&a, g.discretization)),
            diff_phi: diff,
            diff_theta: diff,
            thrust_mass_kg: airframe.mass_kg,
            landed: false,
            supply: 1.0,
        }
    }

    /// Takes new gains, keeping the integral terms W and the differentiators' states.
    pub fn retune_st(&mut self, airframe: &Airframe, g: &StSmcGains, limits: &Limits) {
        let mut fresh = StSmc::new(airframe, g, limits);
        for (new, old) in fresh.law.iter_mut().zip(&self.law) {
            *new = old.retuned(*new);
        }
        self.keep_state(&mut fresh, g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        *self = fresh;
    }

    /// The integral terms W of (x, y, z, φ, θ, ψ), for tests and telemetry.
    pub fn integrals(&self) -> [f64; 6] {
        self.law.map(|l| l.w)
    }
}

impl Smc {
    /// The controller for `airframe` with validated gains.
    pub fn new(airframe: &Airframe, g: &SmcGains, limits: &Limits) -> Self {
        let axes = [g.x, g.y, g.z, g.roll, g.pitch, g.yaw];
        let diff = Differentiator::new(g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        SlidingMode {
            kind: ControllerKind::Smc,
            airframe: airframe.clone(),
            vertical: VerticalPriority::new(limits.thrust_xy_margin, limits.sin_tilt_max()),
            correction_yaw: limits.correction_yaw,
            attitude_model: limits.attitude_model,
            lambda: axes.map(|a| a.lambda),
            law: axes.map(|a| HardSign { k: a.k, boundary: a.boundary }),
            diff_phi: diff,
            diff_theta: diff,
            thrust_mass_kg: airframe.mass_kg,
            landed: false,
            supply: 1.0,
        }
    }

    /// Takes new gains, keeping the differentiators' states (the hard sign has none).
    pub fn retune_smc(&mut self, airframe: &Airframe, g: &SmcGains, limits: &Limits) {
        let mut fresh = Smc::new(airframe, g, limits);
        self.keep_state(&mut fresh, g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        *self = fresh;
    }
}

impl<S: Switching> SlidingMode<S> {
    /// Gives `fresh` the state of this controller that is not its laws': the differentiators (retuned to `kind`,
    /// `lipschitz` and `bandwidth`), the hover-thrust estimate's mass and whether it flies landed.
    fn keep_state(&self, fresh: &mut Self, kind: DifferentiatorKind, lipschitz: f64, bandwidth: f64) {
        fresh.diff_phi = self.diff_phi;
        fresh.diff_theta = self.diff_theta;
        fresh.thrust_mass_kg = self.thrust_mass_kg;
        fresh.landed = self.landed;
        fresh.supply = self.supply;
        fresh.diff_phi.retune(kind, lipschitz, bandwidth);
        fresh.diff_theta.retune(kind, lipschitz, bandwidth);
    }
}

/// Where a sliding-mode controller flying the law `Self` finds its gains in [`Gains`], so that
/// [`Controller::retune`] is written once for both.
pub trait SlidingGains: Switching + Sized {
    /// Takes `c`'s new gains from `gains`, keeping its state.
    fn retune(c: &mut SlidingMode<Self>, airframe: &Airframe, gains: &Gains);
}

impl SlidingGains for SuperTwist {
    fn retune(c: &mut StSmc, airframe: &Airframe, gains: &Gains) {
        c.retune_st(airframe, &gains.st_smc, &gains.limits);
    }
}

impl SlidingGains for HardSign {
    fn retune(c: &mut Smc, airframe: &Airframe, gains: &Gains) {
        c.retune_smc(airframe, &gains.smc, &gains.limits);
    }
}

impl<S: SlidingGains> Controller for SlidingMode<S> {
    fn kind(&self) -> ControllerKind {
        self.kind
    }

    fn retune(&mut self, airframe: &Airframe, gains: &Gains) {
        S::retune(self, airframe, gains);
    }

    fn reset(&mut self) {
        for l in &mut self.law {
            l.reset();
        }
        self.diff_phi.reset();
        self.diff_theta.reset();
    }

    fn set_hover_thrust(&mut self, hover_thrust_n: f64) {
        let g = self.airframe.gravity_m_s2;
        if let Some((m, w)) = super::hover_mass(hover_thrust_n, g, self.thrust_mass_kg, self.law[2].integral()) {
            self.thrust_mass_kg = m;
            if w.is_finite() {
                self.law[2].set_integral(w);
            }
        }
    }

    fn set_landed(&mut self, landed: bool) {
        self.landed = landed;
    }

    fn set_supply(&mut self, omega_max_factor: f64) {
        self.supply = valid_supply(omega_max_factor);
    }

    fn update(&mut self, x: &State, r: &Sample, dt: f64) -> ControlOutput {
        let af = &self.airframe;
        let m = self.thrust_mass_kg;
        let kd = af.drag_kg_s;
        let lam = self.lambda;
        let (phi, theta) = (x.euler.x, x.euler.y);
        let eta_dot = x.euler_rates();

        // Altitude, from ż = cφcθ U_z/m − g − k_dz ż/m: f₃ = −g − k_dz ż/m, g₃ = cφcθ/m.
        let e_z = r.position.z - x.position.z;
        let de_z = r.velocity.z - x.velocity.z;
        let s_z = de_z + lam[2] * e_z;
        let v_z = self.law[2].control(s_z, dt);
        let a_z = r.acceleration.z + af.gravity_m_s2 + kd[2] / m * x.velocity.z + lam[2] * de_z + v_z;
        let cc = (phi.cos() * theta.cos()).max(0.5);
        let uz = m * a_z / cc;
        let uz_avail = uz.clamp(0.0, thrust_max_at(af, self.supply));

        // Outer loop, from ẍ = U_z U_x/m − k_dx ẋ/m: the virtual inputs of eq. (7) are U_x = m a_x / U_z.
        let e_x = r.position.x - x.position.x;
        let de_x = r.velocity.x - x.velocity.x;
        let s_x = de_x + lam[0] * e_x;
        let v_x = self.law[0].control(s_x, dt);
        let a_x = r.acceleration.x + kd[0] / m * x.velocity.x + lam[0] * de_x + v_x;
        let e_y = r.position.y - x.position.y;
        let de_y = r.velocity.y - x.velocity.y;
        let s_y = de_y + lam[1] * e_y;
        let v_y = self.law[1].control(s_y, dt);
        let a_y = r.acceleration.y + kd[1] / m * x.velocity.y + lam[1] * de_y + v_y;
        let uz_div = uz_avail.max(0.1 * m * af.gravity_m_s2);
        let ux = m * a_x / uz_div;
        let uy = m * a_y / uz_div;

        // Correction block, eq. (8), with the tilt limit, tightened by the vertical force's priority (PX4's; the
        // PID's step 3): at the thrust limit the outer loop tilts only as far as the altitude loop leaves room for.
        let sin_tilt = self.vertical.sin_tilt(m * a_z, || m * a_x.hypot(a_y), thrust_max_at(af, self.supply));
        let (phi_ref, theta_ref, k_tilt) = tilt_reference(
            self.correction_yaw,
            [&mut self.diff_phi, &mut self.diff_theta],
            ux,
            uy,
            r.yaw,
            x.euler.z,
            eta_dot.z,
            sin_tilt,
            dt,
        );
        let (phi_d, theta_d) = (phi_ref[0], theta_ref[0]);
        let tilt_limited = k_tilt < 1.0;

        let inner = Inner { phi: phi_ref, theta: theta_ref, psi: [r.yaw, r.yaw_rate, r.yaw_acceleration] };
        let (u_att, s_att, v_att) = self.attitude_loop(x, eta_dot, &inner, dt);

        let u_att = if self.landed { [0.0; 3] } else { u_att };
        let u = [uz, u_att[0], u_att[1], u_att[2]];
        let u_sat = saturate_inputs_at(&self.airframe, &u, self.supply);
        let s = [s_x, s_y, s_z, s_att[0], s_att[1], s_att[2]];
        let xy_block = |v: f64| if tilt_limited { sign(v) } else { 0.0 };
        // What the actuators could produce, in each law's units of ṡ (v − g·(U − U_saturated), g the axis's input
        // gain), for the conditioned implicit law; the tilt limit scales the outer loop's (a_x, a_y) by k.
        let applied = [v_x - (1.0 - k_tilt) * a_x, v_y - (1.0 - k_tilt) * a_y, v_z - (u[0] - u_sat[0]) * cc / m];
        let block = [xy_block(ux), xy_block(uy), blocked(&u, &u_sat, 0)];
        for ((law, b), a) in self.law[..3].iter_mut().zip(block).zip(applied) {
            law.commit(dt, b, a);
        }
        if !self.landed {
            self.commit_attitude(&u, &u_sat, v_att, dt);
        }

        ControlOutput {
            u: u_sat,
            sliding: s,
            integrals: self.law.map(|l| l.integral()),
            gains: self.law.map(|l| l.gain()),
            attitude_target: nalgebra::Vector3::new(phi_d, theta_d, r.yaw),
        }
    }

    fn update_attitude(&mut self, x: &State, t: &AttitudeTarget, dt: f64) -> ControlOutput {
        let af = &self.airframe;
        let uz = t.thrust_n.clamp(0.0, thrust_max_at(af, self.supply));
        // The differentiators keep following the attitude flown, so that a return to position control does not
        // start them from a stale angle.
        let flown = nalgebra::Vector3::new(t.attitude.x, t.attitude.y, x.euler.z);
        tilt_reference_follow(self.correction_yaw, [&mut self.diff_phi, &mut self.diff_theta], &flown, dt);
        let inner = Inner {
            phi: [t.attitude.x, t.rate.x, t.acceleration.x],
            theta: [t.attitude.y, t.rate.y, t.acceleration.y],
            psi: [t.attitude.z, t.rate.z, t.acceleration.z],
        };
        let (u_att, s_att, v_att) = self.attitude_loop(x, x.euler_rates(), &inner, dt);
        let u_att = if self.landed { [0.0; 3] } else { u_att };
        let u = [uz, u_att[0], u_att[1], u_att[2]];
        let u_sat = saturate_inputs_at(&self.airframe, &u, self.supply);
        if !self.landed {
            self.commit_attitude(&u, &u_sat, v_att, dt);
        }
        ControlOutput {
            u: u_sat,
            sliding: [f64::NAN, f64::NAN, f64::NAN, s_att[0], s_att[1], s_att[2]],
            integrals: self.law.map(|l| l.integral()),
            gains: self.law.map(|l| l.gain()),
            attitude_target: t.attitude,
        }
    }
}

/// The inner loops' references: (angle (rad), its rate (rad/s), its acceleration (rad/s²)) for φ, θ and ψ.
struct Inner {
    phi: [f64; 3],
    theta: [f64; 3],
    psi: [f64; 3],
}

/// +1 (−1) when the actuators cut input `i` of `u` down (up), 0 when they produced it.
fn blocked(u: &[f64; 4], u_sat: &[f64; 4], i: usize) -> f64 {
    let d = u[i] - u_sat[i];
    if d.abs() > 1e-9 * (1.0 + u[i].abs()) { sign(d) } else { 0.0 }
}

impl<S: Switching> SlidingMode<S> {
    /// The roll, pitch and yaw loops (eqs. (4), (20)–(24)) for the references `r`: the torques (U_φ, U_θ, U_ψ)
    /// (N m), the sliding variables (s_φ, s_θ, s_ψ) and the switching terms v of the three laws; `eta_dot` is the
    /// state's Euler rates ([`State::euler_rates`]), which the caller has already taken.
    fn attitude_loop(
        &mut self,
        x: &State,
        eta_dot: nalgebra::Vector3<f64>,
        r: &Inner,
        dt: f64,
    ) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let af = &self.airframe;
        let [ix, iy, iz] = af.inertia_kg_m2;
        let ka = af.angular_drag;
        let lam = self.lambda;
        let eta = x.euler;
        let (phi, theta) = (eta.x, eta.y);
        let (dphi, dtheta, dpsi) = (eta_dot.x, eta_dot.y, eta_dot.z);
        let omega_bar = x.omega_bar();
        let [phi_d, dphi_d, ddphi_d] = r.phi;
        let [theta_d, dtheta_d, ddtheta_d] = r.theta;
        let [psi_d, dpsi_d, ddpsi_d] = r.psi;

        // Roll, from eq. (4) with τ_a = −k_a φ̇|φ̇| (errata 2) and the gyroscopic sign of the model docs (errata 5):
        // f₄ = ((I_y − I_z) θ̇ψ̇ + I_r ω̄ θ̇ − k_aφ φ̇|φ̇|)/I_x, g₄ = 1/I_x.
        let ir = af.rotor_inertia_kg_m2;
        let e_phi = phi_d - phi;
        let de_phi = dphi_d - dphi;
        let s_phi = de_phi + lam[3] * e_phi;
        let v_phi = self.law[3].control(s_phi, dt);
        let ddphi = ddphi_d + lam[3] * de_phi + v_phi;

        // Pitch: f₅ = ((I_z − I_x) φ̇ψ̇ − I_r ω̄ φ̇ − k_aθ θ̇|θ̇|)/I_y, g₅ = 1/I_y.
        let e_theta = theta_d - theta;
        let de_theta = dtheta_d - dtheta;
        let s_theta = de_theta + lam[4] * e_theta;
        let v_theta = self.law[4].control(s_theta, dt);
        let ddtheta = ddtheta_d + lam[4] * de_theta + v_theta;

        // Yaw, eqs. (20)–(24): f₆ = ((I_x − I_y) φ̇θ̇ − k_aψ ψ̇|ψ̇|)/I_z, g₆ = 1/I_z. The error is wrapped.
        let e_psi = wrap_angle(psi_d - eta.z);
        let de_psi = dpsi_d - dpsi;
        let s_psi = de_psi + lam[5] * e_psi;
        let v_psi = self.law[5].control(s_psi, dt);
        let ddpsi = ddpsi_d + lam[5] * de_psi + v_psi;

        let (u_phi, u_theta, u_psi) = match self.attitude_model {
            AttitudeModel::Paper => {
                let f4 = ((iy - iz) * dtheta * dpsi + ir * omega_bar * dtheta - ka[0] * dphi * dphi.abs()) / ix;
                let f5 = ((iz - ix) * dphi * dpsi - ir * omega_bar * dphi - ka[1] * dtheta * dtheta.abs()) / iy;
                let f6 = ((ix - iy) * dphi * dtheta - ka[2] * dpsi * dpsi.abs()) / iz;
                // In the order of operations of before the rigid-body model, so that the paper's flights stay
                // bit for bit.
                (
                    ix * (ddphi_d - f4 + lam[3] * de_phi + v_phi),
                    iy * (ddtheta_d - f5 + lam[4] * de_theta + v_theta),
                    iz * (ddpsi_d - f6 + lam[5] * de_psi + v_psi),
                )
            }
            AttitudeModel::RigidBody => {
                // Each row takes its own axis's acceleration from its law and the other axes' from the
                // references: one law's switching must not enter another axis (classical SMC's pitch switching
                // would move its yaw), and yaw, the axis the allocation gives up first, must not ask roll and
                // pitch for a yaw acceleration that will not come.
                let t = rigid_body_torques(
                    af,
                    x,
                    eta_dot,
                    [ddphi, ddtheta, ddpsi],
                    [ddphi_d, ddtheta_d, ddpsi_d],
                    omega_bar,
                );
                (t[0], t[1], t[2])
            }
        };

        ([u_phi, u_theta, u_psi], [s_phi, s_theta, s_psi], [v_phi, v_theta, v_psi])
    }

    /// Advances the roll, pitch and yaw laws after their switching terms `v` gave the command `u`, which the
    /// actuators turned into `u_sat`.
    fn commit_attitude(&mut self, u: &[f64; 4], u_sat: &[f64; 4], v: [f64; 3], dt: f64) {
        let [ix, iy, iz] = self.airframe.inertia_kg_m2;
        let applied = [v[0] - (u[1] - u_sat[1]) / ix, v[1] - (u[2] - u_sat[2]) / iy, v[2] - (u[3] - u_sat[3]) / iz];
        for (i, a) in applied.into_iter().enumerate() {
            self.law[3 + i].commit(dt, blocked(u, u_sat, 1 + i), a);
        }
    }
}

/// The torques (U_φ, U_θ, U_ψ) (N m) that give the Euler accelerations `eta_ddot` (rad/s²) on the exact rigid body
/// ([`AttitudeModel::RigidBody`]): Ω̇ = R_r(η) η̈ + Ṙ_r(η, η̇) η̇ from eq. (2), Ω = R_r η̇, and Euler's equations as
/// `model/dynamics.rs` integrates them, τ = I Ω̇ + Ω × IΩ − (I_r ω̄ q, −I_r ω̄ p, 0) + k_a Ω|Ω|. Each row takes its
/// own axis's acceleration from `eta_ddot` (the laws') and the other axes' from `cross` (the references'): the
/// roll and pitch rows ψ̈ of `cross`, the yaw row θ̈ of `cross`.
fn rigid_body_torques(
    af: &Airframe,
    x: &State,
    eta_dot: nalgebra::Vector3<f64>,
    eta_ddot: [f64; 3],
    cross: [f64; 3],
    omega_bar: f64,
) -> [f64; 3] {
    let [ix, iy, iz] = af.inertia_kg_m2;
    let ka = af.angular_drag;
    let ir = af.rotor_inertia_kg_m2;
    let (sf, cf) = x.euler.x.sin_cos();
    let (st, ct) = x.euler.y.sin_cos();
    let (dphi, dtheta, dpsi) = (eta_dot.x, eta_dot.y, eta_dot.z);
    let [ddphi, ddtheta, ddpsi] = eta_ddot;
    let (ddtheta_cross, ddpsi_cross) = (cross[1], cross[2]);
    let (p, q, r) = (x.body_rates.x, x.body_rates.y, x.body_rates.z);
    // Ω̇ = R_r η̈ + Ṙ_r η̇, with p = φ̇ − sθ ψ̇, q = cφ θ̇ + sφ cθ ψ̇, r = −sφ θ̇ + cφ cθ ψ̇.
    let dp = ddphi - st * ddpsi_cross - ct * dtheta * dpsi;
    let dq =
        cf * ddtheta + sf * ct * ddpsi_cross - sf * dphi * dtheta + cf * ct * dphi * dpsi - sf * st * dtheta * dpsi;
    let dr =
        -sf * ddtheta_cross + cf * ct * ddpsi - cf * dphi * dtheta - sf * ct * dphi * dpsi - cf * st * dtheta * dpsi;
    [
        ix * dp + (iz - iy) * q * r - ir * omega_bar * q + ka[0] * p * p.abs(),
        iy * dq + (ix - iz) * r * p + ir * omega_bar * p + ka[1] * q * q.abs(),
        iz * dr + (iy - ix) * p * q + ka[2] * r * r.abs(),
    ]
}

#[cfg(test)]
mod tests {
    /// The law of one axis on its own (`smc/tests/law.rs`).
    mod law;

    use std::path::Path;

    use nalgebra::Vector3;

    use super::*;
    use crate::config::load_airframe;
    use crate::model::Plant;

    fn x500() -> crate::config::AirframeFile {
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml")).unwrap()
    }

    /// The plant is 10 % heavier than the controller's model. With the errata's signs the integral term W of the
    /// altitude loop converges to exactly the missing acceleration, g (m_true/m_model − 1), and s_z to zero.
    #[test]
    fn the_altitude_integral_term_cancels_a_model_error() {
        let file = x500();
        let mut heavy = file.airframe.clone();
        heavy.mass_kg *= 1.1;
        let plant = Plant::new(heavy.clone());
        let mut c = StSmc::new(&file.airframe, &file.gains.st_smc, &file.gains.limits);
        let target = Vector3::new(0.0, 0.0, 2.0);
        let r = Sample::hold(target, 0.0);
        let mut x = State::at_rest(target, 0.0, heavy.hover_rotor_speed());
        let (mut s_z, mut w_sum) = (f64::NAN, 0.0);
        for k in 0..20_000 {
            let out = c.update(&x, &r, 1e-3);
            s_z = out.sliding[2];
            if k >= 18_000 {
                w_sum += c.integrals()[2];
            }
            plant.step(&mut x, &out.u, 1e-3);
        }
        // W keeps a small discrete oscillation about its equilibrium; its mean over the last 2 s is the estimate.
        let w_expected = file.airframe.gravity_m_s2 * 0.1;
        let w = w_sum / 2000.0;
        assert!((w - w_expected).abs() < 0.05, "mean W_z = {w}, expected {w_expected}");
        assert!(s_z.abs() < 1e-3 && (x.position.z - 2.0).abs() < 2e-3, "s_z {s_z}, z {}", x.position.z);
    }

    /// Climbing at full thrust, the altitude W does not wind up (conditional integration), so the vehicle arrives
    /// without a large overshoot.
    #[test]
    fn the_altitude_integral_term_does_not_wind_up_while_saturated() {
        let file = x500();
        let plant = Plant::new(file.airframe.clone());
        let mut c = StSmc::new(&file.airframe, &file.gains.st_smc, &file.gains.limits);
        let target = Vector3::new(0.0, 0.0, 30.0);
        let r = Sample::hold(target, 0.0);
        let mut x = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let (mut saturated_ticks, mut w_max_seen, mut z_max): (u32, f64, f64) = (0, 0.0, 0.0);
        for _ in 0..30_000 {
            let out = c.update(&x, &r, 1e-3);
            if out.u[0] >= 0.999 * file.airframe.thrust_max() {
                saturated_ticks += 1;
            }
            w_max_seen = w_max_seen.max(c.integrals()[2].abs());
            plant.step(&mut x, &out.u, 1e-3);
            z_max = z_max.max(x.position.z);
        }
        let w_bound = file.gains.st_smc.z.w_max;
        assert!(saturated_ticks > 100, "the climb never saturated the thrust ({saturated_ticks} ticks)");
        assert!(w_max_seen <= w_bound, "W_z reached {w_max_seen}, bound {w_bound}");
        assert!(z_max < 30.5, "overshoot to {z_max} m");
        assert!((x.position.z - 30.0).abs() < 0.01, "ended at {} m", x.position.z);
    }

    /// With the pack sagged to 90 % of the highest rotor speed ([`Controller::set_supply`]), the thrust asked never
    /// exceeds what that speed gives (81 % of the full pack's), the climb saturates there, and the altitude W does not
    /// wind up against it. The supply survives a retune; a value that cannot be flown counts as the full pack.
    #[test]
    fn a_sagging_supply_lowers_the_thrust_limit_and_the_altitude_term_does_not_wind_up_against_it() {
        let file = x500();
        let plant = Plant::new(file.airframe.clone());
        let mut c = StSmc::new(&file.airframe, &file.gains.st_smc, &file.gains.limits);
        c.set_supply(0.9);
        let limit = 0.81 * file.airframe.thrust_max();
        let r = Sample::hold(Vector3::new(0.0, 0.0, 30.0), 0.0);
        let mut x = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let (mut at_limit, mut w_max_seen, mut z_max): (u32, f64, f64) = (0, 0.0, 0.0);
        for _ in 0..30_000 {
            let out = c.update(&x, &r, 1e-3);
            assert!(out.u[0] <= limit * (1.0 + 1e-12), "asked {} N past the supply's {limit} N", out.u[0]);
            if out.u[0] >= 0.999 * limit {
                at_limit += 1;
            }
            w_max_seen = w_max_seen.max(c.integrals()[2].abs());
            plant.step(&mut x, &out.u, 1e-3);
            z_max = z_max.max(x.position.z);
        }
        assert!(at_limit > 100, "the climb never reached the supply's limit ({at_limit} ticks)");
        assert!(w_max_seen <= file.gains.st_smc.z.w_max, "W_z reached {w_max_seen}");
        assert!(
            z_max < 30.5 && (x.position.z - 30.0).abs() < 0.01,
            "overshoot to {z_max} m, ended at {}",
            x.position.z
        );

        let far = Sample::hold(Vector3::new(0.0, 0.0, 60.0), 0.0);
        c.retune(&file.airframe, &file.gains);
        assert!(c.update(&x, &far, 1e-3).u[0] <= limit * (1.0 + 1e-12), "the retune forgot the supply");
        c.set_supply(f64::NAN);
        assert!(c.update(&x, &far, 1e-3).u[0] > limit, "a NaN supply should leave the full pack's limit");
    }

    /// The rigid-body model inverts the plant: on the paper airframe (ideal actuators, so the torques reach the body
    /// as asked), tilted and spinning at 12 rad/s, the torques of [`rigid_body_torques`] for an Euler acceleration
    /// give that acceleration, to the finite difference's accuracy; eq. (4)'s small-angle torques are off by tens of
    /// rad/s², the disturbance a spinning vehicle's inner loop would otherwise have to reject.
    #[test]
    fn the_rigid_body_torques_give_the_euler_accelerations_asked_in_a_spin() {
        let file = paper();
        let af = &file.airframe;
        let plant = Plant::new(af.clone());
        let mut x = State::at_rest(Vector3::new(0.0, 0.0, 5.0), 1.0, af.hover_rotor_speed());
        x.euler = Vector3::new(0.2, -0.15, 1.0);
        x.body_rates = Vector3::new(0.5, -0.3, -12.0);
        let eta_dot = x.euler_rates();
        let asked = [3.0, -2.0, 1.5];
        let omega_bar = x.omega_bar();
        let euler_accel = |tau: [f64; 3]| {
            let dt = 1e-7;
            let mut next = x;
            plant.step(&mut next, &[af.mass_kg * af.gravity_m_s2, tau[0], tau[1], tau[2]], dt);
            (next.euler_rates() - eta_dot) / dt
        };
        // With ideal actuators the rotors turn at the speeds the command asks, so ω̄ depends on the torques: two
        // passes settle it.
        let mut tau = rigid_body_torques(af, &x, eta_dot, asked, asked, omega_bar);
        for _ in 0..2 {
            let w = plant.rotor_commands(&[af.mass_kg * af.gravity_m_s2, tau[0], tau[1], tau[2]]);
            tau = rigid_body_torques(af, &x, eta_dot, asked, asked, -w[0] + w[1] - w[2] + w[3]);
        }
        let got = euler_accel(tau);
        for i in 0..3 {
            assert!((got[i] - asked[i]).abs() < 1e-3, "axis {i}: {} rad/s², asked {}", got[i], asked[i]);
        }
        // Eq. (4): U = I (η̈ − f(η̇)).
        let [ix, iy, iz] = af.inertia_kg_m2;
        let ka = af.angular_drag;
        let ir = af.rotor_inertia_kg_m2;
        let (dphi, dtheta, dpsi) = (eta_dot.x, eta_dot.y, eta_dot.z);
        let f4 = ((iy - iz) * dtheta * dpsi + ir * omega_bar * dtheta - ka[0] * dphi * dphi.abs()) / ix;
        let f5 = ((iz - ix) * dphi * dpsi - ir * omega_bar * dphi - ka[1] * dtheta * dtheta.abs()) / iy;
        let f6 = ((ix - iy) * dphi * dtheta - ka[2] * dpsi * dpsi.abs()) / iz;
        let small = euler_accel([ix * (asked[0] - f4), iy * (asked[1] - f5), iz * (asked[2] - f6)]);
        let off = (0..3).map(|i| (small[i] - asked[i]).abs()).fold(0.0, f64::max);
        assert!(off > 10.0, "eq. (4) is off by only {off} rad/s² in a 12 rad/s spin");
    }

    fn paper() -> crate::config::AirframeFile {
        load_airframe(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/paper.toml")).unwrap()
    }

    /// One control tick of a hover: (t (s), φ, φ_d (rad), W_φ (rad/s²), y (m)) after the tick.
    type Tick = (f64, f64, f64, f64, f64);

    /// The paper airframe at 2 m for `seconds` at 1 kHz under the matched input disturbance `d(t)` (U_z (N), U_φ,
    /// U_θ, U_ψ (N m)): flown by the ST-SMC with the paper's gains, or, with `control` false, in open loop (U held
    /// at the undisturbed hover input, starting with the roll rate `roll_rate0` (rad/s)).
    fn hover(d: impl Fn(f64) -> [f64; 4], seconds: f64, control: bool, roll_rate0: f64) -> Vec<Tick> {
        let file = paper();
        let af = &file.airframe;
        let plant = Plant::new(af.clone());
        let mut c = StSmc::new(af, &file.gains.st_smc, &file.gains.limits);
        let target = Vector3::new(0.0, 0.0, 2.0);
        let r = Sample::hold(target, 0.0);
        let mut x = State::at_rest(target, 0.0, af.hover_rotor_speed());
        x.body_rates.x = roll_rate0;
        let hover_u = [af.mass_kg * af.gravity_m_s2, 0.0, 0.0, 0.0];
        let dt = 1e-3;
        let mut env = crate::model::Env::NEUTRAL;
        let mut out = Vec::new();
        for k in 0..(seconds / dt).round() as usize {
            let t = k as f64 * dt;
            env.input_disturbance = d(t);
            let (u, phi_d) = if control {
                let o = c.update(&x, &r, dt);
                (o.u, o.attitude_target.x)
            } else {
                (hover_u, 0.0)
            };
            plant.step_in(&mut x, &u, dt, &env);
            out.push((t + dt, x.euler.x, phi_d, c.integrals()[3], x.position.y));
        }
        out
    }

    /// A constant roll torque d on the paper airframe in hover: the model-based U_eq knows nothing of it, so the
    /// super-twisting integral W_φ must take it over. ṡ_φ = −v + δ with δ = −d/I_x (the torque enters φ̈ = U_φ/I_x
    /// with the opposite sign to ṡ_φ, e = φ_d − φ), so in sliding mode W_φ → −d/I_x; the vehicle stays level on
    /// average and holds its position.
    #[test]
    fn a_constant_roll_torque_is_taken_over_by_the_integral_term() {
        let ix = paper().airframe.inertia_kg_m2[0];
        for d in [0.1, 1.0] {
            let rec = hover(|_| [0.0, d, 0.0, 0.0], 40.0, true, 0.0);
            let tail = &rec[10_000..];
            let mean = |f: &dyn Fn(&Tick) -> f64| tail.iter().map(f).sum::<f64>() / tail.len() as f64;
            let w = mean(&|r| r.3);
            let e = mean(&|r| r.2 - r.1);
            let y_max = tail.iter().map(|r| r.4.abs()).fold(0.0, f64::max);
            let phi = mean(&|r| r.1);
            // Without feedback the torque would roll the body by d t²/(2 I_x): 0.04 rad after 1 s at 0.1 N m. With
            // the implicit law the vehicle stays level, on its attitude target and on its point to rounding
            // (measured 2e-14 rad, 2e-17 rad, 7e-12 m at 0.1 N m); the bounds leave room for rounding only.
            assert!(phi.abs() < 1e-9, "d = {d} N m: mean roll {phi} rad");
            assert!(e.abs() < 1e-9, "d = {d} N m: mean attitude error {e} rad");
            assert!(y_max < 1e-6, "d = {d} N m: drifted {y_max} m sideways");
            // W is the disturbance estimate itself once s is on the band (Seeber & Andritsch: v_k = −w̄_{k−2}), so
            // its mean is −d/I_x (measured to 4e-12 relative). Explicit Euler moved W by c₂·dt = 0.32 rad/s² a tick,
            // and its discrete cycle offset W's mean by 0.05–0.09 rad/s², as much as d/I_x itself at 0.1 N m.
            let expected = -d / ix;
            assert!((w - expected).abs() < 1e-9 * expected.abs(), "mean W_φ {w}, expected {expected}");
        }
    }

    /// A sinusoidal roll torque A sin(2π f t) with A = 0.1 N m, f = 0.5 Hz: its Lipschitz bound over I_x, 2π f A/I_x
    /// = 0.26 rad/s³, is far inside the roll gains' C = 160 (eq. (17)), so the ST-SMC rejects it; the free body's
    /// periodic response is A/(I_x (2π f)²) = 8.3 mrad. Compared at the disturbance's frequency (the Fourier
    /// component over whole periods).
    #[test]
    fn a_sinusoidal_roll_torque_is_rejected_far_below_the_open_loop_response() {
        let ix = paper().airframe.inertia_kg_m2[0];
        let om = std::f64::consts::TAU * 0.5;
        let sine = |t: f64| [0.0, 0.1 * (om * t).sin(), 0.0, 0.0];
        let component = |rec: &[Tick]| {
            let n = rec.len() as f64;
            let a = rec.iter().map(|r| r.1 * (om * r.0).sin()).sum::<f64>() * 2.0 / n;
            let b = rec.iter().map(|r| r.1 * (om * r.0).cos()).sum::<f64>() * 2.0 / n;
            a.hypot(b)
        };
        // Open loop, started at the rate −A/(I_x ω) of the periodic solution so that the body does not drift off;
        // two periods.
        let open = component(&hover(sine, 4.0, false, -0.1 / (ix * om)));
        assert!((open - 0.1 / (ix * om * om)).abs() < 0.01 * open, "open-loop amplitude {open} rad");
        let closed = hover(sine, 30.0, true, 0.0);
        // Ten periods after the first ten seconds. Measured: 2.6e-8 rad, 3e5 times below the open loop (the explicit
        // law left 3.3e-5 rad, 250 times below).
        let st = component(&closed[10_000..]);
        assert!(st < open / 1e4, "ST-SMC keeps {st} rad at 0.5 Hz against {open} rad in open loop");
    }
}
