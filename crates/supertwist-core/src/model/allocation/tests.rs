//! The airmode-off allocation on the x500: what fits passes, what does not keeps roll and pitch, gives up yaw, and
//! never gains thrust beyond the thrust asked.

use super::mix_saturated;
use crate::control::tests::x500;
use crate::model::{Airframe, mix, mix_inverse};

fn w2_max(af: &Airframe) -> f64 {
    af.omega_max().expect("the x500 has rotors").powi(2)
}

fn inside(w: &[f64; 4], w2_max: f64) -> bool {
    w.iter().all(|v| (0.0..=w2_max).contains(v))
}

/// The hover thrust of the x500 (N).
fn hover(af: &Airframe) -> f64 {
    af.mass_kg * af.gravity_m_s2
}

#[test]
fn a_command_that_fits_passes_exactly() {
    let af = x500();
    let u = [hover(&af), 0.3, -0.2, 0.02];
    let exact = mix_inverse(&af, &u);
    assert!(inside(&exact, w2_max(&af)));
    assert_eq!(mix_saturated(&af, &u, w2_max(&af)), exact);
}

#[test]
fn roll_and_pitch_are_kept_and_yaw_is_lost() {
    let af = x500();
    let max = w2_max(&af);
    // At hover, roll and pitch torques that fit alone, and a yaw torque that does not fit beside them.
    let u = [hover(&af), 1.5, -1.0, 0.6];
    assert!(inside(&mix_inverse(&af, &[u[0], u[1], u[2], 0.0]), max));
    assert!(!inside(&mix_inverse(&af, &u), max));
    let w = mix_saturated(&af, &u, max);
    assert!(inside(&w, max));
    let got = mix(&af, &w);
    assert!((got[1] - u[1]).abs() < 1e-9, "roll {} of {}", got[1], u[1]);
    assert!((got[2] - u[2]).abs() < 1e-9, "pitch {} of {}", got[2], u[2]);
    assert!(got[3] > 0.0 && got[3] < u[3], "yaw {} of {}: given up in part, same sign", got[3], u[3]);
    assert!(got[0] <= u[0] + 1e-9, "thrust {} above the command {}", got[0], u[0]);
}

#[test]
fn full_thrust_with_roll_keeps_the_roll_and_lowers_the_thrust() {
    let af = x500();
    let max = w2_max(&af);
    let full = af.thrust_max();
    let u = [full, 2.0, 0.0, 0.0];
    let w = mix_saturated(&af, &u, max);
    assert!(inside(&w, max));
    let got = mix(&af, &w);
    assert!((got[1] - u[1]).abs() < 1e-9, "roll {} of {}", got[1], u[1]);
    assert!(got[0] < full, "thrust {} not lowered from {full}", got[0]);
    // Lowered only as far as the roll needs: the loaded rotor sits at the top.
    assert!((w.iter().copied().fold(0.0, f64::max) - max).abs() < 1e-6 * max);
}

#[test]
fn thrust_is_never_raised_to_make_room() {
    let af = x500();
    let max = w2_max(&af);
    // Near idle, a roll torque that would need a rotor below zero: airmode off cuts the roll instead of lifting.
    let idle = 0.2 * hover(&af);
    let u = [idle, 3.0, 0.0, 0.3];
    let w = mix_saturated(&af, &u, max);
    assert!(inside(&w, max));
    let got = mix(&af, &w);
    assert!(got[0] <= idle + 1e-9, "thrust {} above the command {idle}", got[0]);
    assert!(got[1] > 0.0 && got[1] < u[1], "roll {} of {}: cut, same sign", got[1], u[1]);
}

#[test]
fn every_result_lies_inside_the_range() {
    let af = x500();
    let max = w2_max(&af);
    let full = af.thrust_max();
    let mut worst_thrust_gain = f64::NEG_INFINITY;
    for uz in [-5.0, 0.0, 0.3 * full, hover(&af), 0.9 * full, full, 1.3 * full] {
        for tr in [-20.0, -2.0, 0.0, 1.0, 20.0] {
            for tp in [-15.0, -0.5, 0.0, 3.0] {
                for ty in [-5.0, -0.1, 0.0, 0.4, 5.0] {
                    let u = [uz, tr, tp, ty];
                    let w = mix_saturated(&af, &u, max);
                    assert!(inside(&w, max), "u = {u:?} gave ω² = {w:?}");
                    worst_thrust_gain = worst_thrust_gain.max(mix(&af, &w)[0] - uz.max(0.0));
                }
            }
        }
    }
    assert!(worst_thrust_gain <= 1e-9, "thrust raised by {worst_thrust_gain} N");
}

#[test]
fn once_roll_costs_thrust_yaw_is_given_up_to_win_it_back() {
    let af = x500();
    let max = w2_max(&af);
    // Full thrust with a roll torque: the roll pair (rotors 2, 4) saturates, PX4's sequence lowers the thrust to
    // t = max − d, and with yaw held the pitch pair (1, 3) would stay at t. Here it is raised to the top: the roll
    // and pitch torques are kept exactly, and the thrust won back costs a yaw torque.
    let u = [af.thrust_max(), 2.0, 0.0, 0.0];
    let d = u[1] / (2.0 * af.arm_m * af.k_f);
    let w = mix_saturated(&af, &u, max);
    assert!(inside(&w, max));
    let got = mix(&af, &w);
    assert!((got[1] - u[1]).abs() < 1e-9 && got[2].abs() < 1e-9, "roll/pitch {:?}", &got[1..3]);
    assert!((w[0] - max).abs() < 1e-6 * max && (w[2] - max).abs() < 1e-6 * max, "pitch pair not at the top: {w:?}");
    let yaw_held = af.k_f * 4.0 * (max - d);
    assert!(got[0] > yaw_held + 0.5, "thrust {} not above the {yaw_held} N of yaw held", got[0]);
    assert!(got[3] < 0.0, "yaw {} : the raised pair turns the vehicle", got[3]);
}

#[test]
fn a_yaw_command_never_takes_thrust_that_roll_and_pitch_already_cut() {
    let af = x500();
    let max = w2_max(&af);
    // As above, with a yaw command that the 15 % headroom would pay for out of the thrust: no headroom here.
    let u = [af.thrust_max(), 2.0, 0.0, 0.5];
    let without = mix(&af, &mix_saturated(&af, &[u[0], u[1], u[2], 0.0], max))[0];
    let got = mix(&af, &mix_saturated(&af, &u, max));
    assert!(got[0] >= without - 1e-9 * without, "thrust {} below {without}: yaw took it", got[0]);
}
