//! The gains an airframe file that leaves out a controller's `[gains.*]` table (or `[gains.limits]`) flies with:
//! those `sitl/x500.toml` carries, the built-in airframe every mission and `sitl` fly by default. They were tuned
//! for the x500 with its motor lag, and `sitl/paper.toml` carries the same fuzzy gains; an airframe of very
//! different size or actuators should write its own tables. A test keeps them equal to the file.

use super::Discretization;
use super::{
    AstSmcGains, AxisAst, AxisSt, FuzzyAxis, FuzzyGains, Limits, PidAxis, PidGains, SmcAxis, SmcGains, StSmcGains,
};
use crate::control::differentiator::{DEFAULT_BANDWIDTH_RAD_S, DifferentiatorKind};

impl Default for Limits {
    /// A 35° tilt limit: PX4's MPC_TILTMAX_AIR default, and both shipped airframes' value; the correction block at
    /// the flown yaw, as `sitl/x500.toml` says.
    fn default() -> Self {
        Limits {
            tilt_max_deg: 35.0,
            correction_yaw: crate::control::CorrectionYaw::Flown,
            attitude_model: crate::control::AttitudeModel::RigidBody,
            thrust_xy_margin: crate::control::common::DEFAULT_THRUST_XY_MARGIN,
        }
    }
}

impl Default for StSmcGains {
    /// The x500's: c₂ = 2C and c₁ ≥ 3.46 √C on every axis (eq. (17)), the implicit law, the command filter at
    /// 30 rad/s on the tilt references, a design period of 1/λ for yaw, and for x, y (with λ = 2.5), z, roll and
    /// pitch (with C = 100) the robustness campaign's choice for a calm attitude (`sitl/x500.toml` says how).
    fn default() -> Self {
        let axis = |lambda, c1, c2, perturbation_bound, w_max, period_s| AxisSt {
            lambda,
            c1,
            c2,
            perturbation_bound,
            w_max,
            period_s,
        };
        StSmcGains {
            x: axis(2.5, 1.78885, 0.4, 0.2, 5.0, 0.75),
            y: axis(2.5, 1.78885, 0.4, 0.2, 5.0, 0.75),
            z: axis(2.0, 4.0, 2.0, 1.0, 5.0, 0.2),
            roll: axis(8.0, 40.0, 200.0, 100.0, 200.0, 0.125),
            pitch: axis(8.0, 40.0, 200.0, 100.0, 200.0, 0.125),
            yaw: axis(3.0, 5.65685, 4.0, 2.0, 20.0, 0.333),
            differentiator_lipschitz: 200.0,
            differentiator: DifferentiatorKind::Linear,
            differentiator_bandwidth_rad_s: DEFAULT_BANDWIDTH_RAD_S,
            discretization: Discretization::Implicit,
        }
    }
}

impl Default for AstSmcGains {
    /// The x500's: each axis starts from the ST-SMC's c₁, c₂, λ, w_max and design period (so ε = c₂/(2c₁)), and the
    /// same command filter on the tilt references, with
    /// α_m about c₁/4 (which keeps α_m > 2ε on every axis), α_max about 4c₁, ω₁ about c₁ per second and γ₁ = 2 (α can
    /// double in a second and fall to α_m in 0.75 s) except roll and pitch at 5c₁ per second (a weak rotor's spin
    /// needs the gain within a few tenths of a second), η = c₁/10 per second, μ three RMS of the high-pass part of s averaged
    /// over 1 s, with floors of 2 cm/s (x, y, z) and 0.01 rad/s (roll, pitch, yaw).
    fn default() -> Self {
        let axis = |lambda, c1, c2, w_max, period_s, [alpha_min, alpha_max, omega1, eta, mu_min]: [f64; 5]| AxisAst {
            lambda,
            c1,
            c2,
            w_max,
            period_s,
            alpha_min,
            alpha_max,
            omega1,
            eta,
            mu_min,
        };
        AstSmcGains {
            x: axis(2.5, 1.78885, 0.4, 5.0, 0.75, [0.45, 7.2, 1.8, 0.18, 0.02]),
            y: axis(2.5, 1.78885, 0.4, 5.0, 0.75, [0.45, 7.2, 1.8, 0.18, 0.02]),
            z: axis(2.0, 4.0, 2.0, 5.0, 0.2, [1.0, 16.0, 4.0, 0.4, 0.02]),
            roll: axis(8.0, 40.0, 200.0, 200.0, 0.125, [10.0, 160.0, 200.0, 4.0, 0.01]),
            pitch: axis(8.0, 40.0, 200.0, 200.0, 0.125, [10.0, 160.0, 200.0, 4.0, 0.01]),
            yaw: axis(3.0, 5.65685, 4.0, 20.0, 0.333, [1.4, 22.6, 5.7, 0.57, 0.01]),
            gamma1: 2.0,
            mu_factor: 3.0,
            noise_time_s: 1.0,
            differentiator_lipschitz: 200.0,
            differentiator: DifferentiatorKind::Linear,
            differentiator_bandwidth_rad_s: DEFAULT_BANDWIDTH_RAD_S,
        }
    }
}

impl Default for SmcGains {
    /// The x500's, with Levant's explicit differentiator. The attitude switching gains are sized for the airmode-off
    /// allocation, and every axis flies a boundary layer (`sitl/x500.toml` says how).
    fn default() -> Self {
        let axis = |lambda, k, boundary| SmcAxis { lambda, k, boundary };
        SmcGains {
            x: axis(1.0, 1.0, 0.375),
            y: axis(1.0, 1.0, 0.375),
            z: axis(2.0, 4.0, 0.4),
            roll: axis(8.0, 40.0, 0.5),
            pitch: axis(8.0, 40.0, 0.5),
            yaw: axis(3.0, 0.5, 0.08333),
            differentiator_lipschitz: 200.0,
            differentiator: DifferentiatorKind::Explicit,
            differentiator_bandwidth_rad_s: DEFAULT_BANDWIDTH_RAD_S,
        }
    }
}

impl Default for FuzzyGains {
    /// The x500's: footprint 0.3, lower height 0.8, Levant's explicit differentiator; roll and pitch k_u 240, the
    /// tuner's choice behind the gyro filter chain (the paper airframe, whose sensors are ideal, keeps 3840).
    fn default() -> Self {
        let axis = |k_e, k_de, k_u| FuzzyAxis { k_e, k_de, k_u };
        FuzzyGains {
            x: axis(1.0, 1.2, 10.0),
            y: axis(1.0, 1.2, 10.0),
            z: axis(1.5, 1.2, 6.0),
            roll: axis(4.0, 0.6, 240.0),
            pitch: axis(4.0, 0.6, 240.0),
            yaw: axis(2.5, 1.2, 14.0),
            footprint: 0.3,
            lower_height: 0.8,
            differentiator_lipschitz: 50.0,
            differentiator: DifferentiatorKind::Explicit,
            differentiator_bandwidth_rad_s: DEFAULT_BANDWIDTH_RAD_S,
        }
    }
}

impl Default for PidGains {
    /// The x500's: PX4's multicopter defaults, the rate gains as angular accelerations, the attitude and rate P
    /// gains as the tuner chose them behind the gyro filter chain (`sitl/x500.toml` says how).
    fn default() -> Self {
        let axis = |p, i, d, i_max| PidAxis { p, i, d, i_max };
        PidGains {
            xy_p: 1.9,
            z_p: 1.0,
            xy_vel: axis(5.0, 0.8, 0.0, 3.0),
            z_vel: axis(4.0, 2.0, 0.0, 5.0),
            xy_vel_max: 5.0,
            z_vel_max: 3.0,
            attitude_p: 6.5,
            yaw_p: 2.8,
            rate: axis(60.0, 30.0, 0.6, 20.0),
            yaw_rate: axis(10.0, 5.0, 0.0, 5.0),
            rate_max: 3.8,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use nalgebra::Vector3;

    use crate::config::{AirframeSource, parse_airframe};
    use crate::control::{CONTROLLERS, ControllerKind, Gains};
    use crate::model::{Plant, State};
    use crate::reference::Sample;

    #[test]
    fn the_defaults_are_the_gains_of_sitl_x500() {
        let x500 = AirframeSource::BuiltIn.load().unwrap();
        assert_eq!(Gains::default(), x500.gains);
        assert!(Gains::default().validate().is_ok());
    }

    /// `sitl/x500.toml` without the table `key` (and its comments), as text.
    fn x500_without(key: &str) -> String {
        let header = format!("[gains.{key}]");
        let mut out = String::new();
        let mut skipping = false;
        for line in crate::config::BUILT_IN_AIRFRAME_TEXT.lines() {
            if line.starts_with('[') {
                skipping = line.trim() == header;
            }
            if !skipping {
                out += line;
                out += "\n";
            }
        }
        assert_ne!(out.len(), crate::config::BUILT_IN_AIRFRAME_TEXT.len() + 1, "{header} was in the file");
        out
    }

    /// An airframe file may leave out the tables of the controllers it does not tune: each is then its default, and
    /// the controller flies exactly as with the table written out.
    #[test]
    fn an_airframe_without_a_controllers_table_loads_and_flies_with_its_defaults() {
        let full = AirframeSource::BuiltIn.load().unwrap();
        for c in CONTROLLERS.iter().map(|c| c.gains_key).chain(["limits"]) {
            let text = x500_without(c);
            let file = parse_airframe(Path::new("x500-without.toml"), &text).unwrap_or_else(|e| panic!("{c}: {e}"));
            assert_eq!(file, full, "without [gains.{c}]");
        }
        // The fuzzy controller, from a file without its table, flies a step of 1 m in x and z from a hover exactly
        // as with it.
        let file = parse_airframe(Path::new("x500-without.toml"), &x500_without("it2_fuzzy")).unwrap();
        let af = &file.airframe;
        let target = Vector3::new(1.0, 0.0, 3.0);
        let fly = |gains: &Gains| {
            let plant = Plant::new(af.clone());
            let mut x = State::at_rest(Vector3::new(0.0, 0.0, 2.0), 0.0, af.hover_rotor_speed());
            let mut ctl = ControllerKind::It2Fuzzy.build(af, gains);
            let r = Sample::hold(target, 0.0);
            let mut inputs = Vec::new();
            for _ in 0..8000 {
                let o = ctl.update(&x, &r, 1e-3);
                plant.step(&mut x, &o.u, 1e-3);
                inputs.push(o.u);
            }
            (inputs, x.position)
        };
        let (with_defaults, end) = fly(&file.gains);
        let (written_out, _) = fly(&full.gains);
        assert!(with_defaults == written_out, "the same flight, bit for bit");
        assert!((end - target).norm() < 0.1, "it flew to the step: {end:?}");
    }
}
