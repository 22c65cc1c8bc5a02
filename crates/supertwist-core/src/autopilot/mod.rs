//! The autopilot: what the vehicle decides, as PX4 would — arming, flight modes, take-off, hold, land and
//! return-to-launch (to home or the closest rally point), go-to (DO_REPOSITION), orbit (DO_ORBIT) and follow-me
//! (AUTO.FOLLOW_TARGET), OFFBOARD setpoint streams with their loss failsafe, the
//! data-link-loss and geofence failsafes, and the parameter store — around one simulated vehicle (plant +
//! controller). Pure and deterministic: it advances only when [`Vehicle::step`] is called, and knows no time but the
//! simulated one. It speaks in the paper's frame (NWU, z up); MAVLink's NED is converted at the protocol boundary.
//!
//! # Layout
//!
//! - `types`: flight modes, landed states, refusals, setpoints, events, the telemetry snapshot.
//! - `vehicle`: the [`Vehicle`] and its control tick (mode logic, landing, arming, parameters), with its concerns in
//!   files of their own beside it: `setpoints` (OFFBOARD setpoints taken), `plan` (the stored mission), `auto`
//!   (AUTO.MISSION flown), `fence` (geofence and rally points), `datalink` (data-link loss), `world` (the world's
//!   events and failures injected), `failsafe` (battery, navigation loss, the failure detector's crash),
//!   `world_params` (the world's parameters: wind, sensor noise, the battery simulator), `stored` (PARAM_SET and
//!   the counters of what a ground station stored, for `--data-dir`); `guided` (what DO_REPOSITION's go-to
//!   `reposition`, DO_ORBIT's `orbit` and AUTO.FOLLOW_TARGET's `follow` share).
//! - `offboard`: the setpoint stream followed, with the derivatives a stream leaves out taken from it.
//! - `attitude`: OFFBOARD attitude and body-rate setpoints, shaped or integrated into the attitude target flown.
//! - `shaper`: the jerk-limited reference shaper and the yaw shaper.
//! - `params`, `param_table`: the parameter store and every parameter with its range.

mod attitude;
mod hover_thrust;
mod offboard;
mod param_table;
mod params;
mod shaper;
mod types;
mod vehicle;

pub use hover_thrust::{HoverThrustEkf, HoverThrustEstimator, HoverThrustParams};
pub use params::{ParamError, ParamKind, ParamStore, ParamValue};
pub use types::{
    AttitudeSetpoint, BatteryWarning, Event, FlightMode, Generations, LandedState, Reject, Setpoint, Telemetry,
    VehicleConfig,
};
pub use vehicle::{
    FollowSample, ManualInput, OrbitCommand, OrbitStatus, Polyline, Reposition, TARGET_LOST_S, Vehicle, path_distance,
};

#[cfg(test)]
mod tests;
