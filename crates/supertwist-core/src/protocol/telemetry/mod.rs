//! Telemetry: the streamed messages, their default rates, the per-link schedule in simulated time, and how each
//! message is built from a [`Telemetry`] snapshot (NWU → NED at this boundary, see [`super::frames`]).

use mavlink::dialects::common::*;

use super::frames::heading_cdeg;
use super::modes;
use crate::autopilot::{LandedState, Telemetry};
use crate::geo::GeoHome;
use crate::geo::frames::{euler_to_ned, flu_to_frd, nwu_to_ned, quaternion, wrap_pi};

mod global;
mod sensors;
pub mod stream_sets;
mod world;

pub(super) use sensors::SensorsView;
pub use stream_sets::StreamSet;
pub(super) use world::{BatteryView, GpsView};

/// A message streamed at a rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// HEARTBEAT (#0).
    Heartbeat,
    /// SYS_STATUS (#1).
    SysStatus,
    /// EXTENDED_SYS_STATE (#245).
    ExtendedSysState,
    /// MISSION_CURRENT (#42): the mission's current item (also sent at once when it changes).
    MissionCurrent,
    /// HOME_POSITION (#242).
    HomePosition,
    /// GPS_RAW_INT (#24).
    GpsRawInt,
    /// ATTITUDE (#30).
    Attitude,
    /// ATTITUDE_QUATERNION (#31).
    AttitudeQuaternion,
    /// LOCAL_POSITION_NED (#32).
    LocalPositionNed,
    /// GLOBAL_POSITION_INT (#33).
    GlobalPositionInt,
    /// POSITION_TARGET_LOCAL_NED (#85): the reference being tracked.
    PositionTargetLocalNed,
    /// ATTITUDE_TARGET (#83).
    AttitudeTarget,
    /// SERVO_OUTPUT_RAW (#36): motor commands as PWM.
    ServoOutputRaw,
    /// ESC_STATUS (#291): rotor speeds (rpm).
    EscStatus,
    /// ACTUATOR_OUTPUT_STATUS (#375): rotor speeds as a fraction of the largest.
    ActuatorOutputStatus,
    /// VFR_HUD (#74).
    VfrHud,
    /// NAMED_VALUE_FLOAT (#251): sliding variables s_x … s_psi, inputs u_z … u_psi and adapted gains a_x … a_psi
    /// (ast-smc's α), one message each.
    NamedValueFloat,
    /// SIM_STATE (#108): the true state (off until requested, as in PX4).
    SimState,
    /// BATTERY_STATUS (#147): the pack, when the world models one.
    BatteryStatus,
    /// HIGHRES_IMU (#105): the IMU, magnetometer and barometer samples (`sensors`).
    HighresImu,
    /// ALTITUDE (#141).
    Altitude,
    /// SCALED_PRESSURE (#29): the barometer.
    ScaledPressure,
    /// POSITION_TARGET_GLOBAL_INT (#87): the reference being tracked, on the planet.
    PositionTargetGlobalInt,
    /// GPS_GLOBAL_ORIGIN (#49): the local frame's origin, sent on change.
    GpsGlobalOrigin,
    /// ORBIT_EXECUTION_STATUS (#360): the orbit flown, only while in ORBIT.
    OrbitExecutionStatus,
    /// ESTIMATOR_STATUS (#230): the estimator's solution flags, test ratios and accuracies.
    EstimatorStatus,
    /// ODOMETRY (#331): the estimate with its variances, valid or not (off until requested).
    Odometry,
}

impl Stream {
    /// Every stream, in the order they go out when due together.
    pub const ALL: &[Stream] = &[
        Stream::Heartbeat,
        Stream::SysStatus,
        Stream::ExtendedSysState,
        Stream::MissionCurrent,
        Stream::HomePosition,
        Stream::GpsRawInt,
        Stream::Attitude,
        Stream::AttitudeQuaternion,
        Stream::LocalPositionNed,
        Stream::GlobalPositionInt,
        Stream::PositionTargetLocalNed,
        Stream::AttitudeTarget,
        Stream::ServoOutputRaw,
        Stream::EscStatus,
        Stream::ActuatorOutputStatus,
        Stream::VfrHud,
        Stream::NamedValueFloat,
        Stream::SimState,
        Stream::BatteryStatus,
        Stream::HighresImu,
        Stream::Altitude,
        Stream::ScaledPressure,
        Stream::PositionTargetGlobalInt,
        Stream::GpsGlobalOrigin,
        Stream::OrbitExecutionStatus,
        Stream::EstimatorStatus,
        Stream::Odometry,
    ];

    /// The MAVLink message id.
    pub fn message_id(self) -> u32 {
        match self {
            Stream::Heartbeat => 0,
            Stream::SysStatus => 1,
            Stream::ExtendedSysState => 245,
            Stream::MissionCurrent => 42,
            Stream::HomePosition => 242,
            Stream::GpsRawInt => 24,
            Stream::Attitude => 30,
            Stream::AttitudeQuaternion => 31,
            Stream::LocalPositionNed => 32,
            Stream::GlobalPositionInt => 33,
            Stream::PositionTargetLocalNed => 85,
            Stream::AttitudeTarget => 83,
            Stream::ServoOutputRaw => 36,
            Stream::EscStatus => 291,
            Stream::ActuatorOutputStatus => 375,
            Stream::VfrHud => 74,
            Stream::NamedValueFloat => 251,
            Stream::SimState => 108,
            Stream::BatteryStatus => 147,
            Stream::HighresImu => 105,
            Stream::Altitude => 141,
            Stream::ScaledPressure => 29,
            Stream::PositionTargetGlobalInt => 87,
            Stream::GpsGlobalOrigin => 49,
            Stream::OrbitExecutionStatus => 360,
            Stream::EstimatorStatus => 230,
            Stream::Odometry => 331,
        }
    }

    /// The stream carrying message `id`.
    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.iter().copied().find(|s| s.message_id() == id)
    }

    /// Default interval (µs) on a `--mavlink` link, the contract's table ([`StreamSet::Table`]); `None`: off until
    /// requested.
    pub fn default_interval_us(self) -> Option<u64> {
        StreamSet::Table.interval_us(self)
    }

    fn index(self) -> usize {
        Stream::ALL.iter().position(|s| *s == self).expect("every stream is in ALL")
    }
}

/// The wall-clock cost of one message of a stream on one link (µs): on average at most 250 Hz of wall time per
/// stream, whatever the speed. Rates are exact in simulated time up to that (a 50 Hz stream up to `--speed 5`);
/// faster, a due message is skipped rather than sent, so that `--speed 20` or `max` does not flood a ground station
/// (or the outbound queue, where it would crowd out the replies to its requests).
pub const MIN_WALL_GAP_US: u64 = 4_000;

/// How many messages of one stream may go out closer together than [`MIN_WALL_GAP_US`] (a token bucket of this
/// size, refilled one message per gap). Ticks that catch up after a late wake run back to back, several due
/// messages of a stream falling within one gap: at `--speed 4` a 50 Hz stream is due every 5 ms of wall time, and
/// with a bare minimum gap a tick 2 ms late lost the next message. With the bucket a stall of up to 8 gaps
/// (32 ms of wall time) loses nothing, and the long-run rate is still capped.
pub const WALL_BURST: u64 = 8;

/// One stream's schedule on one link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Slot {
    interval_us: Option<u64>,
    next_due_us: u64,
    /// Wall time (µs) the bucket was last filled; `None`: full.
    last_wall_us: Option<u64>,
    /// The bucket: wall time (µs) earned and not spent, at most [`WALL_BURST`] × [`MIN_WALL_GAP_US`].
    credit_us: u64,
}

/// The streams of one link, each due at `next_due += interval` in simulated time so that rates are exact at any
/// speed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    set: StreamSet,
    slots: [Slot; Stream::ALL.len()],
    /// The earliest `next_due_us` of the streams that are on (`u64::MAX`: none): a tick before it has nothing to
    /// send, and at 1 kHz most ticks are such, so [`Schedule::due`] answers them without reading every slot.
    next_due_us: u64,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule::for_set(StreamSet::default())
    }
}

impl Schedule {
    /// The streams of `set` at its rates.
    pub fn for_set(set: StreamSet) -> Self {
        let mut slots =
            [Slot { interval_us: None, next_due_us: 0, last_wall_us: None, credit_us: 0 }; Stream::ALL.len()];
        for (slot, s) in slots.iter_mut().zip(Stream::ALL) {
            slot.interval_us = set.interval_us(*s);
        }
        let mut schedule = Schedule { set, slots, next_due_us: 0 };
        schedule.next_due_us = schedule.earliest_due_us();
        schedule
    }

    /// The earliest due time of the streams that are on (`u64::MAX`: none).
    fn earliest_due_us(&self) -> u64 {
        (self.slots.iter()).filter(|s| s.interval_us.is_some()).map(|s| s.next_due_us).min().unwrap_or(u64::MAX)
    }

    /// The set this schedule started from.
    pub fn set(&self) -> StreamSet {
        self.set
    }

    /// The interval (µs) `stream` has in this schedule's set (`None`: off), what an interval of 0 in
    /// SET_MESSAGE_INTERVAL returns to.
    pub fn default_interval_us(&self, stream: Stream) -> Option<u64> {
        self.set.interval_us(stream)
    }

    /// Sets a stream's interval (µs; `None`: off), first due at `now_us`.
    pub fn set_interval(&mut self, stream: Stream, interval_us: Option<u64>, now_us: u64) {
        let slot = &mut self.slots[stream.index()];
        slot.interval_us = interval_us.map(|i| i.max(1));
        slot.next_due_us = now_us;
        slot.last_wall_us = None;
        slot.credit_us = 0;
        self.next_due_us = self.earliest_due_us();
    }

    /// A stream's interval (µs), `None` when off.
    pub fn interval_us(&self, stream: Stream) -> Option<u64> {
        self.slots[stream.index()].interval_us
    }

    /// The streams due at simulated time `now_us`, advancing their due times (a late call sends each once and
    /// catches up), except those whose wall-time bucket ([`WALL_BURST`]) is empty at the wall clock `wall_us`.
    pub fn due(&mut self, now_us: u64, wall_us: u64, out: &mut Vec<Stream>) {
        const FULL_US: u64 = WALL_BURST * MIN_WALL_GAP_US;
        if now_us < self.next_due_us {
            return;
        }
        let mut earliest = u64::MAX;
        for (slot, s) in self.slots.iter_mut().zip(Stream::ALL) {
            let Some(interval) = slot.interval_us else { continue };
            if now_us >= slot.next_due_us {
                let earned = slot.last_wall_us.map_or(FULL_US, |w| wall_us.saturating_sub(w));
                let credit = slot.credit_us.saturating_add(earned).min(FULL_US);
                slot.last_wall_us = Some(wall_us);
                if credit >= MIN_WALL_GAP_US {
                    out.push(*s);
                    slot.credit_us = credit - MIN_WALL_GAP_US;
                } else {
                    slot.credit_us = credit;
                }
                slot.next_due_us += interval;
                if slot.next_due_us <= now_us {
                    let behind = (now_us - slot.next_due_us) / interval + 1;
                    slot.next_due_us += behind * interval;
                }
            }
            earliest = earliest.min(slot.next_due_us);
        }
        self.next_due_us = earliest;
    }
}

/// MISSION_CURRENT: the current item, the item count (UINT16_MAX without a mission, as the message defines) and the
/// mission's state.
pub fn mission_current(s: &Snapshot) -> MavMessage {
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq: s.mission_current,
        total: if s.mission_total == 0 { u16::MAX } else { s.mission_total },
        mission_state: s.mission_state,
        mission_mode: 0,
        mission_id: 0,
        fence_id: 0,
        rally_points_id: 0,
    })
}

/// Where the vehicle's mission stands (MISSION_STATE).
pub fn mission_state(vehicle: &crate::autopilot::Vehicle) -> MissionState {
    use crate::autopilot::FlightMode;
    if vehicle.mission().is_empty() {
        MissionState::MISSION_STATE_NO_MISSION
    } else if vehicle.mission_finished() {
        MissionState::MISSION_STATE_COMPLETE
    } else if vehicle.mode() == FlightMode::Mission {
        MissionState::MISSION_STATE_ACTIVE
    } else if vehicle.mission_current() > 0 || !vehicle.mission_reached().is_empty() {
        MissionState::MISSION_STATE_PAUSED
    } else {
        MissionState::MISSION_STATE_NOT_STARTED
    }
}

/// Everything a telemetry message is built from.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot<'a> {
    /// The vehicle's telemetry.
    pub tm: &'a Telemetry,
    /// The local origin on the planet.
    pub geo: &'a GeoHome,
    /// Largest collective thrust (N), to normalise U_z.
    pub thrust_max: f64,
    /// The airframe's gravity (m/s²), for the specific force SIM_STATE reports.
    pub gravity_m_s2: f64,
    /// The battery, when the world models one.
    pub battery: Option<BatteryView>,
    /// The GPS receiver, when the world models the sensors.
    pub gps: Option<GpsView>,
    /// The last sensor samples, when the world models the sensors.
    pub sensors: Option<SensorsView>,
    /// What the estimate is valid for ([`crate::estimate::EstimatorStatus::exact`] with ideal sensors).
    pub estimator: crate::estimate::EstimatorStatus,
    /// An arming request would be accepted now.
    pub armable: bool,
    /// A failsafe is acting (HEARTBEAT says CRITICAL).
    pub failsafe: bool,
    /// The mission's current item (0 without a mission).
    pub mission_current: u16,
    /// Items in the mission (0 without one).
    pub mission_total: u16,
    /// Where the mission stands, as MISSION_CURRENT reports it.
    pub mission_state: MissionState,
    /// The orbit flown, in ORBIT.
    pub orbit: Option<crate::autopilot::OrbitStatus>,
}

impl Snapshot<'_> {
    fn time_boot_ms(&self) -> u32 {
        (self.tm.t_us / 1000) as u32
    }

    fn thrust(&self) -> f64 {
        if self.thrust_max > 0.0 { (self.tm.output.u[0] / self.thrust_max).clamp(0.0, 1.0) } else { 0.0 }
    }

    fn rotor_fraction(&self, i: usize) -> f64 {
        let w = self.tm.state.rotor_speeds[i];
        if self.tm.omega_max > 0.0 { (w / self.tm.omega_max).clamp(0.0, 1.0) } else { 0.0 }
    }
}

/// The sensors SYS_STATUS reports as present, enabled and healthy.
fn sensors() -> MavSysStatusSensor {
    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | MavSysStatusSensor::MAV_SYS_STATUS_AHRS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY
}

/// Builds the message of `stream`; NAMED_VALUE_FLOAT pushes several.
pub fn build(stream: Stream, s: &Snapshot<'_>, out: &mut Vec<MavMessage>) {
    let tm = s.tm;
    let st = &tm.state;
    let ms = s.time_boot_ms();
    match stream {
        Stream::Heartbeat => out.push(heartbeat(s)),
        Stream::SysStatus => {
            let present = sensors() | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
            let mut health = sensors();
            let (voltage_battery, current_battery, battery_remaining, battery_healthy) = world::sys_status_battery(s);
            if !battery_healthy {
                health.remove(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY);
            }
            health.remove(world::sys_status_unhealthy(s));
            if s.armable || tm.armed {
                health |= MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
            }
            out.push(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: present,
                onboard_control_sensors_enabled: present,
                onboard_control_sensors_health: health,
                load: 100,
                voltage_battery,
                current_battery,
                drop_rate_comm: 0,
                errors_comm: 0,
                errors_count1: 0,
                errors_count2: 0,
                errors_count3: 0,
                errors_count4: 0,
                battery_remaining,
                onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            }));
        }
        Stream::ExtendedSysState => out.push(MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: match tm.landed {
                LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                LandedState::TakingOff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
            },
        })),
        // The dialect as built has no extension fields, so no `total` or `mission_state` (see `mission`).
        Stream::MissionCurrent => {
            out.push(mission_current(s));
        }
        Stream::HomePosition => out.push(home_position(s)),
        Stream::GpsRawInt if s.gps.is_some() => out.extend(world::gps_raw_int(s)),
        Stream::GpsRawInt => {
            let (lat, lon) = s.geo.to_geo_e7(&st.position);
            let v = nwu_to_ned(&st.velocity);
            let ground = v.xy().norm();
            out.push(MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: tm.t_us,
                lat,
                lon,
                alt: (s.geo.amsl(&st.position) * 1000.0).round() as i32,
                eph: 100,
                epv: 100,
                vel: (ground * 100.0).round().min(65_534.0) as u16,
                cog: if ground > 0.1 { heading_cdeg(v.y.atan2(v.x)) } else { 0 },
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                satellites_visible: 12,
                alt_ellipsoid: 0,
                h_acc: 0,
                v_acc: 0,
                vel_acc: 0,
                hdg_acc: 0,
                yaw: 0,
            }));
        }
        Stream::Attitude => {
            let e = euler_to_ned(&st.euler);
            let w = flu_to_frd(&st.body_rates);
            out.push(MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: e.x as f32,
                pitch: e.y as f32,
                yaw: e.z as f32,
                rollspeed: w.x as f32,
                pitchspeed: w.y as f32,
                yawspeed: w.z as f32,
            }));
        }
        Stream::AttitudeQuaternion => {
            let e = euler_to_ned(&st.euler);
            let q = quaternion(e.x, e.y, e.z);
            let w = flu_to_frd(&st.body_rates);
            out.push(MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: ms,
                q1: q[0] as f32,
                q2: q[1] as f32,
                q3: q[2] as f32,
                q4: q[3] as f32,
                rollspeed: w.x as f32,
                pitchspeed: w.y as f32,
                yawspeed: w.z as f32,
                repr_offset_q: [0.0; 4],
            }));
        }
        // PX4 sends no position it does not have (`LOCAL_POSITION_NED.hpp`, `GLOBAL_POSITION_INT.hpp`).
        Stream::LocalPositionNed | Stream::GlobalPositionInt if !world::position_reported(stream, s) => {}
        Stream::LocalPositionNed => {
            let p = nwu_to_ned(&st.position);
            let v = nwu_to_ned(&st.velocity);
            out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
            }));
        }
        Stream::GlobalPositionInt => {
            let (lat, lon) = s.geo.to_geo_e7(&st.position);
            let v = nwu_to_ned(&st.velocity) * 100.0;
            let cms = |x: f64| x.round().clamp(-32_767.0, 32_767.0) as i16;
            out.push(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat,
                lon,
                alt: (s.geo.amsl(&st.position) * 1000.0).round() as i32,
                relative_alt: ((st.position.z - tm.home.z) * 1000.0).round() as i32,
                vx: cms(v.x),
                vy: cms(v.y),
                vz: cms(v.z),
                hdg: heading_cdeg(euler_to_ned(&st.euler).z),
            }));
        }
        Stream::PositionTargetLocalNed => out.push(position_target(s)),
        Stream::AttitudeTarget => {
            let a = &tm.output.attitude_target;
            let e = euler_to_ned(a);
            let q = quaternion(e.x, e.y, e.z);
            out.push(MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
                time_boot_ms: ms,
                q: q.map(|x| x as f32),
                body_roll_rate: 0.0,
                body_pitch_rate: 0.0,
                body_yaw_rate: 0.0,
                thrust: s.thrust() as f32,
                type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                    | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                    | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            }));
        }
        Stream::ServoOutputRaw => {
            let pwm = |i: usize| (1000.0 + 1000.0 * s.rotor_fraction(i)).round() as u16;
            out.push(MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: tm.t_us as u32,
                servo1_raw: pwm(0),
                servo2_raw: pwm(1),
                servo3_raw: pwm(2),
                servo4_raw: pwm(3),
                servo5_raw: 0,
                servo6_raw: 0,
                servo7_raw: 0,
                servo8_raw: 0,
                port: 0,
                servo9_raw: 0,
                servo10_raw: 0,
                servo11_raw: 0,
                servo12_raw: 0,
                servo13_raw: 0,
                servo14_raw: 0,
                servo15_raw: 0,
                servo16_raw: 0,
            }));
        }
        Stream::EscStatus => {
            let rpm = st.rotor_speeds.map(|w| (w * 60.0 / std::f64::consts::TAU).round() as i32);
            out.push(MavMessage::ESC_STATUS(ESC_STATUS_DATA {
                time_usec: tm.t_us,
                rpm,
                voltage: [16.2; 4],
                current: [0.0; 4],
                index: 0,
            }));
        }
        Stream::ActuatorOutputStatus => {
            let mut actuator = [0.0f32; 32];
            for (i, a) in actuator.iter_mut().take(4).enumerate() {
                *a = s.rotor_fraction(i) as f32;
            }
            out.push(MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA {
                time_usec: tm.t_us,
                active: 4,
                actuator,
            }));
        }
        Stream::VfrHud => {
            let speed = st.velocity.xy().norm();
            out.push(MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: speed as f32,
                groundspeed: speed as f32,
                alt: s.geo.amsl(&st.position) as f32,
                climb: st.velocity.z as f32,
                heading: (heading_cdeg(euler_to_ned(&st.euler).z) / 100) as i16,
                throttle: (s.thrust() * 100.0).round() as u16,
            }));
        }
        Stream::SimState => out.push(world::sim_state(s)),
        Stream::HighresImu => sensors::highres_imu(s, &mut sensors::HighresSent::default(), true, out),
        Stream::Altitude => sensors::altitude(s, out),
        Stream::ScaledPressure => sensors::scaled_pressure(s, out),
        Stream::PositionTargetGlobalInt => global::position_target_global_int(s, out),
        Stream::GpsGlobalOrigin => global::gps_global_origin(s, &mut None, true, out),
        Stream::BatteryStatus => world::battery_status(s, out),
        Stream::OrbitExecutionStatus => out.extend(s.orbit.map(|o| global::orbit_execution_status(s, &o))),
        Stream::EstimatorStatus => out.push(world::estimator_status(s)),
        Stream::Odometry => out.push(world::odometry(s)),
        Stream::NamedValueFloat => {
            // The sliding variables, the inputs and the adapted gains α of ast-smc (NaN, so not sent, for the
            // controllers with fixed gains).
            const NAMES: [&str; 16] = [
                "s_x", "s_y", "s_z", "s_phi", "s_theta", "s_psi", "u_z", "u_phi", "u_theta", "u_psi", "a_x", "a_y",
                "a_z", "a_phi", "a_theta", "a_psi",
            ];
            let o = &tm.output;
            let values = o.sliding.iter().chain(o.u.iter()).chain(o.gains.iter());
            for (name, v) in NAMES.iter().zip(values) {
                if v.is_finite() {
                    out.push(MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                        time_boot_ms: ms,
                        value: *v as f32,
                        name: (*name).into(),
                    }));
                }
            }
        }
    }
}

/// HEARTBEAT in PX4's encoding.
pub fn heartbeat(s: &Snapshot<'_>) -> MavMessage {
    let tm = s.tm;
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: modes::custom_mode(tm.mode),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: modes::base_mode(tm.mode, tm.armed),
        system_status: if s.failsafe && tm.armed {
            MavState::MAV_STATE_CRITICAL
        } else if tm.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

/// HOME_POSITION: home on the planet and in local NED.
pub fn home_position(s: &Snapshot<'_>) -> MavMessage {
    let home = &s.tm.home;
    let (latitude, longitude) = s.geo.to_geo_e7(home);
    let h = nwu_to_ned(home);
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude,
        longitude,
        altitude: (s.geo.amsl(home) * 1000.0).round() as i32,
        x: h.x as f32,
        y: h.y as f32,
        z: h.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: 0,
    })
}

/// POSITION_TARGET_LOCAL_NED: the shaped reference the controller is tracking now.
fn position_target(s: &Snapshot<'_>) -> MavMessage {
    let r = &s.tm.reference;
    let p = nwu_to_ned(&r.position);
    let v = nwu_to_ned(&r.velocity);
    let a = nwu_to_ned(&r.acceleration);
    MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: s.time_boot_ms(),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        afx: a.x as f32,
        afy: a.y as f32,
        afz: a.z as f32,
        yaw: wrap_pi(-r.yaw) as f32,
        yaw_rate: -r.yaw_rate as f32,
        type_mask: PositionTargetTypemask::empty(),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_is_exact_in_sim_time() {
        let mut s = Schedule::default();
        let mut out = Vec::new();
        let mut attitude = 0;
        let mut heartbeat = 0;
        for tick in 0..=10_000u64 {
            out.clear();
            s.due(tick * 1000, tick * 1000, &mut out);
            attitude += out.iter().filter(|m| **m == Stream::Attitude).count();
            heartbeat += out.iter().filter(|m| **m == Stream::Heartbeat).count();
        }
        // 10 s inclusive of both ends: 501 ATTITUDE, 11 HEARTBEAT.
        assert_eq!(attitude, 501);
        assert_eq!(heartbeat, 11);
        assert_eq!(Stream::from_message_id(30), Some(Stream::Attitude));
        assert_eq!(s.interval_us(Stream::NamedValueFloat), None);
    }

    #[test]
    fn a_fast_simulation_is_capped_in_wall_time() {
        // 20x: 1 ms of simulated time every 50 µs of wall time. ATTITUDE (50 Hz simulated) would be 1000 Hz wall.
        let mut s = Schedule::default();
        let mut out = Vec::new();
        let mut attitude = 0;
        for tick in 0..20_000u64 {
            out.clear();
            s.due(tick * 1000, tick * 50, &mut out);
            attitude += out.iter().filter(|m| **m == Stream::Attitude).count();
        }
        // Due every 1 ms of wall time from 0 to 999 ms: the bucket starts full (WALL_BURST gaps, 32 ms) and earns the
        // 999 ms that pass, so it pays for (32 + 999) / 4 = 257 messages: 250 a second and the burst once.
        assert_eq!(attitude, 257);
    }

    #[test]
    fn ticks_catching_up_after_a_stall_lose_nothing() {
        // As the daemon paces --speed 4 (4 ms simulated a tick, due every 1 ms of wall time), with the machine
        // stalling the thread 24 ms every 2 s of simulated time and the late ticks then run back to back. ATTITUDE
        // (50 Hz simulated) is due every 5 ms of wall time: close enough to MIN_WALL_GAP_US that a bare minimum
        // gap skipped messages after each stall.
        let mut s = Schedule::default();
        let mut out = Vec::new();
        let (mut attitude, mut wall) = (0, 0u64);
        for tick in 0..=10_000u64 {
            wall = (wall + 10).max(tick * 1000);
            if tick % 500 == 250 {
                wall += 24_000;
            }
            out.clear();
            s.due(tick * 4000, wall, &mut out);
            attitude += out.iter().filter(|m| **m == Stream::Attitude).count();
        }
        // 40 s simulated, both ends included.
        assert_eq!(attitude, 2001);
    }

    #[test]
    fn a_stream_turned_on_between_the_others_due_times_is_due_at_once() {
        // Only HEARTBEAT on (1 Hz): after t = 0 nothing is due before 1 s, and a tick in between returns early.
        let mut s = Schedule::default();
        for stream in Stream::ALL {
            if *stream != Stream::Heartbeat {
                s.set_interval(*stream, None, 0);
            }
        }
        let mut out = Vec::new();
        s.due(0, 0, &mut out);
        assert_eq!(out, [Stream::Heartbeat]);
        out.clear();
        s.due(300_000, 300_000, &mut out);
        assert!(out.is_empty());
        s.set_interval(Stream::Attitude, Some(10_000), 300_000);
        s.due(300_000, 300_000, &mut out);
        assert_eq!(out, [Stream::Attitude]);
        out.clear();
        s.due(310_000, 310_000, &mut out);
        assert_eq!(out, [Stream::Attitude]);
        // Off again: only the heartbeat is left, due at 1 s.
        s.set_interval(Stream::Attitude, None, 310_000);
        out.clear();
        s.due(320_000, 320_000, &mut out);
        s.due(999_000, 999_000, &mut out);
        assert!(out.is_empty());
        s.due(1_000_000, 1_000_000, &mut out);
        assert_eq!(out, [Stream::Heartbeat]);
    }

    #[test]
    fn a_late_call_catches_up_without_a_burst() {
        let mut s = Schedule::default();
        let mut out = Vec::new();
        s.due(0, 0, &mut out);
        out.clear();
        s.due(1_000_000, 1_000_000, &mut out);
        assert_eq!(out.iter().filter(|m| **m == Stream::Attitude).count(), 1);
        out.clear();
        s.due(1_010_000, 1_010_000, &mut out);
        assert!(!out.contains(&Stream::Attitude));
        out.clear();
        s.due(1_020_000, 1_020_000, &mut out);
        assert!(out.contains(&Stream::Attitude));
    }
}
