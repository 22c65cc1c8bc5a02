//! The flight loops every headless flight shares: a scenario flown through [`crate::sim::Flight`], a mission flown
//! by the [`Vehicle`], each handing its records to a sink and scoring them as they pass, so that `fly` (which keeps
//! the records for its figures and writes them to `flight.csv`) and a campaign (which keeps nothing) run the same
//! code.

use std::path::Path;
use std::time::Instant;

use crate::autopilot::{LandedState, Telemetry, Vehicle};
use crate::config::{AirframeFile, Scenario};
use crate::control::ControllerKind;
use crate::geo::GeoHome;
use crate::mission::MissionFile;
use crate::model::State;
use crate::report::ulog_topics::Status;
use crate::score::metrics::{Metrics, MetricsAccumulator};
use crate::score::mission::{MissionAccumulator, MissionMetrics};
use crate::sim::{LiftOff, OnCrash, Rates, Record, Sim};
use crate::world::WorldSpec;

use super::{MISSION_BOUND_M, MISSION_RATES, RunError, partial_csv, partial_ulog, vehicle_for_mission};

/// The attitude at which PX4's failure detector declares a critical failure, with its defaults: |roll| beyond
/// `FD_FAIL_R` = 60° for `FD_FAIL_R_TTRI` = 0.3 s, or |pitch| beyond `FD_FAIL_P` = 60° for `FD_FAIL_P_TTRI` = 0.3 s
/// (PX4 `src/modules/commander/failure_detector/failure_detector_params.c`; the same limits as the vehicle's own
/// failure detector, [`crate::autopilot`]'s `FD_FAIL_*` parameters). A scenario has no autopilot to cut the motors;
/// this judges its true attitude by the same rule, so that a scenario flight and a mission flight call the same
/// flight a crash.
#[derive(Debug, Clone, PartialEq)]
pub struct TiltCrash {
    /// Largest |roll| and |pitch| (rad) (default 60°).
    pub limit_rad: f64,
    /// How long the limit must be exceeded (s) (default 0.3).
    pub hold_s: f64,
    roll_since: Option<f64>,
    pitch_since: Option<f64>,
    crashed: bool,
}

impl Default for TiltCrash {
    fn default() -> Self {
        TiltCrash { limit_rad: 60f64.to_radians(), hold_s: 0.3, roll_since: None, pitch_since: None, crashed: false }
    }
}

impl TiltCrash {
    /// Judges the true state at `t` (s).
    pub fn push(&mut self, t: f64, state: &State) {
        let over = |angle: f64, since: Option<f64>| {
            // A non-finite angle is past every limit.
            let within = angle.abs() <= self.limit_rad;
            (!within).then(|| since.unwrap_or(t))
        };
        self.roll_since = over(crate::control::wrap_angle(state.euler.x), self.roll_since);
        self.pitch_since = over(crate::control::wrap_angle(state.euler.y), self.pitch_since);
        let held = |since: Option<f64>| since.is_some_and(|s| t - s >= self.hold_s);
        self.crashed |= held(self.roll_since) || held(self.pitch_since);
    }

    /// True once the limits have been exceeded for long enough.
    pub fn crashed(&self) -> bool {
        self.crashed
    }
}

/// A scenario flight, scored.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioScore {
    /// Its metrics.
    pub metrics: Metrics,
    /// PX4's failure detector would have called it a crash ([`TiltCrash`]); a flight that diverged by tilting
    /// past 90° has crashed too.
    pub crashed: bool,
}

/// The vehicle a scenario flight flies, at its start: `kind` freshly built for the scenario's airframe (told about
/// the ground when the scenario starts on it), the plant made for the scenario's world seeded with `world.seed`
/// (else 0), at the scenario's initial state, diverging outside its flyable box. [`fly_scenario_with`] flies it, and
/// so does the Python package's `Sim`, which is how the two give the same flight.
pub fn scenario_sim(scenario: &Scenario, kind: ControllerKind) -> Sim {
    let seed = scenario.world.seed.unwrap_or(0);
    let initial = scenario.initial_state();
    headless_sim(&scenario.airframe, kind, &scenario.world, seed, scenario.rates, initial, scenario.position_bound_m)
}

/// A vehicle with no autopilot around it, at `initial`: `kind` freshly built for `airframe` (told about the ground
/// when it starts on it), the plant made for `world` seeded with `seed`, diverging outside `|x|, |y|, |z| ≤
/// position_bound_m`. A scenario's vehicle ([`scenario_sim`]) and the Python package's `Sim` and `Batch` vehicles.
pub fn headless_sim(
    airframe: &AirframeFile,
    kind: ControllerKind,
    world: &WorldSpec,
    seed: u64,
    rates: Rates,
    initial: State,
    position_bound_m: f64,
) -> Sim {
    let a = &airframe.airframe;
    let plant = crate::world::plant_for(world, a);
    // A flight that starts on the ground has no autopilot to tell its controller about the ground.
    let controller = LiftOff::for_start(kind.build(a, &airframe.gains), a, &initial);
    Sim::new(plant, world, seed, controller, rates, initial, OnCrash::Diverge { position_bound_m })
}

/// Flies `kind` on `scenario` in the scenario's world (seeded with `world.seed`, else 0), handing every control
/// tick's record to `sink` in order, and scores it.
pub fn fly_scenario_with(scenario: &Scenario, kind: ControllerKind, mut sink: impl FnMut(&Record)) -> ScenarioScore {
    let mut sim = scenario_sim(scenario, kind);
    let mut acc = MetricsAccumulator::new(scenario.duration_s, scenario.rates.control_dt());
    let mut tilt = TiltCrash::default();
    let start = Instant::now();
    let outcome = sim.fly(&scenario.reference, scenario.duration_s, |r| {
        acc.push(r);
        tilt.push(r.t, &r.state);
        sink(r);
    });
    let wall = start.elapsed().as_secs_f64();
    let metrics = acc.finish(
        kind.name(),
        &scenario.airframe.airframe.name,
        &scenario.name,
        outcome.plant_steps,
        outcome.diverged,
        wall,
    );
    let crashed = tilt.crashed() || outcome.diverged == Some(crate::sim::Divergence::Tilt);
    ScenarioScore { metrics, crashed }
}

/// Flies `kind` on `scenario` and scores it, keeping no record; with `records_dir`, writes `flight.csv` and
/// `flight.ulg` there (the directory must exist).
pub fn fly_scenario_scored(
    scenario: &Scenario,
    kind: ControllerKind,
    records_dir: Option<&Path>,
) -> Result<ScenarioScore, RunError> {
    let Some(dir) = records_dir else { return Ok(fly_scenario_with(scenario, kind, |_| {})) };
    let mut csv = partial_csv(dir, true)?;
    let table = super::scenario_vehicle(scenario, kind);
    let mut ulog = partial_ulog(dir, true, &table)?;
    let status = Status::scenario(kind);
    let score = fly_scenario_with(scenario, kind, |r| {
        csv.write(|w| w.write(r));
        ulog.write(|w| w.write(r, status));
    });
    csv.finish()?;
    ulog.finish()?;
    Ok(score)
}

/// A mission flight, scored.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionScore {
    /// Its metrics.
    pub metrics: MissionMetrics,
    /// The vehicle's failure detector declared a crash at some point (its motors were cut).
    pub crashed: bool,
}

/// The vehicle to fly `file` with: loaded ([`vehicle_for_mission`]), AUTO.MISSION started and armed on the ground
/// at home.
pub fn mission_vehicle(
    name: &str,
    file: &MissionFile,
    airframe: &AirframeFile,
    kind: ControllerKind,
    world: &WorldSpec,
) -> Result<Vehicle, RunError> {
    let mut vehicle = vehicle_for_mission(file, airframe, kind, GeoHome::default(), world)
        .map_err(|e| RunError::Mission { name: name.to_string(), source: e })?;
    vehicle.start_mission(None).map_err(|e| RunError::Refused(e.to_string()))?;
    vehicle.arm(false).map_err(|e| RunError::Refused(e.to_string()))?;
    Ok(vehicle)
}

/// Flies the mission started in `vehicle` ([`mission_vehicle`]) until it has ended (landed and disarmed, or its
/// last item done), the flight diverges, or `time_limit_s` (simulated) pass — and, with `stop_when_down`, once the
/// vehicle, having flown, is disarmed on the ground (a crashed vehicle's wreck at rest, or a failsafe landing that
/// ended the mission early), where nothing more can happen without a command. Hands each tick's record and the
/// telemetry after it to `sink`.
pub fn fly_mission_with(
    vehicle: &mut Vehicle,
    name: &str,
    time_limit_s: f64,
    stop_when_down: bool,
    mut sink: impl FnMut(&Record, &Telemetry),
) -> MissionScore {
    let mut mission_acc = MissionAccumulator::for_vehicle(vehicle);
    let dt = vehicle.control_dt();
    let mut acc = MetricsAccumulator::new(time_limit_s, dt);
    let mut divergence = None;
    let mut ticks = 0u64;
    let mut crashed = false;
    let mut flown = false;
    let start = Instant::now();
    let max_ticks = (time_limit_s / dt).round() as u64;
    for _ in 0..max_ticks {
        let before = vehicle.telemetry();
        vehicle.step();
        vehicle.take_events();
        let after = vehicle.telemetry();
        let rec = Record {
            t: before.t,
            state: before.truth,
            estimate: before.state,
            reference: after.reference,
            output: after.output,
        };
        acc.push(&rec);
        sink(&rec, &after);
        ticks += 1;
        mission_acc.push(&after, vehicle.mission_finished());
        crashed |= vehicle.crashed();
        divergence = crate::sim::divergence(&after.state, MISSION_BOUND_M);
        flown |= after.landed != LandedState::OnGround;
        let down = stop_when_down && flown && !after.armed && after.landed == LandedState::OnGround;
        if divergence.is_some() || mission_acc.ended() || down {
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let substeps = u64::from(MISSION_RATES.substeps());
    let airframe = vehicle.airframe().airframe.name.clone();
    let kind = vehicle.telemetry().controller;
    let flight = acc.finish(kind.name(), &airframe, name, ticks * substeps, divergence, wall);
    MissionScore { metrics: mission_acc.finish(flight, vehicle.mission_reached()), crashed }
}

/// Flies `kind` on the mission of `file` in `world` and scores it, keeping no record, stopping early once the
/// vehicle is down (disarmed on the ground after flying); with `records_dir`, writes `flight.csv` and `flight.ulg` there (the directory must
/// exist).
#[allow(clippy::too_many_arguments)]
pub fn fly_mission_scored(
    name: &str,
    file: &MissionFile,
    airframe: &AirframeFile,
    kind: ControllerKind,
    world: &WorldSpec,
    time_limit_s: f64,
    records_dir: Option<&Path>,
) -> Result<MissionScore, RunError> {
    let mut vehicle = mission_vehicle(name, file, airframe, kind, world)?;
    let Some(dir) = records_dir else { return Ok(fly_mission_with(&mut vehicle, name, time_limit_s, true, |_, _| {})) };
    let mut csv = partial_csv(dir, true)?;
    let mut ulog = partial_ulog(dir, true, &vehicle)?;
    let score = fly_mission_with(&mut vehicle, name, time_limit_s, true, |r, tm| {
        csv.write(|w| w.write(r));
        ulog.write(|w| w.write(r, Status::of(tm)));
    });
    csv.finish()?;
    ulog.finish()?;
    Ok(score)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn tilted(roll_deg: f64) -> State {
        let mut s = State::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0);
        s.euler.x = roll_deg.to_radians();
        s
    }

    #[test]
    fn a_tilt_past_the_failure_detectors_limit_is_a_crash_only_once_it_has_lasted() {
        let mut d = TiltCrash::default();
        // 61° for 0.29 s, then level: PX4 would not trigger.
        for k in 0..=290 {
            d.push(f64::from(k) * 1e-3, &tilted(61.0));
        }
        d.push(0.291, &tilted(10.0));
        assert!(!d.crashed());
        for k in 0..=300 {
            d.push(1.0 + f64::from(k) * 1e-3, &tilted(-61.0));
        }
        assert!(d.crashed());
    }

    #[test]
    fn a_non_finite_attitude_counts_as_past_the_limit() {
        let mut d = TiltCrash::default();
        d.push(0.0, &tilted(f64::NAN));
        d.push(0.3, &tilted(f64::NAN));
        assert!(d.crashed());
    }
}
