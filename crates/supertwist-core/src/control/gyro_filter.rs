//! The gyro filter chain every controller flies: what PX4's sensors module does to the body rates before its rate
//! controller sees them (`src/modules/sensors/vehicle_angular_velocity/VehicleAngularVelocity.cpp`,
//! `FilterAngularVelocity` and `FilterAngularAcceleration`; parameters in `imu_gyro_parameters.yaml` there).
//!
//! Per body axis, at the control rate:
//!
//! 1. an optional static notch (`IMU_GYRO_NF0_FRQ`, `IMU_GYRO_NF0_BW`; 0 Hz = off, PX4's default), PX4's
//!    second-order notch (`src/lib/mathlib/math/filter/NotchFilter.hpp`, `setParameters`): with
//!    α = tan(π·BW/f_s), β = −cos(2π f₀/f_s): b = (1, 2β, 1)/(1 + α), a = (1, 2β/(1 + α), (1 − α)/(1 + α));
//! 2. the second-order Butterworth low-pass at `IMU_GYRO_CUTOFF` (default 40 Hz), PX4's `LowPassFilter2p`
//!    (`src/lib/mathlib/math/filter/LowPassFilter2p.hpp`, bilinear transform with pre-warping): with
//!    Ω = tan(π f_c/f_s), c = 1 + √2 Ω + Ω²: b = (Ω², 2Ω², Ω²)/c, a₁ = 2(Ω² − 1)/c, a₂ = (1 − √2 Ω + Ω²)/c; off
//!    (passes the sample) when f_c ≤ 0 or f_c ≥ f_s/2, as PX4's;
//! 3. the angular acceleration, the D term's input: the difference of the filtered rate over the period, through a
//!    first-order low-pass at `IMU_DGYRO_CUTOFF` (default 20 Hz; PX4's `AlphaFilter`, α = T/(T + 1/(2π f_c)),
//!    which `ResetFilters` sets with `setCutoffFreq` and disables with α = 1 for 0 Hz).
//!
//! The parameters file calls the D-term filter a Butterworth; the code (`_lp_filter_acceleration`, an
//! `AlphaFilter`) is first order, and so is this one.
//!
//! The chain runs only when the controllers fly an estimate from sensors: in the ideal world they fly the true
//! state, which has no noise to filter, and the paper's flights stay bit for bit what they were.

use nalgebra::Vector3;

use crate::model::measure::GyroFilterSpec;

/// A second-order IIR section in direct form II: y = (b₀ + b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²) x.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    /// The delay line w[n−1], w[n−2].
    w: [f64; 2],
    /// Off: the sample passes unchanged.
    on: bool,
}

impl Biquad {
    const OFF: Biquad = Biquad { b: [1.0, 0.0, 0.0], a: [0.0, 0.0], w: [0.0; 2], on: false };

    /// PX4's `LowPassFilter2p` at `cutoff_hz` for the sample rate `fs_hz`; off outside (0, f_s/2).
    fn low_pass(fs_hz: f64, cutoff_hz: f64) -> Biquad {
        if !(cutoff_hz > 0.0 && fs_hz > 0.0 && cutoff_hz < 0.5 * fs_hz) {
            return Biquad::OFF;
        }
        let ohm = (std::f64::consts::PI * cutoff_hz / fs_hz).tan();
        let k = std::f64::consts::SQRT_2 * ohm;
        let c = 1.0 + k + ohm * ohm;
        let b0 = ohm * ohm / c;
        Biquad {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (ohm * ohm - 1.0) / c, (1.0 - k + ohm * ohm) / c],
            w: [0.0; 2],
            on: true,
        }
    }

    /// PX4's `NotchFilter` at `freq_hz` with the stop band `bandwidth_hz` wide; off when either is not positive or
    /// the notch is not below f_s/2.
    fn notch(fs_hz: f64, freq_hz: f64, bandwidth_hz: f64) -> Biquad {
        if !(freq_hz > 0.0 && bandwidth_hz > 0.0 && fs_hz > 0.0 && freq_hz < 0.5 * fs_hz) {
            return Biquad::OFF;
        }
        let alpha = (std::f64::consts::PI * bandwidth_hz / fs_hz).tan();
        let beta = -(std::f64::consts::TAU * freq_hz / fs_hz).cos();
        let a0_inv = 1.0 / (alpha + 1.0);
        let b1 = 2.0 * beta * a0_inv;
        Biquad { b: [a0_inv, b1, a0_inv], a: [b1, (1.0 - alpha) * a0_inv], w: [0.0; 2], on: true }
    }

    #[inline]
    fn apply(&mut self, x: f64) -> f64 {
        if !self.on {
            return x;
        }
        let w0 = x - self.a[0] * self.w[0] - self.a[1] * self.w[1];
        let y = self.b[0] * w0 + self.b[1] * self.w[0] + self.b[2] * self.w[1];
        self.w = [w0, self.w[0]];
        y
    }

    /// Sets the delay line so that a constant input `x` gives `x` at once (PX4's `reset(sample)`).
    fn reset(&mut self, x: f64) {
        if !self.on {
            return;
        }
        // A steady state of direct form II holds w[n] = x / (1 + a₁ + a₂); the output is then x times the DC gain,
        // which is 1 for both filters here.
        let den = 1.0 + self.a[0] + self.a[1];
        let w = if den.abs() > 1e-12 { x / den } else { 0.0 };
        self.w = [w, w];
    }

    /// The low-frequency group delay (s) of a Butterworth low-pass at `cutoff_hz`: √2/(2π f_c).
    fn butterworth_delay_s(cutoff_hz: f64) -> f64 {
        std::f64::consts::SQRT_2 / (std::f64::consts::TAU * cutoff_hz)
    }
}

/// The chain of the three body axes (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct GyroFilter {
    spec: GyroFilterSpec,
    /// The sample rate the coefficients are for (Hz).
    fs_hz: f64,
    notch: [Biquad; 3],
    low_pass: [Biquad; 3],
    /// The D-term low-pass's α (1 = off).
    d_alpha: f64,
    /// The filtered rate of the last sample, for the difference; `None` before the first.
    previous: Option<Vector3<f64>>,
    /// The filtered angular acceleration (rad/s²).
    acceleration: Vector3<f64>,
}

impl GyroFilter {
    /// The chain `spec` for samples `dt_s` apart, at rest.
    pub fn new(spec: &GyroFilterSpec, dt_s: f64) -> GyroFilter {
        let fs = if dt_s > 0.0 { 1.0 / dt_s } else { 0.0 };
        let d_alpha = if spec.d_cutoff_hz > 0.0 && dt_s > 0.0 {
            dt_s / (dt_s + 1.0 / (std::f64::consts::TAU * spec.d_cutoff_hz))
        } else {
            1.0
        };
        GyroFilter {
            spec: spec.clone(),
            fs_hz: fs,
            notch: [Biquad::notch(fs, spec.notch_hz, spec.notch_bandwidth_hz); 3],
            low_pass: [Biquad::low_pass(fs, spec.cutoff_hz); 3],
            d_alpha,
            previous: None,
            acceleration: Vector3::zeros(),
        }
    }

    /// The chain's configuration.
    pub fn spec(&self) -> &GyroFilterSpec {
        &self.spec
    }

    /// Takes a new configuration (a parameter set live): the coefficients are computed again and the filters
    /// start from the last filtered rate and acceleration, as PX4's `ResetFilters` does with the current sample.
    pub fn set_spec(&mut self, spec: &GyroFilterSpec) {
        let dt = if self.fs_hz > 0.0 { 1.0 / self.fs_hz } else { 0.0 };
        let mut fresh = GyroFilter::new(spec, dt);
        if let Some(w) = self.previous {
            for i in 0..3 {
                fresh.notch[i].reset(w[i]);
                fresh.low_pass[i].reset(w[i]);
            }
            fresh.previous = Some(w);
            fresh.acceleration = self.acceleration;
        }
        *self = fresh;
    }

    /// Filters one sample of the body rates `raw` (rad/s): returns the filtered rates (rad/s) and the filtered
    /// angular acceleration (rad/s²). The first sample starts the filters at itself (no transient from zero).
    #[inline]
    pub fn apply(&mut self, raw: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        if self.previous.is_none() {
            for i in 0..3 {
                self.notch[i].reset(raw[i]);
                self.low_pass[i].reset(raw[i]);
            }
        }
        let mut w = Vector3::zeros();
        for i in 0..3 {
            w[i] = self.low_pass[i].apply(self.notch[i].apply(raw[i]));
        }
        if let Some(prev) = self.previous {
            let diff = (w - prev) * self.fs_hz;
            self.acceleration += (diff - self.acceleration) * self.d_alpha;
        }
        self.previous = Some(w);
        (w, self.acceleration)
    }

    /// The chain's low-frequency group delay on the rate (s): what a loop closed through it sees as a dead time
    /// (the Butterworth's √2/(2π f_c), 5.6 ms at 40 Hz; a notch adds none at low frequency). 0 when off.
    pub fn delay_s(&self) -> f64 {
        if self.low_pass[0].on { Biquad::butterworth_delay_s(self.spec.cutoff_hz) } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(cutoff: f64, d_cutoff: f64, notch: f64) -> GyroFilterSpec {
        GyroFilterSpec { cutoff_hz: cutoff, d_cutoff_hz: d_cutoff, notch_hz: notch, notch_bandwidth_hz: 20.0 }
    }

    /// The amplitude of the steady response of axis x to a unit sine at `f_hz`, sampled at 1 kHz: √2 times its RMS
    /// over the second of two seconds (a whole number of periods for the frequencies used).
    fn gain(f: &mut GyroFilter, f_hz: f64) -> f64 {
        let (mut sum, n) = (0.0f64, 2000);
        for k in 0..n {
            let t = k as f64 * 1e-3;
            let (w, _) = f.apply(&Vector3::new((std::f64::consts::TAU * f_hz * t).sin(), 0.0, 0.0));
            if k >= n / 2 {
                sum += w.x * w.x;
            }
        }
        (2.0 * sum / f64::from(n / 2)).sqrt()
    }

    #[test]
    fn the_butterworth_passes_dc_is_3_db_down_at_its_cutoff_and_attenuates_above() {
        let s = spec(40.0, 20.0, 0.0);
        let mut f = GyroFilter::new(&s, 1e-3);
        for _ in 0..200 {
            f.apply(&Vector3::new(0.3, -0.2, 0.1));
        }
        let (w, a) = f.apply(&Vector3::new(0.3, -0.2, 0.1));
        assert!((w - Vector3::new(0.3, -0.2, 0.1)).norm() < 1e-12 && a.norm() < 1e-9, "{w} {a}");
        // The bilinear transform is pre-warped at the cutoff: exactly 1/√2 there.
        let at_cutoff = gain(&mut GyroFilter::new(&s, 1e-3), 40.0);
        assert!((at_cutoff - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.01, "{at_cutoff}");
        // Second order: 12 dB per octave above, so about 1/16 at 160 Hz (1/(1 + 4⁴)^½ = 0.062 in analogue).
        let above = gain(&mut GyroFilter::new(&s, 1e-3), 160.0);
        assert!(above < 0.07, "{above}");
        assert!((f.delay_s() - 5.63e-3).abs() < 1e-4);
    }

    #[test]
    fn the_notch_removes_its_frequency_and_passes_the_rest() {
        let s = spec(0.0, 0.0, 100.0);
        assert!(gain(&mut GyroFilter::new(&s, 1e-3), 100.0) < 0.01);
        assert!(gain(&mut GyroFilter::new(&s, 1e-3), 20.0) > 0.97);
        assert!(gain(&mut GyroFilter::new(&s, 1e-3), 300.0) > 0.97);
    }

    #[test]
    fn off_filters_pass_the_sample_and_the_acceleration_is_the_plain_difference() {
        let mut f = GyroFilter::new(&spec(0.0, 0.0, 0.0), 1e-3);
        f.apply(&Vector3::new(0.1, 0.0, 0.0));
        let (w, a) = f.apply(&Vector3::new(0.3, 0.0, 0.0));
        assert_eq!(w.x, 0.3);
        assert!((a.x - 200.0).abs() < 1e-9, "{}", a.x);
        // A cutoff at or above Nyquist is off, as PX4's LowPassFilter2p.
        let mut f = GyroFilter::new(&spec(500.0, 0.0, 0.0), 1e-3);
        assert_eq!(f.apply(&Vector3::new(0.7, 0.0, 0.0)).0.x, 0.7);
        assert_eq!(f.delay_s(), 0.0);
    }

    #[test]
    fn the_d_term_low_pass_is_first_order_at_its_cutoff() {
        // A ramp of 1 rad/s²: the filtered acceleration converges to 1, and a step in acceleration rises by
        // α = T/(T + 1/(2π f_c)) in the first sample.
        let mut f = GyroFilter::new(&spec(0.0, 20.0, 0.0), 1e-3);
        f.apply(&Vector3::zeros());
        let (_, a) = f.apply(&Vector3::new(1e-3, 0.0, 0.0));
        let alpha = 1e-3 / (1e-3 + 1.0 / (std::f64::consts::TAU * 20.0));
        assert!((a.x - alpha).abs() < 1e-12);
        let mut a = a;
        for k in 2..2000 {
            a = f.apply(&Vector3::new(k as f64 * 1e-3, 0.0, 0.0)).1;
        }
        assert!((a.x - 1.0).abs() < 1e-6, "{}", a.x);
    }

    #[test]
    fn a_new_spec_takes_over_without_a_jump() {
        let mut f = GyroFilter::new(&spec(40.0, 20.0, 0.0), 1e-3);
        for _ in 0..500 {
            f.apply(&Vector3::new(0.5, 0.0, 0.0));
        }
        f.set_spec(&spec(80.0, 30.0, 50.0));
        let (w, _) = f.apply(&Vector3::new(0.5, 0.0, 0.0));
        assert!((w.x - 0.5).abs() < 1e-9, "{}", w.x);
        assert_eq!(f.spec().cutoff_hz, 80.0);
    }

    /// White noise of σ through the 40 Hz Butterworth at 1 kHz: the noise power falls to the filter's noise
    /// bandwidth, f_c·π/(2n sin(π/2n)) = 44.4 Hz for n = 2, out of f_s/2: √(44.4/500) = 0.30 of σ.
    #[test]
    fn white_noise_is_cut_to_the_filters_bandwidth() {
        let mut f = GyroFilter::new(&spec(40.0, 20.0, 0.0), 1e-3);
        // A deterministic pseudo-random sequence (xorshift), uniform on [−√3, √3]: σ = 1.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 3f64.sqrt()
        };
        let (mut sum, n) = (0.0, 100_000);
        for _ in 0..n {
            let w = f.apply(&Vector3::new(next(), 0.0, 0.0)).0;
            sum += w.x * w.x;
        }
        let rms = (sum / f64::from(n)).sqrt();
        assert!((0.28..0.32).contains(&rms), "{rms}");
    }
}
