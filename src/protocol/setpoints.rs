//! OFFBOARD setpoints: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT → the autopilot's local NWU
//! [`Setpoint`]. Frames follow ArduPilot's documented meanings: LOCAL_NED is relative to the local origin;
//! LOCAL_OFFSET_NED is an offset from the current position in NED axes; BODY_NED and BODY_OFFSET_NED are offsets
//! from the current position with x forward and y right along the current heading (velocity and acceleration
//! rotated the same way), and BODY_OFFSET_NED's yaw is relative to the current heading. Only the type_mask
//! combinations the sliding-mode controller can track are accepted: position; position + velocity; position +
//! velocity + acceleration; each with yaw, yaw rate, both or neither.

use mavlink::dialects::common::{
    MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;

use super::GeoHome;
use super::frames::{ned_to_nwu, yaw_from_ned};
use crate::autopilot::Setpoint;
use crate::model::State;

/// Which fields a type_mask leaves in use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Used {
    velocity: bool,
    acceleration: bool,
    yaw: bool,
    yaw_rate: bool,
}

fn used(mask: PositionTargetTypemask) -> Result<Used, String> {
    use PositionTargetTypemask as M;
    let group = |bits: [M; 3], what: &str| -> Result<bool, String> {
        match bits.iter().filter(|b| mask.contains(**b)).count() {
            0 => Ok(true),
            3 => Ok(false),
            _ => Err(format!("type_mask 0x{:04x}: {what} must be all used or all ignored", mask.bits())),
        }
    };
    let position = group(
        [
            M::POSITION_TARGET_TYPEMASK_X_IGNORE,
            M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
            M::POSITION_TARGET_TYPEMASK_Z_IGNORE,
        ],
        "x, y, z",
    )?;
    let velocity = group(
        [
            M::POSITION_TARGET_TYPEMASK_VX_IGNORE,
            M::POSITION_TARGET_TYPEMASK_VY_IGNORE,
            M::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
        ],
        "vx, vy, vz",
    )?;
    let acceleration = group(
        [
            M::POSITION_TARGET_TYPEMASK_AX_IGNORE,
            M::POSITION_TARGET_TYPEMASK_AY_IGNORE,
            M::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
        ],
        "afx, afy, afz",
    )?;
    if !position {
        return Err(format!(
            "type_mask 0x{:04x}: a position is required (position, +velocity, +acceleration)",
            mask.bits()
        ));
    }
    if acceleration && !velocity {
        return Err(format!("type_mask 0x{:04x}: acceleration needs velocity too", mask.bits()));
    }
    if acceleration && mask.contains(M::POSITION_TARGET_TYPEMASK_FORCE_SET) {
        return Err(format!("type_mask 0x{:04x}: force setpoints are not supported", mask.bits()));
    }
    Ok(Used {
        velocity,
        acceleration,
        yaw: !mask.contains(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE),
        yaw_rate: !mask.contains(M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE),
    })
}

/// The raw fields shared by both messages (NED, SI units; position as given).
struct Raw {
    position: [f64; 3],
    velocity: [f64; 3],
    acceleration: [f64; 3],
    yaw: f64,
    yaw_rate: f64,
}

fn check_finite(raw: &Raw, u: &Used) -> Result<(), String> {
    let bad = |name: &str| Err(format!("NaN or infinite {name}"));
    if !raw.position.iter().all(|v| v.is_finite()) {
        return bad("position");
    }
    if u.velocity && !raw.velocity.iter().all(|v| v.is_finite()) {
        return bad("velocity");
    }
    if u.acceleration && !raw.acceleration.iter().all(|v| v.is_finite()) {
        return bad("acceleration");
    }
    if u.yaw && !raw.yaw.is_finite() {
        return bad("yaw");
    }
    if u.yaw_rate && !raw.yaw_rate.is_finite() {
        return bad("yaw rate");
    }
    Ok(())
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Rotates a forward/right/down vector by the NED heading `yaw_ned` into NED.
fn body_to_ned(v: &Vector3<f64>, yaw_ned: f64) -> Vector3<f64> {
    let (s, c) = yaw_ned.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// SET_POSITION_TARGET_LOCAL_NED → a local setpoint, given the vehicle's current state.
pub fn from_local_ned(d: &SET_POSITION_TARGET_LOCAL_NED_DATA, state: &State) -> Result<Setpoint, String> {
    let u = used(d.type_mask)?;
    let raw = Raw {
        position: [d.x, d.y, d.z].map(f64::from),
        velocity: [d.vx, d.vy, d.vz].map(f64::from),
        acceleration: [d.afx, d.afy, d.afz].map(f64::from),
        yaw: f64::from(d.yaw),
        yaw_rate: f64::from(d.yaw_rate),
    };
    check_finite(&raw, &u)?;
    let heading_ned = -state.euler.z;
    let (p, v, a) = (v3(raw.position), v3(raw.velocity), v3(raw.acceleration));
    let (position, velocity, acceleration, yaw_ned) = match d.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => (ned_to_nwu(&p), v, a, raw.yaw),
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => (state.position + ned_to_nwu(&p), v, a, raw.yaw),
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED => {
            let rot = |x: &Vector3<f64>| body_to_ned(x, heading_ned);
            let yaw =
                if d.coordinate_frame == MavFrame::MAV_FRAME_BODY_OFFSET_NED { heading_ned + raw.yaw } else { raw.yaw };
            (state.position + ned_to_nwu(&rot(&p)), rot(&v), rot(&a), yaw)
        }
        other => {
            return Err(format!(
                "frame {} not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED)",
                other as u8
            ));
        }
    };
    Ok(assemble(position, ned_to_nwu(&velocity), ned_to_nwu(&acceleration), yaw_ned, raw.yaw_rate, &u))
}

/// SET_POSITION_TARGET_GLOBAL_INT → a local setpoint. `home_z` is home's height in the local frame (m), the datum
/// of the relative-altitude frames.
pub fn from_global_int(
    d: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    geo: &GeoHome,
    home_z: f64,
) -> Result<Setpoint, String> {
    let u = used(d.type_mask)?;
    if d.lat_int.unsigned_abs() > 900_000_000 || d.lon_int.unsigned_abs() > 1_800_000_000 {
        return Err(format!("latitude/longitude out of range ({} {})", d.lat_int, d.lon_int));
    }
    let z = match d.coordinate_frame {
        MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => f64::from(d.alt) - geo.alt_m,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => {
            home_z + f64::from(d.alt)
        }
        other => {
            return Err(format!("frame {} not supported (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT)", other as u8));
        }
    };
    let raw = Raw {
        position: [0.0, 0.0, z],
        velocity: [d.vx, d.vy, d.vz].map(f64::from),
        acceleration: [d.afx, d.afy, d.afz].map(f64::from),
        yaw: f64::from(d.yaw),
        yaw_rate: f64::from(d.yaw_rate),
    };
    check_finite(&raw, &u)?;
    let mut position = geo.to_local(f64::from(d.lat_int) * 1e-7, f64::from(d.lon_int) * 1e-7);
    position.z = z;
    let (v, a) = (v3(raw.velocity), v3(raw.acceleration));
    Ok(assemble(position, ned_to_nwu(&v), ned_to_nwu(&a), raw.yaw, raw.yaw_rate, &u))
}

fn assemble(
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
    yaw_ned: f64,
    yaw_rate_ned: f64,
    u: &Used,
) -> Setpoint {
    Setpoint {
        position: Some(position),
        velocity: u.velocity.then_some(velocity),
        acceleration: u.acceleration.then_some(acceleration),
        yaw: u.yaw.then(|| yaw_from_ned(yaw_ned)),
        yaw_rate: u.yaw_rate.then_some(-yaw_rate_ned),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const POS_ONLY: u16 = 0b1101_1111_1000; // vel, acc, yaw, yaw rate ignored (pymavlink's usual 3576)

    use crate::protocol::tests::setpoint_data as msg;

    fn state_at(p: Vector3<f64>, yaw_nwu: f64) -> State {
        State::at_rest(p, yaw_nwu, 0.0)
    }

    #[test]
    fn local_frames() {
        let here = state_at(Vector3::new(1.0, 2.0, 3.0), -FRAC_PI_2); // heading east
        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [5.0, 1.0, -2.0], 0.0), &here).unwrap();
        assert_eq!(sp.position, Some(Vector3::new(5.0, -1.0, 2.0)));
        assert_eq!((sp.velocity, sp.yaw, sp.yaw_rate), (None, None, None));

        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED, POS_ONLY, [1.0, 1.0, -1.0], 0.0), &here);
        assert_eq!(sp.unwrap().position, Some(Vector3::new(2.0, 1.0, 4.0)));

        // 1 m forward while heading east is 1 m east = 1 m towards −y (NWU).
        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_BODY_OFFSET_NED, 0x9f8, [1.0, 0.0, 0.0], 0.5), &here).unwrap();
        let p = sp.position.unwrap();
        assert!((p - Vector3::new(1.0, 1.0, 3.0)).norm() < 1e-9, "{p}");
        // Relative yaw: east + 0.5 rad in NED.
        assert!((sp.yaw.unwrap() - (-(FRAC_PI_2 + 0.5))).abs() < 1e-6);
        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_BODY_NED, 0x9f8, [0.0, 1.0, 0.0], 0.5), &here).unwrap();
        // 1 m right while heading east is 1 m south.
        assert!((sp.position.unwrap() - Vector3::new(0.0, 2.0, 3.0)).norm() < 1e-9);
        assert!((sp.yaw.unwrap() + 0.5).abs() < 1e-6);
    }

    #[test]
    fn masks() {
        let here = state_at(Vector3::zeros(), 0.0);
        let pv = 0b1101_1100_0000; // position + velocity
        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, pv, [1.0, 0.0, -1.0], 0.0), &here).unwrap();
        assert_eq!(sp.velocity, Some(Vector3::zeros()));
        assert_eq!(sp.acceleration, None);
        let pva_yaw = 0b1000_0000_0000;
        let sp = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, pva_yaw, [1.0, 0.0, -1.0], 0.0), &here).unwrap();
        assert!(sp.acceleration.is_some() && sp.yaw.is_some() && sp.yaw_rate.is_none());
        // FORCE_SET without acceleration (0x0ff8, seen in the wild) is accepted.
        assert!(from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, 0x0ff8, [1.0, 0.0, -1.0], 0.0), &here).is_ok());
        for bad in [0b1101_1111_1001u16, 0b1101_1111_1111, 0b1101_1110_0000, 0b1101_1000_0111] {
            assert!(from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, bad, [1.0, 0.0, -1.0], 0.0), &here).is_err());
        }
        let err = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [f32::NAN, 0.0, -1.0], 0.0), &here);
        assert!(err.unwrap_err().contains("NaN"));
        // NaN in a masked-out field is fine.
        assert!(
            from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_NED, POS_ONLY, [1.0, 0.0, -1.0], f32::NAN), &here).is_ok()
        );
        let err = from_local_ned(&msg(MavFrame::MAV_FRAME_LOCAL_ENU, POS_ONLY, [1.0, 0.0, -1.0], 0.0), &here);
        assert!(err.is_err());
    }

    #[test]
    fn global_frames() {
        let geo = GeoHome::default();
        let target = Vector3::new(30.0, -40.0, 0.0);
        let (lat, lon) = geo.to_geo_e7(&target);
        let d = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            time_boot_ms: 0,
            lat_int: lat,
            lon_int: lon,
            alt: 5.0,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(POS_ONLY),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        };
        let p = from_global_int(&d, &geo, 0.0).unwrap().position.unwrap();
        assert!((p - Vector3::new(30.0, -40.0, 5.0)).norm() < 0.02, "{p}");
        let amsl =
            SET_POSITION_TARGET_GLOBAL_INT_DATA { alt: 498.0, coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT, ..d };
        assert!((from_global_int(&amsl, &geo, 0.0).unwrap().position.unwrap().z - 10.0).abs() < 1e-9);
        let bad = SET_POSITION_TARGET_GLOBAL_INT_DATA { lat_int: 950_000_000, ..d };
        assert!(from_global_int(&bad, &geo, 0.0).is_err());
    }
}
