//! Headless flights, the I/O shell around [`crate::sim`]: load a scenario, fly one controller (`fly`) or several on
//! the same scenario (`compare`), and write the flight CSV, metrics, tables and figures. Files are written under a
//! temporary name and renamed when complete, so an interrupted run leaves nothing half-written under the real name.

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::config::Scenario;
use crate::control::ControllerKind;
use crate::model::Plant;
use crate::report::csv::CsvWriter;
use crate::report::metrics::{Metrics, MetricsAccumulator};
use crate::report::plot::{self, Series};
use crate::report::table::comparison_markdown;
use crate::sim::{Flight, Record};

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
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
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
    /// Write `flight.csv`.
    pub csv: bool,
    /// Draw figures.
    pub figures: bool,
    /// Show a progress bar on a terminal.
    pub progress: bool,
}

/// Flies `kind` on `scenario`, writing `flight.csv`, `metrics.json` and figures into `dir`.
pub fn fly(scenario: &Scenario, kind: ControllerKind, dir: &Path, opts: &FlyOptions) -> Result<FlightResult, RunError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let plant = Plant::new(scenario.airframe.airframe.clone());
    let mut controller = kind.build(&scenario.airframe.airframe, &scenario.airframe.gains);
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

    let csv_path = dir.join("flight.csv");
    let csv_tmp = dir.join(".flight.csv.partial");
    let mut csv = if opts.csv {
        let f = File::create(&csv_tmp).map_err(io(&csv_tmp))?;
        Some(CsvWriter::new(BufWriter::with_capacity(1 << 20, f)).map_err(io(&csv_tmp))?)
    } else {
        None
    };
    let mut acc = MetricsAccumulator::new(scenario.duration_s, scenario.rates.control_dt());
    let mut records = Vec::with_capacity(ticks as usize);
    let mut csv_error = None;
    let start = Instant::now();
    let flight = Flight {
        plant: &plant,
        controller: controller.as_mut(),
        reference: &scenario.reference,
        initial: scenario.initial_state(),
        rates: scenario.rates,
        duration_s: scenario.duration_s,
        position_bound_m: scenario.position_bound_m,
    };
    let outcome = flight.run(|r| {
        acc.push(r);
        if let Some(w) = csv.as_mut()
            && csv_error.is_none()
            && let Err(e) = w.write(r)
        {
            csv_error = Some(e);
        }
        records.push(*r);
        if records.len() % 10_000 == 0 {
            bar.set_position(records.len() as u64);
            bar.set_message(format!("{:.0} s", r.t));
        }
    });
    let wall = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    if let Some(e) = csv_error {
        let _ = fs::remove_file(&csv_tmp);
        return Err(RunError::Io { path: csv_tmp, source: e });
    }
    if let Some(w) = csv {
        if let Err(e) = w.finish() {
            let _ = fs::remove_file(&csv_tmp);
            return Err(RunError::Io { path: csv_tmp, source: e });
        }
        fs::rename(&csv_tmp, &csv_path).map_err(io(&csv_path))?;
    }
    let metrics = acc.finish(
        kind.name(),
        &scenario.airframe.airframe.name,
        &scenario.name,
        outcome.plant_steps,
        outcome.diverged,
        wall,
    );
    write_json(&dir.join("metrics.json"), &metrics)?;
    if opts.figures {
        let title = format!("{} on {}: {}", scenario.name, scenario.airframe.airframe.name, kind.name());
        plot::figures(dir, &title, &[Series { label: kind.name(), records: &records }])?;
    }
    Ok(FlightResult { metrics, records, dir: dir.to_path_buf() })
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
