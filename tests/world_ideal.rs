//! `world = "ideal"` flies exactly the flight the project flew before the world existed: the same state at every
//! tick. The digests below were taken from the code before the world layer was added (commit 0ef5ed3); every
//! paper scenario on the paper airframe and the helix on the x500, each controller, over the whole flight, and a
//! mission flown through the autopilot. A digest is FNV-1a over the bits of every state component and every
//! control input of every tick, so one changed bit anywhere changes it.
//!
//! Issue 10 has since retuned every controller and moved the super-twisting one to the implicit discretisation; the
//! flights here use the gains of then (tests/data/gains-before-issue-10.toml, with ST-SMC's `discretization` and
//! `differentiator` "explicit"), which still fly bit for bit.

use std::path::{Path, PathBuf};

use supertwist::config::{AirframeSource, load_scenario};
use supertwist::control::ControllerKind;
use supertwist::geo::GeoHome;
use supertwist::model::State;
use supertwist::run::vehicle_for_mission;
use supertwist::sim::{OnCrash, Sim};
use supertwist::world::WorldSpec;

fn repo(p: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(p)
}

struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn f(&mut self, v: f64) {
        for b in v.to_bits().to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn state(&mut self, s: &State) {
        for v in s.position.iter().chain(s.velocity.iter()).chain(s.euler.iter()).chain(s.body_rates.iter()) {
            self.f(*v);
        }
        for w in s.rotor_speeds {
            self.f(w);
        }
    }
}

/// The `[gains]` of `airframe` as they were when the digests were taken (tests/data/gains-before-issue-10.toml).
fn gains_then(airframe: &str) -> supertwist::control::Gains {
    let all: toml::Table = toml::from_str(include_str!("data/gains-before-issue-10.toml")).unwrap();
    all[airframe].clone().try_into().unwrap()
}

fn scenario_digest(name: &str, airframe: Option<&str>, kind: ControllerKind) -> u64 {
    let af = airframe.map(repo);
    let mut sc = load_scenario(&repo(&format!("mission/{name}.toml")), af.as_deref()).unwrap();
    sc.airframe.gains = gains_then(&sc.airframe.airframe.name);
    assert_eq!(sc.world, WorldSpec::ideal(), "{name} states the ideal world");
    let plant = supertwist::world::plant_for(&sc.world, &sc.airframe.airframe);
    assert_eq!(plant.airframe(), &sc.airframe.airframe);
    let ctrl = kind.build(&sc.airframe.airframe, &sc.airframe.gains);
    let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
    let mut sim = Sim::new(plant, &sc.world, 0, ctrl, sc.rates, sc.initial_state(), on_crash);
    let mut h = Fnv::new();
    let out = sim.fly(&sc.reference, sc.duration_s, |r| {
        assert_eq!(r.estimate, r.state, "the controller flies the true state");
        h.state(&r.state);
        for u in r.output.u {
            h.f(u);
        }
    });
    h.state(&out.final_state);
    h.0
}

fn mission_digest(kind: ControllerKind) -> u64 {
    let file = supertwist::mission::load(&repo("mission/survey.plan")).unwrap();
    let mut airframe = AirframeSource::BuiltIn.load().unwrap();
    airframe.gains = gains_then(&airframe.airframe.name);
    let mut v = vehicle_for_mission(&file, &airframe, kind, GeoHome::default(), &supertwist::world::WorldSpec::ideal())
        .unwrap();
    v.start_mission(None).unwrap();
    v.arm(false).unwrap();
    let mut h = Fnv::new();
    for _ in 0..60_000 {
        v.step();
        v.take_events();
        let tm = v.telemetry();
        assert_eq!(tm.truth, tm.state);
        h.state(&tm.state);
        for u in tm.output.u {
            h.f(u);
        }
    }
    h.0
}

const SCENARIOS: [(&str, Option<&str>); 5] =
    [("paper", None), ("ramp", None), ("horizontal", None), ("sinusoid", None), ("helix", None)];

/// (scenario or mission, controller, digest) taken before the world layer existed. The survey mission's were taken
/// again when a vehicle armed on the ground began to spool up and idle until its take-off (as PX4's), which moves
/// the mission's start by the spool-up (st-smc on the survey: mission time 136.2 → 137.2 s, path error RMS 0.375 →
/// 0.377 m, max 1.740 → 1.739 m, `supertwist fly mission/survey.plan`); the scenarios, which start in hover, are
/// the digests of before.
///
/// Taken again when the allocation became PX4's airmode-off sequential desaturation (roll and pitch before thrust,
/// thrust only lowered, yaw last; `model/allocation.rs`) and the take-off PX4's ramp (MPC_TKO_RAMP_T) with its
/// ground contact. The survey's four: the reference's climb now ramps, which moves the mission by 2.5 s (st-smc:
/// mission time 137.2 → 139.6 s, path error RMS 0.377 → 0.372 m, max 1.739 → 1.740 m; pid 137.2 → 139.7 s, RMS
/// 0.375 → 0.370 m, `supertwist fly mission/survey.plan --controller …`). The helix's smc: the gains of then (roll
/// and pitch k = 160) ask more torque than the x500's rotors have, which the mixer of before cut from the torques
/// and the airmode-off allocation takes out of the thrust: that SMC no longer holds its altitude (RMS 0.013 →
/// 5.87 m; the x500's SMC gains of now, k = 40, fit: 0.034 m). The paper airframe's flights (ideal actuators, no
/// mixer) and the helix's other three controllers (rotors never saturated) are the digests of before.
///
/// And again when the thrust feed-forward began to fly the hover-thrust estimate (MPC_USE_HTE) and the controllers
/// the gyro filter chain (off here: the sensors are ideal), with the x500's gains of then (st-smc: mission time
/// 139.6 s, path error RMS 0.372 m, max 1.741 m; pid 139.7 s, 0.370 m, 1.670 m).
///
/// And again, three of them, when the landing gear began to hold the attitude on the ground (it no longer jumps to
/// level) and the allocation to give yaw up for thrust once roll and pitch have cost thrust (`model/allocation.rs`):
/// the helix's smc, which sinks to the ground (above), and the survey's smc, which touches down tilted, meet the
/// gear; the survey's pid saturates a rotor in its turns. With the shipped gains, `supertwist fly
/// mission/survey.plan --controller pid`: mission time 139.7 s, path error RMS 0.370 → 0.364 m, max 1.670 →
/// 1.666 m. The correction block flies ψ_d here, as it did then (`correction_yaw` in the gains of then).
///
/// And again, the survey's four, when the mission's carrot began to wait for a vehicle behind its reference (PX4's
/// MPC_XY_ERR_MAX time stretch, `autopilot/vehicle/auto.rs`). A controller that tracks its reference within
/// centimetres barely meets it; the PID, which lags by half a metre at cruise, waits. With the shipped gains,
/// `supertwist fly mission/survey.plan --controller …`: st-smc mission time 139.6 → 139.7 s, path error RMS
/// 0.372 m either way; pid 139.7 → 144.4 s, path error RMS 0.364 → 0.369 m, reference error RMS 0.520 → 0.248 m.
///
/// And again, the survey's four, when the carrot began to be held to the take-off ramp the shaper follows, so that
/// the reference no longer stalls half a metre below the take-off altitude and crawls up the rest: st-smc 139.7 →
/// 137.7 s, path error RMS 0.372 → 0.376 m; pid 144.4 → 142.4 s, 0.369 → 0.372 m.
///
/// And again, the helix's and the survey's smc, when the sliding-mode family began to fly PX4's vertical priority
/// with its horizontal margin (MPC_THR_XY_MARG, `control::common::vertical_force_kept`): the SMC of then is the one
/// controller here whose torques take its rotors to their limit (above), where the priority now cuts its tilt. The
/// other 22 are the digests of before: their thrust never meets the bound, and below it the limit passes bit for
/// bit.
const GOLDEN: [(&str, &str, u64); 24] = [
    ("paper", "st-smc", 0xc27a17e2b3e6b786),
    ("paper", "smc", 0x1e701e7d399d03b8),
    ("paper", "it2-fuzzy", 0x37455f706222fa61),
    ("paper", "pid", 0x6c30fba6958ee140),
    ("ramp", "st-smc", 0x3effde45f68811be),
    ("ramp", "smc", 0xbe5bc12cd864c3b5),
    ("ramp", "it2-fuzzy", 0xa12c5902e4ece7ca),
    ("ramp", "pid", 0xde8406b74d8576b5),
    ("horizontal", "st-smc", 0x0891d8385ac754a7),
    ("horizontal", "smc", 0xa2d8e67b618a7146),
    ("horizontal", "it2-fuzzy", 0xbd39687c95c1d42c),
    ("horizontal", "pid", 0x7803c99bd63708be),
    ("sinusoid", "st-smc", 0x18a039f31444d619),
    ("sinusoid", "smc", 0x3679289a5fbb92ef),
    ("sinusoid", "it2-fuzzy", 0xf06e2b3590baaac4),
    ("sinusoid", "pid", 0x9b29b04a59477c34),
    ("helix", "st-smc", 0x8f3c117a22027ea0),
    ("helix", "smc", 0xa4eda6be2f2cba6b),
    ("helix", "it2-fuzzy", 0xa209f18e4e284f93),
    ("helix", "pid", 0xc86491ea603086e2),
    ("survey.plan", "st-smc", 0xc3b1b13a5cd48248),
    ("survey.plan", "smc", 0x25526a9a4edeece5),
    ("survey.plan", "it2-fuzzy", 0x2080e10089d22442),
    ("survey.plan", "pid", 0x52a113621cff2d12),
];

#[test]
fn the_ideal_world_flies_the_flights_of_before_bit_for_bit() {
    let mut wrong = Vec::new();
    for (name, kind, want) in GOLDEN {
        let k: ControllerKind = kind.parse().unwrap();
        let got = if name == "survey.plan" {
            mission_digest(k)
        } else {
            let af = SCENARIOS.iter().find(|(n, _)| *n == name).unwrap().1;
            scenario_digest(name, af, k)
        };
        if got != want {
            wrong.push(format!("{name}/{kind}: 0x{got:016x}, was 0x{want:016x}"));
        }
    }
    assert!(wrong.is_empty(), "flights changed in the ideal world:\n{}", wrong.join("\n"));
}
