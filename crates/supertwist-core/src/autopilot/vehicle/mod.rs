//! One vehicle: the plant, the flying controller and PX4-style flight logic, stepped one control tick at a time.

use nalgebra::Vector3;

use crate::config::AirframeFile;
use crate::control::{ControlOutput, ControllerKind, Gains};
use crate::model::State;
use crate::reference::Sample;
use crate::sim::{Control, OnCrash, Sim};

use crate::geo::GeoHome;
use crate::mission::{Fence, Mission, MissionError, Rally};

mod auto;
mod carrot;
mod datalink;
mod failsafe;
mod fence;
mod follow;
mod guided;
mod hover;
mod landing;
mod manual;
mod orbit;
mod plan;
mod reposition;
mod setpoints;
mod stored;
mod world;
mod world_params;

use auto::Auto;
pub use auto::{Polyline, path_distance};
use datalink::DataLink;
pub use follow::{FollowSample, TARGET_LOST_S};
pub use manual::ManualInput;
pub use orbit::{OrbitCommand, OrbitStatus};
pub use reposition::Reposition;

use super::attitude::AttitudeStream;
use super::offboard::Stream;
use super::param_table::{base_params, controller_code, gain_params};
use super::params::{ParamError, ParamKind, ParamStore, ParamValue};
pub(super) use super::shaper::ShapeLimits;
use super::shaper::{Shaper, Target, YawShaper};
use super::types::{
    AttitudeSetpoint, Event, FlightMode, Generations, LandedState, Reject, Setpoint, Telemetry, VehicleConfig,
};

/// How far below the ground a landing target goes, so that the vehicle settles on the ground (m).
const GROUND_PRESS_M: f64 = -0.3;

/// The RTL phases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RtlPhase {
    Climb,
    Return,
    Descend,
}

/// One simulated vehicle with PX4-style flight logic.
pub struct Vehicle {
    airframe: AirframeFile,
    gains: Gains,
    /// The plant in its world (wind, model error, sensors, faults, battery), the estimator and the controller,
    /// stepped once per tick. Every decision below is taken on its estimate ([`Sim::estimate`]), never on the true
    /// state, but for the crash detector's wreck on the ground.
    sim: Sim,
    kind: ControllerKind,
    params: ParamStore,
    mode: FlightMode,
    armed: bool,
    landed: LandedState,
    home: Vector3<f64>,
    shaper: Shaper,
    yaw: YawShaper,
    target: Vector3<f64>,
    target_vel: Vector3<f64>,
    target_acc: Vector3<f64>,
    /// The target's jerk, fed forward while OFFBOARD follows a stream (m/s³).
    target_jerk: Vector3<f64>,
    target_yaw: f64,
    target_yaw_rate: f64,
    /// The OFFBOARD setpoints received, as followed.
    stream: Stream,
    /// A pilot's sticks (MANUAL_CONTROL).
    sticks: manual::Sticks,
    /// The OFFBOARD attitude and body-rate setpoints received, and the attitude target flown from them.
    att_stream: AttitudeStream,
    /// The attitude the sticks ask for in ALTCTL and STABILIZED, shaped as an OFFBOARD attitude is.
    stick_att: AttitudeStream,
    /// Ground-station heartbeats and the data-link-loss failsafe.
    datalink: DataLink,
    /// The battery, navigation and failure-detector failsafes.
    failsafes: failsafe::Failsafes,
    /// The MPC_* limits as last set.
    shape_limits: ShapeLimits,
    /// The other parameters read every tick, as last set.
    every_tick: TickParams,
    rtl: RtlPhase,
    landed_since: Option<f64>,
    armed_at: f64,
    /// The vehicle has left the ground since it was armed (PX4's `have_taken_off_since_arming`): which auto-disarm
    /// delay applies on the ground.
    taken_off: bool,
    /// The highest the estimate has put the vehicle while it sat armed on the ground (m; −∞ in the air).
    ground_z: f64,
    /// When the last take-off began, the height it began from (the higher of the estimate and the target as the
    /// vehicle came to the ground) and the estimated height then (s, m, m).
    takeoff_from: (f64, f64, f64),
    /// A take-off has begun and the vehicle has not yet left the ground (PX4's land detector still sees ground
    /// contact): the estimated height it is leaving from (m). The controller's torques are not applied against the
    /// ground meanwhile (see [`landing`]).
    ground_contact: Option<f64>,
    /// While taking off out of ground contact: since when the estimate has looked on the ground again (s).
    resting_since: Option<f64>,
    reference: Sample,
    events: Vec<Event>,
    /// The local origin on the planet: missions' coordinates are projected around it.
    geo: GeoHome,
    /// The mission stored (as uploaded), and the index of its current item.
    mission: Mission,
    mission_current: usize,
    /// The mission executor's state.
    auto: Auto,
    /// Items reached since the mission last started, in order.
    mission_reached: Vec<u16>,
    /// The mission's items in the local frame, while nothing they depend on changes (`None`: to be projected).
    legs: Option<auto::Legs>,
    /// The geofence stored (as uploaded) and its zones in the local frame.
    fence: Fence,
    fence_local: Vec<fence::LocalZone>,
    /// GF_ACTION, GF_MAX_HOR_DIST, GF_MAX_VER_DIST as set.
    gf: fence::FenceParams,
    /// The vehicle is outside the fence and GF_ACTION has acted (until it is inside again).
    fence_breached: bool,
    /// The rally points stored (as uploaded).
    rally: Rally,
    /// Where the return in progress goes (local frame, on the ground): home or a rally point.
    rtl_dest: Vector3<f64>,
    /// Changes to the parameters, mission, fence and rally, counted for the shell that saves them.
    generations: Generations,
    /// DO_REPOSITION's go-to, DO_ORBIT's circle, AUTO.FOLLOW_TARGET.
    guided: guided::Guided,
    /// A hold's brake to its point (the target), while the reference is still stopping.
    brake: Option<carrot::Brake>,
    /// The hover-thrust estimator (PX4 `mc_hover_thrust_estimator`).
    hte: super::hover_thrust::HoverThrustEstimator,
    /// The hover thrust last handed to the controller (normalised); `None` while it flies the model's mass.
    hover_applied: Option<f64>,
}

impl Vehicle {
    /// A vehicle on the ground at the local origin (home), disarmed, in POSCTL (hold).
    pub fn new(cfg: VehicleConfig) -> Self {
        let mut gains = cfg.airframe.gains.clone();
        let mut entries = base_params();
        for (name, get, min, max, doc) in gain_params() {
            let value = *get(&mut gains) as f32;
            entries.push(ParamValue { name, value, min, max, kind: ParamKind::Real32, doc });
        }
        let plant = crate::world::plant_for(&cfg.world, &cfg.airframe.airframe);
        let state = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        let seed = cfg.world.seed.unwrap_or(0);
        entries.extend(world_params::world_params(&cfg.world));
        entries.extend(hover::hover_params(&cfg.airframe.airframe));
        let mut params = ParamStore::new(entries);
        params.set("CTRL_TYPE", controller_code(cfg.controller)).expect("in range");
        params.set("MPC_TILTMAX_AIR", gains.limits.tilt_max_deg as f32).ok();
        gains.limits.tilt_max_deg = f64::from(params.get("MPC_TILTMAX_AIR"));
        // The airframe's margin as it is (0.15 has no exact f32): the parameter shows it, and only a margin outside
        // the parameter's range is replaced by what the parameter holds.
        if params.set("MPC_THR_XY_MARG", gains.limits.thrust_xy_margin as f32).is_err() {
            gains.limits.thrust_xy_margin = f64::from(params.get("MPC_THR_XY_MARG"));
        }
        let controller = cfg.controller.build(&cfg.airframe.airframe, &gains);
        let mut sim = Sim::new(plant, &cfg.world, seed, controller, cfg.rates, state, OnCrash::Fall);
        sim.set_armed(false);
        let reference = Sample::hold(Vector3::zeros(), 0.0);
        let gf = fence::FenceParams::read(&params);
        let hte = super::hover_thrust::HoverThrustEstimator::new(hover::read_hover_params(&params));
        let mut vehicle = Vehicle {
            sim,
            kind: cfg.controller,
            params,
            mode: FlightMode::Position,
            armed: false,
            landed: LandedState::OnGround,
            home: Vector3::zeros(),
            shaper: Shaper::at(Vector3::zeros()),
            yaw: YawShaper { yaw: 0.0, rate: 0.0, acc: 0.0 },
            target: Vector3::zeros(),
            target_vel: Vector3::zeros(),
            target_acc: Vector3::zeros(),
            target_jerk: Vector3::zeros(),
            target_yaw: 0.0,
            target_yaw_rate: 0.0,
            stream: Stream::default(),
            sticks: manual::Sticks::default(),
            att_stream: AttitudeStream::default(),
            stick_att: AttitudeStream::default(),
            datalink: DataLink::default(),
            failsafes: failsafe::Failsafes::default(),
            shape_limits: ShapeLimits::default(),
            every_tick: TickParams::default(),
            rtl: RtlPhase::Climb,
            landed_since: Some(0.0),
            armed_at: 0.0,
            taken_off: false,
            ground_z: f64::NEG_INFINITY,
            takeoff_from: (0.0, 0.0, 0.0),
            ground_contact: None,
            resting_since: None,
            reference,
            events: Vec::new(),
            geo: GeoHome::default(),
            mission: Mission::default(),
            mission_current: 0,
            auto: Auto::new(),
            mission_reached: Vec::new(),
            legs: None,
            fence: Fence::default(),
            fence_local: Vec::new(),
            gf,
            fence_breached: false,
            rally: Rally::default(),
            rtl_dest: Vector3::zeros(),
            generations: Generations::default(),
            guided: guided::Guided::default(),
            brake: None,
            hte,
            hover_applied: None,
            gains,
            airframe: cfg.airframe,
        };
        vehicle.failsafe_params_changed();
        vehicle.shape_limits = Vehicle::read_limits(&vehicle.params);
        vehicle.every_tick = TickParams::read(&vehicle.params);
        vehicle
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    /// Simulated time (µs), exact.
    pub fn time_us(&self) -> u64 {
        self.sim.time_us()
    }

    /// Control period (s).
    pub fn control_dt(&self) -> f64 {
        self.sim.rates().control_dt()
    }

    /// Control ticks so far.
    pub fn ticks(&self) -> u64 {
        self.sim.ticks()
    }

    /// The vehicle's physics and control: plant, world, estimator, controller.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The airframe file flown.
    pub fn airframe(&self) -> &AirframeFile {
        &self.airframe
    }

    /// The parameters.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// A snapshot for telemetry.
    pub fn telemetry(&self) -> Telemetry {
        Telemetry {
            t: self.time_s(),
            t_us: self.time_us(),
            state: *self.sim.estimate(),
            truth: *self.sim.state(),
            truth_acceleration: self.sim.world().true_acceleration(),
            reference: self.reference,
            output: *self.sim.output(),
            mode: self.mode,
            armed: self.armed,
            landed: self.landed,
            home: self.home,
            controller: self.kind,
            omega_max: self
                .airframe
                .airframe
                .omega_max()
                .unwrap_or_else(|| 2.0 * self.airframe.airframe.hover_rotor_speed()),
        }
    }

    /// Home in the local frame (m): where it was set at arming or by DO_SET_HOME.
    pub fn home(&self) -> Vector3<f64> {
        self.home
    }

    /// The land detector's state.
    pub fn landed(&self) -> LandedState {
        self.landed
    }

    /// True when an arming request would be accepted now.
    pub fn armable(&self) -> bool {
        !self.armed && self.landed == LandedState::OnGround
    }

    /// The MPC_* limits in force (read when a parameter is set: the shaper needs them every tick).
    pub(super) fn limits(&self) -> ShapeLimits {
        self.shape_limits
    }

    fn read_limits(p: &ParamStore) -> ShapeLimits {
        ShapeLimits {
            xy_vel: f64::from(p.get("MPC_XY_VEL_MAX")),
            z_up: f64::from(p.get("MPC_Z_VEL_MAX_UP")),
            z_down: f64::from(p.get("MPC_Z_VEL_MAX_DN")),
            acc_xy: f64::from(p.get("MPC_ACC_HOR")),
            acc_z: f64::from(p.get("MPC_ACC_UP_MAX")),
            jerk: f64::from(p.get("MPC_JERK_AUTO")),
        }
    }

    fn set_mode_internal(&mut self, mode: FlightMode) {
        if self.mode != mode {
            self.mode = mode;
            self.events.push(Event::Mode(mode));
        }
    }

    /// Holds where the vehicle comes to rest: the reference brakes from its velocity and acceleration at the
    /// MPC_* limits ([`carrot::Brake`]), and the target is where that brake ends, so a hold from cruise stops
    /// ahead and never turns back. The brake starts from the vehicle's position (the reference's own may be stale
    /// after a mode without a position loop) and is flown while AUTO.LOITER or POSCTL hold at that target.
    fn hold_here(&mut self) {
        let lim = self.limits();
        let here = self.sim.estimate().position;
        self.brake = carrot::Brake::new(here, self.shaper.v, self.shaper.a, &lim, self.control_dt());
        if let Some(b) = &mut self.brake {
            b.stop.z = b.stop.z.max(0.0);
        }
        self.target = self.brake.map_or(here, |b| b.stop);
        self.target.z = self.target.z.max(0.0);
        self.target_vel = Vector3::zeros();
        self.target_acc = Vector3::zeros();
        self.target_jerk = Vector3::zeros();
        self.target_yaw = self.sim.estimate().euler.z;
        self.target_yaw_rate = 0.0;
        self.guided.cancel();
    }

    /// The hold's brake, stepped, as the shaper's target: while AUTO.LOITER or POSCTL still hold at the point it
    /// ends at (nothing since has moved the target), until it is at rest. Otherwise the brake is dropped.
    fn brake_logic(&mut self, lim: &ShapeLimits, dt: f64) -> Option<Target> {
        let b = self.brake.as_mut()?;
        let holding = matches!(self.mode, FlightMode::Loiter | FlightMode::Position)
            && self.armed
            && self.guided.goto.is_none()
            && self.target == b.stop
            && self.target_vel == Vector3::zeros();
        if !holding {
            self.brake = None;
            return None;
        }
        let (mut p, v, a, j) = b.step(lim, dt);
        if b.done() {
            self.brake = None;
        }
        p.z = p.z.max(0.0);
        Some(Target { p, v, a, j })
    }

    /// Starts the shaper from the vehicle's current position and heading (at arming, or after a controller switch).
    fn reset_reference(&mut self) {
        self.shaper = Shaper::at(self.sim.estimate().position);
        self.yaw = YawShaper { yaw: self.sim.estimate().euler.z, rate: 0.0, acc: 0.0 };
        self.hold_here();
    }

    /// Arms. Refused in the air unless forced (PX4 allows arming only on the ground).
    pub fn arm(&mut self, force: bool) -> Result<(), Reject> {
        if self.armed {
            return Ok(());
        }
        self.failsafe_arming()?;
        if self.landed != LandedState::OnGround && !force {
            return Err(Reject::Denied("arming refused: not on the ground".into()));
        }
        if self.mode == FlightMode::Offboard && !self.setpoint_fresh() {
            return Err(Reject::Denied("arming refused: OFFBOARD without a setpoint stream".into()));
        }
        self.arming_fence_check()?;
        self.armed = true;
        self.armed_at = self.time_s();
        self.taken_off = self.landed != LandedState::OnGround;
        self.home = Vector3::new(self.sim.estimate().position.x, self.sim.estimate().position.y, 0.0);
        self.legs = None;
        self.sim.controller_mut().reset();
        self.reset_reference();
        self.grounded();
        if self.mode == FlightMode::Offboard {
            self.apply_setpoint_target();
        }
        if self.mode == FlightMode::Mission {
            self.mission_resumed();
        }
        self.events.push(Event::Armed);
        Ok(())
    }

    /// Disarms. In the air only when forced (MAV_CMD_COMPONENT_ARM_DISARM param2 = 21196).
    pub fn disarm(&mut self, force: bool) -> Result<(), Reject> {
        if !self.armed {
            return Ok(());
        }
        if self.landed != LandedState::OnGround && !force {
            return Err(Reject::Denied("disarm refused: in the air (use force)".into()));
        }
        self.do_disarm("commanded");
        Ok(())
    }

    fn do_disarm(&mut self, why: &'static str) {
        self.armed = false;
        self.sim.controller_mut().reset();
        self.events.push(Event::Disarmed(why));
        if matches!(
            self.mode,
            FlightMode::Land
                | FlightMode::Rtl
                | FlightMode::Takeoff
                | FlightMode::Mission
                | FlightMode::Orbit
                | FlightMode::FollowTarget
        ) {
            self.set_mode_internal(FlightMode::Loiter);
        }
    }

    /// Switches mode (MAV_CMD_DO_SET_MODE, SET_MODE).
    pub fn set_mode(&mut self, mode: FlightMode) -> Result<(), Reject> {
        match mode {
            FlightMode::Position | FlightMode::Loiter => {
                self.hold_here();
                self.set_mode_internal(mode);
                Ok(())
            }
            FlightMode::Offboard => {
                if !self.setpoint_fresh() {
                    return Err(Reject::TemporarilyRejected(
                        "OFFBOARD refused: no setpoint stream (send setpoints first)".into(),
                    ));
                }
                self.set_mode_internal(FlightMode::Offboard);
                self.apply_setpoint_target();
                Ok(())
            }
            FlightMode::Takeoff => self.takeoff(None),
            FlightMode::Land => self.land(),
            FlightMode::Rtl => self.rtl(),
            FlightMode::Mission => self.start_mission(None),
            FlightMode::Altitude | FlightMode::Stabilized => self.start_manual(mode),
            FlightMode::Orbit => self.orbit(OrbitCommand::default()),
            FlightMode::FollowTarget => self.follow_start(),
        }
    }

    /// AUTO.TAKEOFF to `altitude_m` above home (default MIS_TAKEOFF_ALT). Needs the vehicle armed.
    pub fn takeoff(&mut self, altitude_m: Option<f64>) -> Result<(), Reject> {
        if !self.armed {
            return Err(Reject::TemporarilyRejected("takeoff refused: disarmed".into()));
        }
        let alt =
            altitude_m.filter(|a| a.is_finite() && *a > 0.0).unwrap_or(f64::from(self.params.get("MIS_TAKEOFF_ALT")));
        if alt > 150.0 {
            return Err(Reject::Denied(format!("takeoff refused: altitude {alt:.1} m is above 150 m")));
        }
        self.hold_here();
        self.target.z = self.home.z + alt;
        self.set_mode_internal(FlightMode::Takeoff);
        Ok(())
    }

    /// AUTO.LAND here.
    pub fn land(&mut self) -> Result<(), Reject> {
        if !self.armed {
            return Err(Reject::TemporarilyRejected("land refused: disarmed".into()));
        }
        self.hold_here();
        self.set_mode_internal(FlightMode::Land);
        Ok(())
    }

    /// AUTO.RTL: climb to RTL_RETURN_ALT, fly to the closest of home and the rally points (RTL_TYPE 0), land.
    pub fn rtl(&mut self) -> Result<(), Reject> {
        if !self.armed {
            return Err(Reject::TemporarilyRejected("return refused: disarmed".into()));
        }
        self.hold_here();
        // PX4's RTL does not take off: on the ground it is already landed.
        self.rtl = if self.landed == LandedState::OnGround { RtlPhase::Descend } else { RtlPhase::Climb };
        self.rtl_dest = self.rtl_destination(&self.sim.estimate().position);
        self.set_mode_internal(FlightMode::Rtl);
        Ok(())
    }

    /// AUTO.LOITER: hold here.
    pub fn hold(&mut self) -> Result<(), Reject> {
        self.set_mode(FlightMode::Loiter)
    }

    /// Sets home to `position` in the local frame (MAV_CMD_DO_SET_HOME).
    pub fn set_home(&mut self, position: Vector3<f64>) {
        self.home = position;
        self.legs = None;
    }

    /// Places the local origin on the planet (default PX4 SITL's home). Missions are projected around it.
    pub fn set_geo_origin(&mut self, geo: GeoHome) {
        self.geo = geo;
        self.legs = None;
        self.fence_local = self.project_fence();
    }

    /// The local origin on the planet.
    pub fn geo_origin(&self) -> GeoHome {
        self.geo
    }

    /// [`Vehicle::set_param`] without counting the change.
    fn apply_param(&mut self, name: &str, value: f32) -> Result<f32, (Reject, f32)> {
        let current = self.params.find(name).map(|(_, p)| p.value);
        let Some(current) = current else {
            return Err((Reject::Param(format!("unknown parameter {name}")), f32::NAN));
        };
        let v = self.params.set(name, value).map_err(|e| {
            let msg = match &e {
                ParamError::OutOfRange { .. } | ParamError::Unknown(_) => e.to_string(),
            };
            (Reject::Param(msg), current)
        })?;
        if let Err(why) = self.apply_world_param(name, v) {
            self.params.set(name, current).expect("the old value was valid");
            return Err((Reject::Param(format!("{name} = {v} refused: {why}; keeping {current}")), current));
        }
        // MIS_TAKEOFF_ALT places take-off items.
        self.legs = None;
        self.gf = fence::FenceParams::read(&self.params);
        self.failsafe_params_changed();
        if name.starts_with("HTE_") || name == "MPC_THR_HOVER" || name == "MPC_USE_HTE" {
            self.hover_params_changed();
        }
        self.shape_limits = Vehicle::read_limits(&self.params);
        self.every_tick = TickParams::read(&self.params);
        if name == "CTRL_TYPE" {
            let kind = ControllerKind::from_ctrl_type(v as u8).expect("CTRL_TYPE's range is the table's codes");
            if kind != self.kind {
                self.kind = kind;
                self.sim.set_controller(kind.build(&self.airframe.airframe, &self.gains));
                // The new controller starts from the model's mass: the hover thrust in force is handed to it again.
                self.hover_applied = None;
                self.events.push(Event::Controller(kind));
            }
            return Ok(v);
        }
        let gain = gain_params().into_iter().find(|(n, ..)| *n == name);
        let touches_gains = gain.is_some() || name == "MPC_TILTMAX_AIR" || name == "MPC_THR_XY_MARG";
        if touches_gains {
            let mut g = self.gains.clone();
            if let Some((_, get, ..)) = gain {
                *get(&mut g) = f64::from(v);
            } else if name == "MPC_THR_XY_MARG" {
                // The value in force, sent back unchanged (as a GCS writes a whole table), keeps its f64 bits.
                if v != g.limits.thrust_xy_margin as f32 {
                    g.limits.thrust_xy_margin = f64::from(v);
                }
            } else {
                g.limits.tilt_max_deg = f64::from(v);
            }
            if let Err(crate::control::GainError { key, expected }) = g.validate() {
                self.params.set(name, current).expect("the old value was valid");
                return Err((Reject::Param(format!("{name} = {v} refused: gains.{key} must be {expected}")), current));
            }
            self.gains = g;
            self.sim.controller_mut().retune(&self.airframe.airframe, &self.gains);
        }
        Ok(v)
    }

    /// One control tick: the mode logic picks the target, the shaper turns it into a reference, the controller
    /// acts and the plant integrates until the next tick.
    pub fn step(&mut self) {
        let t = self.time_s();
        let dt = self.control_dt();
        self.world_logic();
        self.datalink_logic(t);
        self.failsafe_logic(t);
        self.mode_logic(t);
        self.ground_logic(t);
        self.ground_contact_logic(t);
        let lim = self.limits();
        let feeds_jerk = matches!(
            self.mode,
            FlightMode::Offboard | FlightMode::Loiter | FlightMode::Orbit | FlightMode::FollowTarget
        );
        let jerk = if feeds_jerk { self.target_jerk } else { Vector3::zeros() };
        let mut target = self.brake_logic(&lim, dt).unwrap_or(Target {
            p: self.target,
            v: self.target_vel,
            a: self.target_acc,
            j: jerk,
        });
        if let Some([p, v, a]) = self.takeoff_ceiling(t).filter(|c| c[0] < target.p.z) {
            (target.p.z, target.v.z, target.a.z, target.j.z) = (p, v, a, 0.0);
        }
        self.shaper.step(&target, &lim, dt);
        // A moving target (an OFFBOARD position + velocity setpoint, a descent) advances with its velocity.
        self.target += self.target_vel * dt;
        self.target.z = self.target.z.max(GROUND_PRESS_M);
        if self.target_yaw_rate != 0.0 && self.stream.last().is_none_or(|r| r.setpoint.yaw.is_none()) {
            self.target_yaw += self.target_yaw_rate * dt;
        }
        let yaw_rate_max = self.every_tick.yawrauto_max_rad_s;
        self.yaw.step(self.target_yaw, self.target_yaw_rate, yaw_rate_max, dt);
        self.reference = Sample {
            position: self.shaper.p,
            velocity: self.shaper.v,
            acceleration: self.shaper.a,
            yaw: self.yaw.yaw,
            yaw_rate: self.yaw.rate,
            yaw_acceleration: self.yaw.acc,
        };
        let attitude = match self.offboard_attitude(dt) {
            Some(a) => Some(a),
            None => self.manual_attitude(dt),
        };
        let control = if self.idle_on_ground() {
            Control::Output(self.idle_output(t))
        } else if self.armed {
            match attitude.as_ref() {
                Some(a) => Control::Attitude(a),
                None => Control::Track,
            }
        } else {
            Control::Output(ControlOutput {
                u: [0.0; 4],
                sliding: [0.0; 6],
                integrals: [0.0; 6],
                // Not flown: the adapted gains stay those of the last tick the controller flew.
                gains: self.sim.output().gains,
                attitude_target: Vector3::new(0.0, 0.0, self.sim.estimate().euler.z),
            })
        };
        self.sim.set_armed(self.armed);
        self.sim.controller_mut().set_landed(self.ground_contact.is_some());
        let reference = self.reference;
        self.sim.step_with(&reference, control);
        if self.sim.crashed_in_last_tick() {
            self.events.push(Event::Critical("Critical failure detected: lockdown (tumbled, motors cut)".into()));
        }
        if !self.armed {
            // Disarmed: the reference follows the vehicle so that arming starts from where it is.
            self.reset_reference();
        }
        self.landing_logic(t + dt);
        self.hover_thrust_logic(t + dt);
        self.fence_logic();
    }

    fn mode_logic(&mut self, t: f64) {
        match self.mode {
            FlightMode::Offboard => {
                if self.armed && !self.setpoint_fresh() {
                    let action = self.params.get("COM_OBL_RC_ACT") as i32;
                    let (mode, what) = match action {
                        3 => (FlightMode::Rtl, "return"),
                        4 => (FlightMode::Land, "land"),
                        _ => (FlightMode::Loiter, "hold"),
                    };
                    self.events.push(Event::Failsafe(format!("offboard setpoint lost: {what}")));
                    let _ = match mode {
                        FlightMode::Rtl => self.rtl(),
                        FlightMode::Land => self.land(),
                        _ => self.hold(),
                    };
                } else {
                    self.follow_stream();
                }
            }
            FlightMode::Takeoff => {
                if (self.sim.estimate().position.z - self.target.z).abs() < 0.15
                    && self.sim.estimate().velocity.z.abs() < 0.3
                {
                    self.events.push(Event::TakeoffComplete);
                    self.set_mode_internal(FlightMode::Loiter);
                }
            }
            FlightMode::Land => self.descend(),
            FlightMode::Rtl => {
                let ret = self.home.z + f64::from(self.params.get("RTL_RETURN_ALT"));
                match self.rtl {
                    RtlPhase::Climb => {
                        self.target.z = self.target.z.max(ret);
                        if self.sim.estimate().position.z >= self.target.z - 0.3 {
                            self.rtl = RtlPhase::Return;
                            self.target.x = self.rtl_dest.x;
                            self.target.y = self.rtl_dest.y;
                        }
                    }
                    RtlPhase::Return => {
                        if (self.sim.estimate().position.xy() - self.rtl_dest.xy()).norm() < 0.3 {
                            self.rtl = RtlPhase::Descend;
                        }
                    }
                    RtlPhase::Descend => self.descend(),
                }
            }
            FlightMode::Mission => {
                if self.armed {
                    self.mission_logic(t, self.control_dt());
                }
            }
            FlightMode::Position | FlightMode::Altitude | FlightMode::Stabilized => self.manual_logic(t),
            FlightMode::Loiter => self.reposition_logic(self.control_dt()),
            FlightMode::Orbit => self.orbit_logic(self.control_dt()),
            FlightMode::FollowTarget => self.follow_logic(t, self.control_dt()),
        }
        let _ = t;
    }
}

/// The parameters the vehicle reads on every tick besides the MPC_* limits, read when a parameter is set: a lookup
/// by name each tick was a few per cent of a swarm's time.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct TickParams {
    /// MIS_TAKEOFF_ALT (m).
    pub(super) takeoff_alt_m: f64,
    /// MPC_USE_HTE ≥ 0.5.
    pub(super) use_hte: bool,
    /// MPC_THR_HOVER (fraction).
    pub(super) thr_hover: f64,
    /// COM_SPOOLUP_TIME (s).
    pub(super) spoolup_s: f64,
    /// MOT_SPIN_ARM (fraction of the largest rotor speed).
    pub(super) spin_arm: f64,
    /// MPC_YAWRAUTO_MAX (rad/s).
    pub(super) yawrauto_max_rad_s: f64,
    /// COM_DL_LOSS_T (s).
    pub(super) dl_loss_s: f64,
    /// MPC_XY_ERR_MAX (m).
    pub(super) xy_err_max_m: f64,
}

impl TickParams {
    fn read(p: &ParamStore) -> TickParams {
        TickParams {
            takeoff_alt_m: f64::from(p.get("MIS_TAKEOFF_ALT")),
            use_hte: p.get("MPC_USE_HTE") >= 0.5,
            thr_hover: f64::from(p.get("MPC_THR_HOVER")),
            spoolup_s: f64::from(p.get("COM_SPOOLUP_TIME")),
            spin_arm: f64::from(p.get("MOT_SPIN_ARM")),
            yawrauto_max_rad_s: f64::from(p.get("MPC_YAWRAUTO_MAX")).to_radians(),
            dl_loss_s: f64::from(p.get("COM_DL_LOSS_T")),
            xy_err_max_m: f64::from(p.get("MPC_XY_ERR_MAX")),
        }
    }
}
