//! Pieces every controller shares: limits, the correction block of eq. (8), input saturation and angle wrapping.

use serde::{Deserialize, Serialize};

use crate::model::{Actuators, Airframe, mix, mix_saturated};

/// Limits every controller respects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest tilt of the thrust vector from vertical the outer loop may ask for (degrees).
    pub tilt_max_deg: f64,
    /// The yaw at which the correction block (8) turns the outer loop's (U_x, U_y) into roll and pitch.
    #[serde(default)]
    pub correction_yaw: CorrectionYaw,
    /// The rotational model the sliding-mode inner loops invert.
    #[serde(default)]
    pub attitude_model: AttitudeModel,
    /// PX4's MPC_THR_XY_MARG: the share of the thrust limit kept for horizontal control when the vertical force has
    /// priority ([`vertical_force_kept`]), in [0, 1]. The PID, SMC, ST-SMC and the adaptive ST-SMC fly it.
    #[serde(default = "default_thrust_xy_margin")]
    pub thrust_xy_margin: f64,
}

/// The x500's [`Limits::thrust_xy_margin`], for a `[gains.limits]` table that names none: 0.15, the robustness
/// campaign's choice (`sitl/x500.toml` says how); PX4's default is 0.3.
pub const DEFAULT_THRUST_XY_MARGIN: f64 = 0.15;

fn default_thrust_xy_margin() -> f64 {
    DEFAULT_THRUST_XY_MARGIN
}

/// Vertical priority with a horizontal margin: of the vertical force `fz_n` asked (N), what is kept when the
/// horizontal force `fxy_n` is asked too and the thrust is limited to `thrust_max_n`.
///
/// PX4's position controller (`src/modules/mc_pos_control/PositionControl/PositionControl.cpp`,
/// `PositionControl::_velocityControl`, "Prioritize vertical control while keeping a horizontal margin") sets aside
/// min(|F_xy|, MPC_THR_XY_MARG·T_max) of the thrust for the horizontal and saturates the vertical to what is left,
/// √(T_max² − allocated²); the horizontal then gets whatever the saturated vertical leaves of T_max. Below that
/// bound the vertical force passes unchanged, bit for bit.
#[inline]
pub fn vertical_force_kept(fz_n: f64, fxy_n: f64, thrust_max_n: f64, margin: f64) -> f64 {
    let allocated = fxy_n.min(margin * thrust_max_n);
    let bound = (thrust_max_n * thrust_max_n - allocated * allocated).max(0.0).sqrt();
    if fz_n > bound { bound } else { fz_n }
}

/// The largest |(U_x, U_y)| of eq. (7), the sine of the thrust's tilt, under PX4's vertical priority
/// ([`vertical_force_kept`]): tilted by α with the thrust at most T_max, the vertical force T cos α can be the
/// F_z kept only while sin α ≤ √(1 − (F_z/T_max)²). `fz_n` is the world-vertical force the altitude loop asks
/// (m·a_z, before eq. (5)'s division by cφcθ), `fxy_n` the horizontal force the outer loop asks (m·|a_xy|).
/// Returns `sin_tilt_max` itself, bit for bit, wherever that is the tighter bound.
///
/// Without it a vehicle at its thrust limit that tilts to follow the horizontal reference loses height it cannot
/// win back: on the survey carrying 1 kg (the robustness campaign's payload condition), ST-SMC tilted 0.17–0.26
/// rad through the corners at 5 m/s and sank from 10 m to the ground, where the PID, limited this way, fell behind
/// a carrot that waits for it and held its height.
#[inline]
pub fn sin_tilt_vertical_priority(fz_n: f64, fxy_n: f64, thrust_max_n: f64, margin: f64, sin_tilt_max: f64) -> f64 {
    let kept = vertical_force_kept(fz_n, fxy_n, thrust_max_n, margin).max(0.0);
    let r = (kept / thrust_max_n).min(1.0);
    let sin_kept = (1.0 - r * r).sqrt();
    if sin_kept < sin_tilt_max { sin_kept } else { sin_tilt_max }
}

/// [`sin_tilt_vertical_priority`] for a controller's hot path: the same bits, with the thrust level below which the
/// bound cannot bind worked out once, so that a tick far from the thrust limit (every hover and cruise) asks for no
/// horizontal force and takes no square root.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalPriority {
    margin: f64,
    sin_tilt_max: f64,
    /// Below `free_below`·T_max the vertical force is kept whole and √(1 − (F_z/T_max)²) exceeds `sin_tilt_max`:
    /// 0.999 of the smaller of cos(tilt_max) and √(1 − m²), so that rounding cannot reach either bound.
    free_below: f64,
}

impl VerticalPriority {
    /// For the margin `margin` ([`Limits::thrust_xy_margin`]) and the tilt limit's sine `sin_tilt_max`.
    pub fn new(margin: f64, sin_tilt_max: f64) -> Self {
        let cos_tilt_max = (1.0 - sin_tilt_max * sin_tilt_max).max(0.0).sqrt();
        let free_below = 0.999 * cos_tilt_max.min((1.0 - margin * margin).max(0.0).sqrt());
        VerticalPriority { margin, sin_tilt_max, free_below }
    }

    /// The largest |(U_x, U_y)| for the vertical force `fz_n` (N) asked, the horizontal force `fxy_n()` asked, and
    /// the thrust limit `thrust_max_n`: [`sin_tilt_vertical_priority`]'s value, `fxy_n` called only near the limit.
    #[inline]
    pub fn sin_tilt(&self, fz_n: f64, fxy_n: impl FnOnce() -> f64, thrust_max_n: f64) -> f64 {
        if fz_n <= self.free_below * thrust_max_n {
            return self.sin_tilt_max;
        }
        sin_tilt_vertical_priority(fz_n, fxy_n(), thrust_max_n, self.margin, self.sin_tilt_max)
    }
}

/// The rotational dynamics the sliding-mode inner loops (SMC, ST-SMC, adaptive ST-SMC) invert for their equivalent
/// control.
///
/// Eq. (4) is the small-angle model (Remark 2.2 of the paper: body rates taken for Euler rates): φ̈ = ((I_y − I_z)
/// θ̇ψ̇ + I_r ω̄ θ̇ − k_a φ̇|φ̇|)/I_x + U_φ/I_x, and alike for θ and ψ. It holds while the vehicle flies level and
/// slowly in yaw. A vehicle that has given yaw up (a weak motor: it spins at 12–14 rad/s) does not: with I_x = I_y,
/// spinning at r with the tilt φ, the roll acceleration the model leaves out is ((I_y − I_z)/I_x − 1) r² φ, about
/// 270 φ rad/s² on the x500 at 12 rad/s, a disturbance at the spin frequency that no sliding-mode integral term
/// follows, and the tilt ends up 60–110° from where the outer loop points it (measured on the survey with the weak
/// motor). The rigid-body model inverts the plant's own equations instead: Ω = R_r(η) η̇ (eq. (2), exact),
/// Ω̇ = R_r η̈ + Ṙ_r η̇, and Euler's equations I Ω̇ = τ − Ω × IΩ + (I_r ω̄ q, −I_r ω̄ p, 0) − k_a Ω|Ω|
/// (`model/dynamics.rs`), so that each axis's η̈ is the law's and the axes do not couple.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttitudeModel {
    /// Eq. (4) as printed (with errata 2 and 5): `sitl/paper.toml`, so that the paper's flights are the paper's.
    Paper,
    /// The exact rigid body with the exact kinematics: `sitl/x500.toml`, and any airframe file that does not say.
    #[default]
    RigidBody,
}

/// The yaw ψ the correction block, eq. (8), is evaluated at.
///
/// Eq. (8) inverts eq. (7), whose ψ is the vehicle's own: tilted by the (φ_d, θ_d) of (8) at ψ, the thrust points
/// along (U_x, U_y) only while the vehicle flies at that ψ. The paper writes ψ_d, which is the same while yaw is
/// tracked. When it is not (the allocation gives yaw up first, so a rotor at its limit, a weak motor or a heavy
/// take-off with the centre of gravity off can leave ψ far from ψ_d), (8) at ψ_d points the thrust off by the yaw
/// error, and past 90° the outer loop's feedback turns positive. PX4 avoids the same trap by building its
/// attitude setpoint from the thrust vector and flying the reduced attitude (the thrust direction) before yaw
/// (`src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp`, `AttitudeControl::update`); with the
/// paper's Euler-angle inner loop the equivalent is (8) at the flown ψ.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CorrectionYaw {
    /// ψ_d, as the paper prints (8): `sitl/paper.toml`, so that the paper's flights are the paper's.
    Desired,
    /// The flown (estimated) ψ: `sitl/x500.toml`, and any airframe file that does not say.
    #[default]
    Flown,
}

impl CorrectionYaw {
    /// The yaw (rad) to evaluate (8) at, given the desired `psi_d` and the flown `psi`.
    #[inline]
    pub fn pick(self, psi_d: f64, psi: f64) -> f64 {
        match self {
            CorrectionYaw::Desired => psi_d,
            CorrectionYaw::Flown => psi,
        }
    }
}

impl Limits {
    /// Checks the values; returns the offending key and what was expected.
    pub fn validate(&self) -> Result<(), GainError> {
        if !(self.tilt_max_deg.is_finite() && self.tilt_max_deg > 0.0 && self.tilt_max_deg < 90.0) {
            return Err(GainError::new("tilt_max_deg", format!("degrees in (0, 90), found {}", self.tilt_max_deg)));
        }
        if !(self.thrust_xy_margin.is_finite() && (0.0..=1.0).contains(&self.thrust_xy_margin)) {
            return Err(GainError::new(
                "thrust_xy_margin",
                format!("a share of the thrust in [0, 1], found {}", self.thrust_xy_margin),
            ));
        }
        Ok(())
    }

    /// sin of the tilt limit: the largest magnitude of the virtual input vector (U_x, U_y) of eq. (7).
    pub fn sin_tilt_max(&self) -> f64 {
        self.tilt_max_deg.to_radians().sin()
    }
}

/// Wraps an angle to (−π, π] (rad).
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a % two_pi;
    if w > std::f64::consts::PI {
        w -= two_pi;
    } else if w <= -std::f64::consts::PI {
        w += two_pi;
    }
    w
}

/// The correction block, eq. (8): the roll and pitch (φ_d, θ_d) (rad) that point the thrust along the virtual inputs
/// (U_x, U_y) of eq. (7) at yaw ψ_d.
///
/// `U_x² + U_y² = sin²(tilt)`, so the vector is first scaled down to `sin_tilt_max` (the tilt limit; the returned
/// factor k ∈ (0, 1] is that scaling, 1 when the vector was inside the limit), which also keeps both arcsin arguments
/// inside [−1, 1]; they are clamped anyway against rounding.
pub fn correction_block(ux: f64, uy: f64, psi_d: f64, sin_tilt_max: f64) -> (f64, f64, f64) {
    let c = Correction::new(ux, uy, psi_d, sin_tilt_max);
    (c.phi, c.theta, c.k)
}

/// [`correction_block`] with the sines and cosines it went through, for the chain rule of
/// [`tilt_reference`](super::tilt::tilt_reference), which would otherwise take them again.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Correction {
    pub phi: f64,
    pub theta: f64,
    pub k: f64,
    /// (sin φ, cos φ), (sin θ, cos θ), (sin ψ, cos ψ).
    pub trig: [(f64, f64); 3],
}

impl Correction {
    pub fn new(ux: f64, uy: f64, psi: f64, sin_tilt_max: f64) -> Self {
        Correction::with_factor(ux, uy, Correction::tilt_factor(ux, uy, sin_tilt_max), psi)
    }

    /// [`Correction::new`] with the tilt limit's factor `k` ([`Correction::tilt_factor`]) already taken.
    pub fn with_factor(ux: f64, uy: f64, k: f64, psi: f64) -> Self {
        let (ux, uy) = if k < 1.0 { (ux * k, uy * k) } else { (ux, uy) };
        let (sp, cp) = psi.sin_cos();
        let sf = (ux * sp - uy * cp).clamp(-1.0, 1.0);
        let phi = sf.asin();
        let cf = phi.cos();
        let st = ((ux * cp + uy * sp) / cf).clamp(-1.0, 1.0);
        let theta = st.asin();
        Correction { phi, theta, k, trig: [(sf, cf), (st, (1.0 - st * st).sqrt()), (sp, cp)] }
    }

    /// The tilt limit's factor k of [`Correction::new`] alone: sin_tilt_max / |(U_x, U_y)| where that is below 1.
    ///
    /// Most ticks are well inside the limit, and there the factor is 1 without the `hypot` (about 50 instructions a
    /// call, twice a tick at the flown ψ): the sum of squares carries at most a few units of rounding, so a sum
    /// below (1 − 10⁻⁹) sin_tilt_max² means `hypot` is below the limit too, and the answer is the same bits. Near
    /// the limit, beyond it, or with a non-finite input, `hypot` decides as it always has.
    pub fn tilt_factor(ux: f64, uy: f64, sin_tilt_max: f64) -> f64 {
        if ux * ux + uy * uy < sin_tilt_max * sin_tilt_max * (1.0 - 1e-9) {
            return 1.0;
        }
        let norm = ux.hypot(uy);
        if norm > sin_tilt_max { sin_tilt_max / norm } else { 1.0 }
    }
}

/// The control inputs the actuators can actually produce for the command `u` (U_z N, U_φ U_θ U_ψ N m): with rotors,
/// the mixer's allocation ([`mix_saturated`], PX4's airmode off: roll and pitch kept first, thrust only ever
/// lowered, yaw given up first) and eq. (5) again; with
/// ideal actuators the thrust is clamped to [0, thrust_max] and the torques pass unchanged. Controllers use the
/// difference for anti-windup.
pub fn saturate_inputs(airframe: &Airframe, u: &[f64; 4]) -> [f64; 4] {
    saturate_inputs_at(airframe, u, 1.0)
}

/// [`saturate_inputs`] with the highest rotor speed scaled by `supply`, the share of it the sagging battery allows
/// ([`Controller::set_supply`](super::Controller::set_supply)).
pub fn saturate_inputs_at(airframe: &Airframe, u: &[f64; 4], supply: f64) -> [f64; 4] {
    match airframe.actuators {
        Actuators::Ideal { thrust_max_n } => [u[0].clamp(0.0, thrust_max_n), u[1], u[2], u[3]],
        Actuators::Rotors { omega_max_rad_s, .. } => {
            let w = omega_max_rad_s * supply;
            mix(airframe, &mix_saturated(airframe, u, w * w))
        }
    }
}

/// The largest collective thrust (N) at the supply `supply` ([`saturate_inputs_at`]): with rotors, the airframe's
/// [`thrust_max`](Airframe::thrust_max) times `supply²` (thrust goes with the square of the rotor speed); ideal
/// actuators have no supply.
#[inline]
pub fn thrust_max_at(airframe: &Airframe, supply: f64) -> f64 {
    match airframe.actuators {
        Actuators::Ideal { thrust_max_n } => thrust_max_n,
        Actuators::Rotors { .. } => airframe.thrust_max() * (supply * supply),
    }
}

/// What [`Controller::set_supply`](super::Controller::set_supply) keeps of the factor it is given: a finite
/// factor in (0, 1], else 1.
#[inline]
pub(crate) fn valid_supply(omega_max_factor: f64) -> f64 {
    if omega_max_factor.is_finite() && omega_max_factor > 0.0 { omega_max_factor.min(1.0) } else { 1.0 }
}

/// sign(x) with sign(0) = 0, as sliding-mode laws use it.
#[inline]
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// A gain that cannot be flown: its key and what was expected instead (with what was found). [`Gains::validate`](super::Gains::validate)
/// gives the key relative to `[gains]` (`st_smc.roll.c1`, `limits.tilt_max_deg`); a controller's own `validate`
/// relative to its table (`roll.c1`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("key `{key}`: expected {expected}")]
pub struct GainError {
    /// The dotted key.
    pub key: String,
    /// What was expected, and what was found.
    pub expected: String,
}

impl GainError {
    /// The error for `key`, which should have been `expected`.
    pub fn new(key: impl Into<String>, expected: impl Into<String>) -> Self {
        GainError { key: key.into(), expected: expected.into() }
    }

    /// The same error with its key inside `table`: `table.key`.
    #[must_use]
    pub fn within(self, table: &str) -> Self {
        GainError::new(format!("{table}.{}", self.key), self.expected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tilt factor's shortcut inside the limit gives the bits of the `hypot` it skips: swept across the limit
    /// in steps of a few units of rounding, at every angle, for small and large limits, and for non-finite inputs.
    #[test]
    fn the_tilt_factor_is_the_hypots_to_the_bit() {
        let by_hypot = |ux: f64, uy: f64, s: f64| {
            let norm = ux.hypot(uy);
            if norm > s { s / norm } else { 1.0 }
        };
        for tilt_deg in [0.5, 20.0, 35.0, 45.0, 89.0] {
            let s = f64::to_radians(tilt_deg).sin();
            for k in 0..36 {
                let (sa, ca) = f64::to_radians(10.0 * f64::from(k) + 0.37).sin_cos();
                // Across the shortcut's threshold (1 − 5·10⁻¹⁰ of the limit) and the limit itself, then everywhere.
                let near = (-20_000..=20_000).map(|i| s * (1.0 + f64::from(i) * 1e-13));
                let far = (0..=3000).map(|i| s * f64::from(i) * 1e-3);
                for r in near.chain(far) {
                    let (ux, uy) = (r * ca, r * sa);
                    let (got, want) = (Correction::tilt_factor(ux, uy, s), by_hypot(ux, uy, s));
                    assert_eq!(got.to_bits(), want.to_bits(), "({ux}, {uy}) at sin {s}");
                }
            }
            for (ux, uy) in [(f64::NAN, 0.0), (0.0, f64::INFINITY), (1e200, 1e200), (1e-200, -1e-200), (0.0, 0.0)] {
                let (got, want) = (Correction::tilt_factor(ux, uy, s), by_hypot(ux, uy, s));
                assert_eq!(got.to_bits(), want.to_bits(), "({ux}, {uy}) at sin {s}");
            }
        }
    }

    /// PX4's vertical priority with its margin (`PositionControl::_velocityControl`): below the bound the vertical
    /// force and the tilt limit pass bit for bit; at the thrust limit the margin's share is what is left of the tilt.
    #[test]
    fn vertical_priority_keeps_the_margin_and_nothing_else() {
        let (t, sin35) = (40.0, 35f64.to_radians().sin());
        // Far from the limit: untouched, for any margin.
        for margin in [0.0, 0.15, 0.3, 1.0] {
            assert_eq!(vertical_force_kept(20.0, 5.0, t, margin).to_bits(), 20f64.to_bits());
            assert_eq!(sin_tilt_vertical_priority(20.0, 5.0, t, margin, sin35).to_bits(), sin35.to_bits());
        }
        // Asked for more than the limit with a large horizontal demand: the vertical keeps √(T² − (mT)²), and the
        // tilt's sine is the margin itself.
        for margin in [0.1, 0.15, 0.3] {
            let kept = vertical_force_kept(45.0, 30.0, t, margin);
            assert!((kept - t * (1.0 - margin * margin).sqrt()).abs() < 1e-12, "{margin}: {kept}");
            let s = sin_tilt_vertical_priority(45.0, 30.0, t, margin, sin35);
            assert!((s - margin).abs() < 1e-12, "{margin}: {s}");
        }
        // A horizontal demand smaller than the margin is all that is set aside.
        let kept = vertical_force_kept(45.0, 2.0, t, 0.3);
        assert!((kept - (t * t - 4.0_f64).sqrt()).abs() < 1e-12);
        // No margin: at the limit the vertical takes all of it and no tilt is left.
        assert_eq!(vertical_force_kept(45.0, 30.0, t, 0.0), t);
        assert_eq!(sin_tilt_vertical_priority(45.0, 30.0, t, 0.0, sin35), 0.0);
        // The hot path's shortcut gives the same bits everywhere, its threshold included.
        for margin in [0.0, 0.15, 0.3, 0.5, 1.0] {
            for tilt_deg in [20.0, 35.0, 60.0, 89.0] {
                let sin_max = f64::to_radians(tilt_deg).sin();
                let vp = VerticalPriority::new(margin, sin_max);
                for i in 0..=400 {
                    let fz = -5.0 + 0.125 * f64::from(i);
                    let fz = [fz, vp.free_below * t, f64::from_bits((vp.free_below * t).to_bits() + 1)][i as usize % 3];
                    for fxy in [0.0, 1.0, 5.0, 12.0, 30.0, 60.0] {
                        let want = sin_tilt_vertical_priority(fz, fxy, t, margin, sin_max);
                        assert_eq!(
                            vp.sin_tilt(fz, || fxy, t).to_bits(),
                            want.to_bits(),
                            "{margin} {tilt_deg} {fz} {fxy}"
                        );
                    }
                }
            }
        }
        // A margin outside [0, 1] is refused by name.
        let bad = Limits { thrust_xy_margin: 1.5, ..Limits::default() };
        assert_eq!(bad.validate().unwrap_err().key, "thrust_xy_margin");
        assert!(Limits { thrust_xy_margin: f64::NAN, ..Limits::default() }.validate().is_err());
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for k in -20..20 {
            let a = k as f64 * 0.7;
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn correction_block_inverts_eq7_inside_the_tilt_limit() {
        // Eq. (7) forward from (φ, θ, ψ), then eq. (8) back: the same angles.
        for &(phi, theta, psi) in &[(0.1, -0.2, 0.3), (-0.3, 0.25, -2.0), (0.0, 0.4, 1.2), (0.35, 0.0, 3.0)] {
            let (sf, cf) = f64::sin_cos(phi);
            let (st, _) = f64::sin_cos(theta);
            let (sp, cp) = f64::sin_cos(psi);
            let ux = cf * st * cp + sf * sp;
            let uy = cf * st * sp - sf * cp;
            let (p, t, k) = correction_block(ux, uy, psi, 45f64.to_radians().sin());
            assert_eq!(k, 1.0);
            assert!((p - phi).abs() < 1e-12 && (t - theta).abs() < 1e-12, "{p} {t} vs {phi} {theta}");
        }
    }

    #[test]
    fn correction_block_caps_tilt_and_never_returns_nan() {
        for &(ux, uy) in &[(5.0, 0.0), (-3.0, 7.0), (1.0, 1.0), (1e9, -1e9)] {
            let (p, t, k) = correction_block(ux, uy, 0.4, 35f64.to_radians().sin());
            assert!(k < 1.0 && p.is_finite() && t.is_finite());
            let tilt = (p.cos() * t.cos()).acos();
            assert!(tilt <= 35f64.to_radians() + 1e-9, "tilt {tilt}");
        }
    }
}
