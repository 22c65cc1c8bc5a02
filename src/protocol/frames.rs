//! Frames, in one place. The autopilot speaks the paper's local frame, NWU (x north, y west, z up; body FLU); MAVLink
//! speaks NED (x north, y east, z down; body FRD). With T = diag(1, −1, −1), R_NED = T R_NWU T, so the Z-Y-X Euler
//! angles map as (φ, θ, ψ) → (φ, −θ, −ψ) and body rates as (p, q, r) → (p, −q, −r). The planet's projection around the
//! local origin is [`crate::geo::GeoHome`]'s.

use nalgebra::Vector3;

/// A vector in the local NWU frame → NED (m, m/s, m/s²).
pub fn nwu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, -v.z)
}

/// A vector in NED → the local NWU frame (the map is its own inverse).
pub fn ned_to_nwu(v: &Vector3<f64>) -> Vector3<f64> {
    nwu_to_ned(v)
}

/// Z-Y-X Euler angles (φ, θ, ψ) in NWU/FLU → MAVLink's (roll, pitch, yaw) in NED/FRD (rad), yaw wrapped to (−π, π].
pub fn euler_to_ned(euler: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(euler.x, -euler.y, wrap_pi(-euler.z))
}

/// Body rates (p, q, r) in FLU → FRD (rad/s).
pub fn rates_to_frd(rates: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(rates.x, -rates.y, -rates.z)
}

/// A NED heading (rad) → ψ in NWU (rad).
pub fn yaw_from_ned(yaw_ned: f64) -> f64 {
    -yaw_ned
}

/// Wraps an angle to (−π, π] (rad).
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI { w + std::f64::consts::TAU } else { w }
}

/// The quaternion (w, x, y, z) of Z-Y-X Euler angles (roll, pitch, yaw), Hamilton convention as MAVLink's.
pub fn quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
}

/// A heading in NED (rad) → centidegrees in [0, 36000).
pub fn heading_cdeg(yaw_ned: f64) -> u16 {
    let d = yaw_ned.to_degrees().rem_euclid(360.0);
    ((d * 100.0).round() as u32 % 36000) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_and_headings() {
        // ψ = −π/2 in NWU is east: +90° in NED.
        let e = euler_to_ned(&Vector3::new(0.1, 0.2, -std::f64::consts::FRAC_PI_2));
        assert!((e.x - 0.1).abs() < 1e-12 && (e.y + 0.2).abs() < 1e-12);
        assert!((e.z - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(heading_cdeg(e.z), 9000);
        assert_eq!(heading_cdeg(-0.0001), 35999);
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        let q = quaternion(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q[0] - q[3]).abs() < 1e-12 && q[1] == 0.0 && q[2] == 0.0);
    }
}
