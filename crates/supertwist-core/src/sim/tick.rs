//! [`Sim`]: one vehicle's physics and control as an owned value, and its one tick.

use nalgebra::Vector3;

use super::{Divergence, Outcome, Rates, Record, divergence};
use crate::control::{AttitudeTarget, ControlOutput, Controller, GyroFilter};
use crate::estimate::{Estimator, EstimatorStatus, ImuNoise};
use crate::model::measure::{EstimatorSpec, GyroFilterSpec};
use crate::model::{Plant, State};
use crate::reference::{Reference, Sample};
use crate::world::sensors::SensorSpec;
use crate::world::{PlantStep, World, WorldEvent, WorldSpec};

/// What ends a flight that tumbles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OnCrash {
    /// A headless flight: the plant steps on whatever it does, and the flight diverges (and stops) once the state
    /// is non-finite, tilted past 90° or outside `|x|, |y|, |z| ≤ position_bound_m` ([`divergence`]).
    Diverge {
        /// The flyable box's half-size (m).
        position_bound_m: f64,
    },
    /// A SITL vehicle: a plant step that would leave the state non-finite or at the Euler singularity crashes the
    /// vehicle instead; its motors are cut and the body falls ([`World::step_plant`]). The flight goes on.
    Fall,
}

/// How the controller's output is decided this tick.
#[derive(Debug, Clone, Copy)]
pub enum Control<'a> {
    /// The controller tracks the reference ([`Controller::update`]).
    Track,
    /// The controller flies this attitude and thrust directly ([`Controller::update_attitude`]): OFFBOARD
    /// attitude, ALTCTL and STABILIZED sticks.
    Attitude(&'a AttitudeTarget),
    /// This output, decided without the controller: motors off while disarmed, at idle on the ground.
    Output(ControlOutput),
}

/// One vehicle's physics and control, owned: the plant, its world, the estimator, the controller, the true and
/// estimated state and the tick counter. [`Sim::step`] advances one control tick.
///
/// The tick, in this order and nowhere else:
///
/// 1. the world's failures and payload events due at t ([`World::begin_tick`]; [`Sim::begin_tick`] runs it alone
///    when the autopilot must hear of them before it decides);
/// 2. the controller's output from the estimate at t ([`Control`]);
/// 3. the plant's substeps at the physics rate under that output, held ([`World::step_plant`]);
/// 4. the battery drained and the sensors read at t + dt ([`World::end_tick`]);
/// 5. the estimator fed those readings: its state is what the controller flies at t + dt.
pub struct Sim {
    plant: Plant,
    world: World,
    /// The estimator, with the sensors (`None` when they are ideal).
    estimator: Option<Estimator>,
    /// The estimator's configuration, as last set live: a restarted estimator starts from it.
    estimator_spec: EstimatorSpec,
    /// The gyro filter chain between the estimate and the controller (`None` when the sensors are ideal).
    gyro: Option<GyroFilter>,
    controller: Box<dyn Controller>,
    /// The supply the controller was last told ([`Controller::set_supply`]); NaN until it has been, and again
    /// once another controller is set, so that the next tick tells it.
    supply_told: f64,
    rates: Rates,
    /// The control period, the plant step (s) and the plant steps per tick, from `rates` (computed once: a tick
    /// should not divide).
    dt: f64,
    dt_p: f64,
    substeps: u32,
    /// The true state of the plant.
    state: State,
    /// The state the controller flies: the estimator's, or the true state when the sensors are ideal.
    estimate: State,
    tick: u64,
    plant_steps: u64,
    /// The controller's output of the last tick, held.
    output: ControlOutput,
    /// What the world did at the start of the current tick (reused, so that a tick does not allocate).
    events: Vec<WorldEvent>,
    /// [`Sim::begin_tick`] has run for the current tick.
    begun: bool,
    /// The motors draw power (the battery drains): the vehicle is armed.
    armed: bool,
    on_crash: OnCrash,
    /// The last tick crashed the vehicle ([`OnCrash::Fall`]).
    crashed_now: bool,
    diverged: Option<Divergence>,
}

impl Sim {
    /// A vehicle at `initial` (at t = 0): `plant` (made for the world by [`crate::world::plant_for`]) in the world
    /// `world` seeded with `seed`, flown by `controller` (freshly built) at `rates`. The estimator, when the sensors
    /// are not ideal, starts at `initial`.
    pub fn new(
        plant: Plant,
        world: &WorldSpec,
        seed: u64,
        controller: Box<dyn Controller>,
        rates: Rates,
        initial: State,
        on_crash: OnCrash,
    ) -> Sim {
        let world_now = World::new(world, seed, &plant);
        let gravity = plant.airframe().gravity_m_s2;
        let estimator = world.sensors.as_ref().map(|s| estimator_for(&world.estimator, s, gravity, &initial));
        Sim {
            plant,
            world: world_now,
            estimator,
            estimator_spec: world.estimator.clone(),
            gyro: world.sensors.as_ref().map(|_| GyroFilter::new(&world.gyro_filter, rates.control_dt())),
            controller,
            supply_told: f64::NAN,
            rates,
            dt: rates.control_dt(),
            dt_p: rates.physics_dt(),
            substeps: rates.substeps(),
            state: initial,
            estimate: initial,
            tick: 0,
            plant_steps: 0,
            output: ControlOutput {
                u: [0.0; 4],
                sliding: [0.0; 6],
                integrals: [0.0; 6],
                gains: [f64::NAN; 6],
                attitude_target: Vector3::zeros(),
            },
            events: Vec::new(),
            begun: false,
            armed: true,
            on_crash,
            crashed_now: false,
            diverged: None,
        }
    }

    /// Simulated time of the current tick (s): the tick count times the control period.
    #[inline]
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Simulated time of the current tick (µs), exact.
    pub fn time_us(&self) -> u64 {
        self.tick * 1_000_000 / u64::from(self.rates.control_hz)
    }

    /// Control ticks stepped.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// Plant steps integrated.
    pub fn plant_steps(&self) -> u64 {
        self.plant_steps
    }

    /// The rates.
    pub fn rates(&self) -> Rates {
        self.rates
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The true state of the plant.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The state the controller flies: the estimator's, or the true state when the sensors are ideal.
    pub fn estimate(&self) -> &State {
        &self.estimate
    }

    /// The controller's output of the last tick (held until the next).
    pub fn output(&self) -> &ControlOutput {
        &self.output
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, to change it live (wind, failures, sensor noise, the battery).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// The controller flying.
    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }

    /// The controller flying, to reset or retune it.
    pub fn controller_mut(&mut self) -> &mut dyn Controller {
        self.controller.as_mut()
    }

    /// Flies another controller from the next tick on.
    pub fn set_controller(&mut self, controller: Box<dyn Controller>) {
        self.controller = controller;
        self.supply_told = f64::NAN;
    }

    /// Tells whether the motors draw power (the vehicle is armed); a headless flight is armed throughout.
    pub fn set_armed(&mut self, armed: bool) {
        self.armed = armed;
    }

    /// Why the flight diverged ([`OnCrash::Diverge`]), once it has.
    pub fn diverged(&self) -> Option<Divergence> {
        self.diverged
    }

    /// The last tick crashed the vehicle: its motors are cut and it falls ([`OnCrash::Fall`]).
    pub fn crashed_in_last_tick(&self) -> bool {
        self.crashed_now
    }

    /// Step 1 of the tick, alone: the world's failures and payload events due now, once per tick. [`Sim::step`]
    /// runs it when it has not run yet.
    #[inline]
    pub fn begin_tick(&mut self) -> &[WorldEvent] {
        if !self.begun {
            self.events.clear();
            let t = self.time_s();
            self.world.begin_tick(t, self.dt, &self.state, &mut self.events);
            self.begun = true;
        }
        &self.events
    }

    /// One control tick tracking `reference`; returns the tick's record (the state at its start and the output
    /// decided).
    #[inline]
    pub fn step(&mut self, reference: &Sample) -> Record {
        self.step_with(reference, Control::Track)
    }

    /// One control tick with the output decided as `control` says; `reference` is what the record shows.
    #[inline]
    pub fn step_with(&mut self, reference: &Sample, control: Control<'_>) -> Record {
        self.begin_tick();
        let t = self.time_s();
        let dt = self.dt;
        // The controller flies the estimate with its body rates through the gyro filter chain (which runs every
        // tick, whoever decides the output, as PX4's sensors module does).
        let filtered;
        let flown = match self.gyro.as_mut() {
            Some(gyro) => {
                let (rates, acceleration) = gyro.apply(&self.estimate.body_rates);
                self.controller.set_angular_acceleration(&acceleration);
                filtered = State { body_rates: rates, ..self.estimate };
                &filtered
            }
            None => &self.estimate,
        };
        // The controller's limits at the supply the battery gives now (PX4's normalised throttle), told when it
        // changes (the battery steps at 100 Hz) and to every controller set.
        let supply = self.world.env().omega_max_factor;
        if supply != self.supply_told {
            self.controller.set_supply(supply);
            self.supply_told = supply;
        }
        self.output = match control {
            Control::Track => self.controller.update(flown, reference, dt),
            Control::Attitude(target) => self.controller.update_attitude(flown, target, dt),
            Control::Output(output) => output,
        };
        let record =
            Record { t, state: self.state, estimate: self.estimate, reference: *reference, output: self.output };
        let (substeps, dt_p) = (self.substeps, self.dt_p);
        let falls = self.on_crash == OnCrash::Fall;
        let mut rest = None;
        self.crashed_now = false;
        for _ in 0..substeps {
            match self.world.step_plant(&self.plant, &mut self.state, &self.output.u, dt_p, falls) {
                PlantStep::Flying => {}
                PlantStep::Crashed => self.crashed_now = true,
                PlantStep::CameToRest => rest = Some(State::at_rest(self.state.position, self.state.euler.z, 0.0)),
            }
        }
        self.plant_steps += u64::from(substeps);
        if let Some(start) = rest {
            // The wreck lies down level without rotating: the estimator starts again where it lies, as if it had
            // felt the impact.
            self.restart_estimator(&start);
        }
        // The end of the tick, as each of the two ticks this one replaces stamped it: a headless flight (k + 1)·dt,
        // the SITL vehicle t + dt. They differ by an ulp at some ticks, which no record shows but a chaotic flight
        // (a crash) amplifies: kept apart so that every flight stays the same bytes as before.
        let t_next = if falls { t + dt } else { (self.tick + 1) as f64 * dt };
        self.estimate = match (self.world.end_tick(t_next, dt, &self.state, self.armed), self.estimator.as_mut()) {
            (Some(readings), Some(e)) => {
                e.update(readings);
                e.state(self.state.rotor_speeds)
            }
            _ => self.state,
        };
        if let OnCrash::Diverge { position_bound_m } = self.on_crash {
            self.diverged = divergence(&self.state, position_bound_m);
        }
        self.tick += 1;
        self.begun = false;
        record
    }

    /// Flies `reference` for `duration_s` (or to divergence) from the current tick, handing each tick's record to
    /// `sink` in order.
    pub fn fly(&mut self, reference: &Reference, duration_s: f64, mut sink: impl FnMut(&Record)) -> Outcome {
        let ticks = (duration_s * f64::from(self.rates.control_hz)).round() as u64;
        let (first, steps) = (self.tick, self.plant_steps);
        for _ in 0..ticks {
            let r = reference.sample(self.time_s());
            let record = self.step(&r);
            sink(&record);
            if self.diverged.is_some() {
                break;
            }
        }
        Outcome {
            ticks: self.tick - first,
            plant_steps: self.plant_steps - steps,
            diverged: self.diverged,
            final_state: self.state,
        }
    }

    /// Puts the vehicle at `state` at rest (a crashed vehicle righted for a new flight): the estimate is the same
    /// and the estimator starts again there, as at power-up.
    pub fn place(&mut self, state: State) {
        self.state = state;
        self.estimate = state;
        self.restart_estimator(&state);
    }

    /// Starts the estimator again at `start`, as at power-up, its clock at the current tick.
    fn restart_estimator(&mut self, start: &State) {
        if let (Some(sensors), Some(_)) = (self.world.spec().sensors.as_ref(), self.estimator.as_ref()) {
            let mut e = estimator_for(&self.estimator_spec, sensors, self.plant.airframe().gravity_m_s2, start);
            e.set_clock(self.world.time_s());
            self.estimator = Some(e);
        }
    }

    /// The gyro filter chain, `None` when the sensors are ideal (the controller flies the true rates).
    pub fn gyro_filter(&self) -> Option<&GyroFilter> {
        self.gyro.as_ref()
    }

    /// IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF, IMU_GYRO_NF0_FRQ and IMU_GYRO_NF0_BW set live: the chain takes them
    /// from the next tick, starting from its last output ([`GyroFilter::set_spec`]). Ignored when the sensors are
    /// ideal.
    pub fn set_gyro_filter(&mut self, spec: &GyroFilterSpec) {
        if let Some(g) = self.gyro.as_mut() {
            g.set_spec(spec);
        }
    }

    /// The estimator, `None` when the sensors are ideal.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_ref()
    }

    /// Seconds since the estimator last fused a GNSS fix; 0 when the sensors are ideal (the position is always
    /// known).
    pub fn since_gps_s(&self) -> f64 {
        self.estimator.as_ref().map_or(0.0, Estimator::since_gps_s)
    }

    /// What the estimate is valid for now ([`Estimator::status`]); with ideal sensors the truth, valid throughout.
    pub fn estimator_status(&self) -> EstimatorStatus {
        self.estimator.as_ref().map_or_else(EstimatorStatus::exact, Estimator::status)
    }

    /// The estimate's horizontal position is valid ([`Estimator::xy_valid`]); always with ideal sensors.
    pub fn position_valid(&self) -> bool {
        self.estimator.as_ref().is_none_or(Estimator::xy_valid)
    }

    /// Tells the estimator what the land detector says, once per tick ([`Estimator::set_landed`]).
    pub fn set_landed(&mut self, landed: bool, at_rest: bool) {
        if let Some(e) = self.estimator.as_mut() {
            e.set_landed(landed, at_rest);
        }
    }

    /// EKF2_NOAID_TOUT (s) and EKF2_NOAID_NOISE (m) set live: for the estimator flying now and any it is restarted
    /// as.
    pub fn set_estimator_noaid(&mut self, timeout_s: f64, noise_m: f64) {
        self.estimator_spec.dead_reckoning_timeout_s = timeout_s;
        self.estimator_spec.noaid_noise_m = noise_m;
        if let Some(e) = self.estimator.as_mut() {
            e.set_noaid(timeout_s, noise_m);
        }
    }
}

/// The estimator for the sensors `sensors`: its IMU noise from theirs but never below PX4 EKF2's defaults
/// (EKF2_ACC_NOISE 0.35 m/s², EKF2_GYR_NOISE 0.015 rad/s, and the bias walks EKF2_ACC_B_NOISE, EKF2_GYR_B_NOISE):
/// PX4's filter is tuned by its own parameters, more cautious than the simulated sensors, and so is this one. Its
/// baro and magnetometer noise, home altitude and magnetic declination from their models, gravity from the
/// airframe, the rest from `[world.estimator]` (`spec`); started at `initial`.
pub fn estimator_for(spec: &EstimatorSpec, sensors: &SensorSpec, gravity: f64, initial: &State) -> Estimator {
    let imu = &sensors.imu;
    let ekf2 = ImuNoise::default();
    let noise = ImuNoise {
        accel_noise_m_s2: imu.accel_noise_m_s2.max(EKF2_ACC_NOISE),
        gyro_noise_rad_s: imu.gyro_noise_rad_s.max(EKF2_GYR_NOISE),
        accel_bias_walk: imu.accel_bias_walk.max(ekf2.accel_bias_walk),
        gyro_bias_walk: imu.gyro_bias_walk.max(ekf2.gyro_bias_walk),
    };
    let mut e = spec.clone();
    e.home_altitude_amsl_m = sensors.baro.home_alt_amsl_m;
    e.baro_noise_pa = sensors.baro.noise_pa.max(1e-3);
    e.mag_noise_gauss = sensors.mag.noise_gauss.max(1e-4);
    let f = sensors.mag.earth_field_gauss;
    // NWU: the field's east component is −y; declination is east of true north.
    e.mag_declination_deg = (-f[1]).atan2(f[0]).to_degrees();
    e.gravity_m_s2 = gravity;
    Estimator::new(&e, &noise, initial)
}

/// PX4 EKF2's accelerometer and gyro process noise defaults (`EKF2_ACC_NOISE`, `EKF2_GYR_NOISE`).
const EKF2_ACC_NOISE: f64 = 0.35;
const EKF2_GYR_NOISE: f64 = 0.015;
