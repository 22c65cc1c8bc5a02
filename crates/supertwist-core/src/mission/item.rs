//! Mission items and their validation.

use std::fmt;

/// The most items a mission may hold (MISSION_COUNT above it is answered MAV_MISSION_NO_SPACE).
pub const MAX_ITEMS: usize = 500;

/// Acceptance radius of a waypoint whose param2 is 0 (m), PX4's NAV_ACC_RAD default.
pub const ACCEPTANCE_RADIUS_DEFAULT_M: f32 = 2.0;

/// The fastest speed DO_CHANGE_SPEED may ask for (m/s), MPC_XY_VEL_MAX's upper bound.
pub const SPEED_MAX_M_S: f32 = 20.0;

/// MAV_CMD ids of the items flown here.
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_LOITER_TIME.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND.
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_DO_CHANGE_SPEED.
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// MAV_CMD_NAV_FENCE_RETURN_POINT (geofence plans).
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: param1 the polygon's vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: param1 the polygon's vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    /// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: param1 the radius (m).
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    /// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: param1 the radius (m).
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    /// MAV_CMD_NAV_RALLY_POINT (rally plans).
    pub const NAV_RALLY_POINT: u16 = 5100;
}

/// MAV_FRAME ids accepted in a mission.
pub mod frame {
    /// MAV_FRAME_GLOBAL: altitude above mean sea level.
    pub const GLOBAL: u8 = 0;
    /// MAV_FRAME_MISSION: no position (DO_ commands).
    pub const MISSION: u8 = 2;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitude above home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// MAV_FRAME_GLOBAL_INT (the same meaning as GLOBAL; the integer encoding is the message's business).
    pub const GLOBAL_INT: u8 = 5;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT.
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
}

/// One mission item, as MISSION_ITEM_INT carries it (the sequence number is its index in the [`Mission`]).
/// Equality treats NaN as equal to NaN: an unused parameter is NaN, and a mission read back from a file or a
/// download must compare equal to the one written or uploaded.
#[derive(Debug, Clone, Copy)]
pub struct MissionItem {
    /// MAV_CMD id.
    pub command: u16,
    /// MAV_FRAME id.
    pub frame: u8,
    /// param1 … param4 (meaning per command; NaN where unused).
    pub params: [f32; 4],
    /// Latitude (deg) in the global frames; param5 otherwise.
    pub x: f64,
    /// Longitude (deg) in the global frames; param6 otherwise.
    pub y: f64,
    /// Altitude (m, above mean sea level or above home per `frame`); param7 otherwise.
    pub z: f32,
    /// Go on to the next item once this one is done.
    pub autocontinue: bool,
}

impl PartialEq for MissionItem {
    fn eq(&self, o: &Self) -> bool {
        let f32_eq = |a: f32, b: f32| a == b || (a.is_nan() && b.is_nan());
        let f64_eq = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        self.command == o.command
            && self.frame == o.frame
            && self.params.iter().zip(&o.params).all(|(a, b)| f32_eq(*a, *b))
            && f64_eq(self.x, o.x)
            && f64_eq(self.y, o.y)
            && f32_eq(self.z, o.z)
            && self.autocontinue == o.autocontinue
    }
}

/// A whole mission: its items in order (item `i` has sequence number `i`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mission {
    /// The items.
    pub items: Vec<MissionItem>,
}

/// `items` as flown from home `to` instead of `from`: each item in a global frame keeps its position relative to
/// the home (its local north/east offset, by PX4's projection), so that a swarm flying one plan from many homes
/// flies it side by side rather than to the same points. Altitudes are kept as they are; items without a position
/// (a MISSION-frame command, or latitude and longitude 0 or NaN: "here") are unchanged.
pub fn moved(items: &[MissionItem], from: &crate::geo::GeoHome, to: &crate::geo::GeoHome) -> Vec<MissionItem> {
    items
        .iter()
        .map(|it| {
            let global = matches!(
                it.frame,
                frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_INT | frame::GLOBAL_RELATIVE_ALT_INT
            );
            // Latitude and longitude 0 (or NaN) is no position: "here" for a take-off or a landing, as PX4 reads it.
            let here = !it.x.is_finite() || !it.y.is_finite() || (it.x == 0.0 && it.y == 0.0);
            if !global || here {
                return *it;
            }
            let (x, y) = to.to_geo(&from.to_local(it.x, it.y));
            MissionItem { x, y, ..*it }
        })
        .collect()
}

/// The commands flown here, decoded from [`MissionItem::command`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavCommand {
    /// Fly to a position, optionally holding there (param1 s) within an acceptance radius (param2 m) at a yaw
    /// (param4 deg, NaN: face along the path).
    Waypoint,
    /// Fly to a position and hold there for param1 s.
    LoiterTime,
    /// Return to launch.
    ReturnToLaunch,
    /// Land at a position (latitude/longitude 0 or NaN: here).
    Land,
    /// Take off to the item's altitude.
    Takeoff,
    /// Change the cruise speed (param2 m/s; −1 or NaN: no change).
    ChangeSpeed,
}

impl NavCommand {
    /// The command of a MAV_CMD id, if flown here.
    pub fn from_id(id: u16) -> Option<Self> {
        Some(match id {
            cmd::NAV_WAYPOINT => NavCommand::Waypoint,
            cmd::NAV_LOITER_TIME => NavCommand::LoiterTime,
            cmd::NAV_RETURN_TO_LAUNCH => NavCommand::ReturnToLaunch,
            cmd::NAV_LAND => NavCommand::Land,
            cmd::NAV_TAKEOFF => NavCommand::Takeoff,
            cmd::DO_CHANGE_SPEED => NavCommand::ChangeSpeed,
            _ => return None,
        })
    }

    /// True for the commands that carry a position (latitude, longitude, altitude).
    pub fn has_position(self) -> bool {
        !matches!(self, NavCommand::ReturnToLaunch | NavCommand::ChangeSpeed)
    }
}

/// The field of an item a problem is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The command id.
    Command,
    /// The frame.
    Frame,
    /// param1 … param7 (1-based: 5 is x / latitude, 6 is y / longitude, 7 is z / altitude).
    Param(u8),
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Field::Command => f.write_str("command"),
            Field::Frame => f.write_str("frame"),
            Field::Param(5) => f.write_str("param5 (latitude)"),
            Field::Param(6) => f.write_str("param6 (longitude)"),
            Field::Param(7) => f.write_str("param7 (altitude)"),
            Field::Param(n) => write!(f, "param{n}"),
        }
    }
}

/// What is wrong, mapped one-to-one onto MAV_MISSION_RESULT at the protocol boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Problem {
    /// MAV_MISSION_UNSUPPORTED: a command not flown here.
    UnsupportedCommand,
    /// MAV_MISSION_UNSUPPORTED_FRAME: a frame not flown here.
    UnsupportedFrame,
    /// MAV_MISSION_INVALID_PARAMn: a value out of its range (the field says which).
    InvalidParam,
    /// MAV_MISSION_NO_SPACE: more items than [`MAX_ITEMS`].
    NoSpace,
    /// MAV_MISSION_INVALID: every item is valid, but the plan as a whole cannot be used here (a geofence that does
    /// not contain home, or the vehicle flying outside it).
    Infeasible,
}

/// A mission that cannot be flown: which item, which field, what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("item {item}: {field}: {expected}")]
pub struct MissionError {
    /// Index (sequence number) of the item; for [`Problem::NoSpace`], the count asked for.
    pub item: usize,
    /// The field.
    pub field: Field,
    /// What was expected, for a person.
    pub expected: String,
    /// The kind of problem.
    pub problem: Problem,
}

impl MissionError {
    pub(super) fn new(item: usize, field: Field, problem: Problem, expected: impl Into<String>) -> Self {
        MissionError { item, field, expected: expected.into(), problem }
    }
}

impl MissionItem {
    /// A NAV_WAYPOINT at a latitude, longitude (deg) and altitude above home (m), no hold, default radius.
    pub fn waypoint(lat_deg: f64, lon_deg: f64, alt_rel_m: f32) -> Self {
        MissionItem {
            command: cmd::NAV_WAYPOINT,
            frame: frame::GLOBAL_RELATIVE_ALT_INT,
            params: [0.0, 0.0, 0.0, f32::NAN],
            x: lat_deg,
            y: lon_deg,
            z: alt_rel_m,
            autocontinue: true,
        }
    }

    /// True when the altitude is above home rather than above mean sea level.
    pub fn relative_alt(&self) -> bool {
        matches!(self.frame, frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT)
    }

    /// True when latitude and longitude are on the planet: finite, |lat| ≤ 90°, |lon| ≤ 180°. `Err` names the field.
    pub(super) fn check_coordinates(&self, index: usize) -> Result<(), MissionError> {
        if !(self.x.is_finite() && (-90.0..=90.0).contains(&self.x)) {
            let expected = format!("latitude in [-90, 90] deg; got {}", self.x);
            return Err(MissionError::new(index, Field::Param(5), Problem::InvalidParam, expected));
        }
        if !(self.y.is_finite() && (-180.0..=180.0).contains(&self.y)) {
            let expected = format!("longitude in [-180, 180] deg; got {}", self.y);
            return Err(MissionError::new(index, Field::Param(6), Problem::InvalidParam, expected));
        }
        Ok(())
    }

    /// True for the frames whose x, y are latitude and longitude: GLOBAL, GLOBAL_RELATIVE_ALT and their `_INT`s.
    pub fn global_frame(&self) -> bool {
        matches!(
            self.frame,
            frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_INT | frame::GLOBAL_RELATIVE_ALT_INT
        )
    }

    /// True when latitude and longitude name no place ("here"): both 0, or either NaN. Used by NAV_TAKEOFF and
    /// NAV_LAND, which PX4 flies in place when their position is left empty.
    pub fn no_position(&self) -> bool {
        (self.x == 0.0 && self.y == 0.0) || self.x.is_nan() || self.y.is_nan()
    }

    /// Checks this item as item `index`: a command flown here, a frame it can be flown in, parameters in range,
    /// coordinates on the planet.
    pub fn validate(&self, index: usize) -> Result<NavCommand, MissionError> {
        let err = |field, problem, expected: &str| Err(MissionError::new(index, field, problem, expected));
        let Some(nav) = NavCommand::from_id(self.command) else {
            return err(
                Field::Command,
                Problem::UnsupportedCommand,
                &format!(
                    "one of NAV_WAYPOINT (16), NAV_LOITER_TIME (19), NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21), \
                     NAV_TAKEOFF (22), DO_CHANGE_SPEED (178); got {}",
                    self.command
                ),
            );
        };
        let global = matches!(
            self.frame,
            frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_INT | frame::GLOBAL_RELATIVE_ALT_INT
        );
        let frame_ok = if nav.has_position() { global } else { global || self.frame == frame::MISSION };
        if !frame_ok {
            let expected = if nav.has_position() {
                "a global frame: GLOBAL (0), GLOBAL_RELATIVE_ALT (3), GLOBAL_INT (5) or GLOBAL_RELATIVE_ALT_INT (6)"
            } else {
                "MISSION (2) or a global frame (0, 3, 5, 6)"
            };
            return err(Field::Frame, Problem::UnsupportedFrame, &format!("{expected}; got {}", self.frame));
        }
        let [p1, p2, _p3, p4] = self.params;
        let non_negative = |v: f32| v.is_nan() || (v.is_finite() && v >= 0.0);
        match nav {
            NavCommand::Waypoint => {
                if !non_negative(p1) {
                    return err(Field::Param(1), Problem::InvalidParam, &format!("hold time >= 0 s; got {p1}"));
                }
                if !non_negative(p2) {
                    return err(Field::Param(2), Problem::InvalidParam, &format!("acceptance radius >= 0 m; got {p2}"));
                }
            }
            NavCommand::LoiterTime => {
                if !(p1.is_finite() && p1 >= 0.0) {
                    return err(Field::Param(1), Problem::InvalidParam, &format!("loiter time >= 0 s; got {p1}"));
                }
            }
            NavCommand::ChangeSpeed => {
                let no_change = p2.is_nan() || p2 == -1.0;
                let in_range = p2.is_finite() && p2 > 0.0 && p2 <= SPEED_MAX_M_S;
                if !(no_change || in_range) {
                    return err(
                        Field::Param(2),
                        Problem::InvalidParam,
                        &format!("speed in (0, {SPEED_MAX_M_S}] m/s, or -1 for no change; got {p2}"),
                    );
                }
            }
            NavCommand::ReturnToLaunch | NavCommand::Land | NavCommand::Takeoff => {}
        }
        if matches!(nav, NavCommand::Waypoint | NavCommand::Land | NavCommand::Takeoff) && p4.is_infinite() {
            return err(Field::Param(4), Problem::InvalidParam, "yaw in degrees, or NaN to keep the heading");
        }
        if nav.has_position() {
            let empty_ok = matches!(nav, NavCommand::Land | NavCommand::Takeoff) && self.no_position();
            if !empty_ok {
                if !(self.x.is_finite() && (-90.0..=90.0).contains(&self.x)) {
                    return err(
                        Field::Param(5),
                        Problem::InvalidParam,
                        &format!("latitude in [-90, 90] deg; got {}", self.x),
                    );
                }
                if !(self.y.is_finite() && (-180.0..=180.0).contains(&self.y)) {
                    return err(
                        Field::Param(6),
                        Problem::InvalidParam,
                        &format!("longitude in [-180, 180] deg; got {}", self.y),
                    );
                }
            }
            let alt_ok = self.z.is_finite() || (nav == NavCommand::Land && self.z.is_nan());
            if !alt_ok {
                return err(Field::Param(7), Problem::InvalidParam, &format!("a finite altitude in m; got {}", self.z));
            }
        }
        Ok(nav)
    }
}

impl Mission {
    /// Checks every item (see [`MissionItem::validate`]) and the count.
    pub fn validate(&self) -> Result<(), MissionError> {
        if self.items.len() > MAX_ITEMS {
            return Err(MissionError::new(
                self.items.len(),
                Field::Command,
                Problem::NoSpace,
                format!("at most {MAX_ITEMS} items; got {}", self.items.len()),
            ));
        }
        for (i, item) in self.items.iter().enumerate() {
            item.validate(i)?;
        }
        Ok(())
    }

    /// True when the mission has no items.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.items.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAT: f64 = 47.397742;
    const LON: f64 = 8.545594;

    #[test]
    fn a_moved_mission_keeps_its_items_places_relative_to_home_and_here_stays_here() {
        let from = crate::geo::GeoHome { lat_deg: LAT, lon_deg: LON, alt_m: 488.0 };
        let to = crate::geo::GeoHome { lat_deg: LAT + 0.001, lon_deg: LON - 0.002, alt_m: 500.0 };
        let (lat, lon) = from.to_geo(&nalgebra::Vector3::new(30.0, -12.0, 0.0));
        let wp = MissionItem::waypoint(lat, lon, 10.0);
        let mut land_here = MissionItem::waypoint(0.0, 0.0, 0.0);
        land_here.command = cmd::NAV_LAND;
        let speed = MissionItem { command: cmd::DO_CHANGE_SPEED, frame: frame::MISSION, ..wp };
        let out = moved(&[wp, land_here, speed], &from, &to);
        let there = to.to_local(out[0].x, out[0].y);
        assert!((there - nalgebra::Vector3::new(30.0, -12.0, 0.0)).norm() < 1e-6, "{there:?}");
        assert_eq!(out[0].z, 10.0, "altitudes are kept");
        assert_eq!(out[1], land_here, "latitude and longitude 0: here");
        assert_eq!(out[2], speed, "no position");
    }

    #[test]
    fn a_plain_tour_validates() {
        let mut takeoff = MissionItem::waypoint(0.0, 0.0, 5.0);
        takeoff.command = cmd::NAV_TAKEOFF;
        let speed = MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, 3.0, -1.0, 0.0],
            x: 0.0,
            y: 0.0,
            z: 0.0,
            autocontinue: true,
        };
        let m = Mission {
            items: vec![takeoff, speed, MissionItem::waypoint(LAT + 1e-4, LON, 5.0), {
                let mut rtl = MissionItem::waypoint(0.0, 0.0, 0.0);
                rtl.command = cmd::NAV_RETURN_TO_LAUNCH;
                rtl
            }],
        };
        assert_eq!(m.validate(), Ok(()));
    }

    #[test]
    fn each_problem_names_its_item_and_field() {
        let wp = MissionItem::waypoint(LAT, LON, 10.0);
        let check = |item: MissionItem, field: Field, problem: Problem| {
            let m = Mission { items: vec![wp, item] };
            let e = m.validate().unwrap_err();
            assert_eq!((e.item, e.field, e.problem), (1, field, problem), "{e}");
        };
        check(MissionItem { command: 31000, ..wp }, Field::Command, Problem::UnsupportedCommand);
        check(MissionItem { frame: 1, ..wp }, Field::Frame, Problem::UnsupportedFrame);
        check(MissionItem { frame: frame::MISSION, ..wp }, Field::Frame, Problem::UnsupportedFrame);
        check(MissionItem { params: [-1.0, 0.0, 0.0, 0.0], ..wp }, Field::Param(1), Problem::InvalidParam);
        check(MissionItem { params: [0.0, -2.0, 0.0, 0.0], ..wp }, Field::Param(2), Problem::InvalidParam);
        check(MissionItem { x: 91.0, ..wp }, Field::Param(5), Problem::InvalidParam);
        check(MissionItem { y: -180.5, ..wp }, Field::Param(6), Problem::InvalidParam);
        check(MissionItem { z: f32::NAN, ..wp }, Field::Param(7), Problem::InvalidParam);
        let fast =
            MissionItem { command: cmd::DO_CHANGE_SPEED, frame: frame::MISSION, params: [1.0, 45.0, -1.0, 0.0], ..wp };
        check(fast, Field::Param(2), Problem::InvalidParam);
    }

    #[test]
    fn takeoff_and_land_may_leave_their_position_empty() {
        let mut land = MissionItem::waypoint(0.0, 0.0, f32::NAN);
        land.command = cmd::NAV_LAND;
        assert_eq!(land.validate(0), Ok(NavCommand::Land));
        let mut wp = MissionItem::waypoint(f64::NAN, f64::NAN, 5.0);
        assert_eq!(wp.validate(0).unwrap_err().field, Field::Param(5));
        wp.command = cmd::NAV_TAKEOFF;
        assert_eq!(wp.validate(0), Ok(NavCommand::Takeoff));
    }

    #[test]
    fn equality_treats_nan_as_equal() {
        let a = MissionItem::waypoint(LAT, LON, 5.0);
        assert_eq!(a, a);
        assert_ne!(a, MissionItem { z: 5.5, ..a });
        assert_ne!(a, MissionItem { params: [0.0, 0.0, 0.0, 1.0], ..a });
    }

    #[test]
    fn too_many_items_is_no_space() {
        let m = Mission { items: vec![MissionItem::waypoint(LAT, LON, 5.0); MAX_ITEMS + 1] };
        assert_eq!(m.validate().unwrap_err().problem, Problem::NoSpace);
    }
}
