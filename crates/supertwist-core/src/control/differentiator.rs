//! Second-order robust exact differentiators for the inner-loop references φ_d, θ_d, which come out of the
//! correction block (8) without analytic derivatives (errata: "derivatives of the inner-loop references").
//!
//! - [`Levant`]: Levant's differentiator discretised by explicit Euler (`differentiator = "explicit"`). Its third
//!   state switches by ±1.1 L h every tick, so φ̈_d, and with it U_φ, carries a ripple of total variation ≈ 2.2 L
//!   per second even on a smooth signal.
//! - [`ImplicitRed`]: the same differentiator discretised implicitly, with the "proper" outputs of Seeber,
//!   "Proper implicit discretization of arbitrary-order robust exact differentiators", arXiv:2404.02770
//!   (`differentiator = "implicit"`, the default). On a signal with |f⃛| ≤ L it converges in finite time to
//!   |ŷ₁ − ḟ| ≤ L h²/3, |ŷ₂ − f̈| ≤ L h, and it does not chatter.
//! - [`CommandFilter`]: a critically damped second-order linear filter whose states are the filtered signal and
//!   its rate (`differentiator = "linear"`), the command filter of command-filtered backstepping. It is not
//!   exact: it gives up the exactness of the two above for a bounded gain on noise. A controller that flies it
//!   takes the filtered signal as its reference as well ([`Differentiator::filters`]), so that the reference and
//!   its derivatives are one consistent, band-limited triplet.

use serde::{Deserialize, Serialize};

use super::common::sign;

/// Which differentiator a controller runs (`differentiator` in its `[gains.*]` table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DifferentiatorKind {
    /// [`Levant`], explicit Euler.
    Explicit,
    /// [`ImplicitRed`].
    #[default]
    Implicit,
    /// [`CommandFilter`], at the bandwidth `differentiator_bandwidth_rad_s`.
    Linear,
}

/// The default bandwidth of [`CommandFilter`] (rad/s), for a `[gains.*]` table that names none.
pub const DEFAULT_BANDWIDTH_RAD_S: f64 = 30.0;

/// A differentiator of either kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Differentiator {
    /// Explicit Euler.
    Explicit(Levant),
    /// Implicit, with proper outputs.
    Implicit(ImplicitRed),
    /// A linear second-order filter.
    Linear(CommandFilter),
}

impl Differentiator {
    /// A differentiator of `kind`: the robust exact ones for signals with |f⃛| ≤ `lipschitz` (units of f per s³),
    /// the linear one with the natural frequency `bandwidth` (rad/s); each ignores the other's setting.
    pub fn new(kind: DifferentiatorKind, lipschitz: f64, bandwidth: f64) -> Self {
        match kind {
            DifferentiatorKind::Explicit => Differentiator::Explicit(Levant::new(lipschitz)),
            DifferentiatorKind::Implicit => Differentiator::Implicit(ImplicitRed::new(lipschitz)),
            DifferentiatorKind::Linear => Differentiator::Linear(CommandFilter::new(bandwidth)),
        }
    }

    /// Whether the first output is a filtered signal and not the signal itself (up to the exact differentiators'
    /// convergence): a controller then flies that output as its reference, consistent with its derivatives.
    pub fn filters(&self) -> bool {
        matches!(self, Differentiator::Linear(_))
    }

    /// Forgets the signal.
    pub fn reset(&mut self) {
        match self {
            Differentiator::Explicit(d) => d.reset(),
            Differentiator::Implicit(d) => d.reset(),
            Differentiator::Linear(d) => d.reset(),
        }
    }

    /// Takes a new bound `lipschitz` or `bandwidth`, keeping the estimates; a new `kind` starts a differentiator of
    /// that kind afresh (the three keep different states).
    pub fn retune(&mut self, kind: DifferentiatorKind, lipschitz: f64, bandwidth: f64) {
        match (self, kind) {
            (Differentiator::Explicit(d), DifferentiatorKind::Explicit) => d.lipschitz = lipschitz,
            (Differentiator::Implicit(d), DifferentiatorKind::Implicit) => d.lipschitz = lipschitz,
            (Differentiator::Linear(d), DifferentiatorKind::Linear) => d.omega = bandwidth,
            (d, kind) => *d = Differentiator::new(kind, lipschitz, bandwidth),
        }
    }

    /// Feeds one sample `f` taken `dt` seconds after the previous one; returns the estimates (f, ḟ, f̈).
    #[inline]
    pub fn update(&mut self, f: f64, dt: f64) -> [f64; 3] {
        match self {
            Differentiator::Explicit(d) => d.update(f, dt),
            Differentiator::Implicit(d) => d.update(f, dt),
            Differentiator::Linear(d) => d.update(f, dt),
        }
    }
}

/// Levant's second-order robust exact differentiator (Levant 2003, recursive form with λ = 3, 1.5, 1.1), discretised
/// by explicit Euler at the control period. It estimates f, ḟ and f̈ of a signal whose third derivative is bounded
/// by `lipschitz`; the inner loop uses it for φ̇_d, φ̈_d, θ̇_d, θ̈_d, which come out of the correction block and have
/// no analytic derivatives (errata: "derivatives of the inner-loop references").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levant {
    lipschitz: f64,
    z: [f64; 3],
    started: bool,
}

impl Levant {
    /// A differentiator for signals with |f⃛| ≤ `lipschitz`.
    pub fn new(lipschitz: f64) -> Self {
        Levant { lipschitz, z: [0.0; 3], started: false }
    }

    /// Forgets the signal.
    pub fn reset(&mut self) {
        self.z = [0.0; 3];
        self.started = false;
    }

    /// Feeds one sample `f` taken `dt` seconds after the previous one; returns the estimates (f, ḟ, f̈) after the
    /// update, i.e. one step ahead (for a sine at 1 kHz: errors about 1e-3, 1.5e-3, 6e-3 of unit amplitude).
    pub fn update(&mut self, f: f64, dt: f64) -> [f64; 3] {
        if !self.started {
            self.z = [f, 0.0, 0.0];
            self.started = true;
            return self.z;
        }
        let l = self.lipschitz;
        let [z0, z1, z2] = self.z;
        let e0 = z0 - f;
        let v0 = -3.0 * l.cbrt() * e0.abs().powf(2.0 / 3.0) * e0.signum() + z1;
        let e1 = z1 - v0;
        let v1 = -1.5 * l.sqrt() * e1.abs().sqrt() * e1.signum() + z2;
        let e2 = z2 - v1;
        let dz2 = -1.1 * l * sign(e2);
        self.z = [z0 + dt * v0, z1 + dt * v1, z2 + dt * dz2];
        self.z
    }
}

/// The gains (λ₀, λ₁, λ₂) of the non-recursive second-order differentiator: Levant's recursive 2, 1.5, 1.1 written
/// non-recursively (λ₁ = 1.5 √2). The implicit step stays exact on |f⃛| ≤ L only if λ₂ > 1.
const RED2_GAINS: [f64; 3] = [2.0, 2.12, 1.1];

/// Levant's second-order robust exact differentiator in its non-recursive form,
///
/// ```text
/// ż₀ = −λ₀ L^⅓ ⌈σ⌋^⅔ + z₁,  ż₁ = −λ₁ L^⅔ ⌈σ⌋^⅓ + z₂,  ż₂ = −λ₂ L sign(σ),  σ = z₀ − f,
/// ```
///
/// discretised by implicit (backward) Euler, σ taken at the new sample. With the prediction residual
/// b = f_k − (z₀ + h z₁ + h² z₂) and B = |b| / (L h³):
///
/// - B ≤ λ₂: σ = 0 (the set-valued sign takes the value that makes it so), z₂ += b/h², z₁ += h z₂, z₀ += h z₁;
///   then z₀ = f_k exactly and (z₁, z₂) are backward differences of the samples;
/// - otherwise σ = −sign(b) L h³ r³ with r > 0 the root of r³ + λ₀ r² + λ₁ r + λ₂ − B = 0 (Newton from B^⅓, which
///   decreases monotonically onto it), and z₂ += λ₂ L h sign b, z₁ += h z₂ + λ₁ L h² r sign b,
///   z₀ += h z₁ + λ₀ L h³ r² sign b.
///
/// The outputs are Seeber's proper linear combinations of the states (arXiv:2404.02770): ŷ₀ = z₀,
/// ŷ₁ = z₁ + (h/2) z₂, ŷ₂ = z₂. The raw z₁ lags ḟ by (h/2) f̈, a bias that is unbounded over |f⃛| ≤ L; the
/// combination is exact for polynomials of degree 2 and leaves |ŷ₁ − ḟ| ≤ L h²/3, |ŷ₂ − f̈| ≤ L h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImplicitRed {
    lipschitz: f64,
    z: [f64; 3],
    started: bool,
}

impl ImplicitRed {
    /// A differentiator for signals with |f⃛| ≤ `lipschitz`.
    pub fn new(lipschitz: f64) -> Self {
        ImplicitRed { lipschitz, z: [0.0; 3], started: false }
    }

    /// Forgets the signal.
    pub fn reset(&mut self) {
        self.z = [0.0; 3];
        self.started = false;
    }

    /// Feeds one sample `f` taken `dt` seconds after the previous one; returns (ŷ₀, ŷ₁, ŷ₂).
    pub fn update(&mut self, f: f64, dt: f64) -> [f64; 3] {
        if !self.started || dt.is_nan() || dt <= 0.0 {
            if !self.started {
                self.z = [f, 0.0, 0.0];
                self.started = true;
            }
            return self.outputs(dt.max(0.0));
        }
        let (l, h) = (self.lipschitz, dt);
        let [l0, l1, l2] = RED2_GAINS;
        let [z0, z1, z2] = self.z;
        let b = f - (z0 + h * z1 + h * h * z2);
        let lh3 = l * h * h * h;
        let big_b = b.abs() / lh3;
        if big_b <= l2 || !big_b.is_finite() {
            let n2 = z2 + b / (h * h);
            let n1 = z1 + h * n2;
            let n0 = z0 + h * n1;
            self.z = [n0, n1, n2];
        } else {
            let r = red2_root(big_b);
            let sb = sign(b);
            let n2 = z2 + l2 * l * h * sb;
            let n1 = z1 + h * n2 + l1 * l * h * h * r * sb;
            let n0 = z0 + h * n1 + l0 * lh3 * r * r * sb;
            self.z = [n0, n1, n2];
        }
        self.outputs(h)
    }

    fn outputs(&self, h: f64) -> [f64; 3] {
        let [z0, z1, z2] = self.z;
        [z0, z1 + 0.5 * h * z2, z2]
    }
}

/// A critically damped second-order low-pass, H(s) = ω² / (s + ω)², whose states are the filtered signal x₁ and its
/// rate x₂:
///
/// ```text
/// ẋ₁ = x₂,  ẋ₂ = ω² (f − x₁) − 2ω x₂,
/// ```
///
/// the second-order command filter of command-filtered backstepping (Farrell, Polycarpou, Sharma and Dong,
/// "Command Filtered Backstepping", IEEE Trans. Automatic Control 54(6), 2009), with damping 1 so that it does not
/// overshoot. It is discretised by implicit (backward) Euler, stable at any ω h:
/// x₂ ← (x₂ + h ω² (f − x₁)) / (1 + 2ωh + ω²h²), x₁ ← x₁ + h x₂; the outputs are (x₁, x₂, ω² (f − x₁) − 2ω x₂),
/// the last being (x₂ − x₂ previous)/h exactly.
///
/// Unlike [`Levant`] and [`ImplicitRed`] it is not exact: at low frequencies x₁ lags f by 2/ω seconds, and a ramp
/// leaves x₁ behind by 2/ω times its slope with x₂ equal to the slope. In exchange its value is a low-pass of the
/// signal, which a controller can fly as its reference ([`Differentiator::filters`]), and white noise of σ per
/// sample h reaches the rate with the RMS σ √(h ω³/4) (4 σ at 40 rad/s and 1 kHz, a fifth of the implicit exact
/// differentiator's at L = 200); the acceleration takes the sample through with gain ω².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandFilter {
    omega: f64,
    z: [f64; 2],
    started: bool,
}

impl CommandFilter {
    /// A filter of natural frequency (bandwidth) `omega` (rad/s).
    pub fn new(omega: f64) -> Self {
        CommandFilter { omega, z: [0.0; 2], started: false }
    }

    /// Forgets the signal.
    pub fn reset(&mut self) {
        self.z = [0.0; 2];
        self.started = false;
    }

    /// Feeds one sample `f` taken `dt` seconds after the previous one; returns (x₁, x₂, ẋ₂). The first sample
    /// starts the filter at rest on it.
    pub fn update(&mut self, f: f64, dt: f64) -> [f64; 3] {
        let w = self.omega;
        if !self.started {
            self.z = [f, 0.0];
            self.started = true;
        }
        let [x1, x2] = self.z;
        if dt.is_nan() || dt <= 0.0 {
            return [x1, x2, w * w * (f - x1) - 2.0 * w * x2];
        }
        let n2 = (x2 + dt * w * w * (f - x1)) / (1.0 + 2.0 * w * dt + w * w * dt * dt);
        let n1 = x1 + dt * n2;
        self.z = [n1, n2];
        [n1, n2, w * w * (f - n1) - 2.0 * w * n2]
    }
}

/// The positive root of p(r) = r³ + λ₀ r² + λ₁ r + λ₂ − B for B > λ₂. p is increasing and convex on r ≥ 0 with
/// p(0) < 0 and p(B^⅓) > 0, so Newton's method from B^⅓ decreases monotonically onto the root without overshoot.
fn red2_root(big_b: f64) -> f64 {
    let [l0, l1, l2] = RED2_GAINS;
    let mut r = big_b.cbrt();
    for _ in 0..60 {
        let p = ((r + l0) * r + l1) * r + l2 - big_b;
        let dp = (3.0 * r + 2.0 * l0) * r + l1;
        let step = p / dp;
        r -= step;
        if step.abs() <= 1e-14 * r.abs() {
            break;
        }
    }
    r.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differentiator_recovers_derivatives_of_a_sine() {
        let dt = 1e-3;
        let mut d = Levant::new(2.0);
        let mut worst = [0.0f64; 3];
        for k in 0..20_000 {
            let t = k as f64 * dt;
            let est = d.update(t.sin(), dt);
            if t > 5.0 {
                worst[0] = worst[0].max((est[0] - t.sin()).abs());
                worst[1] = worst[1].max((est[1] - t.cos()).abs());
                worst[2] = worst[2].max((est[2] + t.sin()).abs());
            }
        }
        assert!(worst[0] < 2e-3 && worst[1] < 5e-3 && worst[2] < 2e-2, "{worst:?}");
    }

    /// On a cubic, f⃛ ≡ L: once exact, the proper outputs carry exactly the errors of the bound, −L h²/3 and −L h.
    #[test]
    fn implicit_differentiator_meets_its_bound_exactly_on_a_cubic() {
        let (l, h) = (50.0, 0.01);
        let f = |t: f64| l * t * t * t / 6.0 + 0.3 * t * t - t + 2.0;
        let df = |t: f64| l * t * t / 2.0 + 0.6 * t - 1.0;
        let ddf = |t: f64| l * t + 0.6;
        let mut d = ImplicitRed::new(l);
        let mut last = [0.0; 3];
        for k in 0..2000 {
            let t = k as f64 * h;
            last = d.update(f(t), h);
            if k == 1999 {
                let e1 = last[1] - df(t);
                let e2 = last[2] - ddf(t);
                // The backward differences of a cubic, in closed form; rounding grows with f (≈ 6.7e4 here).
                assert!((e1 + l * h * h / 3.0).abs() < 1e-6 * (1.0 + df(t).abs()), "ḟ error {e1}");
                assert!((e2 + l * h).abs() < 1e-6 * (1.0 + ddf(t).abs()), "f̈ error {e2}");
                assert_eq!(last[0], f(t), "z₀ is the sample itself once exact");
            }
        }
        assert!(last.iter().all(|v| v.is_finite()));
    }

    /// On a sine with |f⃛| ≤ L, after convergence: |ŷ₁ − ḟ| ≤ L h²/3 and |ŷ₂ − f̈| ≤ L h (1 % margin for rounding),
    /// far inside the explicit form's errors, and no ripple: the total variation of ŷ₂ is that of f̈ itself (explicit
    /// Euler's is 1.7 times it).
    #[test]
    fn implicit_differentiator_recovers_derivatives_of_a_sine_within_the_bound() {
        let (a, w, h) = (0.5, 4.0, 1e-3);
        let l = a * w * w * w;
        let mut d = ImplicitRed::new(l);
        let mut e = Levant::new(l);
        let (mut worst, mut worst_explicit) = ([0.0f64; 2], [0.0f64; 2]);
        let (mut tv, mut tv_true, mut tv_explicit, mut prev) = (0.0, 0.0, 0.0, None::<(f64, f64, f64)>);
        for k in 0..20_000 {
            let t = k as f64 * h;
            let y = d.update(a * (w * t).sin(), h);
            let x = e.update(a * (w * t).sin(), h);
            let (df, ddf) = (a * w * (w * t).cos(), -a * w * w * (w * t).sin());
            if t > 5.0 {
                worst[0] = worst[0].max((y[1] - df).abs());
                worst[1] = worst[1].max((y[2] - ddf).abs());
                worst_explicit[0] = worst_explicit[0].max((x[1] - df).abs());
                worst_explicit[1] = worst_explicit[1].max((x[2] - ddf).abs());
                if let Some((p, q, r)) = prev {
                    tv += (y[2] - p).abs();
                    tv_true += (ddf - q).abs();
                    tv_explicit += (x[2] - r).abs();
                }
                prev = Some((y[2], ddf, x[2]));
            }
        }
        assert!(worst[0] <= 1.01 * l * h * h / 3.0, "ḟ error {} > L h²/3 = {}", worst[0], l * h * h / 3.0);
        assert!(worst[1] <= 1.01 * l * h, "f̈ error {} > L h = {}", worst[1], l * h);
        // Explicit Euler: ḟ two orders of magnitude worse, f̈ more than twice as bad, and a ripple far above the signal.
        assert!(worst_explicit[0] > 100.0 * worst[0], "explicit {worst_explicit:?} vs implicit {worst:?}");
        assert!(worst_explicit[1] > 2.0 * worst[1], "explicit {worst_explicit:?} vs implicit {worst:?}");
        assert!((tv / tv_true - 1.0).abs() < 0.01, "implicit TV {tv} vs the signal's {tv_true}");
        assert!(tv_explicit > 1.5 * tv_true, "explicit TV {tv_explicit} vs the signal's {tv_true}");
    }

    /// From a wrong start (a step in the signal), the implicit differentiator converges in finite time to z₀ = f.
    #[test]
    fn implicit_differentiator_converges_after_a_step() {
        let (l, h) = (20.0, 1e-3);
        let mut d = ImplicitRed::new(l);
        d.update(0.0, h);
        let mut exact_from = None;
        for k in 1..20_000 {
            let t = k as f64 * h;
            let f = 0.2 + 0.1 * t;
            let y = d.update(f, h);
            if exact_from.is_none() && y[0] == f && (y[1] - 0.1).abs() < 1e-9 {
                exact_from = Some(t);
            }
            assert!(y.iter().all(|v| v.is_finite()));
        }
        assert!(exact_from.is_some_and(|t| t < 5.0), "never exact: {exact_from:?}");
    }

    /// On a ramp the filter's rate is the slope exactly and its value lags by 2/ω times it, the backward-Euler
    /// step included; on a sine at ω it passes half the amplitude (|H(jω)| = ω²/|jω + ω|² = ½).
    #[test]
    fn command_filter_lags_a_ramp_by_two_over_omega_and_halves_a_sine_at_its_bandwidth() {
        let (w, h) = (40.0, 1e-3);
        let mut d = CommandFilter::new(w);
        let ramp = |t: f64| 0.3 - 0.8 * t;
        let mut last = [0.0; 3];
        for k in 0..5_000 {
            last = d.update(ramp(k as f64 * h), h);
        }
        let t = 4_999.0 * h;
        assert!((last[1] + 0.8).abs() < 1e-9, "rate {} against the slope −0.8", last[1]);
        assert!((ramp(t) - last[0] - 2.0 * -0.8 / w).abs() < 1e-9, "lag {} against 2/ω·slope", ramp(t) - last[0]);
        assert!(last[2].abs() < 1e-6, "acceleration {} on a ramp", last[2]);

        let mut d = CommandFilter::new(w);
        let (mut peak, mut rate_peak) = (0.0f64, 0.0f64);
        for k in 0..20_000 {
            let t = k as f64 * h;
            let y = d.update((w * t).sin(), h);
            if t > 2.0 {
                peak = peak.max(y[0].abs());
                rate_peak = rate_peak.max(y[1].abs());
            }
        }
        // Backward Euler at ωh = 0.04 damps a little more than the continuous filter.
        assert!((peak - 0.5).abs() < 0.03, "gain {peak} at ω, not ½");
        assert!((rate_peak / w - 0.5).abs() < 0.03, "rate gain {} at ω, not ½", rate_peak / w);
    }

    /// White noise of σ per sample: the filter's rate has the RMS σ √(h ω³ / 4) of its continuous form, a fifth of
    /// the implicit robust exact differentiator's at L = 200 (whose accuracy under noise goes as L^⅓ ε^⅔). Its
    /// acceleration, ω² (f − x₁) − 2ω x₂, takes the sample through with gain ω²: ω² σ, more than the exact one's.
    #[test]
    fn command_filter_bounds_the_noise_on_the_rate() {
        let (w, h, sigma) = (40.0, 1e-3, 1e-3);
        let mut rng = crate::world::rng(7);
        let (mut lin, mut red) = (CommandFilter::new(w), ImplicitRed::new(200.0));
        let (mut rate, mut acc, mut n) = ([0.0; 2], [0.0; 2], 0.0);
        for k in 0..200_000 {
            let f = sigma * crate::world::normal(&mut rng);
            let (a, b) = (lin.update(f, h), red.update(f, h));
            if k > 10_000 {
                rate = [rate[0] + a[1] * a[1], rate[1] + b[1] * b[1]];
                acc = [acc[0] + a[2] * a[2], acc[1] + b[2] * b[2]];
                n += 1.0;
            }
        }
        let [rate_lin, rate_red] = rate.map(|v| (v / n).sqrt());
        let [acc_lin, acc_red] = acc.map(|v| (v / n).sqrt());
        let predicted = sigma * (h * w * w * w / 4.0).sqrt();
        assert!((rate_lin / predicted - 1.0).abs() < 0.1, "rate RMS {rate_lin} against σ √(hω³/4) = {predicted}");
        assert!(
            rate_red > 4.0 * rate_lin,
            "the exact differentiator's rate {rate_red} against the filter's {rate_lin}"
        );
        assert!((acc_lin / (w * w * sigma) - 1.0).abs() < 0.1, "acceleration RMS {acc_lin} against ω² σ");
        assert!(acc_red < acc_lin, "the exact differentiator's acceleration {acc_red} against the filter's {acc_lin}");
    }

    /// A new bandwidth keeps the filter's state; a new kind starts afresh; the linear kind says it filters.
    #[test]
    fn command_filter_retunes_in_place() {
        let mut d = Differentiator::new(DifferentiatorKind::Linear, 200.0, 40.0);
        assert!(d.filters() && !Differentiator::new(DifferentiatorKind::Implicit, 200.0, 40.0).filters());
        for k in 0..100 {
            d.update(0.01 * k as f64, 1e-3);
        }
        let before = d;
        d.retune(DifferentiatorKind::Linear, 200.0, 20.0);
        match (before, d) {
            (Differentiator::Linear(a), Differentiator::Linear(b)) => assert!(a.z == b.z && b.omega == 20.0),
            other => panic!("{other:?}"),
        }
        d.retune(DifferentiatorKind::Implicit, 200.0, 20.0);
        assert!(matches!(d, Differentiator::Implicit(_)));
    }
}
