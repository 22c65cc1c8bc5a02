//! Closed-loop flights of every controller on every shipped scenario, with metric thresholds, and the paper's
//! comparison claims checked on its own airframe (Table 1, ideal actuators).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use supertwist::config::{Scenario, load_scenario};
use supertwist::control::ControllerKind;
use supertwist::run::{FlyOptions, fly};
use supertwist::score::metrics::Metrics;

const PAPER_SCENARIOS: [&str; 4] = ["paper", "ramp", "horizontal", "sinusoid"];

fn repo(p: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(p)
}

fn scenario(name: &str, airframe: Option<&str>) -> Scenario {
    let a = airframe.map(repo);
    load_scenario(&repo(&format!("mission/{name}.toml")), a.as_deref()).unwrap_or_else(|e| panic!("{e}"))
}

/// Flies every controller on the scenario (in parallel), returning metrics in `ControllerKind::ALL` order.
fn fly_all(sc: &Scenario) -> Vec<Metrics> {
    let dir = tempfile::tempdir().unwrap();
    let opts = FlyOptions { csv: false, figures: false, progress: false };
    ControllerKind::ALL.par_iter().map(|&k| fly(sc, k, &dir.path().join(k.name()), &opts).unwrap().metrics).collect()
}

fn by<'a>(ms: &'a [Metrics], name: &str) -> &'a Metrics {
    ms.iter().find(|m| m.controller == name).unwrap()
}

#[test]
fn every_controller_flies_every_paper_scenario_on_the_paper_airframe() {
    for name in PAPER_SCENARIOS {
        let sc = scenario(name, None);
        for m in fly_all(&sc) {
            assert!(!m.diverged, "{name}/{}: diverged", m.controller);
            assert!(
                m.final_position_error_m < 0.05,
                "{name}/{}: final error {}",
                m.controller,
                m.final_position_error_m
            );
            // Classical SMC's gains come from the same sweep, whose wobble rule keeps its hard sign from exciting an
            // attitude limit cycle: the price is a slow approach (it settles after 30-100 s), so its RMS error over
            // the flight is larger. The README gives the figures.
            let rms_bound = if m.controller == "smc" { 0.5 } else { 0.25 };
            assert!(
                m.rms_position_error_m < rms_bound,
                "{name}/{}: RMS error {}",
                m.controller,
                m.rms_position_error_m
            );
            assert!(m.settling_time_s.is_some(), "{name}/{}: never settled", m.controller);
            assert!(m.rms_yaw_error_rad < 0.05, "{name}/{}: yaw RMS {}", m.controller, m.rms_yaw_error_rad);
        }
    }
}

/// The paper's claims (section 4), on each of its scenarios: ST-SMC and SMC converge, and ST-SMC removes SMC's
/// chattering on every torque input — total variation of U_φ, U_θ, U_ψ at most 5 % of SMC's (the paper's Fig. 8
/// shows U_ψ; issue 10's target is every axis) and at most 10 times the PID's — with a steady roll/pitch rate no
/// higher than the PID's. The README gives the numbers for the claims that do not reproduce.
#[test]
fn the_paper_claims_hold_on_its_airframe() {
    for name in PAPER_SCENARIOS {
        let ms = fly_all(&scenario(name, None));
        let (st, smc, pid) = (by(&ms, "st-smc"), by(&ms, "smc"), by(&ms, "pid"));
        assert!(st.final_position_error_m < 0.05 && smc.final_position_error_m < 0.05, "{name}: convergence");
        chattering_targets(name, st, smc, pid);
    }
}

/// Issue 10's targets for ST-SMC against classical SMC and the PID on one flight.
fn chattering_targets(name: &str, st: &Metrics, smc: &Metrics, pid: &Metrics) {
    let axes = |m: &Metrics| [m.chattering.uphi, m.chattering.utheta, m.chattering.upsi];
    for ((a, b), c) in axes(st).into_iter().zip(axes(smc)).zip(axes(pid)) {
        assert!(a <= 0.05 * b, "{name}: ST-SMC total variation {a} > 5 % of SMC's {b}");
        assert!(a <= 10.0 * c, "{name}: ST-SMC total variation {a} > 10 x the PID's {c}");
    }
    let (wobble, pid_wobble) = (st.steady_rms_tilt_rate_rad_s.unwrap(), pid.steady_rms_tilt_rate_rad_s.unwrap());
    assert!(wobble <= pid_wobble, "{name}: ST-SMC steady roll/pitch rate {wobble} rad/s, the PID's {pid_wobble}");
}

/// The same targets on the x500's helix, behind the motors' lag.
#[test]
fn st_smc_meets_the_chattering_targets_on_the_x500_helix() {
    let ms = fly_all(&scenario("helix", None));
    chattering_targets("helix", by(&ms, "st-smc"), by(&ms, "smc"), by(&ms, "pid"));
}

/// The explicit-Euler law, kept selectable, misses them: its discrete sign chatters (the "before" of the README).
#[test]
fn the_explicit_law_chatters_where_the_implicit_one_does_not() {
    let mut sc = scenario("paper", None);
    let dir = tempfile::tempdir().unwrap();
    let opts = FlyOptions { csv: false, figures: false, progress: false };
    let implicit = fly(&sc, ControllerKind::StSmc, &dir.path().join("i"), &opts).unwrap().metrics;
    sc.airframe.gains.st_smc.discretization = supertwist::control::Discretization::Explicit;
    sc.airframe.gains.st_smc.differentiator = supertwist::control::DifferentiatorKind::Explicit;
    let explicit = fly(&sc, ControllerKind::StSmc, &dir.path().join("e"), &opts).unwrap().metrics;
    assert!(
        explicit.chattering.uphi > 100.0 * implicit.chattering.uphi,
        "explicit U_phi TV {} vs implicit {}",
        explicit.chattering.uphi,
        implicit.chattering.uphi
    );
}

#[test]
fn every_controller_flies_every_scenario_on_the_x500() {
    for name in PAPER_SCENARIOS.into_iter().chain(["helix"]) {
        let sc = scenario(name, Some("sitl/x500.toml"));
        assert_eq!(sc.airframe.airframe.name, "x500");
        for m in fly_all(&sc) {
            assert!(!m.diverged, "x500 {name}/{}: diverged", m.controller);
            // The classical SMC's yaw chatters, and with the correction block at the flown yaw (sitl/x500.toml)
            // its chatter enters its tilt targets: 0.077 m measured at the end of the paper scenario.
            let final_bound = if m.controller == "smc" { 0.1 } else { 0.05 };
            assert!(
                m.final_position_error_m < final_bound,
                "x500 {name}/{}: final {}",
                m.controller,
                m.final_position_error_m
            );
            assert!(m.rms_position_error_m < 0.25, "x500 {name}/{}: RMS {}", m.controller, m.rms_position_error_m);
        }
    }
}

#[test]
fn st_smc_tracks_a_one_metre_per_second_helix_on_the_x500_within_ten_centimetres() {
    let sc = scenario("helix", None);
    assert_eq!(sc.airframe.airframe.name, "x500");
    let ms = fly_all(&sc);
    let st = by(&ms, "st-smc");
    assert!(st.rms_position_error_m <= 0.10, "helix RMS {}", st.rms_position_error_m);
}

/// Calm: on the x500's helix in the realistic world, with PX4 SIH's IMU noise and with three times it, ST-SMC and
/// the adaptive ST-SMC tilt no faster than the PID (steady RMS tilt rate) and track the helix within 1 % of it. The
/// estimate's noise reaches their tilt targets through the outer loop and eq. (8); the command filter on those
/// targets (`differentiator = "linear"`, control/differentiator.rs) keeps it out of the inner loop, where the exact
/// differentiator of before passed it whole (at three times the noise ST-SMC tilted at 0.065 rad/s and the adaptive
/// ST-SMC at 0.122 against the PID's 0.049; now 0.048 both).
#[test]
fn the_super_twisting_attitude_is_as_calm_as_the_pids_at_px4_sih_noise_and_three_times_it() {
    let mut sc = scenario("helix", None);
    let dir = tempfile::tempdir().unwrap();
    let opts = FlyOptions { csv: false, figures: false, progress: false };
    let three = "[world]\nbase = \"realistic\"\n[world.sensors.imu]\naccel_noise_m_s2 = 0.3\ngyro_noise_rad_s = 0.03\n";
    for (tag, text) in [("realistic", "[world]\nbase = \"realistic\"\n"), ("three-times-noise", three)] {
        sc.world = supertwist::config::parse_world(Path::new(tag), text).unwrap();
        let kinds = [ControllerKind::StSmc, ControllerKind::AstSmc, ControllerKind::Pid];
        let ms: Vec<Metrics> = kinds
            .par_iter()
            .map(|&k| fly(&sc, k, &dir.path().join(format!("{tag}-{}", k.name())), &opts).unwrap().metrics)
            .collect();
        let pid = &ms[2];
        let pid_tilt = pid.steady_rms_tilt_rate_rad_s.unwrap();
        for m in &ms[..2] {
            let tilt = m.steady_rms_tilt_rate_rad_s.unwrap();
            assert!(tilt <= pid_tilt, "{tag}/{}: tilt rate {tilt:.4} against the PID's {pid_tilt:.4}", m.controller);
            assert!(
                m.rms_position_error_m <= 1.01 * pid.rms_position_error_m,
                "{tag}/{}: RMS {:.4} against the PID's {:.4}",
                m.controller,
                m.rms_position_error_m,
                pid.rms_position_error_m
            );
        }
    }
}

/// Calm on the survey too (`mission/survey.plan`, realistic world, PX4 SIH's IMU noise and three times it): over the
/// cruise (the span the vehicle flies within 0.5 m of its survey altitude, the 90th percentile of its height) ST-SMC
/// and the adaptive ST-SMC tilt no faster than the PID (RMS of the true √(p² + q²)), and every one of the three
/// completes the mission. A mission's own steady tilt rate is not this: its steady phase is the landing.
#[test]
fn the_super_twisting_attitude_is_as_calm_as_the_pids_in_the_surveys_cruise() {
    use supertwist::config::{AirframeSource, parse_world};
    use supertwist::run::{fly_mission_with, mission_vehicle};
    let file = supertwist::mission::load(&repo("mission/survey.plan")).unwrap();
    let airframe = AirframeSource::BuiltIn.load().unwrap();
    let three = "[world]\nbase = \"realistic\"\n[world.sensors.imu]\naccel_noise_m_s2 = 0.3\ngyro_noise_rad_s = 0.03\n";
    for (tag, text) in [("realistic", "[world]\nbase = \"realistic\"\n"), ("three-times-noise", three)] {
        let world = parse_world(Path::new(tag), text).unwrap();
        let kinds = [ControllerKind::StSmc, ControllerKind::AstSmc, ControllerKind::Pid];
        let tilt: Vec<f64> = kinds
            .par_iter()
            .map(|&kind| {
                let mut vehicle = mission_vehicle("survey", &file, &airframe, kind, &world).unwrap();
                let mut samples = Vec::new();
                let score = fly_mission_with(&mut vehicle, "survey", 600.0, true, |r, _| {
                    let s = &r.state;
                    samples.push((s.position.z, s.body_rates.x.hypot(s.body_rates.y)));
                });
                assert!(score.metrics.completed, "{tag}/{kind}: the survey not completed");
                let mut heights: Vec<f64> = samples.iter().map(|s| s.0).collect();
                heights.sort_by(f64::total_cmp);
                let cruise = heights[heights.len() * 9 / 10];
                let at = |&(z, _): &(f64, f64)| (z - cruise).abs() < 0.5;
                let (first, last) = (samples.iter().position(at).unwrap(), samples.iter().rposition(at).unwrap());
                let span = &samples[first..=last];
                (span.iter().map(|s| s.1 * s.1).sum::<f64>() / span.len() as f64).sqrt()
            })
            .collect();
        eprintln!(
            "{tag}: cruise tilt rate ST-SMC {:.4}, adaptive ST-SMC {:.4}, PID {:.4} rad/s",
            tilt[0], tilt[1], tilt[2]
        );
        for (kind, t) in kinds.iter().zip(&tilt).take(2) {
            assert!(*t <= tilt[2], "{tag}/{kind}: cruise tilt rate {t:.4} against the PID's {:.4}", tilt[2]);
        }
    }
}

/// The describing-function estimate (control::chattering) against a flight: the x500 holding a point with the
/// explicit law and the gains it was tuned for (tests/data/gains-before-issue-10.toml), whose altitude and yaw loops settle
/// into the lag-driven cycle. (With today's stronger gains the explicit law wobbles by radians per second.) The motor
/// lag is asymmetric (12.5 ms up, 25 ms down), so the estimate takes their mean and one control period of delay
/// (half for the zero-order hold, half for sampling). The frequency is predicted within 15 %; the amplitude only in
/// order (the cascade's own, slower cycle modulates it). The implicit law flies the same hover with no cycle at all.
#[test]
fn the_describing_function_predicts_the_lag_driven_cycle_of_the_explicit_law() {
    let mut sc = scenario("hover", None);
    let gains = sc.airframe.gains.st_smc;
    let all: toml::Table = toml::from_str(include_str!("data/gains-before-issue-10.toml")).unwrap();
    let old: supertwist::control::Gains = all["x500"].clone().try_into().unwrap();
    let old = old.st_smc;
    sc.airframe.gains.st_smc = old;
    let dir = tempfile::tempdir().unwrap();
    let opts = FlyOptions { csv: false, figures: false, progress: false };
    let explicit = fly(&sc, ControllerKind::StSmc, &dir.path().join("e"), &opts).unwrap();
    let tau = match sc.airframe.airframe.actuators {
        supertwist::model::Actuators::Rotors { tau_up_s, tau_down_s, .. } => 0.5 * (tau_up_s + tau_down_s),
        supertwist::model::Actuators::Ideal { .. } => unreachable!("the x500 has rotors"),
    };
    let dt = sc.rates.control_dt();
    for (axis, g) in [(2, old.z), (5, old.yaw)] {
        let predicted = supertwist::control::chattering::cycle_with_delay(g.c1, g.c2, tau, dt).unwrap();
        let tail: Vec<(f64, f64)> =
            explicit.records.iter().filter(|r| r.t > 20.0).map(|r| (r.t, r.output.sliding[axis])).collect();
        let mean = tail.iter().map(|r| r.1).sum::<f64>() / tail.len() as f64;
        let ups: Vec<f64> = tail.windows(2).filter(|w| w[0].1 < mean && w[1].1 >= mean).map(|w| w[1].0).collect();
        let omega = std::f64::consts::TAU * (ups.len() - 1) as f64 / (ups[ups.len() - 1] - ups[0]);
        let peak = tail.iter().map(|r| (r.1 - mean).abs()).fold(0.0, f64::max);
        eprintln!(
            "axis {axis}: ω {omega:.1} rad/s (predicted {:.1}), |s| peak {peak:.3e} (first harmonic predicted {:.3e})",
            predicted.omega_rad_s, predicted.s_amplitude
        );
        assert!((omega / predicted.omega_rad_s - 1.0).abs() < 0.15, "axis {axis}: ω {omega} vs {predicted:?}");
        // Not a clean sinusoid: the cascade's slower roll cycle modulates it (through cos φ cos θ and the
        // gyroscopic terms), so only the order of the amplitude is checked.
        assert!(peak > predicted.s_amplitude && peak < 10.0 * predicted.s_amplitude, "axis {axis}: |s| peak {peak:e}");
    }
    sc.airframe.gains.st_smc = gains;
    let implicit = fly(&sc, ControllerKind::StSmc, &dir.path().join("i"), &opts).unwrap();
    let tail_peak =
        implicit.records.iter().filter(|r| r.t > 20.0).map(|r| r.output.sliding[2].abs()).fold(0.0, f64::max);
    assert!(tail_peak < 1e-9, "the implicit law's altitude surface still moves: {tail_peak:e}");
}
