//! Headless flights, the I/O shell around [`crate::sim`]: load a scenario, fly one controller (`fly`) or several on
//! the same scenario (`compare`), and write the flight CSV, the ULog flight log, metrics, tables and figures. Files
//! are written under a temporary name and renamed when complete, so an interrupted run leaves nothing half-written
//! under the real name.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::autopilot::{Vehicle, VehicleConfig};
use crate::config::{AirframeFile, Scenario};
use crate::control::ControllerKind;
use crate::geo::GeoHome;
use crate::mission::{MissionError, MissionFile};
use crate::report::csv::CsvLogger;
use crate::report::plot::{self, Series};
use crate::report::table::comparison_markdown;
use crate::report::ulog_topics::{FlightLog, LogVehicle, Status};
use crate::score::metrics::Metrics;
use crate::score::mission::MissionMetrics;
use crate::sim::Record;
use crate::world::WorldSpec;

mod scored;

pub use scored::{
    MissionScore, ScenarioScore, TiltCrash, fly_mission_scored, fly_mission_with, fly_scenario_scored,
    fly_scenario_with, headless_sim, mission_vehicle, scenario_sim,
};

/// A headless run that could not write its results.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file or directory could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("{0}")]
    Plot(#[from] plot::PlotError),
    /// A mission that the vehicle cannot fly.
    #[error("{name}: {source}")]
    Mission {
        /// The mission's name (its file).
        name: String,
        /// What is wrong.
        source: MissionError,
    },
    /// The vehicle refused to start.
    #[error("{0}")]
    Refused(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
}

/// A record file being written: to `.NAME.partial`, renamed to NAME when complete; on an error the partial file
/// is removed, so nothing half-written is left under the real name.
struct Partial<W> {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<W>,
    error: Option<std::io::Error>,
}

/// A record writer that flushes when done.
trait Finish {
    fn finish_records(self) -> std::io::Result<()>;
}

impl Finish for CsvLogger<File> {
    fn finish_records(self) -> std::io::Result<()> {
        self.finish().map(drop)
    }
}

impl Finish for FlightLog<File> {
    fn finish_records(self) -> std::io::Result<()> {
        self.finish().map(drop)
    }
}

impl<W: Finish> Partial<W> {
    /// Starts `dir/name` with the writer `open` makes of its file, or writes nothing when `enabled` is false.
    fn create(
        dir: &Path,
        name: &str,
        enabled: bool,
        open: impl FnOnce(File) -> std::io::Result<W>,
    ) -> Result<Self, RunError> {
        let tmp = dir.join(format!(".{name}.partial"));
        let writer = if enabled {
            let f = File::create(&tmp).map_err(io(&tmp))?;
            Some(open(f).map_err(io(&tmp))?)
        } else {
            None
        };
        Ok(Partial { path: dir.join(name), tmp, writer, error: None })
    }

    /// Writes one record with `write`; after the first error, records are dropped and [`Partial::finish`] reports
    /// it.
    fn write(&mut self, write: impl FnOnce(&mut W) -> std::io::Result<()>) {
        if let Some(w) = self.writer.as_mut()
            && self.error.is_none()
            && let Err(e) = write(w)
        {
            self.error = Some(e);
        }
    }

    /// Flushes and renames into place, or removes the partial file and says why.
    fn finish(self) -> Result<(), RunError> {
        let Some(w) = self.writer else { return Ok(()) };
        if let Some(e) = self.error.or_else(|| w.finish_records().err()) {
            let _ = fs::remove_file(&self.tmp);
            return Err(RunError::Io { path: self.tmp, source: e });
        }
        fs::rename(&self.tmp, &self.path).map_err(io(&self.path))
    }
}

/// `flight.csv`, or nothing when `enabled` is false.
fn partial_csv(dir: &Path, enabled: bool) -> Result<Partial<CsvLogger<File>>, RunError> {
    Partial::create(dir, "flight.csv", enabled, CsvLogger::new)
}

/// `flight.ulg` for the vehicle `vehicle` describes (its parameters in force at the start), or nothing when
/// `enabled` is false.
fn partial_ulog(dir: &Path, enabled: bool, vehicle: &Vehicle) -> Result<Partial<FlightLog<File>>, RunError> {
    Partial::create(dir, "flight.ulg", enabled, |f| {
        let tm = vehicle.telemetry();
        let v = LogVehicle {
            system_id: 1,
            thrust_max: vehicle.airframe().airframe.thrust_max(),
            omega_max: tm.omega_max,
            geo: vehicle.geo_origin(),
            params: vehicle.params(),
        };
        FlightLog::new(f, &v)
    })
}

/// What flying one controller produced.
#[derive(Debug, Clone)]
pub struct FlightResult {
    /// The metrics (also in `metrics.json`).
    pub metrics: Metrics,
    /// Every control tick, for figures.
    pub records: Vec<Record>,
    /// The directory written.
    pub dir: PathBuf,
}

/// Options for one flight.
#[derive(Debug, Clone, Default)]
pub struct FlyOptions {
    /// Write the flight records, `flight.csv` and `flight.ulg`.
    pub csv: bool,
    /// Draw figures.
    pub figures: bool,
    /// Show a progress bar on a terminal.
    pub progress: bool,
}

/// Flies `kind` on `scenario`, writing `flight.csv`, `flight.ulg`, `metrics.json` and figures into `dir`. The ULog
/// log's parameters are those of a vehicle with this airframe and controller (the gains in force; the MPC_ and COM_
/// limits do not act on a scenario, which follows its analytic reference), and its status is OFFBOARD, armed.
pub fn fly(scenario: &Scenario, kind: ControllerKind, dir: &Path, opts: &FlyOptions) -> Result<FlightResult, RunError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let ticks = (scenario.duration_s * f64::from(scenario.rates.control_hz)).round() as u64;
    let bar = if opts.progress && ticks > 200_000 {
        let b = ProgressBar::new(ticks);
        b.set_style(
            ProgressStyle::with_template("{prefix:>10} [{bar:30}] {percent:>3}% sim {msg}")
                .expect("static template")
                .progress_chars("=> "),
        );
        b.set_prefix(kind.name());
        b
    } else {
        ProgressBar::hidden()
    };

    let mut csv = partial_csv(dir, opts.csv)?;
    let table = scenario_vehicle(scenario, kind);
    let mut ulog = partial_ulog(dir, opts.csv, &table)?;
    let status = Status::scenario(kind);
    let mut records = Vec::with_capacity(ticks as usize);
    let score = fly_scenario_with(scenario, kind, |r| {
        csv.write(|w| w.write(r));
        ulog.write(|w| w.write(r, status));
        records.push(*r);
        if records.len() % 10_000 == 0 {
            bar.set_position(records.len() as u64);
            bar.set_message(format!("{:.0} s", r.t));
        }
    });
    bar.finish_and_clear();
    csv.finish()?;
    ulog.finish()?;
    let metrics = score.metrics;
    write_json(&dir.join("metrics.json"), &metrics)?;
    if opts.figures {
        let title = format!("{} on {}: {}", scenario.name, scenario.airframe.airframe.name, kind.name());
        plot::figures(dir, &title, &[Series { label: kind.name(), records: &records }])?;
    }
    Ok(FlightResult { metrics, records, dir: dir.to_path_buf() })
}

/// The vehicle whose parameters a scenario's ULog log records: this airframe and controller, the gains in force.
fn scenario_vehicle(scenario: &Scenario, kind: ControllerKind) -> Vehicle {
    Vehicle::new(VehicleConfig {
        airframe: scenario.airframe.clone(),
        controller: kind,
        rates: scenario.rates,
        world: scenario.world.clone(),
    })
}

/// Flies several controllers on the same scenario in parallel; writes each one's flight into `dir/<controller>/`,
/// and `comparison.json`, `comparison.md` and the comparison figures into `dir`.
pub fn compare(
    scenario: &Scenario,
    kinds: &[ControllerKind],
    dir: &Path,
    opts: &FlyOptions,
) -> Result<Vec<FlightResult>, RunError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    // Each controller flies once, even if named twice: two flights must not share a directory.
    let mut unique = Vec::with_capacity(kinds.len());
    for k in kinds {
        if !unique.contains(k) {
            unique.push(*k);
        }
    }
    let kinds = &unique[..];
    let single = FlyOptions { csv: opts.csv, figures: false, progress: opts.progress };
    let results: Vec<FlightResult> =
        kinds.par_iter().map(|&k| fly(scenario, k, &dir.join(k.name()), &single)).collect::<Result<_, _>>()?;
    let metrics: Vec<&Metrics> = results.iter().map(|r| &r.metrics).collect();
    write_json(&dir.join("comparison.json"), &metrics)?;
    let rows: Vec<Metrics> = metrics.into_iter().cloned().collect();
    let md = comparison_markdown(&scenario.name, &scenario.airframe.airframe.name, &rows);
    write_atomic(&dir.join("comparison.md"), md.as_bytes())?;
    if opts.figures {
        let series: Vec<Series> =
            results.iter().map(|r| Series { label: &r.metrics.controller, records: &r.records }).collect();
        let title = format!("{} on {}", scenario.name, scenario.airframe.airframe.name);
        plot::figures(dir, &title, &series)?;
    }
    Ok(results)
}

fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), RunError> {
    let mut text = serde_json::to_string_pretty(value).expect("metrics serialise");
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    fs::write(&tmp, bytes).map_err(io(&tmp))?;
    fs::rename(&tmp, path).map_err(io(path))
}

/// A one-line summary of a flight for the terminal.
pub fn summary(m: &Metrics, dir: &Path) -> String {
    let settle = m.settling_time_s.map_or("never settled".to_string(), |t| format!("settled at {t:.2} s"));
    format!(
        "{} on {} ({}): RMS {:.4} m, final {:.4} m, max {:.4} m, {settle}, chattering U_psi {:.3} N m/s{}; {} steps in {:.3} s ({:.2} M steps/s) -> {}",
        m.controller,
        m.scenario,
        m.airframe,
        m.rms_position_error_m,
        m.final_position_error_m,
        m.max_position_error_m,
        m.chattering.upsi,
        if m.diverged { ", DIVERGED" } else { "" },
        m.plant_steps,
        m.wall_time_s,
        m.steps_per_second / 1e6,
        dir.display()
    )
}

/// The longest a mission flight may take before it counts as not completed (s, simulated).
pub const MISSION_TIME_LIMIT_S: f64 = 3600.0;

/// Control and physics rates of mission flights (Hz), the daemon's.
pub const MISSION_RATES: crate::sim::Rates = crate::sim::Rates { physics_hz: 1000, control_hz: 1000 };

/// A position farther than this from home is a divergence in a mission flight (m).
const MISSION_BOUND_M: f64 = 5000.0;

/// What flying a mission produced.
#[derive(Debug, Clone)]
pub struct MissionFlightResult {
    /// The metrics (also in `metrics.json`).
    pub metrics: MissionMetrics,
    /// The vehicle's failure detector declared a crash (its motors were cut).
    pub crashed: bool,
    /// Every control tick, for figures.
    pub records: Vec<Record>,
    /// The directory written.
    pub dir: PathBuf,
}

/// A vehicle ready to fly `file`: the local origin at the file's planned home (else PX4 SITL's default), the
/// mission, the geofence and the rally points loaded. Shared by `fly` and by `sitl --mission`.
pub fn vehicle_for_mission(
    file: &MissionFile,
    airframe: &AirframeFile,
    kind: ControllerKind,
    default_home: GeoHome,
    world: &WorldSpec,
) -> Result<Vehicle, MissionError> {
    let mut vehicle = Vehicle::new(VehicleConfig {
        airframe: airframe.clone(),
        controller: kind,
        rates: MISSION_RATES,
        world: world.clone(),
    });
    vehicle.set_geo_origin(file.home.unwrap_or(default_home));
    vehicle.set_mission(file.mission.clone())?;
    vehicle.set_fence(file.fence.clone())?;
    vehicle.check_mission_in_fence()?;
    vehicle.set_rally(file.rally.clone());
    Ok(vehicle)
}

/// Flies the mission of `file` headless with `kind` on `airframe`: arms on the ground at home, starts
/// AUTO.MISSION, and flies until the mission has ended (landed and disarmed, or its last item done), the flight
/// diverges, the vehicle is down (disarmed on the ground after flying: a crash's wreck, or a failsafe landing), or
/// [`MISSION_TIME_LIMIT_S`] pass. Writes `flight.csv`, `flight.ulg`, `metrics.json` and figures into `dir`.
pub fn fly_mission(
    name: &str,
    file: &MissionFile,
    airframe: &AirframeFile,
    kind: ControllerKind,
    world: &WorldSpec,
    dir: &Path,
    opts: &FlyOptions,
) -> Result<MissionFlightResult, RunError> {
    let mut vehicle = mission_vehicle(name, file, airframe, kind, world)?;
    fs::create_dir_all(dir).map_err(io(dir))?;
    let mut csv = partial_csv(dir, opts.csv)?;
    let mut ulog = partial_ulog(dir, opts.csv, &vehicle)?;
    let mut records = Vec::new();
    let score = fly_mission_with(&mut vehicle, name, MISSION_TIME_LIMIT_S, true, |rec, tm| {
        csv.write(|w| w.write(rec));
        ulog.write(|w| w.write(rec, Status::of(tm)));
        records.push(*rec);
    });
    csv.finish()?;
    ulog.finish()?;
    let metrics = score.metrics;
    write_json(&dir.join("metrics.json"), &metrics)?;
    if opts.figures {
        let title = format!("mission {name} on {}: {}", airframe.airframe.name, kind.name());
        plot::figures(dir, &title, &[Series { label: kind.name(), records: &records }])?;
    }
    Ok(MissionFlightResult { metrics, crashed: score.crashed, records, dir: dir.to_path_buf() })
}

/// A one-line summary of a mission flight for the terminal.
pub fn mission_summary(m: &MissionMetrics, crashed: bool, dir: &Path) -> String {
    let time = m.mission_time_s.map_or("did not end".to_string(), |t| format!("{t:.1} s"));
    format!(
        "{} on mission {} ({}): {} of {} items reached{}{}, mission time {time}, path error RMS {:.3} m max {:.3} m, \
         reference error RMS {:.4} m -> {}",
        m.flight.controller,
        m.flight.scenario,
        m.flight.airframe,
        m.items_reached.len(),
        m.items_total,
        if m.completed { ", completed" } else { ", NOT completed" },
        if crashed { ", crashed" } else { "" },
        m.path_rms_error_m,
        m.path_max_error_m,
        m.flight.rms_position_error_m,
        dir.display()
    )
}
