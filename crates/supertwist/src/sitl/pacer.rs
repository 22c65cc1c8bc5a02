//! The pacer: simulated time against the wall clock × speed, on absolute deadlines, with the lateness statistics.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::Speed;

/// Lateness (wall time) above which the simulation counts as behind and says so, at most once per second.
pub const BEHIND_WARN: Duration = Duration::from_millis(20);
/// Lateness (wall time) beyond which the pacer stops catching up: the deadlines start again from now, so that a
/// machine that cannot keep up slows simulated time for every vehicle together instead of running the debt off in
/// a burst once it can.
pub const MAX_DEBT: Duration = Duration::from_millis(500);
/// A sleep shorter than this is skipped: the thread runs the tick a little early rather than pay a wake-up.
const MIN_SLEEP: Duration = Duration::from_micros(20);

/// Paces control ticks: tick `k` starts no earlier than `base + (k − k_base) × control_dt / speed`. A tick that
/// wakes late does not change simulated time, which is always `k × control_dt`, so a slow tick is caught up by
/// running the next ones back to back; once a tick is more than [`MAX_DEBT`] late, the base moves to it and the
/// debt is forgiven (simulated time has run slower than asked). `--speed max` runs unpaced. Every node of a run
/// shares one pacer, so they stay in lockstep.
pub struct Pacer {
    start: Instant,
    /// The deadlines' origin: tick `base_k` is due at `base`.
    base: Instant,
    base_k: u64,
    /// Times the debt was forgiven.
    rebased: u64,
    /// Wall nanoseconds per tick; `None` unpaced.
    period_ns: Option<f64>,
    speed: Speed,
    max_late: Duration,
    late_ticks: u64,
    last_warn: Option<Instant>,
}

impl Pacer {
    /// A pacer starting now, for ticks of `control_dt` simulated seconds at `speed`.
    pub fn new(control_dt: f64, speed: Speed) -> Pacer {
        let period_ns = match speed {
            Speed::Factor(s) => Some(control_dt / s * 1e9),
            Speed::Max => None,
        };
        let start = Instant::now();
        Pacer {
            start,
            base: start,
            base_k: 0,
            rebased: 0,
            period_ns,
            speed,
            max_late: Duration::ZERO,
            late_ticks: 0,
            last_warn: None,
        }
    }

    /// Waits for tick `k`'s deadline (or until `stop`; the thread is unparked then), counting its lateness and
    /// saying, at most once a second, that the machine cannot keep up; `sim_t` is the tick's simulated time.
    pub fn wait(&mut self, k: u64, sim_t: f64, stop: &AtomicBool) {
        let Some(p) = self.period_ns else { return };
        // Absolute deadline: base + (k − base_k) × period, never "last wake-up + period".
        let deadline = self.base + Duration::from_nanos((k.saturating_sub(self.base_k) as f64 * p) as u64);
        let late = wait_until(deadline, stop);
        if late > MAX_DEBT {
            self.base = deadline + late;
            self.base_k = k;
            self.rebased += 1;
        }
        self.max_late = self.max_late.max(late);
        if late > BEHIND_WARN {
            self.late_ticks += 1;
            if self.last_warn.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                tracing::warn!(
                    "simulation behind the wall clock by {:.1} ms at {} (simulated t = {sim_t:.3} s): the machine \
                     cannot keep up; catching up",
                    late.as_secs_f64() * 1e3,
                    self.speed,
                );
                self.last_warn = Some(Instant::now());
            }
        }
    }

    /// Wall time since the start (µs).
    pub fn wall_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// Wall time since the start (s).
    pub fn wall_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The largest lateness of a tick against its deadline so far (0 unpaced).
    pub fn max_late(&self) -> Duration {
        self.max_late
    }

    /// Ticks that started more than [`BEHIND_WARN`] late.
    pub fn late_ticks(&self) -> u64 {
        self.late_ticks
    }

    /// Times the pacer gave up catching up (a tick more than [`MAX_DEBT`] late).
    pub fn rebased(&self) -> u64 {
        self.rebased
    }
}

/// Sleeps until `deadline` or until told to stop (the thread is unparked then). Returns how late it woke.
fn wait_until(deadline: Instant, stop: &AtomicBool) -> Duration {
    loop {
        let now = Instant::now();
        if now >= deadline {
            return now - deadline;
        }
        let left = deadline - now;
        if left < MIN_SLEEP || stop.load(Ordering::Relaxed) {
            return Duration::ZERO;
        }
        std::thread::park_timeout(left);
    }
}
