//! The world while a flight runs: the plant's environment for each step ([`Env`]), failures injected or due, and
//! what the sensors read. Stepped by [`crate::sim::Sim`] in a fixed order each control tick: [`World::begin_tick`]
//! before the controller acts, the plant's substeps through [`World::step_plant`] in [`World::env`], then
//! [`World::end_tick`], which reads the sensors at the new true state (the estimator, fed by `Sim`, is not the
//! world's).

use nalgebra::Vector3;

use crate::model::{Airframe, Env, Plant, State, rotation_body_to_inertial};

use super::WorldRng;
use super::battery::{Battery, BatteryFault};
use super::faults::{FailureType, FailureUnit, MotorFaults, ScheduledFault, supported};
use super::sensors::{SensorFault, SensorKind, Sensors};
use super::spec::WorldSpec;
use super::wind::Wind;
use crate::model::measure::Readings;

/// Something the world did that a ground station should hear of.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldEvent {
    /// A scheduled failure was injected.
    Fault {
        /// The part.
        unit: FailureUnit,
        /// How it failed.
        kind: FailureType,
        /// Which one (0 = all).
        instance: u8,
    },
    /// The mass changed by a payload event (kg added, negative when dropped).
    Payload(f64),
}

/// What one plant step did ([`World::step_plant`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantStep {
    /// The plant stepped (flying, on the ground, or a wreck still falling).
    Flying,
    /// This step crashed the vehicle: its motors are cut and it falls.
    Crashed,
    /// The falling wreck came to rest on the ground in this step. It lies down level without rotating (see
    /// [`Plant::fall`]), a turn its gyro never sees: the estimator is to start again where it lies.
    CameToRest,
}

/// Why a failure cannot be injected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InjectError {
    /// The combination is not simulated.
    #[error("failure {kind} of {unit} is not simulated")]
    Unsupported {
        /// The part.
        unit: &'static str,
        /// The failure type.
        kind: &'static str,
    },
    /// The part is ideal in this world, so it cannot fail.
    #[error("{unit} cannot fail: {why} (fly another --world)")]
    NotSimulated {
        /// The part.
        unit: &'static str,
        /// Why.
        why: &'static str,
    },
    /// The instance does not exist.
    #[error("{unit} {instance} does not exist")]
    NoInstance {
        /// The part.
        unit: &'static str,
        /// The instance asked for.
        instance: u8,
    },
}

/// The world of one flight.
pub struct World {
    spec: WorldSpec,
    rng: WorldRng,
    env: Env,
    motors: MotorFaults,
    /// Scheduled failures in time order, and the next one due.
    schedule: Vec<ScheduledFault>,
    next_fault: usize,
    /// The plant's own mass (the airframe it was built from, model error applied) (kg).
    plant_mass: f64,
    payload_kg: f64,
    ideal: bool,
    /// The vehicle has crashed: motors cut, falling (see [`Plant::fall`]).
    crashed: bool,
    /// The crashed body has come to rest on the ground.
    wreck_resting: bool,
    /// Simulated time of the current tick (s).
    t: f64,
    wind: Wind,
    /// The wind can blow: not calm as specified, or set live.
    windy: bool,
    /// The input channel is disturbed (`[world.disturbance]` is not zero).
    disturbed: bool,
    sensors: Option<Sensors>,
    /// What the sensors delivered in the last tick.
    readings: Readings,
    battery: Option<Battery>,
    /// Rotor energy drawn since the battery was last stepped (J) and the time it covers (s): the pack is stepped
    /// every [`BATTERY_PERIOD_S`], as PX4's battery simulator runs at 100 Hz.
    battery_energy_j: f64,
    battery_time_s: f64,
    /// The plant's k_M, for the rotors' mechanical power Σ k_M ω³ (N m s²).
    k_m: f64,
    gravity: f64,
    /// The true velocity at the start of the tick, for the specific force the accelerometer feels (m/s).
    velocity_before: Vector3<f64>,
    /// The true acceleration over the last tick, inertial NWU (m/s²).
    acceleration: Vector3<f64>,
}

/// How often the battery is stepped, with the mean rotor power since (s): PX4's battery simulator's 100 Hz
/// (`BATTERY_SIMLATOR_SAMPLE_INTERVAL_US`).
const BATTERY_PERIOD_S: f64 = 0.01;

/// A vehicle that meets the ground falling faster than this (m/s) crashes: its legs break, as from a drop of
/// 0.46 m. PX4 lands at MPC_LAND_SPEED, 0.7 m/s; a vehicle that loses a motor and falls from altitude hits at
/// 5–8 m/s. Since yaw gives way to thrust in the allocation (`model/allocation.rs`) such a vehicle may fall level
/// rather than flip on the way down, and this is what ends it.
pub const IMPACT_SPEED_M_S: f64 = 3.0;

/// |θ| at which the Z-Y-X Euler angles are too close to their singularity to integrate (85°, rad).
const SINGULAR_PITCH_RAD: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// The plant a world flies for the nominal airframe: the airframe with the model error applied.
pub fn plant_for(spec: &WorldSpec, nominal: &Airframe) -> Plant {
    Plant::new(spec.model.apply(nominal))
}

impl World {
    /// The world of a flight seeded with `seed`, around `plant` (made by [`plant_for`]).
    pub fn new(spec: &WorldSpec, seed: u64, plant: &Plant) -> World {
        let mut schedule = spec.faults.clone();
        schedule.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let mut env = Env::NEUTRAL;
        env.cg_offset = spec.model.cg_offset();
        World {
            rng: super::rng(seed),
            env,
            motors: MotorFaults::default(),
            schedule,
            next_fault: 0,
            plant_mass: plant.airframe().mass_kg,
            payload_kg: 0.0,
            ideal: spec.is_ideal(),
            crashed: false,
            wreck_resting: false,
            t: 0.0,
            wind: Wind::new(&spec.wind),
            windy: !spec.wind.is_calm(),
            disturbed: !spec.disturbance.is_zero(),
            sensors: spec.sensors.as_ref().map(Sensors::new),
            readings: Readings { imu: None, gps: None, baro: None, mag: None },
            battery: spec.battery.as_ref().map(Battery::new),
            battery_energy_j: 0.0,
            battery_time_s: 0.0,
            k_m: plant.airframe().k_m,
            gravity: plant.airframe().gravity_m_s2,
            velocity_before: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            spec: spec.clone(),
        }
    }

    /// The ideal world.
    pub fn ideal(plant: &Plant) -> World {
        World::new(&WorldSpec::ideal(), 0, plant)
    }

    /// The world as specified.
    pub fn spec(&self) -> &WorldSpec {
        &self.spec
    }

    /// True when the world is ideal: the controller flies the true state.
    pub fn is_ideal(&self) -> bool {
        self.ideal
    }

    /// What the plant meets during the current control tick.
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The motors' failures.
    pub fn motors(&self) -> &MotorFaults {
        &self.motors
    }

    /// Before the control tick at `t` (s): failures and payload events that are due, into `events`.
    pub fn begin_tick(&mut self, t: f64, dt: f64, truth: &State, events: &mut Vec<WorldEvent>) {
        self.velocity_before = truth.velocity;
        if self.ideal {
            return;
        }
        self.t = t;
        if self.windy {
            self.env.wind = self.wind.sample(&mut self.rng, t, dt, truth.position.z, &truth.velocity);
        }
        if self.disturbed {
            // Held over the tick's plant substeps, as the commanded inputs are.
            self.env.input_disturbance = self.spec.disturbance.at(t);
        }
        while let Some(f) = self.schedule.get(self.next_fault).filter(|f| f.at_s <= t).cloned() {
            self.next_fault += 1;
            // Validated when the world was read; a failure that could not be injected is not announced.
            if self.inject(f.unit, f.kind, f.instance).is_ok() {
                events.push(WorldEvent::Fault { unit: f.unit, kind: f.kind, instance: f.instance });
            }
        }
        let payload = self.spec.model.payload_at(t);
        if payload != self.payload_kg {
            events.push(WorldEvent::Payload(payload - self.payload_kg));
            self.payload_kg = payload;
            self.env.mass_kg = Some((self.plant_mass + payload).max(0.05 * self.plant_mass));
        }
    }

    /// After the plant has stepped to the end of the tick: the battery drained and the sensors read at the new
    /// true state. `armed` says whether the motors draw power. Returns what the sensors delivered, `None` when they
    /// are ideal (the controller then flies the true state).
    pub fn end_tick(&mut self, t_next: f64, dt: f64, truth: &State, armed: bool) -> Option<&Readings> {
        self.acceleration = (truth.velocity - self.velocity_before) / dt;
        if self.ideal {
            return None;
        }
        if let Some(b) = self.battery.as_mut() {
            let power: f64 = truth.rotor_speeds.iter().map(|w| self.k_m * w.abs() * w * w).sum();
            self.battery_energy_j += power * dt;
            self.battery_time_s += dt;
            if self.battery_time_s >= BATTERY_PERIOD_S - 0.5 * dt {
                b.step(self.battery_time_s, self.battery_energy_j / self.battery_time_s, armed);
                self.env.omega_max_factor = b.omega_max_factor();
                self.battery_energy_j = 0.0;
                self.battery_time_s = 0.0;
            }
        }
        let s = self.sensors.as_mut()?;
        // Specific force: the acceleration over the tick minus gravity's, in the body frame at its end.
        let acc = self.acceleration + Vector3::new(0.0, 0.0, self.gravity);
        let f_body = rotation_body_to_inertial(&truth.euler).transpose() * acc;
        self.readings = s.sample(&mut self.rng, t_next, dt, truth, &f_body);
        Some(&self.readings)
    }

    /// Simulated time of the current tick, as [`World::begin_tick`] last set it outside the ideal world (s).
    pub fn time_s(&self) -> f64 {
        self.t
    }

    /// Sets the mean horizontal wind: the air's velocity towards north and east (m/s).
    pub fn set_wind_ned(&mut self, north_m_s: f64, east_m_s: f64) {
        self.wind.set_mean_ned(north_m_s, east_m_s);
        self.wind_changed();
    }

    /// The mean horizontal wind: the air's velocity towards north and east (m/s).
    pub fn wind_ned(&self) -> (f64, f64) {
        self.wind.mean_ned()
    }

    /// Sets the mean vertical wind, up (m/s).
    pub fn set_wind_vertical(&mut self, up_m_s: f64) {
        self.wind.set_vertical(up_m_s);
        self.wind_changed();
    }

    /// The mean vertical wind, up (m/s).
    pub fn wind_vertical(&self) -> f64 {
        self.wind.vertical()
    }

    /// Sets the Dryden intensity W20, the wind speed at 6 m (m/s); 0 stops the turbulence.
    pub fn set_turbulence_w20(&mut self, w20_m_s: f64) {
        self.wind.set_turbulence_w20(w20_m_s);
        self.wind_changed();
    }

    /// The Dryden intensity W20 (m/s).
    pub fn turbulence_w20(&self) -> f64 {
        self.wind.turbulence_w20()
    }

    /// The velocity of the air at the vehicle this tick, NWU (m/s).
    pub fn wind_now(&self) -> Vector3<f64> {
        self.env.wind
    }

    fn wind_changed(&mut self) {
        let (n, e) = self.wind.mean_ned();
        self.windy = n != 0.0
            || e != 0.0
            || self.wind.vertical() != 0.0
            || self.wind.turbulence_w20() > 0.0
            || !self.spec.wind.gusts.is_empty();
        if self.windy {
            self.ideal = false;
        } else {
            self.env.wind = Vector3::zeros();
        }
    }

    /// The true acceleration over the last tick, inertial NWU (m/s²): what SIM_STATE's accelerometer reports.
    pub fn true_acceleration(&self) -> Vector3<f64> {
        self.acceleration
    }

    /// What the sensors delivered in the last tick (all `None` when they are ideal).
    pub fn readings(&self) -> &Readings {
        &self.readings
    }

    /// The sensors, `None` when they are ideal.
    pub fn sensors(&self) -> Option<&Sensors> {
        self.sensors.as_ref()
    }

    /// The sensors, to change their noise live; `None` when they are ideal.
    pub fn sensors_mut(&mut self) -> Option<&mut Sensors> {
        self.sensors.as_mut()
    }

    /// The battery, `None` for an ideal supply.
    pub fn battery(&self) -> Option<&Battery> {
        self.battery.as_ref()
    }

    /// The battery, to set SIM_BAT_DRAIN live; `None` for an ideal supply.
    pub fn battery_mut(&mut self) -> Option<&mut Battery> {
        self.battery.as_mut()
    }

    /// The last GNSS fix delivered, `None` when the sensors are ideal or none has arrived.
    pub fn gps_fix(&self) -> Option<crate::model::measure::GpsFix> {
        self.sensors.as_ref().and_then(|s| s.last_gps().copied())
    }

    /// True after a crash, until [`World::set_crashed`] clears it.
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Marks the vehicle crashed (motors cut: the plant falls, [`Plant::fall`]) or, once it is on the ground again,
    /// clears the crash for a new flight.
    pub fn set_crashed(&mut self, on: bool) {
        self.crashed = on;
        self.wreck_resting = false;
    }

    /// Advances the plant one step of `dt` under the command `u` in this world: [`Plant::step_in`], or
    /// [`Plant::fall`] after a crash. With `crash_falls`, a step that would leave the state non-finite, or tilted
    /// to within 5° of the Euler singularity (θ = ±90°), crashes the vehicle instead: the step is undone and the
    /// body falls from there (the SITL vehicle). Without it the step stands and the flight's divergence check
    /// ends the flight (a headless flight, [`crate::sim::divergence`]).
    pub fn step_plant(
        &mut self,
        plant: &Plant,
        state: &mut State,
        u: &[f64; 4],
        dt: f64,
        crash_falls: bool,
    ) -> PlantStep {
        if self.crashed {
            plant.fall(state, dt, &self.env);
            if !self.wreck_resting && state.position.z <= 0.0 {
                self.wreck_resting = true;
                return PlantStep::CameToRest;
            }
            return PlantStep::Flying;
        }
        if !crash_falls {
            plant.step_in(state, u, dt, &self.env);
            return PlantStep::Flying;
        }
        let before = *state;
        plant.step_in(state, u, dt, &self.env);
        let impact = before.position.z > 0.0 && state.position.z <= 0.0 && before.velocity.z < -IMPACT_SPEED_M_S;
        if state.is_finite() && state.euler.y.abs() < SINGULAR_PITCH_RAD && !impact {
            return PlantStep::Flying;
        }
        *state = before;
        self.crashed = true;
        self.ideal = false;
        plant.fall(state, dt, &self.env);
        PlantStep::Crashed
    }

    /// Injects a failure, as MAV_CMD_INJECT_FAILURE does: `instance` is 1-based, 0 for all.
    pub fn inject(&mut self, unit: FailureUnit, kind: FailureType, instance: u8) -> Result<(), InjectError> {
        if !supported(unit, kind) {
            return Err(InjectError::Unsupported { unit: unit.name(), kind: kind.name() });
        }
        match unit {
            FailureUnit::Motor => {
                if !self.motors.set(instance, kind) {
                    return Err(InjectError::NoInstance { unit: unit.name(), instance });
                }
                self.env.motor_efficiency = self.motors.efficiency();
            }
            FailureUnit::Battery => {
                if instance > 1 {
                    return Err(InjectError::NoInstance { unit: unit.name(), instance });
                }
                let Some(b) = self.battery.as_mut() else {
                    return Err(InjectError::NotSimulated { unit: unit.name(), why: "the supply is ideal" });
                };
                b.set_fault(match kind {
                    FailureType::Off => BatteryFault::Off,
                    FailureType::Wrong => BatteryFault::Wrong,
                    _ => BatteryFault::Ok,
                });
            }
            _ => {
                if instance > 1 {
                    return Err(InjectError::NoInstance { unit: unit.name(), instance });
                }
                let sensor = match unit {
                    FailureUnit::Gyro => SensorKind::Gyro,
                    FailureUnit::Accel => SensorKind::Accel,
                    FailureUnit::Mag => SensorKind::Mag,
                    FailureUnit::Baro => SensorKind::Baro,
                    _ => SensorKind::Gps,
                };
                let fault = match kind {
                    FailureType::Off => SensorFault::Off,
                    FailureType::Stuck => SensorFault::Stuck,
                    FailureType::Wrong => SensorFault::Wrong,
                    _ => SensorFault::Ok,
                };
                let Some(s) = self.sensors.as_mut() else {
                    return Err(InjectError::NotSimulated { unit: unit.name(), why: "the sensors are ideal" });
                };
                s.set_fault(sensor, fault)
                    .map_err(|_| InjectError::Unsupported { unit: unit.name(), kind: kind.name() })?;
            }
        }
        self.ideal = false;
        Ok(())
    }
}
