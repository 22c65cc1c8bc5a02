//! Controller gains, as they are written in an airframe file's `[gains.*]` tables. Each gain documents its unit;
//! `validate` checks each value once, at load time.

use serde::{Deserialize, Serialize};

use super::common::{GainError, Limits};
use super::differentiator::{DEFAULT_BANDWIDTH_RAD_S, DifferentiatorKind};

mod ast;
mod defaults;

pub use ast::{AstSmcGains, AxisAst};

impl From<crate::error::SpecError> for GainError {
    fn from(e: crate::error::SpecError) -> Self {
        GainError::new(e.key, e.expected)
    }
}

impl From<GainError> for crate::error::SpecError {
    fn from(e: GainError) -> Self {
        crate::error::SpecError::new(e.key, e.expected)
    }
}

/// Every controller's gains for one airframe, and the limits they share. Each table may be left out of an airframe
/// file; it then has its default, the gains `sitl/x500.toml` carries (see each type's `Default`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Limits shared by all controllers.
    #[serde(default)]
    pub limits: Limits,
    /// The paper's super-twisting controller.
    #[serde(default)]
    pub st_smc: StSmcGains,
    /// Classical sliding mode.
    #[serde(default)]
    pub smc: SmcGains,
    /// Interval type-2 fuzzy PD.
    #[serde(default)]
    pub it2_fuzzy: FuzzyGains,
    /// PX4-style cascaded PID.
    #[serde(default)]
    pub pid: PidGains,
    /// The adaptive-gain super-twisting controller.
    #[serde(default)]
    pub ast_smc: AstSmcGains,
}

/// Super-twisting gains for one axis. The surface is s = ė + λe (eqs. (18)–(19)); the switching part, normalised by
/// the input gain g of that axis (so Γ_min = Γ_max = 1 in eq. (17)), is
/// `U_st·g = c₁|s|^½ sign(s) + W`, `Ẇ = c₂ sign(s)` (signs per the errata, for e = x_d − x).
///
/// Units for a position axis (angle axes: replace m by rad): λ 1/s; s m/s; c₁ m^½/s^{3/2}; c₂, C m/s³; W, w_max m/s².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSt {
    /// Surface slope λ (1/s).
    pub lambda: f64,
    /// Proportional super-twisting gain c₁.
    pub c1: f64,
    /// Integral super-twisting gain c₂.
    pub c2: f64,
    /// The bound C on the derivative of the perturbation in ṡ this axis was designed for (eq. (16)); the gains must
    /// satisfy eq. (17) for it: c₂ > C and c₁² ≥ 4C (c₂ + C) / (c₂ − C).
    pub perturbation_bound: f64,
    /// Anti-windup: |W| never exceeds this (units of ṡ).
    pub w_max: f64,
    /// The implicit law's design period T (s): its linear band |s| ≤ c₂T² has bandwidth 1/T (see
    /// [`SuperTwist`](super::SuperTwist)). 0 (the default) or anything shorter than the control period means the
    /// control period, which is the law of Seeber & Andritsch as published.
    #[serde(default)]
    pub period_s: f64,
}

impl AxisSt {
    fn validate(&self, key: &str, discretization: Discretization) -> Result<(), GainError> {
        positive(&format!("{key}.lambda"), self.lambda)?;
        positive(&format!("{key}.c1"), self.c1)?;
        positive(&format!("{key}.c2"), self.c2)?;
        positive(&format!("{key}.perturbation_bound"), self.perturbation_bound)?;
        positive(&format!("{key}.w_max"), self.w_max)?;
        non_negative(&format!("{key}.period_s"), self.period_s)?;
        let c = self.perturbation_bound;
        match discretization {
            // Levant's condition for the continuous law, which explicit Euler approximates (eq. (17)).
            Discretization::Explicit => {
                if self.c2 <= c {
                    return Err(GainError::new(
                        format!("{key}.c2"),
                        format!("c2 > perturbation_bound = {c} (eq. 17), found {}", self.c2),
                    ));
                }
                let c1_min = (4.0 * c * (self.c2 + c) / (self.c2 - c)).sqrt();
                if self.c1 < c1_min {
                    return Err(GainError::new(
                        format!("{key}.c1"),
                        format!("c1 >= {c1_min:.4} for C = {c}, c2 = {} (eq. 17), found {}", self.c2, self.c1),
                    ));
                }
            }
            // The implicit law's conditions, Seeber & Andritsch eq. (15): c₂ > C and c₁ > √(c₂ + C).
            Discretization::Implicit => {
                if self.c2 <= c {
                    return Err(GainError::new(
                        format!("{key}.c2"),
                        format!(
                            "c2 > perturbation_bound = {c} (implicit law, eq. 15 of Seeber & Andritsch), found {}",
                            self.c2
                        ),
                    ));
                }
                let c1_min = (self.c2 + c).sqrt();
                if self.c1 <= c1_min {
                    return Err(GainError::new(
                        format!("{key}.c1"),
                        format!(
                            "c1 > {c1_min:.4} = sqrt(c2 + C) for C = {c}, c2 = {} (implicit law, eq. 15 of Seeber & Andritsch), found {}",
                            self.c2, self.c1
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The super-twisting controller's gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StSmcGains {
    /// Outer loop, x.
    pub x: AxisSt,
    /// Outer loop, y.
    pub y: AxisSt,
    /// Inner loop, altitude z.
    pub z: AxisSt,
    /// Inner loop, roll φ.
    pub roll: AxisSt,
    /// Inner loop, pitch θ.
    pub pitch: AxisSt,
    /// Inner loop, yaw ψ.
    pub yaw: AxisSt,
    /// Bound on the third derivative of φ_d, θ_d for the differentiator (rad/s³).
    pub differentiator_lipschitz: f64,
    /// Which differentiator gives φ̇_d, φ̈_d, θ̇_d, θ̈_d (default "implicit").
    #[serde(default)]
    pub differentiator: DifferentiatorKind,
    /// Bandwidth of the `"linear"` differentiator (rad/s; default 30, the x500's): its natural frequency ω, at
    /// which it passes half of the signal. The robust exact differentiators ignore it.
    #[serde(default = "default_bandwidth")]
    pub differentiator_bandwidth_rad_s: f64,
    /// How the super-twisting law is sampled (default "implicit").
    #[serde(default)]
    pub discretization: Discretization,
}

/// Classical sliding-mode gains for one axis: `U = U_eq + (k/g) sign(s)` on s = ė + λe, or with a boundary layer
/// φ > 0 `U = U_eq + (k/g) sat(s/φ)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcAxis {
    /// Surface slope λ (1/s).
    pub lambda: f64,
    /// Switching gain k, in units of ṡ (m/s² or rad/s²): it must exceed the perturbation in ṡ.
    pub k: f64,
    /// Boundary layer φ, in units of s (m/s or rad/s; default 0: the hard sign the paper compares against).
    #[serde(default)]
    pub boundary: f64,
}

/// The classical sliding-mode controller's gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcGains {
    /// Outer loop, x.
    pub x: SmcAxis,
    /// Outer loop, y.
    pub y: SmcAxis,
    /// Inner loop, z.
    pub z: SmcAxis,
    /// Inner loop, roll.
    pub roll: SmcAxis,
    /// Inner loop, pitch.
    pub pitch: SmcAxis,
    /// Inner loop, yaw.
    pub yaw: SmcAxis,
    /// Bound on the third derivative of φ_d, θ_d for the differentiator (rad/s³).
    pub differentiator_lipschitz: f64,
    /// Which differentiator gives φ̇_d, φ̈_d, θ̇_d, θ̈_d (default "explicit": classical SMC flies the four paper
    /// scenarios and the x500 helix better with Levant's explicit form than with the implicit one).
    #[serde(default = "explicit_differentiator")]
    pub differentiator: DifferentiatorKind,
    /// Bandwidth of the `"linear"` differentiator (rad/s; default 30, the x500's): its natural frequency ω, at
    /// which it passes half of the signal. The robust exact differentiators ignore it.
    #[serde(default = "default_bandwidth")]
    pub differentiator_bandwidth_rad_s: f64,
}

fn explicit_differentiator() -> DifferentiatorKind {
    DifferentiatorKind::Explicit
}

pub(crate) fn default_bandwidth() -> f64 {
    DEFAULT_BANDWIDTH_RAD_S
}

/// Interval type-2 fuzzy PD gains for one axis. The normalised inputs are `clamp(k_e·e)` and `clamp(k_de·ė)` in
/// [−1, 1]; the type-reduced, defuzzified output in [−1, 1] is scaled by `k_u` into an acceleration command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzyAxis {
    /// Error scaling (1/m or 1/rad).
    pub k_e: f64,
    /// Error-rate scaling (s/m or s/rad).
    pub k_de: f64,
    /// Output scaling (m/s² or rad/s²).
    pub k_u: f64,
}

/// The interval type-2 fuzzy controller's gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzyGains {
    /// Outer loop, x.
    pub x: FuzzyAxis,
    /// Outer loop, y.
    pub y: FuzzyAxis,
    /// Inner loop, z.
    pub z: FuzzyAxis,
    /// Inner loop, roll.
    pub roll: FuzzyAxis,
    /// Inner loop, pitch.
    pub pitch: FuzzyAxis,
    /// Inner loop, yaw.
    pub yaw: FuzzyAxis,
    /// Footprint of uncertainty: how much narrower than the upper membership function the lower one is, as a
    /// fraction of the upper one's half-width, in [0, 1) (dimensionless). 0 makes the controller type-1.
    pub footprint: f64,
    /// Height of the lower membership functions, in (0, 1] (dimensionless).
    pub lower_height: f64,
    /// Bound on the third derivative of φ_d, θ_d for the differentiators that give φ̇_d, θ̇_d (rad/s³).
    pub differentiator_lipschitz: f64,
    /// Which differentiator gives φ̇_d, θ̇_d (default "explicit": the fuzzy PD flies as well with either, and its
    /// gains were tuned with this one).
    #[serde(default = "explicit_differentiator")]
    pub differentiator: DifferentiatorKind,
    /// Bandwidth of the `"linear"` differentiator (rad/s; default 30, the x500's): its natural frequency ω, at
    /// which it passes half of the signal. The robust exact differentiators ignore it.
    #[serde(default = "default_bandwidth")]
    pub differentiator_bandwidth_rad_s: f64,
}

/// PID gains for one axis of a cascade stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidAxis {
    /// Proportional gain.
    pub p: f64,
    /// Integral gain.
    pub i: f64,
    /// Derivative gain.
    pub d: f64,
    /// Anti-windup: the integral term's output never exceeds this in magnitude.
    pub i_max: f64,
}

/// PX4's cascade: position P (1/s) → velocity PID (output m/s², PX4's MPC_*_VEL_*_ACC) → attitude P (1/s) → rate
/// PID (output rad/s², multiplied by the inertia into a torque).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// Horizontal position gain (1/s), PX4 MPC_XY_P.
    pub xy_p: f64,
    /// Vertical position gain (1/s), PX4 MPC_Z_P.
    pub z_p: f64,
    /// Horizontal velocity PID, PX4 MPC_XY_VEL_{P,I,D}_ACC: p 1/s, i 1/s², d dimensionless.
    pub xy_vel: PidAxis,
    /// Vertical velocity PID, PX4 MPC_Z_VEL_{P,I,D}_ACC.
    pub z_vel: PidAxis,
    /// Largest horizontal velocity setpoint (m/s), PX4 MPC_XY_VEL_MAX.
    pub xy_vel_max: f64,
    /// Largest vertical velocity setpoint (m/s).
    pub z_vel_max: f64,
    /// Roll and pitch attitude gain (1/s), PX4 MC_ROLL_P / MC_PITCH_P.
    pub attitude_p: f64,
    /// Yaw attitude gain (1/s), PX4 MC_YAW_P.
    pub yaw_p: f64,
    /// Roll and pitch rate PID: p 1/s, i 1/s², d dimensionless; output angular acceleration (rad/s²).
    pub rate: PidAxis,
    /// Yaw rate PID.
    pub yaw_rate: PidAxis,
    /// Largest roll/pitch rate setpoint (rad/s).
    pub rate_max: f64,
}

impl StSmcGains {
    /// Checks every value (eq. (17), or the implicit law's conditions, on every axis); the key is relative to
    /// `[gains.st_smc]`.
    pub fn validate(&self) -> Result<(), GainError> {
        let st = self;
        for (name, a) in
            [("x", &st.x), ("y", &st.y), ("z", &st.z), ("roll", &st.roll), ("pitch", &st.pitch), ("yaw", &st.yaw)]
        {
            a.validate(name, st.discretization)?;
        }
        positive("differentiator_lipschitz", st.differentiator_lipschitz)?;
        positive("differentiator_bandwidth_rad_s", st.differentiator_bandwidth_rad_s)
    }
}

impl SmcGains {
    /// Checks every value; the key is relative to `[gains.smc]`.
    pub fn validate(&self) -> Result<(), GainError> {
        let sm = self;
        for (name, a) in
            [("x", &sm.x), ("y", &sm.y), ("z", &sm.z), ("roll", &sm.roll), ("pitch", &sm.pitch), ("yaw", &sm.yaw)]
        {
            positive(&format!("{name}.lambda"), a.lambda)?;
            positive(&format!("{name}.k"), a.k)?;
            non_negative(&format!("{name}.boundary"), a.boundary)?;
        }
        positive("differentiator_lipschitz", sm.differentiator_lipschitz)?;
        positive("differentiator_bandwidth_rad_s", sm.differentiator_bandwidth_rad_s)
    }
}

impl FuzzyGains {
    /// Checks every value; the key is relative to `[gains.it2_fuzzy]`.
    pub fn validate(&self) -> Result<(), GainError> {
        let fz = self;
        for (name, a) in
            [("x", &fz.x), ("y", &fz.y), ("z", &fz.z), ("roll", &fz.roll), ("pitch", &fz.pitch), ("yaw", &fz.yaw)]
        {
            positive(&format!("{name}.k_e"), a.k_e)?;
            positive(&format!("{name}.k_de"), a.k_de)?;
            positive(&format!("{name}.k_u"), a.k_u)?;
        }
        positive("differentiator_lipschitz", fz.differentiator_lipschitz)?;
        positive("differentiator_bandwidth_rad_s", fz.differentiator_bandwidth_rad_s)?;
        if !(fz.footprint.is_finite() && (0.0..1.0).contains(&fz.footprint)) {
            return Err(GainError::new("footprint", format!("a number in [0, 1), found {}", fz.footprint)));
        }
        if !(fz.lower_height.is_finite() && fz.lower_height > 0.0 && fz.lower_height <= 1.0) {
            return Err(GainError::new("lower_height", format!("a number in (0, 1], found {}", fz.lower_height)));
        }
        Ok(())
    }
}

impl PidGains {
    /// Checks every value; the key is relative to `[gains.pid]`.
    pub fn validate(&self) -> Result<(), GainError> {
        let p = self;
        positive("xy_p", p.xy_p)?;
        positive("z_p", p.z_p)?;
        for (name, a) in [("xy_vel", &p.xy_vel), ("z_vel", &p.z_vel), ("rate", &p.rate), ("yaw_rate", &p.yaw_rate)] {
            positive(&format!("{name}.p"), a.p)?;
            non_negative(&format!("{name}.i"), a.i)?;
            non_negative(&format!("{name}.d"), a.d)?;
            non_negative(&format!("{name}.i_max"), a.i_max)?;
        }
        positive("xy_vel_max", p.xy_vel_max)?;
        positive("z_vel_max", p.z_vel_max)?;
        positive("attitude_p", p.attitude_p)?;
        positive("yaw_p", p.yaw_p)?;
        positive("rate_max", p.rate_max)
    }
}

fn positive(key: &str, v: f64) -> Result<(), GainError> {
    crate::error::positive(key, v).map_err(GainError::from)
}

fn non_negative(key: &str, v: f64) -> Result<(), GainError> {
    crate::error::non_negative(key, v).map_err(GainError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(c1: f64, c2: f64, c: f64) -> AxisSt {
        AxisSt { lambda: 1.0, c1, c2, perturbation_bound: c, w_max: 10.0, period_s: 0.0 }
    }

    #[test]
    fn eq17_thresholds_match_the_errata() {
        // c₂ = 1.1C needs c₁ ≥ 9.17√C; 1.5C → 4.47√C; 2C → 3.46√C; 3C → 2.83√C.
        for (ratio, c1_min) in [(1.1, 9.17), (1.5, 4.47), (2.0, 3.46), (3.0, 2.83)] {
            let c: f64 = 4.0;
            assert!(axis(c1_min * 1.01 * c.sqrt(), ratio * c, c).validate("a", Discretization::Explicit).is_ok());
            assert!(axis(c1_min * 0.99 * c.sqrt(), ratio * c, c).validate("a", Discretization::Explicit).is_err());
        }
        // The popular 1.5√C / 1.1C choice does not satisfy it.
        let err = axis(1.5 * 2.0, 1.1 * 4.0, 4.0).validate("st_smc.yaw", Discretization::Explicit).unwrap_err();
        assert_eq!(err.key, "st_smc.yaw.c1");
    }

    #[test]
    fn the_implicit_law_has_the_weaker_conditions_of_its_own_paper() {
        // Seeber & Andritsch (15): c₂ > C, c₁ > √(c₂ + C); for c₂ = 1.1C that is c₁ > 1.449√C, so 1.5√C / 1.1C passes.
        let c: f64 = 4.0;
        assert!(axis(1.5 * 2.0, 1.1 * c, c).validate("a", Discretization::Implicit).is_ok());
        assert!(axis(1.44 * 2.0, 1.1 * c, c).validate("a", Discretization::Implicit).is_err());
        let err = axis(3.0, 0.9 * c, c).validate("st_smc.roll", Discretization::Implicit).unwrap_err();
        assert_eq!(err.key, "st_smc.roll.c2");
        let mut neg = axis(3.0, 1.1 * c, c);
        neg.period_s = -1.0;
        assert_eq!(neg.validate("st_smc.x", Discretization::Implicit).unwrap_err().key, "st_smc.x.period_s");
    }
}

/// How the super-twisting law is turned into a sampled-data controller (`discretization` in `[gains.st_smc]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Discretization {
    /// Explicit Euler: `v_k = c₁|s_k|^½ sign(s_k) + W_k`, `W_{k+1} = W_k + h c₂ sign(s_k)`, with conditional
    /// integration and the clamp |W| ≤ w_max against windup. Near s = 0 the input jumps by about 2 c₁ √(c₂) h every
    /// tick: numerical chattering.
    Explicit,
    /// The proper implicit discretisation of Seeber & Andritsch ([`SuperTwist`](super::SuperTwist)), conditioned for saturation.
    #[default]
    Implicit,
}
