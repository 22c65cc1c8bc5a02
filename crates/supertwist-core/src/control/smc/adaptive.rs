//! The adaptive-gain super-twisting law and the controller that flies it on the ST-SMC's surfaces.
//!
//! # The law (Shtessel, Taleb, Plestan 2012)
//!
//! Y. Shtessel, M. Taleb, F. Plestan, "A novel adaptive-gain supertwisting sliding mode controller: Methodology and
//! application", Automatica 48(5) (2012) 759–769, Theorem 1: for σ̇ = a + b u with a perturbation whose bounds
//! are unknown, u = −α|σ|^½ sign(σ) + v, v̇ = −β sign(σ), with
//!
//! ```text
//! α̇ = ω₁ √(γ₁/2) sign(|σ| − μ)   if α > α_m,        α̇ = η   if α ≤ α_m,        β = 2εα (+ λ + 4ε²)
//! ```
//!
//! The gain grows while sliding is lost (|σ| > μ) and shrinks once it is held, so that it settles about the value
//! the perturbation needs instead of the worst case. In this module's sign convention (errata 4, see the parent
//! module) σ = s, u = −v/g and v = −W: `v = α|s|^½ sign(s) + W`, `Ẇ = β sign(s)`. Theorem 1's β carries two
//! constants besides 2εα for its Lyapunov proof; the project uses β = 2εα (the form of `CONTROL.md`), with ε fixed
//! by the starting gains, ε = c₂/(2c₁), so that the law starts as the ST-SMC of the same axis. Its validity floor
//! α > √β at every gain is α_m > 2ε, which the gains' validation enforces.
//!
//! # What this implementation adds, and why
//!
//! - **μ from the measured noise of s.** The paper's μ is a constant "small" band. Under measurement noise |s| never
//!   stays inside a μ below the noise level and α would climb to its ceiling; here μ = max(μ_min, k_μ·r), r the
//!   RMS of the high-pass part of s (corner 1/T, T the axis's design period: what the loop cannot follow is
//!   noise to it), averaged over `noise_time_s`. A lag-driven cycle of s faster than the loop is treated the same
//!   way: the gain cannot remove it (a cycle behind a lag, Boiko & Fridman, IEEE TAC 50(9), 2005, as in
//!   [`SuperTwist`]) and must not grow on it.
//! - **Clamped gains, frozen while saturated.** α ∈ [α_m, α_max]; while the actuator saturates on the axis
//!   (`blocked` ≠ 0 in [`Switching::commit`]) α does not move: a lost sliding mode the actuator cannot correct
//!   says nothing about the gain.
//! - **Implicit (backward-Euler) discretisation,** in the spirit of Xiong, Kamal, Jin, "Adaptive gains to
//!   super-twisting technique for sliding mode design", arXiv:1805.07761, who integrate their gain law by a
//!   backward-Euler step so that a fast adaptation does not chatter. Here: (i) the switching term is the proper
//!   implicit super-twisting law of Seeber & Andritsch ([`SuperTwist`] with [`Discretization::Implicit`], its
//!   closed form (13) and conditioned W update (18c)) with c₁ = α_k and c₂ = β_k = 2εα_k, the gains of this tick;
//!   (ii) the gain's update is the backward-Euler step of the clamped law α̇ ∈ ω₁√(γ₁/2) sign(|s| − μ) −
//!   N(α) (N the normal cone of [α_m, α_max]), which is the projection
//!   α_{k+1} = Π_{[α_m, α_max]}(α_k + h ω₁√(γ₁/2) sign(|s_k| − μ_k)) (η in place of the rate at α_m). The sign
//!   itself is evaluated at the sample, explicitly: s_{k+1} does not depend on α_{k+1} within the tick.
//!
//! The adapted state is kept as ρ = α/c₁ (1 at rest), so that a retuned c₁ scales the adapted gain with it and a
//! controller retuned at rest is the one built with the new gains ([`Controller::retune`]).

use super::super::gains::{AstSmcGains, AxisAst, AxisSt};
use super::*;

/// The adaptive-gain super-twisting law of one axis (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveTwist {
    /// The implicit super-twisting law, with c₁ = α and c₂ = β set every tick.
    st: SuperTwist,
    /// c₁ of the gains: the α the axis starts from.
    c1: f64,
    /// ε of β = 2εα.
    eps: f64,
    /// ρ = α/c₁.
    rho: f64,
    /// α_m/c₁ and α_max/c₁.
    rho_min: f64,
    rho_max: f64,
    /// ω₁√(γ₁/2)/c₁ and η/c₁ (1/s): the rates of ρ.
    rate: f64,
    eta: f64,
    /// μ_min, the factor k_μ on the noise RMS, and the RMS's averaging time (s).
    mu_min: f64,
    mu_factor: f64,
    noise_time: f64,
    /// s of this tick, for `commit`.
    s: f64,
    /// The low-passed s, the mean square of s minus it, and whether they hold a sample yet.
    s_low: f64,
    mean_square: f64,
    primed: bool,
    /// μ after the last tick.
    mu: f64,
}

impl AdaptiveTwist {
    /// The law at its starting gains (α = c₁, β = c₂), with W = 0 and no noise measured.
    pub fn new(a: &AxisAst, g: &AstSmcGains) -> Self {
        let st_axis = AxisSt {
            lambda: a.lambda,
            c1: a.c1,
            c2: a.c2,
            perturbation_bound: 0.0,
            w_max: a.w_max,
            period_s: a.period_s,
        };
        AdaptiveTwist {
            st: SuperTwist::new(&st_axis, Discretization::Implicit),
            c1: a.c1,
            eps: a.c2 / (2.0 * a.c1),
            rho: 1.0,
            rho_min: a.alpha_min / a.c1,
            rho_max: a.alpha_max / a.c1,
            rate: a.omega1 * (g.gamma1 / 2.0).sqrt() / a.c1,
            eta: a.eta / a.c1,
            mu_min: a.mu_min,
            mu_factor: g.mu_factor,
            noise_time: g.noise_time_s,
            s: 0.0,
            s_low: 0.0,
            mean_square: 0.0,
            primed: false,
            mu: a.mu_min,
        }
    }

    /// The law with the gains of `fresh` and the state of `self`: W, the adapted ρ (clamped to the new bounds) and
    /// the noise measurement.
    fn retuned(&self, fresh: AdaptiveTwist) -> AdaptiveTwist {
        AdaptiveTwist {
            st: self.st.retuned(fresh.st),
            rho: self.rho.clamp(fresh.rho_min, fresh.rho_max),
            s: self.s,
            s_low: self.s_low,
            mean_square: self.mean_square,
            primed: self.primed,
            mu: fresh.mu_min.max(fresh.mu_factor * self.mean_square.sqrt()),
            ..fresh
        }
    }

    /// The adapted gain α.
    pub fn alpha(&self) -> f64 {
        self.rho * self.c1
    }

    /// β = 2εα.
    pub fn beta(&self) -> f64 {
        2.0 * self.eps * self.alpha()
    }

    /// The band μ inside which α shrinks, as measured after the last tick (units of s).
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// The integral term W.
    pub fn w(&self) -> f64 {
        self.st.w
    }
}

impl Switching for AdaptiveTwist {
    #[inline]
    fn control(&mut self, s: f64, dt: f64) -> f64 {
        let alpha = self.alpha();
        self.st.c1 = alpha;
        self.st.c2 = 2.0 * self.eps * alpha;
        self.s = s;
        self.st.control(s, dt)
    }

    #[inline]
    fn commit(&mut self, dt: f64, blocked: f64, v_applied: f64) {
        self.st.commit(dt, blocked, v_applied);
        let s = self.s;
        if !(s.is_finite() && dt > 0.0) {
            return;
        }
        // The noise of s: the RMS of s minus its low-pass at the loop's bandwidth 1/T.
        if !self.primed {
            self.s_low = s;
            self.primed = true;
        }
        let high = s - self.s_low;
        self.s_low += (dt / self.st.period.max(dt)).min(1.0) * high;
        self.mean_square += (dt / self.noise_time).min(1.0) * (high * high - self.mean_square);
        self.mu = self.mu_min.max(self.mu_factor * self.mean_square.sqrt());
        if blocked != 0.0 || !v_applied.is_finite() {
            return;
        }
        let rate = if self.rho > self.rho_min { self.rate * sign(s.abs() - self.mu) } else { self.eta };
        self.rho = (self.rho + dt * rate).clamp(self.rho_min, self.rho_max);
    }

    fn reset(&mut self) {
        self.st.reset();
        self.rho = 1.0;
        self.s = 0.0;
        self.s_low = 0.0;
        self.mean_square = 0.0;
        self.primed = false;
        self.mu = self.mu_min;
    }

    fn integral(&self) -> f64 {
        self.st.w
    }

    fn set_integral(&mut self, w: f64) {
        self.st.set_integral(w);
    }

    fn gain(&self) -> f64 {
        self.alpha()
    }
}

/// The two-loop controller of the paper with the adaptive-gain super-twisting law on every axis.
pub type AstSmc = SlidingMode<AdaptiveTwist>;

impl AstSmc {
    /// The controller for `airframe` with validated gains.
    pub fn new(airframe: &Airframe, g: &AstSmcGains, limits: &Limits) -> Self {
        let axes = [g.x, g.y, g.z, g.roll, g.pitch, g.yaw];
        let diff = Differentiator::new(g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        SlidingMode {
            kind: ControllerKind::AstSmc,
            airframe: airframe.clone(),
            vertical: VerticalPriority::new(limits.thrust_xy_margin, limits.sin_tilt_max()),
            correction_yaw: limits.correction_yaw,
            attitude_model: limits.attitude_model,
            lambda: axes.map(|a| a.lambda),
            law: axes.map(|a| AdaptiveTwist::new(&a, g)),
            diff_phi: diff,
            diff_theta: diff,
            thrust_mass_kg: airframe.mass_kg,
            landed: false,
            supply: 1.0,
        }
    }

    /// Takes new gains, keeping W, the adapted gains, the noise measurements and the differentiators' states.
    pub fn retune_ast(&mut self, airframe: &Airframe, g: &AstSmcGains, limits: &Limits) {
        let mut fresh = AstSmc::new(airframe, g, limits);
        for (new, old) in fresh.law.iter_mut().zip(&self.law) {
            *new = old.retuned(*new);
        }
        self.keep_state(&mut fresh, g.differentiator, g.differentiator_lipschitz, g.differentiator_bandwidth_rad_s);
        *self = fresh;
    }

    /// The laws of (x, y, z, φ, θ, ψ), for tests and telemetry.
    pub fn laws(&self) -> &[AdaptiveTwist; 6] {
        &self.law
    }
}

impl SlidingGains for AdaptiveTwist {
    fn retune(c: &mut AstSmc, airframe: &Airframe, gains: &Gains) {
        c.retune_ast(airframe, &gains.ast_smc, &gains.limits);
    }
}

#[cfg(test)]
mod tests;
