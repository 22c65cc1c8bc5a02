//! What a link counts, in one type: [`LinkStats`] holds the counts (a snapshot of a link, or what the decoder found
//! in one datagram), [`LinkCounters`] the same counts as atomics, updated by the link's reader and sender while the
//! daemon runs and readable at any time.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};

/// A link's counts, each an `N`: `u64` in a snapshot ([`LinkStats`], the default), [`AtomicU64`] in the live
/// counters ([`LinkCounters`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkStats<N = u64> {
    /// Datagrams received.
    pub datagrams_in: N,
    /// Messages decoded (the link hands them to the protocol unless signing refuses them or the queue is full).
    pub messages_in: N,
    /// Runs of bytes that did not start a frame at all (no start marker, or unsupported flags).
    pub garbage: N,
    /// Frames cut short by the end of their datagram.
    pub truncated: N,
    /// Complete frames of a known message whose checksum did not match.
    pub bad_crc: N,
    /// Frames of a message id this dialect does not know.
    pub unknown_id: N,
    /// Frames with a valid checksum whose payload does not decode (e.g. an enum value out of range).
    pub undecodable: N,
    /// Bytes dropped for any of the reasons above.
    pub bytes_dropped: N,
    /// Datagrams from which no message could be taken.
    pub datagrams_without_message: N,
    /// Messages decoded but dropped because the simulation's inbound queue was full.
    pub inbound_dropped: N,
    /// Messages on a link shared by several vehicles whose `target_system` names none of them.
    pub not_routed: N,
    /// Datagrams dropped unread: their source had used up its rate ([`super::fairness::PEER_LIMIT`]).
    pub rate_limited: N,
    /// Peers removed from the full peer table to make room for a newcomer ([`super::fairness::Heard::Evicted`]).
    pub peers_evicted: N,
    /// Valid frames from a newcomer the full peer table had no room for ([`super::fairness::Heard::Refused`]).
    pub peers_refused: N,
    /// Messages encoded and sent (each to every current peer).
    pub messages_out: N,
    /// Datagrams sent (messages × peers).
    pub datagrams_out: N,
    /// Messages not sent because the link had no peer yet.
    pub unsent_no_peer: N,
    /// Datagrams the operating system refused to send.
    pub send_errors: N,
    /// Peers answered at the last send.
    pub peers: N,
}

/// Live counters of one link, readable while the daemon runs.
pub type LinkCounters = LinkStats<AtomicU64>;

impl<N> LinkStats<N> {
    /// Every count, in the order of the fields.
    fn each(&self) -> [&N; 19] {
        [
            &self.datagrams_in,
            &self.messages_in,
            &self.garbage,
            &self.truncated,
            &self.bad_crc,
            &self.unknown_id,
            &self.undecodable,
            &self.bytes_dropped,
            &self.datagrams_without_message,
            &self.inbound_dropped,
            &self.not_routed,
            &self.rate_limited,
            &self.peers_evicted,
            &self.peers_refused,
            &self.messages_out,
            &self.datagrams_out,
            &self.unsent_no_peer,
            &self.send_errors,
            &self.peers,
        ]
    }
}

impl LinkCounters {
    /// A snapshot.
    pub fn snapshot(&self) -> LinkStats {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkStats {
            datagrams_in: g(&self.datagrams_in),
            messages_in: g(&self.messages_in),
            garbage: g(&self.garbage),
            truncated: g(&self.truncated),
            bad_crc: g(&self.bad_crc),
            unknown_id: g(&self.unknown_id),
            undecodable: g(&self.undecodable),
            bytes_dropped: g(&self.bytes_dropped),
            datagrams_without_message: g(&self.datagrams_without_message),
            inbound_dropped: g(&self.inbound_dropped),
            not_routed: g(&self.not_routed),
            rate_limited: g(&self.rate_limited),
            peers_evicted: g(&self.peers_evicted),
            peers_refused: g(&self.peers_refused),
            messages_out: g(&self.messages_out),
            datagrams_out: g(&self.datagrams_out),
            unsent_no_peer: g(&self.unsent_no_peer),
            send_errors: g(&self.send_errors),
            peers: g(&self.peers),
        }
    }

    /// Adds `n` to the counter `a`.
    pub(super) fn add(a: &AtomicU64, n: u64) {
        a.fetch_add(n, Ordering::Relaxed);
    }

    /// Adds every nonzero count of `s` (what the decoder found in a datagram).
    pub(super) fn add_all(&self, s: &LinkStats) {
        for (a, &n) in self.each().into_iter().zip(s.each()) {
            if n != 0 {
                Self::add(a, n);
            }
        }
    }
}

impl LinkStats {
    /// Frames or byte runs dropped for any reason.
    pub fn dropped(&self) -> u64 {
        self.garbage + self.truncated + self.bad_crc + self.unknown_id + self.undecodable
    }
}

impl fmt::Display for LinkStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "in: {} datagrams, {} messages; dropped: {} garbage, {} truncated, {} bad CRC, {} unknown id, {} \
             undecodable ({} bytes, {} datagrams with no message), {} inbound queue full, {} rate-limited; peer \
             table: {} evicted, {} refused; {} for no vehicle here; out: {} messages, {} datagrams, {} with no peer, {} \
             send errors; {} peers",
            self.datagrams_in,
            self.messages_in,
            self.garbage,
            self.truncated,
            self.bad_crc,
            self.unknown_id,
            self.undecodable,
            self.bytes_dropped,
            self.datagrams_without_message,
            self.inbound_dropped,
            self.rate_limited,
            self.peers_evicted,
            self.peers_refused,
            self.not_routed,
            self.messages_out,
            self.datagrams_out,
            self.unsent_no_peer,
            self.send_errors,
            self.peers
        )
    }
}
