//! SETUP_SIGNING (message 256) and the simulation thread's part of signing: the rules for a new key, the
//! STATUSTEXTs that say what happened, and the [`KeyStore`] hook that persists the key and our timestamp.
//!
//! The rules (the developer guide's "Message signing": setup, and PX4's `MavlinkSignControl::check_for_signing`):
//! a SETUP_SIGNING is for us only when its `target_system` is our system id (a broadcast does not change a key);
//! it is honoured while no key is set, from anyone, or, once a key is set, only when signed with that key; never
//! while armed; an all-zero key with a zero timestamp removes the key, an all-zero key with any other timestamp is
//! refused (PX4 would take it for a key, which everyone knows). PX4 sends no acknowledgement for SETUP_SIGNING;
//! here a STATUSTEXT says what happened, to every link.

use std::sync::{Arc, Mutex};

use mavlink::dialects::common::{MavMessage, MavSeverity, SETUP_SIGNING_DATA};

use super::SigningKey;
use super::state::{SharedSigning, SigningCounters};
use crate::protocol::LinkId;

/// The shortest gap between two rejection summaries, and between two SETUP_SIGNING refusals said (µs, wall).
pub const REPORT_GAP_US: u64 = 1_000_000;
/// How often [`SimSigning::tick`] looks for rejections to report and a timestamp to save (µs, wall): a summary comes
/// at most this much after the rejection it reports.
pub const LOOK_PERIOD_US: u64 = 50_000;
/// How often the timestamp is saved while a key is set (µs, wall).
pub const SAVE_PERIOD_US: u64 = 10_000_000;

/// Where the key and our timestamp are kept across restarts (the data directory). Called by the simulation thread
/// when the key changes, every [`SAVE_PERIOD_US`] while a key is set, and at shutdown.
pub trait KeyStore: Send {
    /// Saves the key (none: removed) and our signing timestamp (10 µs units since 2015-01-01).
    ///
    /// # Errors
    ///
    /// The store could not write; the daemon logs it and goes on.
    fn save(&mut self, key: Option<&SigningKey>, timestamp: u64) -> std::io::Result<()>;
}

/// A [`KeyStore`] as the daemon's configuration holds it (shared so that the configuration stays `Clone`).
pub type StoreHandle = Arc<Mutex<Box<dyn KeyStore>>>;

/// Wraps a store for `supertwist::sitl::VehicleSpec`.
pub fn store_handle(store: Box<dyn KeyStore>) -> StoreHandle {
    Arc::new(Mutex::new(store))
}

/// What the daemon starts signing with: a key (`--signing-key`, or the data directory's), the timestamp persisted
/// with it, and where to save them.
#[derive(Clone, Default)]
pub struct SigningSetup {
    /// The key at start (none: every frame accepted until a SETUP_SIGNING sets one).
    pub key: Option<SigningKey>,
    /// The last timestamp saved (10 µs units since 2015-01-01; 0: none): ours starts past it.
    pub timestamp: u64,
    /// Where the key and timestamp are saved (none: nowhere).
    pub store: Option<StoreHandle>,
}

impl std::fmt::Debug for SigningSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningSetup")
            .field("key", &self.key)
            .field("timestamp", &self.timestamp)
            .field("store", &self.store.as_ref().map(|_| "KeyStore"))
            .finish()
    }
}

/// What a SETUP_SIGNING did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupOutcome {
    /// Addressed to another system: ignored, nothing said.
    NotForUs,
    /// A key was set, with its initial timestamp.
    KeySet(SigningKey, u64),
    /// The key was removed (or there was none).
    KeyRemoved,
    /// Refused, and why.
    Refused(&'static str),
}

/// Decides on a SETUP_SIGNING: `has_key` whether a key is set now, `signed` whether the frame carried a valid
/// signature with it, `armed` the vehicle's state.
pub fn decide(d: &SETUP_SIGNING_DATA, system_id: u8, has_key: bool, signed: bool, armed: bool) -> SetupOutcome {
    if d.target_system != system_id {
        return SetupOutcome::NotForUs;
    }
    if has_key && !signed {
        return SetupOutcome::Refused("not signed with the current key");
    }
    if armed {
        return SetupOutcome::Refused("vehicle armed");
    }
    let key = SigningKey(d.secret_key);
    match (key.is_zero(), d.initial_timestamp) {
        (true, 0) => SetupOutcome::KeyRemoved,
        (true, _) => SetupOutcome::Refused("an all-zero key is no key"),
        (false, ts) => SetupOutcome::KeySet(key, ts),
    }
}

/// The simulation thread's signing: SETUP_SIGNING, the rejection summaries, and the saves.
pub struct SimSigning {
    shared: SharedSigning,
    store: Option<StoreHandle>,
    links: usize,
    /// Wall time (µs, the simulation thread's monotonic clock) of the last save, the last summary and the last
    /// refusal said.
    last_save_us: u64,
    last_report_us: Option<u64>,
    /// The last SETUP_SIGNING refusal said, and when (µs, wall).
    last_refusal: Option<(String, u64)>,
    /// The counters as of the last summary.
    reported: SigningCounters,
    /// Wall time (µs) before which [`SimSigning::tick`] does not look at the shared state again.
    next_look_us: u64,
}

impl SimSigning {
    /// The simulation thread's side of `shared`, talking on `links` links, saving to `store`.
    pub fn new(shared: SharedSigning, store: Option<StoreHandle>, links: usize) -> Self {
        SimSigning {
            shared,
            store,
            links,
            last_save_us: 0,
            last_report_us: None,
            last_refusal: None,
            reported: SigningCounters::default(),
            next_look_us: 0,
        }
    }

    /// Handles a SETUP_SIGNING that arrived `signed` (with the current key) or not, at signing time `now` and wall
    /// time `wall_us`; what happened goes out as STATUSTEXT on every link.
    #[allow(clippy::too_many_arguments)]
    pub fn handle_setup(
        &mut self,
        d: &SETUP_SIGNING_DATA,
        system_id: u8,
        signed: bool,
        armed: bool,
        now: u64,
        wall_us: u64,
        out: &mut Vec<(LinkId, MavMessage)>,
    ) -> SetupOutcome {
        let mut s = self.shared.lock().unwrap_or_else(|p| p.into_inner());
        let outcome = decide(d, system_id, s.key().is_some(), signed, armed);
        let (severity, text) = match outcome {
            SetupOutcome::NotForUs => return outcome,
            SetupOutcome::KeySet(key, ts) => {
                s.set_key(Some(key), ts, now);
                s.count_setup(true);
                (MavSeverity::MAV_SEVERITY_NOTICE, "Signing: key set, signing every frame".to_string())
            }
            SetupOutcome::KeyRemoved => {
                s.set_key(None, 0, now);
                s.count_setup(true);
                (MavSeverity::MAV_SEVERITY_NOTICE, "Signing: key removed, accepting unsigned frames".to_string())
            }
            SetupOutcome::Refused(why) => {
                s.count_setup(false);
                let text = format!("Signing: SETUP_SIGNING refused: {why}");
                // The same refusal is said at most once a second; another reason is said at once.
                if self
                    .last_refusal
                    .as_ref()
                    .is_some_and(|(said, t)| *said == text && wall_us.saturating_sub(*t) < REPORT_GAP_US)
                {
                    return outcome;
                }
                self.last_refusal = Some((text.clone(), wall_us));
                (MavSeverity::MAV_SEVERITY_WARNING, text)
            }
        };
        let (key, ts) = (s.key().copied(), s.timestamp());
        drop(s);
        tracing::info!("{text}");
        if !matches!(outcome, SetupOutcome::Refused(_)) {
            self.save(key.as_ref(), ts, wall_us);
        }
        self.say(severity, &text, out);
        outcome
    }

    /// Once per control tick: a summary of what was rejected since the last one (at most one a second), and a save
    /// of our timestamp every [`SAVE_PERIOD_US`] while a key is set.
    pub fn tick(&mut self, wall_us: u64, out: &mut Vec<(LinkId, MavMessage)>) {
        // The shared state is looked at [`LOOK_PERIOD_US`] apart, not every tick: its lock is the links' too, and a
        // swarm of hundreds would take it hundreds of thousands of times a second for a summary due once a second.
        if wall_us < self.next_look_us {
            return;
        }
        self.next_look_us = wall_us.saturating_add(LOOK_PERIOD_US);
        if self.last_report_us.is_some_and(|t| wall_us.saturating_sub(t) < REPORT_GAP_US)
            && wall_us.saturating_sub(self.last_save_us) < SAVE_PERIOD_US
        {
            return;
        }
        let s = self.shared.lock().unwrap_or_else(|p| p.into_inner());
        let (counters, key, ts) = (s.counters(), s.key().copied(), s.timestamp());
        drop(s);
        if self.last_report_us.is_none_or(|t| wall_us.saturating_sub(t) >= REPORT_GAP_US) {
            let since = counters.rejected_since(&self.reported);
            if !since.is_empty() {
                let total: u64 = since.iter().map(|(n, _)| n).sum();
                let parts: Vec<String> = since.iter().map(|(n, why)| format!("{n} {why}")).collect();
                let text = format!("Signing: rejected {total}: {}", parts.join(", "));
                tracing::warn!("{text}");
                self.say(MavSeverity::MAV_SEVERITY_WARNING, &text, out);
                self.reported = counters;
                self.last_report_us = Some(wall_us);
            }
        }
        if key.is_some() && wall_us.saturating_sub(self.last_save_us) >= SAVE_PERIOD_US {
            self.save(key.as_ref(), ts, wall_us);
        }
    }

    /// At shutdown: saves the key and our timestamp one last time, and returns the counters.
    pub fn finish(&mut self, wall_us: u64) -> SigningCounters {
        let s = self.shared.lock().unwrap_or_else(|p| p.into_inner());
        let (counters, key, ts) = (s.counters(), s.key().copied(), s.timestamp());
        drop(s);
        self.save(key.as_ref(), ts, wall_us);
        counters
    }

    fn save(&mut self, key: Option<&SigningKey>, timestamp: u64, wall_us: u64) {
        self.last_save_us = wall_us;
        if let Some(store) = &self.store
            && let Err(e) = store.lock().unwrap_or_else(|p| p.into_inner()).save(key, timestamp)
        {
            tracing::error!("cannot save the signing key and timestamp: {e}");
        }
    }

    fn say(&self, severity: MavSeverity, text: &str, out: &mut Vec<(LinkId, MavMessage)>) {
        for link in 0..self.links {
            crate::protocol::statustext(link, severity, text, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::state::SigningState;
    use super::*;

    const SYS: u8 = 1;
    const NOW: u64 = 1_000_000_000;

    /// One save: the key and the timestamp.
    type Saved = (Option<SigningKey>, u64);

    /// Remembers every save.
    #[derive(Clone, Default)]
    struct Memory(Arc<Mutex<Vec<Saved>>>);

    impl KeyStore for Memory {
        fn save(&mut self, key: Option<&SigningKey>, timestamp: u64) -> std::io::Result<()> {
            self.0.lock().unwrap().push((key.copied(), timestamp));
            Ok(())
        }
    }

    fn setup(key: [u8; 32], ts: u64, target: u8) -> SETUP_SIGNING_DATA {
        SETUP_SIGNING_DATA { initial_timestamp: ts, target_system: target, target_component: 0, secret_key: key }
    }

    fn texts(out: &[(LinkId, MavMessage)]) -> Vec<(LinkId, String)> {
        out.iter()
            .filter_map(|(l, m)| match m {
                MavMessage::STATUSTEXT(d) => Some((*l, d.text.to_str().unwrap_or("").to_string())),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_rules() {
        let k = [3u8; 32];
        assert_eq!(decide(&setup(k, 5, SYS), SYS, false, false, false), SetupOutcome::KeySet(SigningKey(k), 5));
        assert_eq!(decide(&setup(k, 5, 2), SYS, false, false, false), SetupOutcome::NotForUs);
        assert_eq!(decide(&setup(k, 5, 0), SYS, false, false, false), SetupOutcome::NotForUs);
        assert!(matches!(decide(&setup(k, 5, SYS), SYS, true, false, false), SetupOutcome::Refused(_)));
        assert_eq!(decide(&setup(k, 5, SYS), SYS, true, true, false), SetupOutcome::KeySet(SigningKey(k), 5));
        assert_eq!(decide(&setup(k, 5, SYS), SYS, false, false, true), SetupOutcome::Refused("vehicle armed"));
        assert_eq!(decide(&setup(k, 5, SYS), SYS, true, true, true), SetupOutcome::Refused("vehicle armed"));
        assert_eq!(decide(&setup([0; 32], 0, SYS), SYS, true, true, false), SetupOutcome::KeyRemoved);
        assert!(matches!(decide(&setup([0; 32], 0, SYS), SYS, true, false, false), SetupOutcome::Refused(_)));
        assert!(matches!(decide(&setup([0; 32], 9, SYS), SYS, false, false, false), SetupOutcome::Refused(_)));
    }

    #[test]
    fn a_key_set_is_used_saved_and_said_on_every_link() {
        let shared = SigningState::shared(None, 0, NOW);
        let mem = Memory::default();
        let mut sim = SimSigning::new(shared.clone(), Some(store_handle(Box::new(mem.clone()))), 2);
        let mut out = Vec::new();
        let k = [3u8; 32];
        let r = sim.handle_setup(&setup(k, NOW + 50, SYS), SYS, false, false, NOW, 0, &mut out);
        assert_eq!(r, SetupOutcome::KeySet(SigningKey(k), NOW + 50));
        assert_eq!(shared.lock().unwrap().key(), Some(&SigningKey(k)));
        assert_eq!(shared.lock().unwrap().timestamp(), NOW + 50);
        assert_eq!(*mem.0.lock().unwrap(), vec![(Some(SigningKey(k)), NOW + 50)]);
        let t = texts(&out);
        assert_eq!(t.len(), 2);
        assert_eq!((t[0].0, t[1].0), (0, 1));
        assert!(t[0].1.contains("key set"), "{t:?}");

        // Now an unsigned one is refused, counted and said; the key stays.
        out.clear();
        let r = sim.handle_setup(&setup([4; 32], 0, SYS), SYS, false, false, NOW, 10, &mut out);
        assert!(matches!(r, SetupOutcome::Refused(_)));
        assert_eq!(shared.lock().unwrap().key(), Some(&SigningKey(k)));
        assert_eq!(shared.lock().unwrap().counters().setup_refused, 1);
        assert!(texts(&out)[0].1.contains("refused"), "{:?}", texts(&out));
        // A second refusal within a second is counted, not said.
        out.clear();
        sim.handle_setup(&setup([4; 32], 0, SYS), SYS, false, false, NOW, 500_000, &mut out);
        assert!(out.is_empty());
        assert_eq!(shared.lock().unwrap().counters().setup_refused, 2);
        // Another reason within that second is said at once.
        let r = sim.handle_setup(&setup([4; 32], 0, SYS), SYS, true, true, NOW, 550_000, &mut out);
        assert!(matches!(r, SetupOutcome::Refused(_)));
        assert!(texts(&out)[0].1.contains("armed"), "{:?}", texts(&out));
        out.clear();
        // A signed removal takes the key away, and is saved.
        let r = sim.handle_setup(&setup([0; 32], 0, SYS), SYS, true, false, NOW, 600_000, &mut out);
        assert_eq!(r, SetupOutcome::KeyRemoved);
        assert_eq!(shared.lock().unwrap().key(), None);
        assert_eq!(mem.0.lock().unwrap().last().unwrap().0, None);
    }

    #[test]
    fn rejections_are_summarised_at_most_once_a_second() {
        let key = SigningKey([5; 32]);
        let shared = SigningState::shared(Some(key), 0, NOW);
        let mut sim = SimSigning::new(shared.clone(), None, 1);
        let mut out = Vec::new();
        let mut unsigned = Vec::new();
        mavlink::write_v2_msg(&mut unsigned, mavlink::MavHeader::default(), &super::super::tests::heartbeat()).unwrap();
        let reject = |n: usize| {
            for _ in 0..n {
                let _ = shared.lock().unwrap().check(&unsigned, 76, NOW);
            }
        };
        sim.tick(0, &mut out);
        assert!(out.is_empty(), "nothing rejected, nothing said");
        reject(3);
        // The shared state is looked at LOOK_PERIOD_US apart: the next tick does not see the rejections yet.
        sim.tick(1_000, &mut out);
        assert!(out.is_empty());
        let look = LOOK_PERIOD_US;
        sim.tick(look, &mut out);
        assert_eq!(texts(&out), vec![(0, "Signing: rejected 3: 3 unsigned".to_string())]);
        out.clear();
        reject(2);
        // Every tick for the next second: nothing more is said.
        for t in (look + 1_000..look + 1_000_000).step_by(1_000) {
            sim.tick(t, &mut out);
        }
        assert!(out.is_empty());
        sim.tick(look + 1_000_000, &mut out);
        assert_eq!(texts(&out), vec![(0, "Signing: rejected 2: 2 unsigned".to_string())]);
        out.clear();
        sim.tick(5_000_000, &mut out);
        assert!(out.is_empty(), "nothing new");
    }

    #[test]
    fn the_timestamp_is_saved_every_10_s_with_a_key_and_at_the_end() {
        let shared = SigningState::shared(Some(SigningKey([5; 32])), 0, NOW);
        let mem = Memory::default();
        let mut sim = SimSigning::new(shared.clone(), Some(store_handle(Box::new(mem.clone()))), 1);
        let mut out = Vec::new();
        for t in (0..=25_000_000u64).step_by(1_000) {
            sim.tick(t, &mut out);
        }
        assert_eq!(mem.0.lock().unwrap().len(), 2, "at 10 s and 20 s");
        shared.lock().unwrap().next_outgoing(NOW + 7);
        sim.finish(25_000_001);
        assert_eq!(mem.0.lock().unwrap().last().copied(), Some((Some(SigningKey([5; 32])), NOW + 7)));
        // Without a key nothing is saved on the way.
        let mem = Memory::default();
        let mut sim = SimSigning::new(SigningState::shared(None, 0, NOW), Some(store_handle(Box::new(mem.clone()))), 1);
        for t in (0..=25_000_000u64).step_by(1_000) {
            sim.tick(t, &mut out);
        }
        assert!(mem.0.lock().unwrap().is_empty());
    }
}
