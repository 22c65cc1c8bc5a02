//! Frames, in one place. The autopilot speaks the paper's local frame, NWU (x north, y west, z up; body FLU); MAVLink
//! speaks NED (x north, y east, z down; body FRD). With T = diag(1, −1, −1), R_NED = T R_NWU T, so the Z-Y-X Euler
//! angles map as (φ, θ, ψ) → (φ, −θ, −ψ) and body rates as (p, q, r) → (p, −q, −r). The planet is PX4's azimuthal
//! equidistant projection around the local origin ([`GeoHome`]).

use nalgebra::Vector3;

use super::GeoHome;

/// PX4's CONSTANTS_RADIUS_OF_EARTH (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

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

impl GeoHome {
    /// Latitude and longitude (deg) of a local NWU position (PX4's `map_projection_reproject`).
    pub fn to_geo(&self, local: &Vector3<f64>) -> (f64, f64) {
        let (north, east) = (local.x, -local.y);
        let lat0 = self.lat_deg.to_radians();
        let lon0 = self.lon_deg.to_radians();
        let (x, y) = (north / EARTH_RADIUS_M, east / EARTH_RADIUS_M);
        let c = (x * x + y * y).sqrt();
        if c == 0.0 {
            return (self.lat_deg, self.lon_deg);
        }
        let (sin_c, cos_c) = c.sin_cos();
        let (sin_lat0, cos_lat0) = lat0.sin_cos();
        let lat = (cos_c * sin_lat0 + x * sin_c * cos_lat0 / c).clamp(-1.0, 1.0).asin();
        let lon = lon0 + (y * sin_c).atan2(c * cos_lat0 * cos_c - x * sin_lat0 * sin_c);
        (lat.to_degrees(), lon.to_degrees())
    }

    /// The local NWU horizontal position (x north, y west; m) of a latitude and longitude (deg), PX4's
    /// `map_projection_project`. z is 0.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> Vector3<f64> {
        let (sin_lat0, cos_lat0) = self.lat_deg.to_radians().sin_cos();
        let (sin_lat, cos_lat) = lat_deg.to_radians().sin_cos();
        let d_lon = (lon_deg - self.lon_deg).to_radians();
        let cos_d_lon = d_lon.cos();
        let arg = (sin_lat0 * sin_lat + cos_lat0 * cos_lat * cos_d_lon).clamp(-1.0, 1.0);
        let c = arg.acos();
        let k = if c.abs() > 0.0 { c / c.sin() } else { 1.0 };
        let north = k * (cos_lat0 * sin_lat - sin_lat0 * cos_lat * cos_d_lon) * EARTH_RADIUS_M;
        let east = k * cos_lat * d_lon.sin() * EARTH_RADIUS_M;
        Vector3::new(north, -east, 0.0)
    }

    /// Latitude and longitude in degE7, the MAVLink integer encoding.
    pub fn to_geo_e7(&self, local: &Vector3<f64>) -> (i32, i32) {
        let (lat, lon) = self.to_geo(local);
        ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32)
    }

    /// Altitude above mean sea level (m) of a local position.
    pub fn amsl(&self, local: &Vector3<f64>) -> f64 {
        self.alt_m + local.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_round_trips() {
        let home = GeoHome::default();
        for p in [Vector3::new(0.0, 0.0, 0.0), Vector3::new(100.0, -50.0, 0.0), Vector3::new(-800.0, 400.0, 0.0)] {
            let (lat, lon) = home.to_geo(&p);
            let back = home.to_local(lat, lon);
            assert!((back - p).norm() < 1e-6, "{p} -> {back}");
        }
        // 1 km north is about 0.009° of latitude; 1 km west is a smaller longitude.
        let (lat, lon) = home.to_geo(&Vector3::new(1000.0, 1000.0, 0.0));
        assert!((lat - home.lat_deg - 0.008993).abs() < 1e-5);
        assert!(lon < home.lon_deg);
    }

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
