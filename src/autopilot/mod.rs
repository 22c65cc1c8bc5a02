//! The autopilot: what the vehicle decides, as PX4 would — arming, flight modes, take-off, hold, land and
//! return-to-launch (to home or the closest rally point), OFFBOARD setpoints with their loss failsafe, the geofence
//! failsafe, and the parameter store — around one simulated
//! vehicle (plant + controller). Pure and deterministic: it advances only when [`Vehicle::step`] is called, and
//! knows no time but the simulated one. It speaks in the paper's frame (NWU, z up); MAVLink's NED is converted at
//! the protocol boundary.

mod offboard;
mod param_table;
mod params;
mod shaper;
mod vehicle;

pub use params::{ParamError, ParamKind, ParamStore, ParamValue};
pub use vehicle::{Event, FlightMode, LandedState, Reject, Setpoint, Telemetry, Vehicle, VehicleConfig, path_distance};

#[cfg(test)]
mod tests;

#[cfg(test)]
mod mission_tests;

#[cfg(test)]
mod stream_tests;

#[cfg(test)]
mod fence_tests;
