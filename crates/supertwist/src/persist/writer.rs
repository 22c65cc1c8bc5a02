//! The writer thread (shell): the simulation thread hands it the latest state of each file and goes on at once; the
//! writer encodes and writes each atomically ([`DataDir::write`]). Changes that arrive while a file is being written
//! replace each other (one slot per file), so a burst of PARAM_SETs costs one write after the one in progress,
//! and the file always ends with the last state handed over. [`Writer::finish`] writes what is pending and stops.
//!
//! One thread may serve several data directories ([`Writer::spawn_many`], one per vehicle when hundreds fly in one
//! process): each directory keeps its own slots, so a burst on one vehicle folds only its own files, and the thread
//! takes the directories with something pending in turn, so a busy vehicle never holds the others' writes back by
//! more than one write each. [`Writer::spawn`] is the one-directory case.
//!
//! The simulation thread takes the slots' mutex only to put a value in; the writer holds it only to take one out,
//! never during I/O, so a slow fsync never delays a tick.

use std::collections::VecDeque;
use std::io;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::apply::non_default;
use super::dir::DataDir;
use super::format::FileKind;
use super::state;
use crate::autopilot::{Generations, ParamStore, Vehicle};
use crate::mission::MissionItem;

/// The state of one file, as handed to the writer.
#[derive(Debug, Clone, PartialEq)]
pub enum Snapshot {
    /// Parameters away from their defaults, in the store's order.
    Params(Vec<(String, f32)>),
    /// The mission's items.
    Mission(Vec<MissionItem>),
    /// The geofence's items.
    Fence(Vec<MissionItem>),
    /// The rally points.
    Rally(Vec<MissionItem>),
    /// The signing key and timestamp; no key: the file is removed.
    Signing(Option<[u8; 32]>, u64),
}

impl Snapshot {
    /// The file it goes to.
    pub fn kind(&self) -> FileKind {
        match self {
            Snapshot::Params(_) => FileKind::Params,
            Snapshot::Mission(_) => FileKind::Mission,
            Snapshot::Fence(_) => FileKind::Fence,
            Snapshot::Rally(_) => FileKind::Rally,
            Snapshot::Signing(..) => FileKind::Signing,
        }
    }

    fn slot(&self) -> usize {
        FileKind::ALL.iter().position(|k| *k == self.kind()).unwrap_or(0)
    }
}

/// One directory's slots: per file, the latest snapshot not yet taken and when the oldest change it carries was
/// handed over.
#[derive(Default)]
struct DirSlots {
    pending: [Option<(Snapshot, Instant)>; 5],
    /// Snapshots replaced before they were taken.
    coalesced: u64,
    /// In [`Slots::ready`] (exactly when something is pending).
    queued: bool,
}

/// The slots between the threads, one set per directory, and the directories with something pending, in the order
/// the writer takes them.
struct Slots {
    dirs: Vec<DirSlots>,
    /// Directories with a pending snapshot, each once: the writer takes one file from the front and puts the
    /// directory back at the end if it has more, so directories are served in turn.
    ready: VecDeque<usize>,
    closed: bool,
}

impl Slots {
    fn new(dirs: usize) -> Slots {
        Slots {
            dirs: (0..dirs).map(|_| DirSlots::default()).collect(),
            ready: VecDeque::with_capacity(dirs),
            closed: false,
        }
    }

    /// Puts `snapshot` in directory `index`'s slot for its file, replacing one not yet taken.
    fn put(&mut self, index: usize, snapshot: Snapshot) {
        let dir = &mut self.dirs[index];
        let at = snapshot.slot();
        let since = match dir.pending[at].take() {
            Some((_, since)) => {
                dir.coalesced += 1;
                since
            }
            None => Instant::now(),
        };
        dir.pending[at] = Some((snapshot, since));
        if !dir.queued {
            dir.queued = true;
            self.ready.push_back(index);
        }
    }

    /// The next snapshot to write and its directory: the first pending file of the directory whose turn it is.
    fn take(&mut self) -> Option<(usize, Snapshot, Instant)> {
        while let Some(index) = self.ready.pop_front() {
            let dir = &mut self.dirs[index];
            let taken = dir.pending.iter_mut().find_map(Option::take);
            dir.queued = dir.pending.iter().any(Option::is_some);
            if dir.queued {
                self.ready.push_back(index);
            }
            if let Some((snapshot, since)) = taken {
                return Some((index, snapshot, since));
            }
        }
        None
    }
}

type Shared = Arc<(Mutex<Slots>, Condvar)>;

/// What the writer did for one directory, handed back by [`Writer::finish_many`] ([`Writer::finish`]: all its
/// directories together).
#[derive(Debug, Default)]
pub struct WriterReport {
    /// Files written (or removed).
    pub writes: u64,
    /// Snapshots replaced by a newer one before they were written.
    pub coalesced: u64,
    /// For each write: wall time from the oldest change it carries being handed over to the directory's fsync
    /// returning — how long a change took to become durable.
    pub durable_after: Vec<Duration>,
    /// Writes that failed (the old file stays whole), by file.
    pub errors: Vec<(PathBuf, io::Error)>,
}

impl WriterReport {
    /// The `q`-quantile (0 ≤ q ≤ 1) of [`WriterReport::durable_after`], nearest rank; zero without writes.
    pub fn durable_quantile(&self, q: f64) -> Duration {
        let mut v = self.durable_after.clone();
        v.sort_unstable();
        if v.is_empty() {
            return Duration::ZERO;
        }
        let rank = ((q.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v[rank - 1]
    }

    /// Adds `other` to this report: counts summed, durations and errors appended.
    fn merge(&mut self, other: WriterReport) {
        self.writes += other.writes;
        self.coalesced += other.coalesced;
        self.durable_after.extend(other.durable_after);
        self.errors.extend(other.errors);
    }
}

/// Hands snapshots for one data directory to the writer thread without waiting. Cloneable; every clone feeds the
/// same directory of the same writer.
#[derive(Clone)]
pub struct Submitter {
    shared: Shared,
    /// The directory, as an index into the writer's.
    index: usize,
}

/// The signing key and timestamp go to the data directory like every other state: queued for the writer thread,
/// never written by the simulation thread itself.
impl crate::signing::KeyStore for Submitter {
    fn save(&mut self, key: Option<&crate::signing::SigningKey>, timestamp: u64) -> io::Result<()> {
        self.submit(Snapshot::Signing(key.map(|k| *k.bytes()), timestamp));
        Ok(())
    }
}

impl Submitter {
    /// Puts `snapshot` in its file's slot, replacing one not yet written.
    pub fn submit(&self, snapshot: Snapshot) {
        let (lock, ready) = &*self.shared;
        lock.lock().unwrap_or_else(|p| p.into_inner()).put(self.index, snapshot);
        ready.notify_one();
    }
}

/// The writer thread.
pub struct Writer {
    shared: Shared,
    /// The directories served, in index order (to name them if the thread panicked).
    paths: Vec<PathBuf>,
    thread: JoinHandle<Vec<WriterReport>>,
}

impl Writer {
    /// Starts the writer for `dir`: [`Writer::spawn_many`] with that one directory.
    ///
    /// # Errors
    ///
    /// The thread cannot be started.
    pub fn spawn(dir: Arc<DataDir>) -> io::Result<Writer> {
        Writer::spawn_many(vec![dir])
    }

    /// Starts one writer thread for all of `dirs`; [`Writer::submitter_for`] `(i)` feeds `dirs[i]`. Each directory
    /// keeps its own slots; directories with something pending are written in turn.
    ///
    /// # Errors
    ///
    /// `dirs` is empty ([`io::ErrorKind::InvalidInput`]), or the thread cannot be started.
    pub fn spawn_many(dirs: Vec<Arc<DataDir>>) -> io::Result<Writer> {
        if dirs.is_empty() {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "a persistence writer needs a data directory"));
        }
        let paths = dirs.iter().map(|d| d.path().to_path_buf()).collect();
        let shared: Shared = Arc::new((Mutex::new(Slots::new(dirs.len())), Condvar::new()));
        let theirs = Arc::clone(&shared);
        let thread = std::thread::Builder::new().name("persist".into()).spawn(move || write_loop(&dirs, &theirs))?;
        Ok(Writer { shared, paths, thread })
    }

    /// A handle to hand snapshots over for the first (with [`Writer::spawn`], the only) directory.
    pub fn submitter(&self) -> Submitter {
        self.submitter_for(0)
    }

    /// A handle to hand snapshots over for directory `index` (its place in [`Writer::spawn_many`]'s `dirs`).
    ///
    /// # Panics
    ///
    /// `index` is not below the number of directories.
    pub fn submitter_for(&self, index: usize) -> Submitter {
        assert!(index < self.paths.len(), "no data directory {index}: the writer serves {}", self.paths.len());
        Submitter { shared: Arc::clone(&self.shared), index }
    }

    /// Writes what is pending in every directory, stops the thread and says what it did, all directories together
    /// (counts summed, durations and errors in directory order).
    pub fn finish(self) -> WriterReport {
        let mut all = WriterReport::default();
        for report in self.finish_many() {
            all.merge(report);
        }
        all
    }

    /// Writes what is pending in every directory, stops the thread and says what it did, one report per directory in
    /// index order.
    pub fn finish_many(self) -> Vec<WriterReport> {
        let coalesced: Vec<u64> = {
            let (lock, ready) = &*self.shared;
            let mut slots = lock.lock().unwrap_or_else(|p| p.into_inner());
            slots.closed = true;
            ready.notify_one();
            slots.dirs.iter().map(|d| d.coalesced).collect()
        };
        let mut reports = self.thread.join().unwrap_or_else(|_| {
            let panicked = |path: &PathBuf| WriterReport {
                errors: vec![(path.clone(), io::Error::other("the persistence thread panicked"))],
                ..WriterReport::default()
            };
            self.paths.iter().map(panicked).collect()
        });
        for (report, coalesced) in reports.iter_mut().zip(coalesced) {
            report.coalesced = coalesced;
        }
        reports
    }
}

fn write_loop(dirs: &[Arc<DataDir>], shared: &Shared) -> Vec<WriterReport> {
    let (lock, ready) = &**shared;
    let mut reports: Vec<WriterReport> = dirs.iter().map(|_| WriterReport::default()).collect();
    loop {
        let next = {
            let mut slots = lock.lock().unwrap_or_else(|p| p.into_inner());
            loop {
                if let Some(s) = slots.take() {
                    break Some(s);
                }
                if slots.closed {
                    break None;
                }
                slots = ready.wait(slots).unwrap_or_else(|p| p.into_inner());
            }
        };
        let Some((index, snapshot, since)) = next else {
            return reports;
        };
        write_one(&dirs[index], &snapshot, since, &mut reports[index]);
    }
}

/// Writes `snapshot` to `dir` (the mutex not held) and notes it in `report`.
fn write_one(dir: &DataDir, snapshot: &Snapshot, since: Instant, report: &mut WriterReport) {
    let kind = snapshot.kind();
    let result = match snapshot {
        Snapshot::Params(p) => dir.write(kind, &state::encode_params(p.iter().map(|(n, v)| (n.as_str(), *v)))),
        Snapshot::Mission(items) | Snapshot::Fence(items) | Snapshot::Rally(items) => {
            dir.write(kind, &state::encode_items(items))
        }
        Snapshot::Signing(key, timestamp) => dir.save_signing(key.as_ref(), *timestamp),
    };
    match result {
        Ok(()) => {
            report.writes += 1;
            report.durable_after.push(since.elapsed());
        }
        Err(e) => {
            tracing::error!("{}: not saved: {e}; the previous file stays in place", dir.file(kind).display());
            report.errors.push((dir.file(kind), e));
        }
    }
}

/// The simulation thread's side: compares the vehicle's [`Generations`] with the last handed over (four integer
/// comparisons a tick) and hands over the state that changed.
pub struct Tracker {
    submitter: Submitter,
    defaults: ParamStore,
    last: Generations,
}

impl Tracker {
    /// Tracks changes after the vehicle's present state, against parameter `defaults` (the store as the vehicle was
    /// built, before anything stored was applied).
    pub fn new(submitter: Submitter, defaults: ParamStore, vehicle: &Vehicle) -> Tracker {
        Tracker { submitter, defaults, last: vehicle.generations() }
    }

    /// Hands over what changed since the last call.
    pub fn observe(&mut self, vehicle: &Vehicle) {
        let now = vehicle.generations();
        if now == self.last {
            return;
        }
        if now.params != self.last.params {
            let p = non_default(vehicle.params(), &self.defaults);
            self.submitter.submit(Snapshot::Params(p.into_iter().map(|(n, v)| (n.to_string(), v)).collect()));
        }
        if now.mission != self.last.mission {
            self.submitter.submit(Snapshot::Mission(vehicle.mission().items.clone()));
        }
        if now.fence != self.last.fence {
            self.submitter.submit(Snapshot::Fence(vehicle.fence().items().to_vec()));
        }
        if now.rally != self.last.rally {
            self.submitter.submit(Snapshot::Rally(vehicle.rally().items().to_vec()));
        }
        self.last = now;
    }
}

/// The simulation thread's start: remembers the parameter defaults, applies what the data directory held (checked
/// already by [`super::open_for_daemon`], so a refusal here is only logged), and tracks changes from there.
pub fn restore(vehicle: &mut Vehicle, data: &super::Persisted, submitter: Submitter) -> Tracker {
    let defaults = vehicle.params().clone();
    match super::apply::apply(vehicle, &data.stored) {
        Ok(()) => {
            let s = &data.stored;
            let n = |items: &Option<Vec<MissionItem>>| items.as_ref().map_or(0, Vec::len);
            tracing::info!(
                "data directory {}: {} parameters, {} mission items, {} fence items, {} rally points restored",
                data.dir.path().display(),
                s.params.as_ref().map_or(0, Vec::len),
                n(&s.mission),
                n(&s.fence),
                n(&s.rally)
            );
        }
        Err((kind, why)) => tracing::error!("{}: not applied: {why}", data.dir.file(kind).display()),
    }
    Tracker { submitter, defaults, last: vehicle.generations() }
}

/// Logs what the writer did and how soon a change was durable.
pub fn log_report(r: &WriterReport) {
    let ms = |q| r.durable_quantile(q).as_secs_f64() * 1e3;
    tracing::info!(
        "data directory: {} files written ({} changes folded into a later write), {} failed; durable after the \
         change: median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        r.writes,
        r.coalesced,
        r.errors.len(),
        ms(0.5),
        ms(0.99),
        ms(1.0)
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::persist::format::AirframeId;

    #[test]
    fn a_burst_ends_with_the_last_state_on_disk() {
        let tmp = tempfile::tempdir().unwrap();
        let id = AirframeId { name: "x500".into(), sha256: crate::persist::format::sha256_hex(b"x") };
        let dir = Arc::new(DataDir::open(tmp.path(), id).unwrap());
        let writer = Writer::spawn(Arc::clone(&dir)).unwrap();
        let s = writer.submitter();
        for i in 0..200 {
            s.submit(Snapshot::Params(vec![("MPC_XY_VEL_MAX".into(), i as f32)]));
        }
        s.submit(Snapshot::Signing(Some([1; 32]), 9));
        let report = writer.finish();
        assert!(report.errors.is_empty(), "{:?}", report.errors);
        // Every snapshot was either written or replaced by a newer one.
        assert_eq!(report.writes + report.coalesced, 201);
        assert_eq!(dir.load().unwrap().params, Some(vec![("MPC_XY_VEL_MAX".to_string(), 199.0)]));
        assert_eq!(dir.load_signing().unwrap(), Some(([1; 32], 9)));
        assert_eq!(report.durable_after.len() as u64, report.writes);
    }

    fn data_dir(path: &std::path::Path) -> Arc<DataDir> {
        let id = AirframeId { name: "x500".into(), sha256: crate::persist::format::sha256_hex(b"x") };
        Arc::new(DataDir::open(path, id).unwrap())
    }

    fn waypoint(lat: f64) -> MissionItem {
        MissionItem {
            command: crate::mission::cmd::NAV_WAYPOINT,
            frame: crate::mission::frame::GLOBAL_RELATIVE_ALT_INT,
            params: [0.0, 2.0, 0.0, 0.0],
            x: lat,
            y: 8.5,
            z: 10.0,
            autocontinue: true,
        }
    }

    #[test]
    fn one_thread_serves_two_directories_each_with_only_its_own_files() {
        let (tmp_a, tmp_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let (a, b) = (data_dir(tmp_a.path()), data_dir(tmp_b.path()));
        let writer = Writer::spawn_many(vec![Arc::clone(&a), Arc::clone(&b)]).unwrap();
        let (to_a, to_b) = (writer.submitter_for(0), writer.submitter_for(1));
        // A burst on `a` interleaved with a few changes to `b`.
        for i in 0..200 {
            to_a.submit(Snapshot::Params(vec![("MPC_XY_VEL_MAX".into(), i as f32)]));
            if i % 50 == 0 {
                to_b.submit(Snapshot::Params(vec![("MPC_Z_VEL_MAX_UP".into(), 1000.0 + i as f32)]));
            }
        }
        to_a.submit(Snapshot::Mission(vec![waypoint(47.0)]));
        to_b.submit(Snapshot::Mission(vec![waypoint(46.0), waypoint(46.1)]));
        to_b.submit(Snapshot::Mission(vec![waypoint(46.2)]));
        to_b.submit(Snapshot::Signing(Some([2; 32]), 7));
        let reports = writer.finish_many();
        assert_eq!(reports.len(), 2);
        for (r, submitted) in reports.iter().zip([201, 7]) {
            assert!(r.errors.is_empty(), "{:?}", r.errors);
            // Every snapshot was either written or replaced by a newer one of the same directory.
            assert_eq!(r.writes + r.coalesced, submitted);
            assert_eq!(r.durable_after.len() as u64, r.writes);
        }

        let stored_a = a.load().unwrap();
        assert_eq!(stored_a.params, Some(vec![("MPC_XY_VEL_MAX".to_string(), 199.0)]));
        assert_eq!(stored_a.mission, Some(vec![waypoint(47.0)]));
        assert_eq!((stored_a.fence, stored_a.rally), (None, None));
        assert_eq!(a.load_signing().unwrap(), None);

        let stored_b = b.load().unwrap();
        assert_eq!(stored_b.params, Some(vec![("MPC_Z_VEL_MAX_UP".to_string(), 1150.0)]));
        assert_eq!(stored_b.mission, Some(vec![waypoint(46.2)]));
        assert_eq!((stored_b.fence, stored_b.rally), (None, None));
        assert_eq!(b.load_signing().unwrap(), Some(([2; 32], 7)));
    }

    #[test]
    fn finish_merges_the_directories_reports() {
        let (tmp_a, tmp_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let (a, b) = (data_dir(tmp_a.path()), data_dir(tmp_b.path()));
        let writer = Writer::spawn_many(vec![Arc::clone(&a), Arc::clone(&b)]).unwrap();
        for i in 0..50 {
            writer.submitter_for(i % 2).submit(Snapshot::Rally(vec![waypoint(40.0 + i as f64)]));
        }
        // `submitter` is directory 0's.
        writer.submitter().submit(Snapshot::Fence(vec![waypoint(1.0)]));
        let r = writer.finish();
        assert!(r.errors.is_empty(), "{:?}", r.errors);
        assert_eq!(r.writes + r.coalesced, 51);
        assert_eq!(r.durable_after.len() as u64, r.writes);
        assert_eq!(a.load().unwrap().rally, Some(vec![waypoint(88.0)]));
        assert_eq!(a.load().unwrap().fence, Some(vec![waypoint(1.0)]));
        assert_eq!(b.load().unwrap().rally, Some(vec![waypoint(89.0)]));
        assert_eq!(b.load().unwrap().fence, None);
    }

    #[test]
    fn directories_with_pending_files_are_taken_in_turn() {
        let mut slots = Slots::new(3);
        slots.put(0, Snapshot::Params(vec![]));
        slots.put(0, Snapshot::Mission(vec![]));
        slots.put(0, Snapshot::Fence(vec![]));
        slots.put(1, Snapshot::Params(vec![("A".into(), 1.0)]));
        slots.put(2, Snapshot::Rally(vec![]));
        slots.put(0, Snapshot::Params(vec![("B".into(), 2.0)]));
        let mut order = Vec::new();
        while let Some((index, snapshot, _)) = slots.take() {
            order.push((index, snapshot.kind()));
            if order.len() == 2 {
                // Directory 1 gets a new change after its turn: it queues behind the others.
                slots.put(1, Snapshot::Signing(None, 3));
            }
        }
        use FileKind::{Fence, Mission, Params, Rally, Signing};
        assert_eq!(order, [(0, Params), (1, Params), (2, Rally), (0, Mission), (1, Signing), (0, Fence)]);
        assert_eq!([slots.dirs[0].coalesced, slots.dirs[1].coalesced, slots.dirs[2].coalesced], [1, 0, 0]);
        assert!(slots.ready.is_empty() && slots.dirs.iter().all(|d| !d.queued));
    }

    #[test]
    fn a_writer_needs_a_directory_and_a_submitter_one_it_serves() {
        let err = Writer::spawn_many(Vec::new()).err().unwrap();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        let tmp = tempfile::tempdir().unwrap();
        let writer = Writer::spawn(data_dir(tmp.path())).unwrap();
        let beyond = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| writer.submitter_for(1)));
        assert!(beyond.is_err());
        assert_eq!(writer.finish_many().len(), 1);
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let r =
            WriterReport { durable_after: (1..=100).map(Duration::from_millis).collect(), ..WriterReport::default() };
        assert_eq!(r.durable_quantile(0.5), Duration::from_millis(50));
        assert_eq!(r.durable_quantile(0.99), Duration::from_millis(99));
        assert_eq!(r.durable_quantile(1.0), Duration::from_millis(100));
        assert_eq!(WriterReport::default().durable_quantile(0.5), Duration::ZERO);
    }
}
