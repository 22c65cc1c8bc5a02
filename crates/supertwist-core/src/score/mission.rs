//! The metrics of a mission flight: the flight's own (error to the reference, chattering, …) plus the error to the
//! planned path, the mission time and the items reached.

use nalgebra::Vector3;
use serde::Serialize;

use super::metrics::Metrics;
use crate::autopilot::{FlightMode, LandedState, Polyline, Telemetry, Vehicle};
use crate::mission::cmd;

/// `metrics.json` of a mission flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionMetrics {
    /// The flight's metrics (position error against the shaped reference the controller tracked).
    #[serde(flatten)]
    pub flight: Metrics,
    /// Items in the mission.
    pub items_total: usize,
    /// Items reached, in the order reached.
    pub items_reached: Vec<u16>,
    /// Every item reached in order, the mission finished, and, if it ends on the ground, landed and disarmed.
    pub completed: bool,
    /// From arming to the end of the mission (disarmed after its landing, or its last item done) (s); `null` if it
    /// never ended.
    pub mission_time_s: Option<f64>,
    /// RMS distance from the vehicle to the planned path while in the air (m).
    pub path_rms_error_m: f64,
    /// Largest distance from the vehicle to the planned path while in the air (m).
    pub path_max_error_m: f64,
    /// Live runs (`sitl`): simulated seconds per wall-clock second over the run, the same for every vehicle of a
    /// swarm (they are stepped in lockstep); absent from headless flights.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub real_time_factor: Option<f64>,
}

/// Accumulates [`MissionMetrics`] tick by tick.
#[derive(Debug, Clone)]
pub struct MissionAccumulator {
    path: Polyline,
    items_total: usize,
    ends_on_ground: bool,
    sum2: f64,
    n: u64,
    max: f64,
    armed_at: Option<f64>,
    ended_at: Option<f64>,
    was_armed: bool,
}

impl MissionAccumulator {
    /// For a mission of `items_total` items planned along `path` (local frame, m); `ends_on_ground` when its last
    /// item lands or returns.
    pub fn new(path: Vec<Vector3<f64>>, items_total: usize, ends_on_ground: bool) -> Self {
        MissionAccumulator {
            path: Polyline::new(path),
            items_total,
            ends_on_ground,
            sum2: 0.0,
            n: 0,
            max: 0.0,
            armed_at: None,
            ended_at: None,
            was_armed: false,
        }
    }

    /// For the mission loaded in `vehicle`, along its planned path.
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        let items = &vehicle.mission().items;
        let ends_on_ground =
            items.last().is_some_and(|i| matches!(i.command, cmd::NAV_LAND | cmd::NAV_RETURN_TO_LAUNCH));
        MissionAccumulator::new(vehicle.planned_path(), items.len(), ends_on_ground)
    }

    /// One tick: the vehicle's telemetry after the step and whether its mission has finished.
    pub fn push(&mut self, tm: &Telemetry, finished: bool) {
        if tm.armed && !self.was_armed && self.armed_at.is_none() {
            self.armed_at = Some(tm.t);
        }
        let flying = tm.landed == LandedState::InAir && matches!(tm.mode, FlightMode::Mission | FlightMode::Rtl);
        if flying && self.ended_at.is_none() && !self.path.is_empty() {
            let d = self.path.distance(&tm.state.position);
            self.sum2 += d * d;
            self.n += 1;
            self.max = self.max.max(d);
        }
        if self.ended_at.is_none() && self.armed_at.is_some() {
            let ended = if self.ends_on_ground { finished && !tm.armed } else { finished };
            if ended {
                self.ended_at = Some(tm.t);
            }
        }
        self.was_armed = tm.armed;
    }

    /// True once the mission has ended (see [`MissionMetrics::mission_time_s`]).
    pub fn ended(&self) -> bool {
        self.ended_at.is_some()
    }

    /// The metrics, given the flight's and the items reached.
    pub fn finish(&self, flight: Metrics, reached: &[u16]) -> MissionMetrics {
        let in_order = reached.iter().copied().eq(0..self.items_total as u16);
        MissionMetrics {
            flight,
            items_total: self.items_total,
            items_reached: reached.to_vec(),
            completed: in_order && self.ended(),
            mission_time_s: self.ended_at.zip(self.armed_at).map(|(e, a)| e - a),
            path_rms_error_m: if self.n > 0 { (self.sum2 / self.n as f64).sqrt() } else { 0.0 },
            path_max_error_m: self.max,
            real_time_factor: None,
        }
    }
}
