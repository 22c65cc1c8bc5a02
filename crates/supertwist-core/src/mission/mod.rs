//! Missions as users plan them: the items MAVLink's mission protocol carries ([`MissionItem`], [`Mission`], the
//! geofence [`Fence`] and the [`Rally`] points), their validation (each refusal names the item and the field, and
//! maps onto a specific MAV_MISSION_RESULT), and the files ground stations write (`.plan`, `.waypoints`): parsing and writing are pure; [`load`] and [`save`] are
//! the only functions here that touch the file system.
//!
//! Coordinates stay as the user gave them (latitude and longitude in degrees, altitude in the item's frame); the
//! autopilot projects them into its local frame around home when it flies them.

pub mod fence;
mod file;
mod item;
pub mod rally;

pub use fence::Fence;
pub use rally::Rally;

pub use file::{Format, MissionFile, MissionFileError, ParseError, PlannedHome, load, parse, save, to_string};
pub use item::{
    ACCEPTANCE_RADIUS_DEFAULT_M, Field, MAX_ITEMS, Mission, MissionError, MissionItem, NavCommand, Problem,
    SPEED_MAX_M_S, cmd, frame, moved,
};
