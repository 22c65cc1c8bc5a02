//! The hover-thrust estimator: PX4's `mc_hover_thrust_estimator`
//! (`src/modules/mc_hover_thrust_estimator/zero_order_hover_thrust_ekf.{hpp,cpp}` and
//! `MulticopterHoverThrustEstimator.cpp`), whose estimate every controller's thrust feed-forward flies
//! ([`crate::control::Controller::set_hover_thrust`]) when `MPC_USE_HTE` is 1.
//!
//! One state, the hover thrust T_h (normalised: a fraction of the largest collective thrust), constant but for
//! process noise. The measurement is the vertical acceleration (up) a_z, predicted from the vertical thrust T (the
//! same normalisation) as `a_z = g T / T_h − g`, so `H = ∂a_z/∂T_h = −g T / T_h²`. Per fusion, as the source:
//!
//! - prediction: `P += q dt²` (q = `HTE_HT_NOISE`²);
//! - innovation ν = a_z − (g T/T_h − g), its variance `S = max(H P H + R, R)` with R the learned acceleration
//!   noise; test ratio `ν²/(γ² S)` (γ = `HTE_ACC_GATE`); below 1 the state is updated, `T_h += K ν`, K = P H/S,
//!   clamped to [0.1, 0.9] (`setHoverThrust`'s range), `P = clamp((1 − K H) P, 1e−10, 1)`;
//! - the residual and the signed test ratio are low-passed (1 s); a ratio that stays above 0.2 bumps P by 10³ q dt²
//!   (the hover thrust changed: a payload);
//! - R is learned from the de-biased residual: `R = clamp((1 − α) R + α (r² + H P H), 1, 400)`, α over 2 s.
//!
//! The module fuses only armed and in the air, and only while |v_z| < 2 m/s (prop wash and drag bias a climb); it
//! is reset to `MPC_THR_HOVER` with σ = `HTE_HT_ERR_INIT` while disarmed; its estimate is valid once the variance
//! is below 0.001 (and the test ratio passed once), held for 2 s of validity (`_valid_hysteresis`). It runs at the
//! rate PX4's local position is published, 100 Hz here (PX4 skips intervals of 1 ms and less); a_z is the
//! difference of the estimate's vertical velocity over that interval (EKF2's `az`).

/// PX4's `ZeroOrderHoverThrustEkf`.
#[derive(Debug, Clone, PartialEq)]
pub struct HoverThrustEkf {
    hover: f64,
    var: f64,
    process_var: f64,
    acc_var: f64,
    gate: f64,
    dt: f64,
    residual_lpf: f64,
    ratio_lpf: f64,
    /// The last fusion's test ratio.
    test_ratio: f64,
}

/// Standard gravity as PX4 writes it (`CONSTANTS_ONE_G`, m/s²).
const ONE_G: f64 = 9.80665;
/// The residual's and the test ratio's low-pass time constant (s).
const LPF_TIME_CONSTANT_S: f64 = 1.0;
/// The acceleration noise's learning time constant (s).
const NOISE_LEARNING_TIME_CONSTANT_S: f64 = 2.0;

impl HoverThrustEkf {
    /// At `hover` (normalised, clamped to [0.1, 0.9]) with 1σ `sigma`, process noise 1σ `process_noise` (per
    /// second) and the innovation gate `gate` (σ).
    pub fn new(hover: f64, sigma: f64, process_noise: f64, gate: f64) -> HoverThrustEkf {
        HoverThrustEkf {
            hover: hover.clamp(0.1, 0.9),
            var: sigma * sigma,
            process_var: process_noise * process_noise,
            acc_var: 5.0,
            gate,
            dt: 0.02,
            residual_lpf: 0.0,
            ratio_lpf: 0.0,
            test_ratio: 0.0,
        }
    }

    /// The estimate (normalised thrust).
    pub fn hover_thrust(&self) -> f64 {
        self.hover
    }

    /// Its variance.
    pub fn variance(&self) -> f64 {
        self.var
    }

    /// The last fusion's innovation test ratio (below 1: passed).
    pub fn test_ratio(&self) -> f64 {
        self.test_ratio
    }

    /// The learned acceleration noise variance ((m/s²)²).
    pub fn accel_noise_var(&self) -> f64 {
        self.acc_var
    }

    /// `predict(dt)`: the state is constant, its variance grows.
    pub fn predict(&mut self, dt: f64) {
        self.var += self.process_var * dt * dt;
        self.dt = dt;
    }

    /// `fuseAccZ(acc_z, thrust)`: the vertical acceleration (up, m/s²) measured under the vertical thrust (up,
    /// normalised).
    pub fn fuse(&mut self, acc_z: f64, thrust: f64) {
        let h = -ONE_G * thrust / (self.hover * self.hover);
        let r = self.acc_var;
        let innov_var = (h * self.var * h + r).max(r);
        let innov = acc_z - (ONE_G * thrust / self.hover - ONE_G);
        let k = self.var * h / innov_var;
        let ratio = innov * innov / (self.gate * self.gate * innov_var);
        let mut residual = innov;
        if ratio < 1.0 {
            self.hover = (self.hover + k * innov).clamp(0.1, 0.9);
            self.var = ((1.0 - k * h) * self.var).clamp(1e-10, 1.0);
            residual = acc_z - (ONE_G * thrust / self.hover - ONE_G);
        } else if self.ratio_lpf.abs() > 0.2 {
            self.var += 1e3 * self.process_var * self.dt * self.dt;
        }
        let alpha = self.dt / (LPF_TIME_CONSTANT_S + self.dt);
        self.residual_lpf = (1.0 - alpha) * self.residual_lpf + alpha * residual;
        let signed = innov.signum() * ratio;
        self.ratio_lpf = (1.0 - alpha) * self.ratio_lpf + alpha * signed.clamp(-1.0, 1.0);
        let beta = self.dt / (NOISE_LEARNING_TIME_CONSTANT_S + self.dt);
        let unbiased = residual - self.residual_lpf;
        self.acc_var =
            ((1.0 - beta) * self.acc_var + beta * (unbiased * unbiased + h * self.var * h)).clamp(1.0, 400.0);
        self.test_ratio = ratio;
    }
}

/// The estimator's parameters (PX4's names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverThrustParams {
    /// `MPC_THR_HOVER`: the hover thrust the estimator starts from (normalised).
    pub hover: f64,
    /// `HTE_HT_ERR_INIT`: its initial 1σ.
    pub sigma_init: f64,
    /// `HTE_HT_NOISE`: the process noise 1σ (per second).
    pub process_noise: f64,
    /// `HTE_ACC_GATE`: the innovation gate (σ).
    pub gate: f64,
}

/// The module around the filter: when it fuses, when its estimate is valid.
#[derive(Debug, Clone, PartialEq)]
pub struct HoverThrustEstimator {
    ekf: HoverThrustEkf,
    params: HoverThrustParams,
    /// The vertical velocity and the time of the last sample (for a_z).
    last: Option<(f64, f64)>,
    /// Validity as the filter says it now, and since when it has said so (for the 2 s hysteresis).
    raw_valid: bool,
    raw_since: f64,
    valid: bool,
}

/// The estimator's period (s): PX4's local position rate.
pub const PERIOD_S: f64 = 0.01;
/// The validity hysteresis (s).
const VALID_HYSTERESIS_S: f64 = 2.0;
/// Above this vertical speed nothing is fused (m/s).
const VZ_MAX_M_S: f64 = 2.0;

impl HoverThrustEstimator {
    /// Reset to `params`.
    pub fn new(params: HoverThrustParams) -> HoverThrustEstimator {
        HoverThrustEstimator {
            ekf: HoverThrustEkf::new(params.hover, params.sigma_init, params.process_noise, params.gate),
            params,
            last: None,
            raw_valid: false,
            raw_since: 0.0,
            valid: false,
        }
    }

    /// New parameters, as `updateParams`: the process noise and the gate at once, the initial σ when it changed;
    /// `MPC_THR_HOVER` at the next reset.
    pub fn set_params(&mut self, params: HoverThrustParams) {
        self.ekf.process_var = params.process_noise * params.process_noise;
        self.ekf.gate = params.gate;
        if params.sigma_init != self.params.sigma_init {
            self.ekf.var = params.sigma_init * params.sigma_init;
        }
        self.params = params;
    }

    /// The filter.
    pub fn ekf(&self) -> &HoverThrustEkf {
        &self.ekf
    }

    /// The estimate when it is valid (normalised thrust).
    pub fn estimate(&self) -> Option<f64> {
        self.valid.then_some(self.ekf.hover)
    }

    /// One sample at time `t` (s): armed and in the air or not, the estimate's vertical velocity (m/s, up) and the
    /// vertical thrust commanded (normalised, up). Call every control tick; the filter runs every `PERIOD_S`.
    pub fn update(&mut self, t: f64, armed: bool, in_air: bool, vz: f64, thrust: f64) {
        self.update_with(t, armed, in_air, vz, || thrust);
    }

    /// [`HoverThrustEstimator::update`] with the thrust asked of `thrust` only on the ticks the filter runs (one in
    /// ten at 1 kHz), since the vehicle's takes two cosines to work out.
    pub fn update_with(&mut self, t: f64, armed: bool, in_air: bool, vz: f64, thrust: impl FnOnce() -> f64) {
        if !armed {
            if self.last.is_some() || self.valid {
                *self = HoverThrustEstimator::new(self.params);
            }
            return;
        }
        let Some((t0, vz0)) = self.last else {
            self.last = Some((t, vz));
            return;
        };
        let dt = t - t0;
        if dt + 1e-9 < PERIOD_S {
            return;
        }
        self.last = Some((t, vz));
        let thrust = thrust();
        if !(in_air && dt > 0.001 && dt < 1.0 && vz.is_finite() && thrust.is_finite()) {
            self.set_valid(false, t);
            return;
        }
        self.ekf.predict(dt);
        if vz.abs() < VZ_MAX_M_S {
            self.ekf.fuse((vz - vz0) / dt, thrust);
        }
        let valid = self.ekf.var < 0.001 && (self.valid || self.ekf.test_ratio < 1.0);
        self.set_valid(valid, t);
    }

    /// PX4's `systemlib::Hysteresis` with a 2 s delay from invalid to valid and none back.
    fn set_valid(&mut self, valid: bool, t: f64) {
        if valid != self.raw_valid {
            self.raw_valid = valid;
            self.raw_since = t;
        }
        self.valid = if valid { self.valid || t - self.raw_since >= VALID_HYSTERESIS_S } else { false };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(hover: f64) -> HoverThrustParams {
        HoverThrustParams { hover, sigma_init: 0.1, process_noise: 0.0036, gate: 3.0 }
    }

    /// `update_with` asks for the thrust only on the ticks the filter runs, and flies as `update` does.
    #[test]
    fn the_thrust_is_asked_for_only_when_the_filter_runs() {
        let (mut lazy, mut eager) = (HoverThrustEstimator::new(params(0.59)), HoverThrustEstimator::new(params(0.59)));
        let mut asked = 0;
        for k in 0..5000 {
            let t = f64::from(k) * 1e-3;
            let (vz, thrust) = ((t * 0.7).sin() * 0.2, 0.75 + 0.05 * (t * 1.3).cos());
            lazy.update_with(t, k > 100, k > 300, vz, || {
                asked += 1;
                thrust
            });
            eager.update(t, k > 100, k > 300, vz, thrust);
            assert_eq!(lazy.ekf().hover.to_bits(), eager.ekf().hover.to_bits());
            assert_eq!(lazy.estimate(), eager.estimate());
        }
        assert!((480..=500).contains(&asked), "asked {asked} times in 4 900 armed ticks at 100 Hz");
    }

    /// A vehicle that needs 0.8 of full thrust but starts from the model's 0.59: holding its altitude under the
    /// thrust it needs (a_z = 0 at T = 0.8), with 0.3 m/s² of acceleration noise, the estimate converges to 0.8
    /// within 1 % in a few seconds and becomes valid.
    #[test]
    fn the_estimate_converges_to_a_heavier_vehicles_hover_thrust() {
        let mut h = HoverThrustEstimator::new(params(0.59));
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut noise = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.3 * 12f64.sqrt()
        };
        let (mut vz, mut valid_at) = (0.0, None);
        for k in 0..2000 {
            let t = k as f64 * 1e-3 * 5.0;
            vz += noise() * 5e-3;
            h.update(t, true, true, vz, 0.8);
            if valid_at.is_none() && h.estimate().is_some() {
                valid_at = Some(t);
            }
        }
        let est = h.estimate().expect("valid");
        assert!((est - 0.8).abs() < 0.008, "{est}");
        let at = valid_at.unwrap();
        assert!(at > 2.0 && at < 8.0, "valid after {at} s");
    }

    /// Nothing is learned on the ground, nor climbing fast; disarming resets to MPC_THR_HOVER.
    #[test]
    fn it_fuses_only_in_the_air_below_2_m_s_and_resets_when_disarmed() {
        let mut h = HoverThrustEstimator::new(params(0.5));
        for k in 0..1000 {
            h.update(k as f64 * 0.01, true, false, 0.0, 0.2);
        }
        assert_eq!(h.ekf().hover_thrust(), 0.5);
        assert!(h.estimate().is_none());
        for k in 0..1000 {
            // Climbing at 3 m/s with an acceleration the model says nothing about: ignored.
            h.update(k as f64 * 0.01, true, true, 3.0 + k as f64 * 0.01, 0.9);
        }
        assert_eq!(h.ekf().hover_thrust(), 0.5);
        for k in 0..1000 {
            h.update(10.0 + k as f64 * 0.01, true, true, 0.0, 0.7);
        }
        assert!((h.ekf().hover_thrust() - 0.7).abs() < 0.01, "{}", h.ekf().hover_thrust());
        h.update(30.0, false, false, 0.0, 0.0);
        assert_eq!(h.ekf().hover_thrust(), 0.5);
        assert!(h.estimate().is_none());
    }

    /// A payload dropped in flight (hover thrust 0.7 → 0.5): the estimate follows, slowly (the process noise lets
    /// it move about 0.01 in a second once its variance has settled): within 0.02 after 30 s (measured 0.5145).
    #[test]
    fn a_sudden_change_is_recovered() {
        let mut h = HoverThrustEstimator::new(params(0.7));
        let mut t = 0.0;
        for _ in 0..1000 {
            t += 0.01;
            h.update(t, true, true, 0.0, 0.7);
        }
        // The thrust of 0.7 now accelerates the lighter vehicle by g (0.7/0.5 − 1) until the loop reduces it; here
        // the loop is perfect at once: the thrust falls to 0.5 and a_z stays 0.
        for _ in 0..3000 {
            t += 0.01;
            h.update(t, true, true, 0.0, 0.5);
        }
        let est = h.ekf().hover_thrust();
        assert!((est - 0.5).abs() < 0.02, "{est}");
    }
}
