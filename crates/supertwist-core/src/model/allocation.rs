//! The mixer of eq. (5) and its inverse, and control allocation with priorities: PX4's sequential desaturation
//! with airmode off (`MC_AIRMODE` 0), in rotor ω² space.
//!
//! PX4 `src/modules/control_allocator/ControlAllocation/ControlAllocationSequentialDesaturation.cpp`,
//! `mixAirmodeDisabled`, `mixYaw`, `desaturateActuators` and `computeDesaturationGain`: the command is mixed
//! without yaw; the collective thrust is lowered (never raised) until no rotor asks for more than it can give; the
//! roll and then the pitch torque are cut if a rotor is still out of range; yaw is added last and cut as far as
//! needed to fit a range whose top is raised by 15 % (some yaw response at full thrust), and that overshoot is then
//! taken out of the thrust alone. What is left out of range is clipped. Roll and pitch keep the vehicle upright;
//! yaw is the cheapest axis to lose, and thrust gives way to attitude rather than the reverse (airmode off: thrust
//! is never increased to make room, so a vehicle at idle on the ground cannot be lifted by a torque request).
//! One departure from PX4 ([`YAW_HEADROOM`]): once roll and pitch have cost thrust, yaw is given up to win it back,
//! up to the thrust asked and no further.
//!
//! PX4 works on normalised rotor thrusts in [0, 1] (`_actuator_min` 0, `_actuator_max` 1 for motors; spin-up idle
//! is applied by the output driver after allocation). A rotor's thrust is k_F ω², so PX4's normalised thrust is
//! ω²/ω²_max: the map is linear, and every gain of the sequence is the same in either space. Here the range is
//! [0, ω²_max] and the axis directions are the columns of the inverse of eq. (5) ([`mix_inverse`] of a unit input).

use super::Airframe;

/// Eq. (5): control inputs (U_z N, U_φ U_θ U_ψ N m) from the squared rotor speeds ω_i² ((rad/s)²).
pub fn mix(airframe: &Airframe, w2: &[f64; 4]) -> [f64; 4] {
    let kf = airframe.k_f;
    let lk = airframe.arm_m * kf;
    [
        kf * (w2[0] + w2[1] + w2[2] + w2[3]),
        lk * (w2[3] - w2[1]),
        lk * (w2[2] - w2[0]),
        airframe.k_m * (-w2[0] + w2[1] - w2[2] + w2[3]),
    ]
}

/// The exact inverse of eq. (5): squared rotor speeds ω_i² ((rad/s)²) that produce `u`. A component may come out
/// negative when `u` asks for more than the rotors can give; the caller clamps.
pub fn mix_inverse(airframe: &Airframe, u: &[f64; 4]) -> [f64; 4] {
    let a = u[0] / airframe.k_f;
    let b = u[1] / (airframe.arm_m * airframe.k_f);
    let c = u[2] / (airframe.arm_m * airframe.k_f);
    let d = u[3] / airframe.k_m;
    let odd = 0.5 * (a - d); // ω₁² + ω₃²
    let even = 0.5 * (a + d); // ω₂² + ω₄²
    [0.5 * (odd - c), 0.5 * (even - b), 0.5 * (odd + c), 0.5 * (even + b)]
}

/// PX4 `mixYaw`: the top of the range is raised by this fraction of its width while yaw is desaturated, and the
/// excess then comes out of the thrust ("allow some yaw response at maximum thrust").
///
/// One departure from PX4: the headroom is given only while roll and pitch have left the thrust as asked. Once
/// they have already cost thrust (a rotor at its limit holding the attitude: a weak motor, or a heavy vehicle with
/// its centre of gravity off), the vehicle has no thrust to spare, and a yaw held out of it is a vehicle held on
/// heading while it sinks. With one motor at half efficiency, PX4's rule holds yaw out of the whole thrust margin
/// (yaw balanced, the other pair can give no more than the weak rotor's pair: 85 % of the x500's weight; measured,
/// the vehicle sank at 4 m/s). Here yaw gives way: the pair of rotors that still has room is raised
/// ([`raise_free_pair`]) until the thrust is the thrust asked, the vehicle spins about itself, and with the
/// correction block at the flown yaw it keeps its track.
const YAW_HEADROOM: f64 = 0.15;

/// PX4 `computeDesaturationGain` skips rotors whose share of an axis is weak (below 0.2 in PX4's normalised
/// effectiveness), so that a gain is never computed by dividing by almost nothing. Here: below this fraction of the
/// axis's largest share. On the "+" quadcopter every share is either zero or equal, so only the zeros are skipped.
const WEAK_SHARE: f64 = 0.2;

/// Squared rotor speeds ((rad/s)²) for the command `u` = (U_z N, U_φ U_θ U_ψ N m), each within [0, `w2_max`],
/// allocated with PX4's airmode-off priorities (see the module documentation). A command that fits passes exactly
/// ([`mix_inverse`]); one that does not keeps roll and pitch before thrust, and thrust (never raised) before yaw.
pub fn mix_saturated(airframe: &Airframe, u: &[f64; 4], w2_max: f64) -> [f64; 4] {
    let exact = mix_inverse(airframe, u);
    if exact.iter().all(|w| (0.0..=w2_max).contains(w)) {
        return exact;
    }
    let axis = |i: usize| {
        let mut unit = [0.0; 4];
        unit[i] = 1.0;
        mix_inverse(airframe, &unit)
    };
    let (thrust, roll, pitch, yaw) = (axis(0), axis(1), axis(2), axis(3));
    // mixAirmodeDisabled: mix without yaw, lower the thrust only, then cut roll, then pitch.
    let mut w = mix_inverse(airframe, &[u[0], u[1], u[2], 0.0]);
    let asked = w.iter().sum::<f64>();
    desaturate(&mut w, &thrust, w2_max, true);
    desaturate(&mut w, &roll, w2_max, false);
    desaturate(&mut w, &pitch, w2_max, false);
    // Where roll and pitch have cost thrust, yaw is given up to win it back (see YAW_HEADROOM).
    let short = w.iter().sum::<f64>() < asked * (1.0 - 1e-12);
    if short {
        raise_free_pair(&mut w, &yaw, asked, w2_max);
    }
    // mixYaw: add yaw, cut it to fit a range 15 % taller (no taller once thrust was short), then take the excess
    // out of the thrust only.
    let headroom = if short { 0.0 } else { YAW_HEADROOM };
    for i in 0..4 {
        w[i] += u[3] * yaw[i];
    }
    desaturate(&mut w, &yaw, w2_max * (1.0 + headroom), false);
    desaturate(&mut w, &thrust, w2_max, true);
    // ControlAllocation::clipActuatorSetpoint.
    w.map(|v| v.clamp(0.0, w2_max))
}

/// Gives yaw up for thrust: raises the pair of rotors that turn the same way (the yaw axis `yaw` raises one pair
/// and lowers the other) and still have room, by as much as brings the sum of `w` back to `asked` or the pair's
/// fullest rotor to `w2_max`. Raising a pair together changes neither roll nor pitch, only the thrust and the yaw
/// torque.
fn raise_free_pair(w: &mut [f64; 4], yaw: &[f64; 4], asked: f64, w2_max: f64) {
    let need = 0.5 * (asked - w.iter().sum::<f64>());
    let room = |side: f64| {
        (0..4).filter(|&i| yaw[i] * side > 0.0).map(|i| w2_max - w[i]).fold(f64::INFINITY, f64::min).max(0.0)
    };
    let (up, down) = (room(1.0), room(-1.0));
    let (side, lift) = if up >= down { (1.0, up.min(need)) } else { (-1.0, down.min(need)) };
    if lift > 0.0 {
        for i in 0..4 {
            if yaw[i] * side > 0.0 {
                w[i] += lift;
            }
        }
    }
}

/// PX4 `desaturateActuators`: moves `w` along the axis `d` by the gain that relieves the saturation, then by half
/// the gain that is left (the second pass settles a rotor pushed out by the first). With `reduce_only` the move is
/// skipped if it would raise the rotors (PX4's `increase_only` on its thrust column, which points the other way:
/// "only reduce thrust").
fn desaturate(w: &mut [f64; 4], d: &[f64; 4], w2_max: f64, reduce_only: bool) {
    let gain = desaturation_gain(w, d, w2_max);
    if reduce_only && gain > 0.0 {
        return;
    }
    for i in 0..4 {
        w[i] += gain * d[i];
    }
    let gain = 0.5 * desaturation_gain(w, d, w2_max);
    for i in 0..4 {
        w[i] += gain * d[i];
    }
}

/// PX4 `computeDesaturationGain`: for each rotor out of [0, `w2_max`] the gain along `d` that brings it back to its
/// bound; the result is the most negative plus the most positive of them (each 0 if none), which relieves the worst
/// rotor on each side as far as one move along `d` can.
fn desaturation_gain(w: &[f64; 4], d: &[f64; 4], w2_max: f64) -> f64 {
    let strongest = d.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let (mut k_min, mut k_max) = (0.0_f64, 0.0_f64);
    for i in 0..4 {
        if d[i].abs() < WEAK_SHARE * strongest || d[i] == 0.0 {
            continue;
        }
        let bound = if w[i] < 0.0 {
            0.0
        } else if w[i] > w2_max {
            w2_max
        } else {
            continue;
        };
        let k = (bound - w[i]) / d[i];
        k_min = k_min.min(k);
        k_max = k_max.max(k);
    }
    k_min + k_max
}

#[cfg(test)]
mod tests;
