//! AUTO.MISSION: the mission executor. It flies the stored items one after another over a smooth reference: a
//! "carrot" runs along the straight lines between waypoints at the cruise speed, slowing for corners and stopping
//! only where an item asks for it (a hold time, a loiter, take-off, landing, the last item), and the vehicle's
//! jerk-limited shaper turns the carrot into the reference the controller tracks (continuous velocity, bounded
//! acceleration and jerk). The carrot waits for a vehicle that falls behind that reference, as PX4's trajectory
//! does (MPC_XY_ERR_MAX, `carrot_time_stretch`), and is held to the take-off ramp while the vehicle
//! takes off.
//!
//! Two indices move along the mission: the carrot's (the item it is heading for, which may run ahead through
//! items that need no stop) and the current item's (MISSION_CURRENT), which advances only when the vehicle has
//! reached it. So MISSION_ITEM_REACHED always comes in order, and the current item is never ahead of the vehicle.
//!
//! Choices where PX4 leaves room, written down:
//! - NAV_TAKEOFF climbs vertically where the vehicle is; its latitude/longitude are not flown (a multicopter in
//!   PX4 also takes off vertically). Altitude ≤ 0 or NaN: MIS_TAKEOFF_ALT.
//! - Starting a mission on the ground whose current item is not a take-off climbs to MIS_TAKEOFF_ALT first (PX4
//!   inserts a take-off the same way).
//! - A waypoint's yaw (param4, degrees clockwise from north) is flown; NaN faces along the path (PX4's default yaw
//!   mode, towards the waypoint).
//! - A waypoint is reached when the vehicle is within its acceptance radius (param2; 0 means the default of
//!   [`ACCEPTANCE_RADIUS_DEFAULT_M`]), then held for its hold time (param1) if it has one.
//! - NAV_RETURN_TO_LAUNCH hands over to AUTO.RTL; NAV_LAND flies to its position (or lands in place) and the
//!   item is reached on touch-down. A mission that ends without either holds at its last waypoint.

use nalgebra::{Vector2, Vector3};

use crate::mission::{ACCEPTANCE_RADIUS_DEFAULT_M, Field, Mission, MissionError, MissionItem, NavCommand, Problem};

use super::{Event, FlightMode, LandedState, ShapeLimits, Vehicle};

/// The farthest from home (horizontally) a mission item may be (m).
pub const MISSION_RANGE_M: f64 = 5000.0;

/// Default cruise speed of a mission (m/s), PX4's MPC_XY_CRUISE default.
pub(super) const CRUISE_DEFAULT_M_S: f64 = 5.0;

/// A take-off is done within this height of its altitude (m).
const TAKEOFF_DONE_M: f64 = 0.3;

/// The fraction of MPC_ACC_HOR the carrot uses, leaving the shaper room to follow it without lag.
const CARROT_ACC_FRACTION: f64 = 0.5;

/// The carrot's state: where it is, how fast it goes, which item it heads for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Carrot {
    /// Position (local NWU, m).
    pub p: Vector3<f64>,
    /// Speed along its line (m/s).
    pub speed: f64,
    /// Index of the item it heads for.
    pub leg: usize,
    /// Climbing to MIS_TAKEOFF_ALT before the mission proper (a start on the ground).
    pub implicit_takeoff: bool,
}

/// What the current item is doing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct ItemProgress {
    /// When the vehicle arrived within the acceptance radius (s), for hold times.
    pub arrived_at: Option<f64>,
    /// A landing item is descending.
    pub descending: bool,
    /// The closest the vehicle has come to the current waypoint (m), for the reached fallback.
    pub closest_m: f64,
}

/// The whole executor state, kept in the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Auto {
    pub carrot: Carrot,
    pub progress: ItemProgress,
    /// Cruise speed now (m/s): DO_CHANGE_SPEED changes it.
    pub cruise: f64,
    /// The mission's last item is done.
    pub finished: bool,
}

impl Auto {
    pub fn new() -> Self {
        Auto {
            carrot: Carrot { p: Vector3::zeros(), speed: 0.0, leg: 0, implicit_takeoff: false },
            progress: ItemProgress { closest_m: f64::INFINITY, ..ItemProgress::default() },
            cruise: CRUISE_DEFAULT_M_S,
            finished: false,
        }
    }
}

/// One item projected into the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Leg {
    nav: NavCommand,
    /// Where it goes (for take-off: the altitude only; for landing: its horizontal position, or `None` in place).
    position: Option<Vector3<f64>>,
    /// ψ to fly there (NWU rad), `None` to face along the path.
    yaw: Option<f64>,
    radius: f64,
    hold_s: f64,
}

/// The mission's items projected, and for each whether the carrot comes to rest there ([`Vehicle::stops_at`],
/// asked every tick of a mission and the same until the mission changes).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Legs {
    items: Vec<Option<Leg>>,
    stops: Vec<bool>,
}

impl Vehicle {
    /// The local NWU position of an item's coordinates (altitude relative to home or to mean sea level per frame).
    pub(super) fn item_position(&self, item: &MissionItem) -> Vector3<f64> {
        let geo = self.geo_origin();
        let xy = geo.to_local(item.x, item.y);
        let z = if item.relative_alt() { self.home.z + f64::from(item.z) } else { f64::from(item.z) - geo.alt_m };
        Vector3::new(xy.x, xy.y, z)
    }

    /// Refuses a mission with an item farther than [`MISSION_RANGE_M`] from home or higher than 150 m above it.
    pub(super) fn check_mission_range(&self, mission: &Mission) -> Result<(), MissionError> {
        for (i, item) in mission.items.iter().enumerate() {
            let Some(nav) = NavCommand::from_id(item.command) else { continue };
            if !nav.has_position() || (matches!(nav, NavCommand::Land | NavCommand::Takeoff) && item.no_position()) {
                continue;
            }
            let p = self.item_position(item);
            let d = (p.xy() - self.home.xy()).norm();
            if d > MISSION_RANGE_M {
                return Err(MissionError {
                    item: i,
                    field: Field::Param(5),
                    expected: format!("a position within {MISSION_RANGE_M} m of home; this one is {d:.0} m away"),
                    problem: Problem::InvalidParam,
                });
            }
            let up = p.z - self.home.z;
            if nav != NavCommand::Land && (up.is_nan() || up > 150.0) {
                return Err(MissionError {
                    item: i,
                    field: Field::Param(7),
                    expected: format!("an altitude at most 150 m above home; got {:.1} m", p.z - self.home.z),
                    problem: Problem::InvalidParam,
                });
            }
        }
        Ok(())
    }

    /// Item `i` in the local frame: from the projection kept for the current mission, home, origin and parameters
    /// (the executor asks for a few items several times every tick), or projected now if there is none.
    fn leg(&self, i: usize) -> Option<Leg> {
        match &self.legs {
            Some(legs) => legs.items.get(i).copied().flatten(),
            None => self.project_leg(i),
        }
    }

    /// Projects every item once; anything that changes a projection (the mission, home, the origin, a parameter)
    /// drops the result again.
    fn refresh_legs(&mut self) {
        if self.legs.is_none() {
            let items = (0..self.mission.len()).map(|i| self.project_leg(i)).collect();
            self.legs = Some(Legs { items, stops: Vec::new() });
            let stops = (0..self.mission.len()).map(|i| self.stops_here(i)).collect();
            if let Some(legs) = self.legs.as_mut() {
                legs.stops = stops;
            }
        }
    }

    fn project_leg(&self, i: usize) -> Option<Leg> {
        let item = self.mission.items.get(i)?;
        let nav = NavCommand::from_id(item.command)?;
        let [p1, p2, _, p4] = item.params;
        let yaw = (p4.is_finite()).then(|| -f64::from(p4).to_radians());
        let radius =
            if p2.is_finite() && p2 > 0.0 && nav == NavCommand::Waypoint { p2 } else { ACCEPTANCE_RADIUS_DEFAULT_M };
        let hold_s = match nav {
            NavCommand::Waypoint | NavCommand::LoiterTime if p1.is_finite() => f64::from(p1.max(0.0)),
            _ => 0.0,
        };
        let position = match nav {
            NavCommand::Waypoint | NavCommand::LoiterTime => Some(self.item_position(item)),
            NavCommand::Takeoff => {
                let alt = if item.z.is_finite() && item.z > 0.0 {
                    self.item_position(item).z
                } else {
                    self.home.z + f64::from(self.params.get("MIS_TAKEOFF_ALT"))
                };
                Some(Vector3::new(f64::NAN, f64::NAN, alt))
            }
            NavCommand::Land => (!item.no_position()).then(|| self.item_position(item)),
            NavCommand::ReturnToLaunch | NavCommand::ChangeSpeed => None,
        };
        Some(Leg { nav, position, yaw, radius: f64::from(radius), hold_s })
    }

    /// True when the carrot must come to rest at item `i` (it does not fly through it).
    fn stops_at(&self, i: usize) -> bool {
        match &self.legs {
            Some(legs) => legs.stops.get(i).copied().unwrap_or(true),
            None => self.stops_here(i),
        }
    }

    /// [`Vehicle::stops_at`] worked out from the items.
    fn stops_here(&self, i: usize) -> bool {
        let Some(leg) = self.leg(i) else { return true };
        match leg.nav {
            NavCommand::Waypoint => {
                // A landing or take-off after it starts from rest here, as does the end of the mission.
                let next = self.next_positional(i + 1).and_then(|n| self.leg(n));
                leg.hold_s > 0.0 || next.is_none_or(|n| matches!(n.nav, NavCommand::Land | NavCommand::Takeoff))
            }
            NavCommand::LoiterTime | NavCommand::Takeoff | NavCommand::Land | NavCommand::ReturnToLaunch => true,
            NavCommand::ChangeSpeed => false,
        }
    }

    /// The first item at or after `i` the carrot flies to (skipping speed changes), if any before a stop.
    fn next_positional(&self, mut i: usize) -> Option<usize> {
        while let Some(leg) = self.leg(i) {
            match leg.nav {
                NavCommand::ChangeSpeed => i += 1,
                NavCommand::ReturnToLaunch => return None,
                _ => return Some(i),
            }
        }
        None
    }

    /// Where the carrot goes for item `i`: take-off climbs over the carrot, landing flies at the carrot's height.
    fn carrot_goal(&self, i: usize) -> Option<Vector3<f64>> {
        let leg = self.leg(i)?;
        let c = self.auto.carrot.p;
        match leg.nav {
            NavCommand::Takeoff => Some(Vector3::new(c.x, c.y, leg.position?.z)),
            NavCommand::Land => Some(leg.position.map_or(c, |p| Vector3::new(p.x, p.y, c.z))),
            NavCommand::Waypoint | NavCommand::LoiterTime => leg.position,
            NavCommand::ReturnToLaunch | NavCommand::ChangeSpeed => None,
        }
    }

    /// Applies the speed change of item `i` (param2, m/s; −1 or NaN: no change).
    fn apply_speed(&mut self, i: usize) {
        if let Some(item) = self.mission.items.get(i) {
            let v = item.params[1];
            if v.is_finite() && v > 0.0 {
                self.auto.cruise = f64::from(v);
            }
        }
    }

    /// Restarts the carrot from the reference, heading for the current item (a start, a resume, a jump).
    pub(super) fn mission_resumed(&mut self) {
        self.auto.carrot =
            Carrot { p: self.shaper.p, speed: 0.0, leg: usize::from(self.mission_current()), implicit_takeoff: false };
        self.auto.progress = ItemProgress { closest_m: f64::INFINITY, ..ItemProgress::default() };
        if self.auto.finished || self.mission_current() == 0 {
            self.mission_reached.clear();
        }
        self.auto.finished = false;
    }

    pub(super) fn mission_replaced(&mut self) {
        self.auto.cruise = CRUISE_DEFAULT_M_S;
        if self.mode == FlightMode::Mission {
            if self.mission.is_empty() {
                self.hold_here();
                self.set_mode_internal(FlightMode::Loiter);
            } else {
                self.mission_resumed();
            }
        }
    }

    pub(super) fn mission_jumped(&mut self) {
        if self.mode == FlightMode::Mission {
            self.mission_resumed();
        }
    }

    /// True while a landing item descends (for the landed detector).
    pub(super) fn mission_descending(&self) -> bool {
        self.mode == FlightMode::Mission && self.auto.progress.descending
    }

    /// One tick of AUTO.MISSION (armed): advance the current item, move the carrot, set the target.
    pub(super) fn mission_logic(&mut self, t: f64, dt: f64) {
        self.refresh_legs();
        if self.auto.finished {
            return;
        }
        let on_ground = matches!(self.landed, LandedState::OnGround | LandedState::TakingOff);
        let current = usize::from(self.mission_current());
        let current_nav = self.leg(current).map(|l| l.nav);
        if on_ground
            && !self.auto.carrot.implicit_takeoff
            && !matches!(current_nav, Some(NavCommand::Takeoff | NavCommand::Land))
            && !self.auto.progress.descending
        {
            self.auto.carrot.implicit_takeoff = true;
        }
        self.advance_items(t);
        if self.mode != FlightMode::Mission || self.auto.finished {
            return;
        }
        // The carrot waits on the ground until the motors have spooled up: it would climb away without the vehicle.
        if self.idle_on_ground() && !self.spooled_up(t) {
            return;
        }
        self.move_carrot(dt);
    }

    /// Checks the current item (and those after it that are done at once) and advances MISSION_CURRENT.
    fn advance_items(&mut self, t: f64) {
        loop {
            let i = usize::from(self.mission_current());
            let Some(leg) = self.leg(i) else {
                self.finish();
                return;
            };
            if self.auto.carrot.implicit_takeoff {
                return;
            }
            let pos = self.sim.estimate().position;
            let done = match leg.nav {
                NavCommand::ChangeSpeed => {
                    if self.auto.carrot.leg <= i {
                        self.apply_speed(i);
                    }
                    true
                }
                NavCommand::ReturnToLaunch => true,
                NavCommand::Takeoff => {
                    let goal = leg.position.map_or(pos.z, |p| p.z);
                    (pos.z - goal).abs() < TAKEOFF_DONE_M
                }
                NavCommand::Land => {
                    if self.auto.progress.descending {
                        self.landed == LandedState::OnGround
                    } else {
                        let goal = self.carrot_goal(i).unwrap_or(pos);
                        if self.auto.carrot.leg == i && (pos.xy() - goal.xy()).norm() < leg.radius.min(0.5) {
                            self.auto.progress.descending = true;
                            self.target = Vector3::new(goal.x, goal.y, self.target.z);
                        }
                        false
                    }
                }
                NavCommand::Waypoint | NavCommand::LoiterTime => {
                    let goal = leg.position.unwrap_or(pos);
                    let d = (pos - goal).norm();
                    let stops = self.stops_at(i);
                    let within = d <= leg.radius;
                    // A waypoint flown through is also reached at its closest approach once the carrot has left
                    // it, should the vehicle pass just outside the radius.
                    let passed = !stops && self.auto.carrot.leg > i && d > self.auto.progress.closest_m + 0.05;
                    self.auto.progress.closest_m = self.auto.progress.closest_m.min(d);
                    if (within || passed) && self.auto.progress.arrived_at.is_none() {
                        self.auto.progress.arrived_at = Some(t);
                    }
                    self.auto.progress.arrived_at.is_some_and(|at| t - at >= leg.hold_s)
                }
            };
            if !done {
                return;
            }
            self.events.push(Event::MissionItemReached(i as u16));
            self.mission_reached.push(i as u16);
            if leg.nav == NavCommand::ReturnToLaunch {
                self.finish();
                let _ = self.rtl();
                return;
            }
            if i + 1 >= self.mission.len() {
                self.finish();
                return;
            }
            self.set_mission_current_internal(i + 1);
            self.auto.progress = ItemProgress { closest_m: f64::INFINITY, ..ItemProgress::default() };
            // The carrot moves on at once only if it is at rest; otherwise it first arrives where it was going.
            if self.auto.carrot.leg < i + 1 && self.auto.carrot.speed == 0.0 {
                self.auto.carrot.leg = i + 1;
            }
        }
    }

    fn finish(&mut self) {
        if !self.auto.finished {
            self.auto.finished = true;
            self.events.push(Event::MissionFinished);
            if !self.auto.progress.descending {
                // Hold at the end: the target is where the carrot stopped.
                self.target_vel = Vector3::zeros();
                self.target_acc = Vector3::zeros();
            }
        }
    }

    /// How fast the carrot's clock runs, as a fraction of the vehicle's: PX4's mission trajectory waits for a
    /// vehicle that is behind it (`PositionSmoothing::_generateTrajectory`, src/lib/motion_planning in
    /// PX4-Autopilot). With e_xy the horizontal distance from the vehicle's estimate to the reference it tracks,
    /// the trajectory's time runs at 1 − min(e_xy / MPC_XY_ERR_MAX, 1) of the clock while the reference is ahead
    /// of the vehicle (the lag has no component against the reference's velocity), and at the clock's rate when
    /// the vehicle is ahead (MPC_XY_ERR_MAX is at least 0.1 m, PX4's range; 0 would be read as no wait). At
    /// MPC_XY_ERR_MAX the carrot stops until the vehicle comes back within it, with no timeout, as PX4's
    /// trajectory does: a vehicle that cannot return to its reference is not led further.
    ///
    /// PX4's trajectory is what its position controller tracks; here that is the shaper's output, which follows
    /// the carrot. So the lag is measured from the shaper, not from the carrot: the shaper's own lag behind the
    /// carrot, which rounds every corner by design, is part of the trajectory and does not slow it. The horizontal
    /// lag stretches the carrot's whole 3-D line, as PX4's stretched all three axes before its vertical axis was
    /// given a stretch of its own from the vertical lag (not flown here).
    ///
    /// The velocity fed forward stays the carrot's unstretched speed, as PX4 leaves its trajectory's velocity
    /// unstretched and its position controller flies it. Through the shaper (bandwidth ω) that becomes a lead:
    /// while the clock runs at s, the reference settles 3 (1 − s) v / ω ahead of the carrot, at most 3 v / ω when
    /// the carrot stops (12.5 m at 5 m/s), and it falls back onto the carrot as the vehicle catches up.
    fn carrot_time_stretch(&self) -> f64 {
        let err_max = self.every_tick.xy_err_max_m;
        let lag = self.shaper.p - self.sim.estimate().position;
        let behind = lag.x * self.shaper.v.x + lag.y * self.shaper.v.y >= 0.0;
        if err_max > 0.0 && behind { 1.0 - (lag.x.hypot(lag.y) / err_max).clamp(0.0, 1.0) } else { 1.0 }
    }

    /// While the vehicle takes off, the shaper follows PX4's take-off ramp rather than the carrot
    /// (`takeoff_ceiling`); the carrot is held to the ramp too, its climb rate to the ramp's. Left to climb at the
    /// mission's rate from the spool-up on, it was a metre or more above the reference when the vehicle left the
    /// ramp, and the shaper, capped at MPC_Z_VEL_MAX_UP like the carrot, could not close that lag before the
    /// carrot stopped at the take-off altitude: the reference then crept up its last half-metre for two seconds,
    /// and the take-off was done (within 0.3 m) one to two seconds later than it needed, by an amount the sensor
    /// noise decided. Only a rising line is held (`dir` the carrot's unit direction), its speed so that its climb
    /// rate is the ramp's: a take-off done before the vehicle has left the ramp (a take-off altitude below it)
    /// does not hold the next leg.
    fn hold_carrot_to_the_takeoff_ramp(&mut self, dir: &Vector3<f64>) {
        if dir.z <= 1e-9 {
            return;
        }
        let Some([z, v, _]) = self.takeoff_ceiling(self.time_s()) else { return };
        let c = &mut self.auto.carrot;
        if c.p.z > z {
            c.p.z = z;
            c.speed = c.speed.min(v / dir.z);
        }
    }

    /// Moves the carrot along its line and makes it the target.
    fn move_carrot(&mut self, dt: f64) {
        let lim = self.limits();
        let acc = CARROT_ACC_FRACTION * lim.acc_xy;
        if self.auto.progress.descending {
            self.descend();
            return;
        }
        let takeoff_alt = self.home.z + self.every_tick.takeoff_alt_m;
        let goal = if self.auto.carrot.implicit_takeoff {
            let c = self.auto.carrot.p;
            Some(Vector3::new(c.x, c.y, takeoff_alt.max(c.z)))
        } else {
            self.carrot_goal(self.auto.carrot.leg)
        };
        let Some(goal) = goal else {
            self.target_vel = Vector3::zeros();
            return;
        };
        let to_goal = goal - self.auto.carrot.p;
        let d = to_goal.norm();
        let stop = self.auto.carrot.implicit_takeoff || self.stops_at(self.auto.carrot.leg);
        // Speed to arrive with: 0 at a stop, otherwise what the corner to the next leg allows.
        let next = (!stop).then(|| self.next_positional(self.auto.carrot.leg + 1)).flatten();
        let v_end = match next.and_then(|n| self.carrot_goal(n)) {
            Some(after) if d > 1e-9 => corner_speed(&to_goal, &(after - goal), self.auto.cruise, acc),
            _ => 0.0,
        };
        let dir = if d > 1e-9 { to_goal / d } else { Vector3::zeros() };
        let v_cap = segment_speed_cap(&dir, self.auto.cruise, &lim);
        let v_brake = (v_end * v_end + 2.0 * acc * d).sqrt();
        let current = usize::from(self.mission_current());
        let dt_carrot = dt * self.carrot_time_stretch();
        let c = &mut self.auto.carrot;
        let speed_before = c.speed;
        c.speed = (c.speed + acc * dt_carrot).min(v_cap).min(v_brake);
        let step = c.speed * dt_carrot;
        if step >= d {
            c.p = goal;
            if stop {
                c.speed = 0.0;
                if c.implicit_takeoff && (self.sim.estimate().position.z - goal.z).abs() < TAKEOFF_DONE_M {
                    c.implicit_takeoff = false;
                } else if !c.implicit_takeoff && current > c.leg {
                    // The vehicle reached this item while the carrot was still braking for it.
                    c.leg = current;
                }
            } else if let Some(n) = next {
                // Through the waypoint: speed changes between here and the next leg take effect now.
                for k in c.leg + 1..n {
                    self.apply_speed_at(k);
                }
                self.auto.carrot.leg = n;
            }
        } else {
            c.p += dir * step;
        }
        self.hold_carrot_to_the_takeoff_ramp(&dir);
        let c = self.auto.carrot;
        self.target = c.p;
        self.target_vel = if c.speed > 0.0 { dir * c.speed } else { Vector3::zeros() };
        // The carrot's own acceleration along its line, as feed-forward, so the shaper does not lag its braking.
        self.target_acc = if c.speed > 0.0 { dir * ((c.speed - speed_before) / dt) } else { Vector3::zeros() };
        // Yaw: the item's, or along the horizontal path.
        let leg = self.leg(c.leg);
        match leg.and_then(|l| l.yaw) {
            Some(y) if !c.implicit_takeoff => {
                self.target_yaw = y;
                self.target_yaw_rate = 0.0;
            }
            _ => {
                let h = Vector2::new(to_goal.x, to_goal.y);
                if h.norm() > 1.0 {
                    self.target_yaw = h.y.atan2(h.x);
                    self.target_yaw_rate = 0.0;
                }
            }
        }
    }

    fn apply_speed_at(&mut self, k: usize) {
        if self.leg(k).is_some_and(|l| l.nav == NavCommand::ChangeSpeed) {
            self.apply_speed(k);
        }
    }
}

/// The largest speed along `dir` that respects the cruise speed horizontally and the climb/descent limits
/// vertically (m/s).
pub(super) fn segment_speed_cap(dir: &Vector3<f64>, cruise: f64, lim: &ShapeLimits) -> f64 {
    let h = dir.xy().norm();
    let mut cap = if h > 1e-9 { cruise.min(lim.xy_vel) / h } else { f64::INFINITY };
    if dir.z > 1e-9 {
        cap = cap.min(lim.z_up / dir.z);
    } else if dir.z < -1e-9 {
        cap = cap.min(lim.z_down / -dir.z);
    }
    if cap.is_finite() { cap } else { cruise }
}

/// The speed to pass a corner between the lines `a` (in) and `b` (out): the velocity jump at the corner,
/// 2 v sin(θ/2), is kept within what the carrot's acceleration absorbs in a second (m/s).
fn corner_speed(a: &Vector3<f64>, b: &Vector3<f64>, cruise: f64, acc: f64) -> f64 {
    let (na, nb) = (a.norm(), b.norm());
    if na < 1e-9 || nb < 1e-9 {
        return 0.0;
    }
    let cos = (a.dot(b) / (na * nb)).clamp(-1.0, 1.0);
    let half_sin = ((1.0 - cos) / 2.0).sqrt();
    if half_sin < 1e-6 {
        return cruise;
    }
    (acc / (2.0 * half_sin)).min(cruise)
}

impl Vehicle {
    /// The path the mission plans, in the local frame (m): from home on the ground up to the take-off altitude,
    /// through every positional item, and down at a landing or back home on a return. The reference for the
    /// "error to the planned path" of a mission flight.
    pub fn planned_path(&self) -> Vec<Vector3<f64>> {
        let takeoff_alt = self.home.z + f64::from(self.params.get("MIS_TAKEOFF_ALT"));
        let rtl_alt = self.home.z + f64::from(self.params.get("RTL_RETURN_ALT"));
        let mut path = vec![self.home];
        for i in 0..self.mission.len() {
            let Some(leg) = self.leg(i) else { continue };
            let here = *path.last().expect("starts at home");
            match leg.nav {
                NavCommand::Takeoff => {
                    let z = leg.position.map_or(takeoff_alt, |p| p.z);
                    path.push(Vector3::new(here.x, here.y, z));
                }
                NavCommand::Waypoint | NavCommand::LoiterTime => {
                    if here.z <= self.home.z + 0.05 {
                        // A start on the ground climbs first.
                        path.push(Vector3::new(here.x, here.y, takeoff_alt));
                    }
                    path.extend(leg.position);
                }
                NavCommand::Land => {
                    let p = leg.position.unwrap_or(here);
                    path.push(Vector3::new(p.x, p.y, here.z));
                    path.push(Vector3::new(p.x, p.y, self.home.z));
                    break;
                }
                NavCommand::ReturnToLaunch => {
                    let z = here.z.max(rtl_alt);
                    let dest = self.rtl_destination(&here);
                    path.push(Vector3::new(here.x, here.y, z));
                    path.push(Vector3::new(dest.x, dest.y, z));
                    path.push(dest);
                    break;
                }
                NavCommand::ChangeSpeed => {}
            }
        }
        path.dedup_by(|a, b| (*a - *b).norm() < 1e-9);
        path
    }
}

/// A polyline prepared for [`path_distance`] asked again and again of a moving point (a mission's planned path,
/// every tick of a flight): the same distance to the last bit, with fewer segments worked out in full.
///
/// Each segment keeps its bounding box. The segment nearest last time is measured first, and a segment whose box is
/// farther than that (squared, by a relative 1e-6 and 1e-12 m² to spare, more than the rounding of either within
/// 5 km of the origin) cannot hold the minimum and is skipped. The minimum of the rest is the minimum of all, so
/// the result is `path_distance`'s, bit for bit.
///
/// Most of those boxes need not even be measured: a point moves little from one call to the next, and its distance
/// to a box shrinks by no more than it moved (the triangle inequality). Each segment keeps the box distance it last
/// had plus the distance the point had travelled by then (`reach`); `reach` less the distance travelled since is a
/// lower bound on the box distance now, and a segment whose bound is beyond the nearest segment's distance (with a
/// relative 1e-6, 1e-6 m and 1e-9 of the distance travelled to spare: the running sum's rounding over the
/// 65 536 calls between two restarts of it is below 1e-11 of it) is skipped without its box. A point that
/// is not finite restarts the bounds, so they never rest on a NaN.
#[derive(Debug, Clone)]
pub struct Polyline {
    points: Vec<Vector3<f64>>,
    segments: Vec<Segment>,
    /// The segment nearest at the last call.
    last: usize,
    /// Per segment, its box distance when it was last measured plus `travelled` then (m).
    reach: Vec<f64>,
    /// The distance the point has moved over the calls since the bounds restarted (m), the last point, and the
    /// calls since the restart.
    travelled: f64,
    prev: Option<Vector3<f64>>,
    calls: u32,
}

/// Calls between two restarts of [`Polyline`]'s bounds, which keeps the rounding of its running sum of steps far
/// below the margin it is compared with.
const REBASE_CALLS: u32 = 1 << 16;

/// One segment of a polyline: its start a, b − a, |b − a|² and its box.
#[derive(Debug, Clone, Copy)]
struct Segment {
    a: Vector3<f64>,
    ab: Vector3<f64>,
    ab2: f64,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Segment {
    /// The segment from `a` to `b`.
    #[inline]
    fn new(a: Vector3<f64>, b: Vector3<f64>) -> Segment {
        let ab = b - a;
        Segment { a, ab, ab2: ab.norm_squared(), lo: a.inf(&b), hi: a.sup(&b) }
    }

    /// The squared distance from `p` (the one arithmetic of `path_distance` and [`Polyline`]).
    #[inline]
    fn distance2(&self, p: &Vector3<f64>) -> f64 {
        let t = if self.ab2 > 0.0 { ((p - self.a).dot(&self.ab) / self.ab2).clamp(0.0, 1.0) } else { 0.0 };
        (self.a + self.ab * t - p).norm_squared()
    }

    /// A lower bound on [`Segment::distance2`]: the squared distance from `p` to the box.
    #[inline]
    fn box_distance2(&self, p: &Vector3<f64>) -> f64 {
        let mut d2 = 0.0;
        for i in 0..3 {
            let d = (self.lo[i] - p[i]).max(p[i] - self.hi[i]).max(0.0);
            d2 += d * d;
        }
        d2
    }
}

impl Polyline {
    /// The polyline through `points`.
    pub fn new(points: Vec<Vector3<f64>>) -> Polyline {
        let segments: Vec<Segment> = points.windows(2).map(|w| Segment::new(w[0], w[1])).collect();
        let reach = vec![0.0; segments.len()];
        Polyline { points, segments, last: 0, reach, travelled: 0.0, prev: None, calls: 0 }
    }

    /// Moves the point to `p`: adds the step to the distance travelled, or restarts the bounds (every segment's
    /// bound 0, so each is measured again) after [`REBASE_CALLS`] calls or a step that is not finite.
    fn travel_to(&mut self, p: &Vector3<f64>) {
        let step = self.prev.map_or(0.0, |q| (p - q).norm());
        self.calls += 1;
        if step.is_finite() && self.calls < REBASE_CALLS {
            self.travelled += step;
        } else {
            self.reach.fill(0.0);
            (self.travelled, self.calls) = (0.0, 0);
        }
        self.prev = Some(*p);
    }

    /// True without a point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// `path_distance(p, points)`, to the bit.
    pub fn distance(&mut self, p: &Vector3<f64>) -> f64 {
        if self.segments.is_empty() {
            return path_distance(p, &self.points);
        }
        self.travel_to(p);
        let first = self.last.min(self.segments.len() - 1);
        let mut best = self.segments[first].distance2(p);
        if best.is_nan() {
            // A point that is not one (a flight gone to NaN): path_distance's own answer.
            return path_distance(p, &self.points);
        }
        let mut nearest = first;
        let limit = best.sqrt() * (1.0 + 1e-6) + 1e-6 + self.travelled * 1e-9;
        for (i, s) in self.segments.iter().enumerate() {
            if i == first || self.reach[i] - self.travelled > limit {
                continue;
            }
            let box2 = s.box_distance2(p);
            self.reach[i] = box2.sqrt() + self.travelled;
            if box2 > best * (1.0 + 1e-6) + 1e-12 {
                continue;
            }
            let d2 = s.distance2(p);
            if d2 < best {
                (best, nearest) = (d2, i);
            }
        }
        self.last = nearest;
        best.sqrt()
    }
}

/// Distance from `p` to the polyline through `points` (m); infinite for an empty polyline.
///
/// The nearest segment is found by squared distance and the square root taken once: the square root is monotonic
/// and correctly rounded, so this is the minimum of the segments' distances to the last bit, without a square root
/// per segment (a swarm's mission metrics ask this of every vehicle every tick).
pub fn path_distance(p: &Vector3<f64>, points: &[Vector3<f64>]) -> f64 {
    if points.len() == 1 {
        return (points[0] - p).norm();
    }
    points.windows(2).map(|w| Segment::new(w[0], w[1]).distance2(p)).fold(f64::INFINITY, f64::min).sqrt()
}
