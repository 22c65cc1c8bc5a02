//! The survey carrying 1 kg (the robustness campaign's payload condition, `mission/robustness.toml`): the x500 is
//! 3.06 kg, needs 88 % of its full-battery thrust to hover and on the long legs 99.5 % of what the sagging pack
//! gives. Without a vertical priority the sliding-mode controllers tilted 0.17–0.26 rad through the corners at
//! 5 m/s and sank, 10 m to the ground, while the carrot waited for nothing. Every thrust-vector stage now flies
//! PX4's vertical priority with its horizontal margin (`[gains.limits]` `thrust_xy_margin`, MPC_THR_XY_MARG,
//! `control::common::vertical_force_kept`).
//!
//! On draw 975 of the campaign (its seed below; `supertwist fly mission/survey.plan --world W --seed
//! 7543782473801482663`, W the realistic world with `[world.model]` `mass = 1.4844961240310077`, `events = [{ at_s =
//! 69.0, payload_kg = -1.0 }]`) ST-SMC flew 4.60 m RMS from its reference and the PID 1.98 m before the margin;
//! now ST-SMC 1.47 m, the adaptive ST-SMC 1.45 m and the PID 3.45 m.

use std::path::{Path, PathBuf};

use supertwist::config::{AirframeSource, parse_world};
use supertwist::control::ControllerKind;
use supertwist::run::fly_mission_scored;

fn repo(p: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(p)
}

#[test]
fn the_super_twisting_controllers_carry_the_payload_round_the_survey_without_sinking() {
    let file = supertwist::mission::load(&repo("mission/survey.plan")).unwrap();
    let airframe = AirframeSource::BuiltIn.load().unwrap();
    let text = "[world]\nbase = \"realistic\"\nseed = 7543782473801482663\n[world.model]\nmass = 1.4844961240310077\n\
                events = [{ at_s = 69.0, payload_kg = -1.0 }]\n";
    let world = parse_world(Path::new("payload.toml"), text).unwrap();
    let score = |kind| {
        let s = fly_mission_scored("survey", &file, &airframe, kind, &world, 600.0, None).unwrap();
        let m = &s.metrics;
        assert!(!s.crashed && m.flight.divergence.is_none(), "{kind}: crashed or diverged ({:?})", m.flight.divergence);
        assert!(m.completed, "{kind}: {} of {} items reached", m.items_reached.len(), m.items_total);
        eprintln!("{kind}: {:.4} m RMS from the reference", m.flight.rms_position_error_m);
        m.flight.rms_position_error_m
    };
    let pid = score(ControllerKind::Pid);
    for kind in [ControllerKind::StSmc, ControllerKind::AstSmc] {
        let rms = score(kind);
        assert!(rms < 2.0 && rms < pid, "{kind}: {rms:.3} m RMS from the reference, the PID's {pid:.3} m");
    }
}
