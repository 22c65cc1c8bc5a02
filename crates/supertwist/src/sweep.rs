//! `supertwist sweep`, the campaign shell: reads a campaign and validates every case before anything flies, flies
//! the flights of a shard in parallel on a rayon pool (stopping on SIGINT or SIGTERM once the running flights have
//! finished), and writes `results.parquet`, `summary.json`, `summary.md` and the figures; or merges the results of
//! shards flown elsewhere into the same files.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::campaign::{CaseFlight, FlightId, FlightRow, Loaded, Score, row};
use crate::config::ConfigError;
use crate::report::{campaign as summary, campaign_plot, results};
use crate::run::{self, RunError};

/// A campaign that could not be flown or merged.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The campaign, or a case of it, is invalid (exit status 2).
    #[error("{0}")]
    Config(#[from] Box<ConfigError>),
    /// A file could not be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A flight could not write its records, or the vehicle refused it.
    #[error("flight {flight}: {source}")]
    Flight {
        /// The flight's index.
        flight: u64,
        /// Why.
        source: RunError,
    },
    /// A results file could not be written or read.
    #[error("{}: {source}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// Why.
        source: results::ResultsError,
    },
    /// Shard parts that do not make up this campaign's results.
    #[error("{}: {message}", path.display())]
    Part {
        /// The part.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A figure could not be drawn.
    #[error("{0}")]
    Plot(#[from] crate::report::plot::PlotError),
    /// The thread pool could not be built.
    #[error("cannot start {jobs} threads: {message}")]
    Pool {
        /// Threads asked for.
        jobs: usize,
        /// Why.
        message: String,
    },
}

impl From<ConfigError> for SweepError {
    fn from(e: ConfigError) -> Self {
        SweepError::Config(Box::new(e))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io { path: path.to_path_buf(), source }
}

/// A campaign read, with every case validated and ready to fly.
pub struct Prepared {
    /// The campaign and its files.
    pub loaded: Loaded,
    /// Every case's flight, in case order.
    pub cases: Vec<CaseFlight>,
}

/// Reads the campaign at `path` and validates every case (and, with `yes` false, its size against the cap).
///
/// # Errors
/// [`SweepError::Config`] naming the file, the key and what was expected.
pub fn prepare(path: &Path, yes: bool) -> Result<Prepared, SweepError> {
    let loaded = Loaded::load(path)?;
    loaded.campaign.check_cap(yes).map_err(|crate::error::SpecError { key, expected }| ConfigError::Invalid {
        file: path.to_path_buf(),
        key,
        expected,
    })?;
    let cases = loaded.campaign.cases.par_iter().map(|c| loaded.build(c)).collect::<Result<Vec<_>, _>>()?;
    // A mission the vehicle would refuse to arm in a case's world is refused now, not halfway through.
    for (case, flight) in loaded.campaign.cases.iter().zip(&cases) {
        if let CaseFlight::Mission(m) = flight {
            let kind = loaded.campaign.controllers[0];
            run::mission_vehicle(&m.name, &m.file, &m.airframe, kind, &m.world).map_err(|e| ConfigError::Invalid {
                file: path.to_path_buf(),
                key: format!("flights[{}]", case.flight),
                expected: format!("a mission the vehicle flies in case {}: {e}", case.index),
            })?;
        }
    }
    Ok(Prepared { loaded, cases })
}

/// How to fly a campaign.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The output directory.
    pub out: PathBuf,
    /// Threads (default: all cores).
    pub jobs: Option<usize>,
    /// Fly shard `shard.0` of `shard.1` (0 of 1: everything).
    pub shard: (u64, u64),
    /// Write each flight's `flight.csv` and `flight.ulg` under `out/flights/<i>/`.
    pub csv: bool,
    /// Draw the figures.
    pub figures: bool,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
    /// Counts the flights flown as they end, for a caller that shows progress its own way (the Python package's
    /// bar, polled from another thread).
    pub flown: Option<Arc<AtomicU64>>,
}

/// What a sweep or a merge produced.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The rows written, by flight index.
    pub rows: Vec<FlightRow>,
    /// Flights the shard (or, for a merge, the campaign) holds.
    pub planned: u64,
    /// The signal that stopped the sweep early, if one did.
    pub interrupted: Option<i32>,
    /// Wall-clock time of the flying (s).
    pub wall_s: f64,
    /// The output directory.
    pub out: PathBuf,
}

/// Installs the SIGINT and SIGTERM handlers a sweep stops on: the first signal sets the returned flag to its
/// number (the sweep starts no new flight, finishes the running ones and writes their rows); a second one ends the
/// process at once, as the default action does.
///
/// # Errors
/// When a handler cannot be installed.
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicUsize>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM] {
        let seen = Arc::new(std::sync::atomic::AtomicBool::new(false));
        // The conditional default runs first: on the second signal `seen` is already set.
        signal_hook::flag::register_conditional_default(sig, seen.clone())?;
        signal_hook::flag::register(sig, seen)?;
        signal_hook::flag::register_usize(sig, flag.clone(), sig as usize)?;
    }
    Ok(flag)
}

/// Flies the shard of `prepared` that `opts` names and writes the results; stops early when `stop` becomes
/// non-zero (a signal number).
///
/// # Errors
/// A flight that could not write its records, a results file or a figure that could not be written.
pub fn sweep(prepared: &Prepared, opts: &SweepOptions, stop: &AtomicUsize) -> Result<SweepOutcome, SweepError> {
    let campaign = &prepared.loaded.campaign;
    let ids: Vec<FlightId> = campaign.shard(opts.shard.0, opts.shard.1).collect();
    fs::create_dir_all(&opts.out).map_err(io(&opts.out))?;
    let jobs = opts.jobs.unwrap_or(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::Pool { jobs, message: e.to_string() })?;
    let bar = if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = ProgressBar::new(ids.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} flights, {per_sec}, eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        b.set_prefix(campaign.name.clone());
        b
    } else {
        ProgressBar::hidden()
    };
    let start = Instant::now();
    let flown: Vec<Option<Result<FlightRow, SweepError>>> = pool.install(|| {
        ids.par_iter()
            .map(|id| {
                if stop.load(Ordering::Relaxed) != 0 {
                    return None;
                }
                let row = fly(prepared, *id, opts.csv.then(|| opts.out.join("flights").join(id.index.to_string())));
                bar.inc(1);
                if let Some(n) = &opts.flown {
                    n.fetch_add(1, Ordering::Relaxed);
                }
                Some(row)
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall_s = start.elapsed().as_secs_f64();
    let rows = flown.into_iter().flatten().collect::<Result<Vec<_>, _>>()?;
    let signal = stop.load(Ordering::Relaxed);
    let interrupted = (signal != 0 && rows.len() < ids.len()).then_some(signal as i32);
    let meta = vec![
        ("supertwist.campaign".to_string(), campaign.name.clone()),
        ("supertwist.seed".to_string(), campaign.seed.to_string()),
        ("supertwist.flights_planned".to_string(), campaign.flight_count().to_string()),
        ("supertwist.shard".to_string(), format!("{}/{}", opts.shard.0, opts.shard.1)),
        ("supertwist.complete".to_string(), (rows.len() == ids.len()).to_string()),
    ];
    write_outputs(prepared, &opts.out, &rows, &meta, opts.figures)?;
    Ok(SweepOutcome { rows, planned: ids.len() as u64, interrupted, wall_s, out: opts.out.clone() })
}

/// Flies one flight; with `records_dir`, writes its records there.
fn fly(prepared: &Prepared, id: FlightId, records_dir: Option<PathBuf>) -> Result<FlightRow, SweepError> {
    let campaign = &prepared.loaded.campaign;
    let kind = campaign.controllers[id.controller];
    if let Some(d) = &records_dir {
        fs::create_dir_all(d).map_err(io(d))?;
    }
    let dir = records_dir.as_deref();
    let fail = |source| SweepError::Flight { flight: id.index, source };
    let row = match &prepared.cases[id.case as usize] {
        CaseFlight::Scenario(sc) => {
            let s = run::fly_scenario_scored(sc, kind, dir).map_err(fail)?;
            FlightRow::new(campaign, id, Score { metrics: &s.metrics, crashed: s.crashed, mission: None })
        }
        CaseFlight::Mission(m) => {
            let limit = m.time_limit_s.unwrap_or(run::MISSION_TIME_LIMIT_S);
            let s = run::fly_mission_scored(&m.name, &m.file, &m.airframe, kind, &m.world, limit, dir).map_err(fail)?;
            let score = Score { metrics: &s.metrics.flight, crashed: s.crashed, mission: Some(&s.metrics) };
            FlightRow::new(campaign, id, score)
        }
    };
    Ok(row)
}

/// Writes `results.parquet` (under a temporary name, renamed when complete), `summary.json`, `summary.md` and,
/// with `figures`, the figures under `out/figures/`.
fn write_outputs(
    prepared: &Prepared,
    out: &Path,
    rows: &[FlightRow],
    meta: &[(String, String)],
    figures: bool,
) -> Result<(), SweepError> {
    let campaign = &prepared.loaded.campaign;
    let path = out.join("results.parquet");
    let tmp = out.join(".results.parquet.partial");
    let columns = row::columns(&campaign.columns);
    let cells: Vec<_> = rows.iter().map(FlightRow::cells).collect();
    let file = fs::File::create(&tmp).map_err(io(&tmp))?;
    if let Err(source) = results::write(file, &columns, &cells, meta) {
        let _ = fs::remove_file(&tmp);
        return Err(SweepError::Results { path, source });
    }
    fs::rename(&tmp, &path).map_err(io(&path))?;
    let s = summary::summarise(campaign, rows);
    let mut json = serde_json::to_string_pretty(&s).expect("the summary serialises");
    json.push('\n');
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
    write_atomic(&out.join("summary.md"), summary::markdown(&s).as_bytes())?;
    if figures && !rows.is_empty() {
        campaign_plot::figures(&out.join("figures"), campaign, rows)?;
    }
    Ok(())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    fs::write(&tmp, bytes).map_err(io(&tmp))?;
    fs::rename(&tmp, path).map_err(io(path))
}

/// Reads the results of one part: `PART/results.parquet`, or `PART` itself when it is a file.
fn read_part(prepared: &Prepared, part: &Path) -> Result<Vec<FlightRow>, SweepError> {
    let path = if part.is_dir() { part.join("results.parquet") } else { part.to_path_buf() };
    let campaign = &prepared.loaded.campaign;
    let file = fs::File::open(&path).map_err(io(&path))?;
    let table = results::read(file).map_err(|source| SweepError::Results { path: path.clone(), source })?;
    let bad = |message: String| SweepError::Part { path: path.clone(), message };
    let columns = row::columns(&campaign.columns);
    if table.columns != columns {
        return Err(bad(format!("its columns are not those of campaign {}", campaign.name)));
    }
    let mut rows = Vec::with_capacity(table.rows.len());
    for cells in table.rows {
        let r = FlightRow::from_cells(&campaign.columns, cells).map_err(|e| bad(e.to_string()))?;
        // A row must be the flight the campaign plans under its index: the same case, controller and seed.
        let fits = u64::try_from(r.flight).ok().filter(|&i| i < campaign.flight_count()).is_some_and(|i| {
            let id = campaign.flight(i);
            let case = &campaign.cases[id.case as usize];
            r.case == id.case as i64
                && r.controller == campaign.controllers[id.controller].name()
                && r.condition == campaign.conditions[case.condition].name
                && r.flight_file == campaign.flights[case.flight]
                && r.seed == campaign.case_values(case).world_seed as i64
        });
        if !fits {
            return Err(bad(format!(
                "flight {} is not the flight campaign {} plans under that index",
                r.flight, campaign.name
            )));
        }
        rows.push(r);
    }
    Ok(rows)
}

/// Merges the results of shards (`parts`: directories holding `results.parquet`, or the files) into `out`: the
/// rows by flight index, the summary and the figures — what the unsharded campaign writes, but for the wall times.
///
/// # Errors
/// A part that cannot be read, that is not of this campaign, or a flight found in two parts.
pub fn merge(prepared: &Prepared, parts: &[PathBuf], out: &Path, figures: bool) -> Result<SweepOutcome, SweepError> {
    let campaign = &prepared.loaded.campaign;
    let mut rows = Vec::new();
    for p in parts {
        rows.extend(read_part(prepared, p)?);
    }
    rows.sort_by_key(|r| r.flight);
    if let Some(w) = rows.windows(2).find(|w| w[0].flight == w[1].flight) {
        return Err(SweepError::Part {
            path: parts.first().cloned().unwrap_or_default(),
            message: format!("flight {} is in two parts", w[0].flight),
        });
    }
    fs::create_dir_all(out).map_err(io(out))?;
    let meta = vec![
        ("supertwist.campaign".to_string(), campaign.name.clone()),
        ("supertwist.seed".to_string(), campaign.seed.to_string()),
        ("supertwist.flights_planned".to_string(), campaign.flight_count().to_string()),
        ("supertwist.shard".to_string(), "0/1".to_string()),
        ("supertwist.complete".to_string(), (rows.len() as u64 == campaign.flight_count()).to_string()),
    ];
    write_outputs(prepared, out, &rows, &meta, figures)?;
    Ok(SweepOutcome { rows, planned: campaign.flight_count(), interrupted: None, wall_s: 0.0, out: out.to_path_buf() })
}

/// Reads a results file as rows of `prepared`'s campaign (for tests and tools).
///
/// # Errors
/// As [`merge`] for one part.
pub fn read_results(prepared: &Prepared, path: &Path) -> Result<Vec<FlightRow>, SweepError> {
    read_part(prepared, path)
}
