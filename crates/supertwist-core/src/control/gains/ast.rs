//! The adaptive super-twisting controller's gains (`[gains.ast_smc]`), see
//! [`AdaptiveTwist`](crate::control::AdaptiveTwist) for the law they parametrise.

use serde::{Deserialize, Serialize};

use super::{GainError, non_negative, positive};
use crate::control::differentiator::DifferentiatorKind;

/// Adaptive super-twisting gains for one axis, on the surface s = ė + λe of the ST-SMC (eqs. (18)–(19)), the
/// switching part normalised by the axis's input gain as in [`AxisSt`](super::AxisSt).
///
/// Units for a position axis (angle axes: replace m by rad): λ 1/s; s, μ m/s; α m^½/s^{3/2}; β m/s³; W, w_max
/// m/s²; ω₁, η m^½/s^{5/2} (a rate of α).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisAst {
    /// Surface slope λ (1/s).
    pub lambda: f64,
    /// The gain α the axis starts from (the ST-SMC's c₁ of the same axis in the shipped files).
    pub c1: f64,
    /// The gain β it starts from (the ST-SMC's c₂); β = 2εα throughout, with ε = c2 / (2 c1).
    pub c2: f64,
    /// Anti-windup: |W| never exceeds this (units of ṡ).
    pub w_max: f64,
    /// The implicit law's design period T (s), as in [`AxisSt`](super::AxisSt); 0 (the default) means the control
    /// period. It is also the corner 1/T of the high-pass that measures the noise of s.
    #[serde(default)]
    pub period_s: f64,
    /// α_m, the floor of α: below it the paper's law pushes α up at the rate η.
    pub alpha_min: f64,
    /// α_max, the ceiling of α.
    pub alpha_max: f64,
    /// ω₁: α̇ = ω₁ √(γ₁/2) sign(|s| − μ) while α > α_m.
    pub omega1: f64,
    /// η: α̇ = η while α ≤ α_m.
    pub eta: f64,
    /// The smallest μ, the band inside which α shrinks (units of s): what the axis counts as sliding without noise.
    pub mu_min: f64,
}

impl AxisAst {
    fn validate(&self, key: &str) -> Result<(), GainError> {
        for (name, v) in [
            ("lambda", self.lambda),
            ("c1", self.c1),
            ("c2", self.c2),
            ("w_max", self.w_max),
            ("alpha_min", self.alpha_min),
            ("alpha_max", self.alpha_max),
            ("omega1", self.omega1),
            ("eta", self.eta),
            ("mu_min", self.mu_min),
        ] {
            positive(&format!("{key}.{name}"), v)?;
        }
        non_negative(&format!("{key}.period_s"), self.period_s)?;
        if !(self.alpha_min <= self.c1 && self.c1 <= self.alpha_max) {
            return Err(GainError::new(
                format!("{key}.c1"),
                format!("alpha_min <= c1 <= alpha_max = [{}, {}], found {}", self.alpha_min, self.alpha_max, self.c1),
            ));
        }
        // With β = 2εα, α > √β for every α ≥ α_m iff α_m > 2ε = c2/c1: the implicit law's condition c₁ > √(c₂ + C)
        // (Seeber & Andritsch eq. (15)) for C = 0, so that the law is the super-twisting law at every adapted gain.
        let floor = self.c2 / self.c1;
        if self.alpha_min <= floor {
            return Err(GainError::new(
                format!("{key}.alpha_min"),
                format!(
                    "alpha_min > 2 epsilon = c2/c1 = {floor:.4} (alpha > sqrt(beta) at every gain), found {}",
                    self.alpha_min
                ),
            ));
        }
        Ok(())
    }
}

/// The adaptive super-twisting controller's gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AstSmcGains {
    /// Outer loop, x.
    pub x: AxisAst,
    /// Outer loop, y.
    pub y: AxisAst,
    /// Inner loop, altitude z.
    pub z: AxisAst,
    /// Inner loop, roll φ.
    pub roll: AxisAst,
    /// Inner loop, pitch θ.
    pub pitch: AxisAst,
    /// Inner loop, yaw ψ.
    pub yaw: AxisAst,
    /// γ₁ of the adaptation law α̇ = ω₁ √(γ₁/2) sign(|s| − μ) (dimensionless; 2 makes ω₁ the rate itself).
    pub gamma1: f64,
    /// μ = max(mu_min, mu_factor · RMS of the high-pass part of s) (dimensionless).
    pub mu_factor: f64,
    /// The averaging time of that RMS (s).
    pub noise_time_s: f64,
    /// Bound on the third derivative of φ_d, θ_d for the differentiator (rad/s³).
    pub differentiator_lipschitz: f64,
    /// Which differentiator gives φ̇_d, φ̈_d, θ̇_d, θ̈_d (default "implicit").
    #[serde(default)]
    pub differentiator: DifferentiatorKind,
    /// Bandwidth of the `"linear"` differentiator (rad/s; default 30, the x500's): its natural frequency ω, at
    /// which it passes half of the signal. The robust exact differentiators ignore it.
    #[serde(default = "super::default_bandwidth")]
    pub differentiator_bandwidth_rad_s: f64,
}

impl AstSmcGains {
    /// Checks every value; the key is relative to `[gains.ast_smc]`.
    pub fn validate(&self) -> Result<(), GainError> {
        let g = self;
        for (name, a) in
            [("x", &g.x), ("y", &g.y), ("z", &g.z), ("roll", &g.roll), ("pitch", &g.pitch), ("yaw", &g.yaw)]
        {
            a.validate(name)?;
        }
        positive("gamma1", g.gamma1)?;
        positive("mu_factor", g.mu_factor)?;
        positive("noise_time_s", g.noise_time_s)?;
        positive("differentiator_lipschitz", g.differentiator_lipschitz)?;
        positive("differentiator_bandwidth_rad_s", g.differentiator_bandwidth_rad_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_adaptive_gains_name_their_key() {
        let mut g = AstSmcGains::default();
        assert!(g.validate().is_ok());
        g.roll.alpha_min = g.roll.c2 / g.roll.c1;
        assert_eq!(g.validate().unwrap_err().key, "roll.alpha_min");
        let mut g = AstSmcGains::default();
        g.z.c1 = g.z.alpha_max * 1.01;
        assert_eq!(g.validate().unwrap_err().key, "z.c1");
        let mut g = AstSmcGains::default();
        g.yaw.mu_min = 0.0;
        assert_eq!(g.validate().unwrap_err().key, "yaw.mu_min");
        let g = AstSmcGains { mu_factor: f64::NAN, ..AstSmcGains::default() };
        assert_eq!(g.validate().unwrap_err().key, "mu_factor");
    }
}
