//! The state estimator: sensor samples ([`crate::world::measure`]) → the state the controllers fly and the telemetry
//! reports. An error-state Kalman filter in the manner of PX4's EKF2 (`src/modules/ekf2/EKF/`), simplified:
//!
//! - **Nominal state** p, v (inertial NWU, z up; m, m/s), q (body FLU → NWU), accelerometer bias b_a (m/s²) and gyro
//!   bias b_g (rad/s), propagated at every IMU sample.
//! - **Error state** δx = (δp, δv, δθ, δb_a, δb_g), 15 components, with the attitude error in the *global* frame,
//!   q_true = Exp(δθ) ⊗ q (Solà, "Quaternion kinematics for the error-state Kalman filter", arXiv:1711.02508,
//!   §7, the ESKF with global angular errors). The global error keeps
//!   tilt (δθ_x, δθ_y about north and west) and heading (δθ_z about up) apart, which the heading fusion uses.
//! - **Covariance propagation decimated**: the IMU terms of the transition matrix are accumulated over
//!   [`EstimatorSpec::predict_period_s`] (PX4's `EKF2_PREDICT_US`, 10 ms) and P is propagated once per period, and
//!   before any fusion.
//! - **Sequential scalar updates** with the Joseph form (written out for a scalar measurement, O(n²)), P symmetrised:
//!   GPS position (3) and velocity (3) against the nominal state *at the fix's measurement time* (a ring buffer of
//!   past nominal states), barometric altitude (1, through the ISA), and the magnetometer as heading only (1).
//! - **Innovation gates** of 5σ on each fused quantity (PX4's `EKF2_GPS_P_GATE`, `EKF2_GPS_V_GATE`,
//!   `EKF2_BARO_GATE`, `EKF2_HDG_GATE`), rejections counted.
//! - **Aiding and validity** (`aiding.rs`): which sources constrain the horizontal drift, how long the filter has
//!   dead-reckoned, the validity EKF2 publishes with its position (xy, z, v_xy, v_z, global), and, once GPS has
//!   stopped, EKF2's fake-position fusion at the last known position, which bounds the velocity and the drift.
//!   [`Estimator::status`] reports it all with the test ratios and accuracies of EKF2's `estimator_status`.
//!
//! Pure and deterministic: no I/O, no clock, no random draw. The true state is read only by [`Estimator::nees`],
//! which the tests use to judge the filter.

mod aiding;
mod eskf;
mod fuse;
#[cfg(test)]
mod tests;

pub use aiding::EstimatorStatus;
pub use eskf::Estimator;

use crate::world::sensors::baro::{ISA_EXPONENT, ISA_LAPSE_K_M, ISA_P0_PA, ISA_T0_K};
use nalgebra::Vector3;

/// Noise of the inertial sensor the filter is told about: its process noise. The sensor model's `ImuSpec` carries
/// the same four quantities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// Accelerometer white noise, 1σ per sample and axis (m/s²). PX4 SIH: 0.1.
    pub accel_noise_m_s2: f64,
    /// Gyro white noise, 1σ per sample and axis (rad/s). PX4 SIH: 0.01.
    pub gyro_noise_rad_s: f64,
    /// Accelerometer bias random walk: the bias' 1σ grows by this per √s ((m/s²)/√s). PX4 EKF2_ACC_B_NOISE: 0.003.
    pub accel_bias_walk: f64,
    /// Gyro bias random walk: the bias' 1σ grows by this per √s ((rad/s)/√s). PX4 EKF2_GYR_B_NOISE: 0.001.
    pub gyro_bias_walk: f64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        ImuNoise { accel_noise_m_s2: 0.1, gyro_noise_rad_s: 0.01, accel_bias_walk: 0.003, gyro_bias_walk: 0.001 }
    }
}

impl ImuNoise {
    /// Every σ finite and ≥ 0; errors name the field and what was found.
    pub fn validate(&self) -> Result<(), (String, String)> {
        non_negative("accel_noise_m_s2", self.accel_noise_m_s2)?;
        non_negative("gyro_noise_rad_s", self.gyro_noise_rad_s)?;
        non_negative("accel_bias_walk", self.accel_bias_walk)?;
        non_negative("gyro_bias_walk", self.gyro_bias_walk)
    }
}

/// The estimator's configuration: initial uncertainty, measurement floors, gates, the earth's field and the
/// barometer's reference. PX4's EKF2 parameter each field stands for is named; where the default differs from
/// PX4's, the field says why.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSpec {
    /// Covariance prediction period (s); default 0.01 (PX4 `EKF2_PREDICT_US` = 10 000 µs). The nominal state is
    /// still propagated at every IMU sample.
    pub predict_period_s: f64,
    /// Initial position 1σ per axis (m); default 0.5 (PX4 initialises from `EKF2_GPS_P_NOISE` = 0.5).
    pub init_position_sigma_m: f64,
    /// Initial velocity 1σ per axis (m/s); default 0.5 (PX4 `EKF2_GPS_V_NOISE` = 0.5).
    pub init_velocity_sigma_m_s: f64,
    /// Initial tilt 1σ about north and west (rad); default 0.1 (PX4 `EKF2_ANGERR_INIT` = 0.1).
    pub init_tilt_sigma_rad: f64,
    /// Initial heading 1σ (rad); default 0.1 (PX4 `EKF2_ANGERR_INIT`).
    pub init_yaw_sigma_rad: f64,
    /// Initial accelerometer bias 1σ per axis (m/s²); default 0.2 (PX4 `EKF2_ABIAS_INIT` = 0.2).
    pub init_accel_bias_sigma_m_s2: f64,
    /// Initial gyro bias 1σ per axis (rad/s); default 0.1 (PX4 `EKF2_GBIAS_INIT` = 0.1).
    pub init_gyro_bias_sigma_rad_s: f64,
    /// Lower limit on the GPS horizontal and vertical position 1σ, applied to the receiver's reported accuracy (m);
    /// default 0.01. PX4's `EKF2_GPS_P_NOISE` (0.5) plays this part for real receivers whose reported accuracy is
    /// optimistic; the simulated receiver reports the σ it draws with, so the floor only guards against zero.
    pub gps_position_noise_min_m: f64,
    /// Lower limit on the GPS speed 1σ, applied to the receiver's reported accuracy (m/s); default 0.01 (PX4
    /// `EKF2_GPS_V_NOISE`, 0.3, for the same reason as above).
    pub gps_velocity_noise_min_m_s: f64,
    /// GPS position innovation gate (σ); default 5 (PX4 `EKF2_GPS_P_GATE`).
    pub gps_position_gate: f64,
    /// GPS velocity innovation gate (σ); default 5 (PX4 `EKF2_GPS_V_GATE`).
    pub gps_velocity_gate: f64,
    /// Fewest satellites for a fix to be fused; default 6 (PX4 `EKF2_REQ_NSATS`). Only 3-D fixes are fused.
    pub gps_min_satellites: u8,
    /// Barometer pressure noise, 1σ (Pa); default 1 (PX4 SIH's barometer), turned into metres through the ISA
    /// pressure gradient at the measured altitude (≈ 0.085 m at sea level). PX4's `EKF2_BARO_NOISE` (3.5 m) also
    /// covers a real barometer's drift, which this filter does not model.
    pub baro_noise_pa: f64,
    /// Barometer innovation gate (σ); default 5 (PX4 `EKF2_BARO_GATE`).
    pub baro_gate: f64,
    /// Altitude of the local origin above mean sea level (m): the reference of [`altitude_at_pressure`]; default 0.
    pub home_altitude_amsl_m: f64,
    /// Magnetometer noise, 1σ per axis (gauss); default 0.02 (PX4 SIH's magnetometer; PX4 `EKF2_MAG_NOISE` 0.05).
    pub mag_noise_gauss: f64,
    /// Magnetic declination, east of true north positive (degrees); default 0 (PX4 `EKF2_MAG_DECL`).
    pub mag_declination_deg: f64,
    /// Heading innovation gate (σ); default 5 (PX4 `EKF2_HDG_GATE` is 2.6; five as the other gates).
    pub heading_gate: f64,
    /// Without a GPS fix fused for this long the filter is dead reckoning (s); default 5 (PX4 `EKF2_NOAID_TOUT`
    /// = 5 000 000 µs). Past it the horizontal position and velocity are invalid.
    pub dead_reckoning_timeout_s: f64,
    /// 1σ of the fake position fused at the last known position while nothing aids the horizontal position in the
    /// air (m); default 10 (PX4 `EKF2_NOAID_NOISE`). Below 1 m it counts as 1 m, as EKF2 floors it.
    pub noaid_noise_m: f64,
    /// Gravity (m/s²); default 9.81, the shipped airframes' `gravity_m_s2`.
    pub gravity_m_s2: f64,
    /// Accelerometer full scale per axis (m/s²): samples are clipped to it as a sensor saturates; default 1961
    /// (±200 g, a high-g MEMS range). Flight stays far inside a flight-control IMU's ±16 g, but the world's ground
    /// stops a descending vehicle within one plant step (1 ms): a touchdown at the land speed (0.7 m/s) is one
    /// 70 g sample, where a real airframe's gear spreads the same change of velocity over tens of milliseconds.
    /// Clipped at 16 g, that sample loses 0.5 m/s of vertical velocity at every touchdown: GPS puts it right within
    /// a second, but without GPS the estimate slid away on the ground and the vehicle, holding it, tipped over
    /// (issue 18). ±200 g passes touchdowns up to 2 m/s whole and still keeps absurd samples finite.
    pub accel_range_m_s2: f64,
    /// Gyro full scale per axis (rad/s): samples are clipped to it; default 34.9 (±2000 °/s).
    pub gyro_range_rad_s: f64,
    /// Velocity 1σ growth while no IMU sample arrives ((m/s)/√s); default 2. The estimate is held, its velocity
    /// uncertainty grows as a random walk of this size.
    pub no_imu_velocity_walk: f64,
    /// Attitude 1σ growth while no IMU sample arrives (rad/√s); default 0.2.
    pub no_imu_attitude_walk: f64,
    /// Control period assumed while no IMU sample arrives (s); default 0.001 (the 1 kHz tick). Replaced by the
    /// last valid sample's `dt` once one has arrived.
    pub tick_s: f64,
}

impl Default for EstimatorSpec {
    fn default() -> Self {
        EstimatorSpec {
            predict_period_s: 0.01,
            init_position_sigma_m: 0.5,
            init_velocity_sigma_m_s: 0.5,
            init_tilt_sigma_rad: 0.1,
            init_yaw_sigma_rad: 0.1,
            init_accel_bias_sigma_m_s2: 0.2,
            init_gyro_bias_sigma_rad_s: 0.1,
            gps_position_noise_min_m: 0.01,
            gps_velocity_noise_min_m_s: 0.01,
            gps_position_gate: 5.0,
            gps_velocity_gate: 5.0,
            gps_min_satellites: 6,
            baro_noise_pa: 1.0,
            baro_gate: 5.0,
            home_altitude_amsl_m: 0.0,
            mag_noise_gauss: 0.02,
            mag_declination_deg: 0.0,
            heading_gate: 5.0,
            dead_reckoning_timeout_s: 5.0,
            noaid_noise_m: 10.0,
            gravity_m_s2: 9.81,
            accel_range_m_s2: 1961.3,
            gyro_range_rad_s: 34.9,
            no_imu_velocity_walk: 2.0,
            no_imu_attitude_walk: 0.2,
            tick_s: 0.001,
        }
    }
}

impl EstimatorSpec {
    /// Every field in range; the error names the key (relative to the table) and what was expected.
    pub fn validate(&self) -> Result<(), (String, String)> {
        positive("predict_period_s", self.predict_period_s)?;
        positive("init_position_sigma_m", self.init_position_sigma_m)?;
        positive("init_velocity_sigma_m_s", self.init_velocity_sigma_m_s)?;
        positive("init_tilt_sigma_rad", self.init_tilt_sigma_rad)?;
        positive("init_yaw_sigma_rad", self.init_yaw_sigma_rad)?;
        positive("init_accel_bias_sigma_m_s2", self.init_accel_bias_sigma_m_s2)?;
        positive("init_gyro_bias_sigma_rad_s", self.init_gyro_bias_sigma_rad_s)?;
        positive("gps_position_noise_min_m", self.gps_position_noise_min_m)?;
        positive("gps_velocity_noise_min_m_s", self.gps_velocity_noise_min_m_s)?;
        positive("gps_position_gate", self.gps_position_gate)?;
        positive("gps_velocity_gate", self.gps_velocity_gate)?;
        positive("baro_noise_pa", self.baro_noise_pa)?;
        positive("baro_gate", self.baro_gate)?;
        if !(self.home_altitude_amsl_m.is_finite() && (-500.0..=11_000.0).contains(&self.home_altitude_amsl_m)) {
            return Err((
                "home_altitude_amsl_m".into(),
                format!("an altitude in the ISA troposphere, -500 to 11000 m, found {}", self.home_altitude_amsl_m),
            ));
        }
        positive("mag_noise_gauss", self.mag_noise_gauss)?;
        if !(self.mag_declination_deg.is_finite() && self.mag_declination_deg.abs() <= 180.0) {
            return Err((
                "mag_declination_deg".into(),
                format!("an angle from -180 to 180 degrees, found {}", self.mag_declination_deg),
            ));
        }
        positive("heading_gate", self.heading_gate)?;
        positive("dead_reckoning_timeout_s", self.dead_reckoning_timeout_s)?;
        positive("noaid_noise_m", self.noaid_noise_m)?;
        positive("gravity_m_s2", self.gravity_m_s2)?;
        positive("accel_range_m_s2", self.accel_range_m_s2)?;
        positive("gyro_range_rad_s", self.gyro_range_rad_s)?;
        non_negative("no_imu_velocity_walk", self.no_imu_velocity_walk)?;
        non_negative("no_imu_attitude_walk", self.no_imu_attitude_walk)?;
        positive("tick_s", self.tick_s)
    }
}

fn positive(key: &str, v: f64) -> Result<(), (String, String)> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err((key.to_string(), format!("a finite number > 0, found {v}"))) }
}

fn non_negative(key: &str, v: f64) -> Result<(), (String, String)> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err((key.to_string(), format!("a finite number >= 0, found {v}"))) }
}

/// 1σ of the estimate per axis, as EKF2 reports in ESTIMATOR_STATUS / EKF_STATUS_REPORT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StdDev {
    /// Position, NWU (m).
    pub position: Vector3<f64>,
    /// Velocity, NWU (m/s).
    pub velocity: Vector3<f64>,
    /// Attitude error about the inertial axes (rad): x, y the tilt about north and west, z the heading.
    pub attitude: Vector3<f64>,
}

/// Normalised estimation error squared, e^T P⁻¹ e, of each 3-component block; each is χ²(3) distributed (mean 3)
/// when the filter is consistent. Infinite when the block's covariance is not positive definite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nees {
    /// Position block.
    pub position: f64,
    /// Velocity block.
    pub velocity: f64,
    /// Attitude block (the global rotation error Log(q_true ⊗ q̂⁻¹)).
    pub attitude: f64,
}

/// Static pressure (Pa) at `alt_m` metres above the local origin, the origin lying `ref_amsl_m` above mean sea
/// level: the ISA troposphere (ICAO Doc 7488, ISO 2533), p = p₀ (1 − L h / T₀)^(g₀M/(RL)) with h = ref + alt AMSL.
pub fn pressure_at_altitude(alt_m: f64, ref_amsl_m: f64) -> f64 {
    crate::world::sensors::pressure_at_altitude(alt_m + ref_amsl_m)
}

/// Altitude above the local origin (m) at static pressure `p_pa` (Pa), the origin lying `ref_amsl_m` above mean
/// sea level: the inverse of [`pressure_at_altitude`]. Non-finite for a non-positive or non-finite pressure.
pub fn altitude_at_pressure(p_pa: f64, ref_amsl_m: f64) -> f64 {
    if !(p_pa.is_finite() && p_pa > 0.0) {
        return f64::NAN;
    }
    crate::world::sensors::altitude_at_pressure(p_pa) - ref_amsl_m
}

/// |dp/dh| of the ISA at altitude `alt_m` above an origin `ref_amsl_m` AMSL (Pa/m): ρ g₀, about 12 Pa/m at sea level.
fn pressure_gradient(alt_m: f64, ref_amsl_m: f64) -> f64 {
    let h = alt_m + ref_amsl_m;
    let ratio = (1.0 - ISA_LAPSE_K_M * h / ISA_T0_K).max(1e-6);
    ISA_P0_PA * ISA_EXPONENT * ISA_LAPSE_K_M / ISA_T0_K * ratio.powf(ISA_EXPONENT - 1.0)
}
