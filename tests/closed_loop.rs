//! Closed-loop flights of every controller on every shipped scenario, with metric thresholds, and the paper's
//! comparison claims checked on its own airframe (Table 1, ideal actuators).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use supertwist::config::{Scenario, load_scenario};
use supertwist::control::ControllerKind;
use supertwist::report::metrics::Metrics;
use supertwist::run::{FlyOptions, fly};

const PAPER_SCENARIOS: [&str; 4] = ["paper", "ramp", "horizontal", "sinusoid"];

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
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

/// The paper's claims (section 4) that reproduce with the tuned gains, on each of its scenarios: ST-SMC and SMC
/// converge, and ST-SMC chatters at most 5 % as much as SMC on the yaw input U_ψ (the paper's Fig. 8). The README
/// gives the numbers for the claims that do not reproduce (chattering on U_φ, U_θ; settling; the fuzzy controller's
/// steady-state error). ST-SMC also flies without an attitude limit cycle here.
#[test]
fn the_paper_claims_that_reproduce_hold_on_its_airframe() {
    for name in PAPER_SCENARIOS {
        let ms = fly_all(&scenario(name, None));
        let (st, smc) = (by(&ms, "st-smc"), by(&ms, "smc"));
        assert!(st.final_position_error_m < 0.05 && smc.final_position_error_m < 0.05, "{name}: convergence");
        let (a, b) = (st.chattering.upsi, smc.chattering.upsi);
        assert!(a <= 0.05 * b, "{name}: ST-SMC chattering on U_psi is {a}, SMC's {b}");
        assert!(st.chattering.uphi < smc.chattering.uphi && st.chattering.utheta < smc.chattering.utheta);
        let wobble = st.steady_rms_tilt_rate_rad_s.unwrap();
        assert!(wobble < 0.1, "{name}: ST-SMC steady roll/pitch rate RMS {wobble} rad/s");
    }
}

#[test]
fn every_controller_flies_every_scenario_on_the_x500() {
    for name in PAPER_SCENARIOS.into_iter().chain(["helix"]) {
        let sc = scenario(name, Some("sitl/x500.toml"));
        assert_eq!(sc.airframe.airframe.name, "x500");
        for m in fly_all(&sc) {
            assert!(!m.diverged, "x500 {name}/{}: diverged", m.controller);
            assert!(
                m.final_position_error_m < 0.05,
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
