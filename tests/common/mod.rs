//! Messages a ground station sends, shared by the integration tests that drive the autopilot over MAVLink.

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

/// The autopilot's system id (instance 0).
pub const SYSTEM_ID: u8 = 1;

/// COMMAND_LONG `command` with params 1–7 to our autopilot.
pub fn command_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: SYSTEM_ID,
        target_component: 1,
        confirmation: 0,
    })
}

/// A LOCAL_NED position setpoint (m) with a yaw (rad, NED: clockwise from north), or with yaw masked out, as
/// pymavlink sends it; velocity, acceleration and yaw rate masked out.
pub fn position_setpoint(north: f32, east: f32, down: f32, yaw: Option<f32>) -> MavMessage {
    let yaw_mask = if yaw.is_some() {
        PositionTargetTypemask::empty()
    } else {
        PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
    };
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: north,
        y: east,
        z: down,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: yaw.unwrap_or(0.0),
        yaw_rate: 0.0,
        type_mask: yaw_mask
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: SYSTEM_ID,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// The daemon as the in-process integration tests run it: one vehicle ([`vehicle_spec`]) at `speed`.
// Not every test crate that shares these helpers starts a daemon.
#[allow(dead_code)]
pub fn sitl_config(
    speed: supertwist::sitl::Speed,
    vehicle: supertwist::sitl::VehicleSpec,
) -> supertwist::sitl::SitlConfig {
    supertwist::sitl::SitlConfig { speed, vehicles: vec![vehicle], swarm_dir: None, sim_threads: 1 }
}

/// The vehicle the in-process integration tests fly: the built-in x500 (`sitl/x500.toml`), ST-SMC at 1 kHz, the
/// ideal world, system [`SYSTEM_ID`]; no logs, no mission, no data directory, no signing key.
#[allow(dead_code)]
pub fn vehicle_spec() -> supertwist::sitl::VehicleSpec {
    let airframe = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl/x500.toml");
    supertwist::sitl::VehicleSpec {
        vehicle: supertwist::autopilot::VehicleConfig {
            airframe: supertwist::config::load_airframe(&airframe).expect("sitl/x500.toml loads"),
            controller: supertwist::control::ControllerKind::StSmc,
            rates: supertwist::sim::Rates { physics_hz: 1000, control_hz: 1000 },
            world: supertwist::world::WorldSpec::ideal(),
        },
        system_id: SYSTEM_ID,
        home: supertwist::geo::GeoHome::default(),
        offset_ne_m: [0.0, 0.0],
        log_dir: None,
        mission: None,
        fence: supertwist::mission::Fence::default(),
        rally: supertwist::mission::Rally::default(),
        auto_start: false,
        exit_on_land: false,
        data: None,
        signing: Default::default(),
    }
}
