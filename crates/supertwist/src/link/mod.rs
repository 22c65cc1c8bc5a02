//! The MAVLink link layer (shell): UDP endpoints as PX4 SITL opens them, each with a peer table so that several
//! ground stations are answered at once; MAVLink 1 and 2 frames decoded from datagrams (several per datagram, with
//! garbage, truncated frames and bad CRCs counted and dropped), MAVLink 2 frames encoded with a per-link sequence;
//! and the `.tlog` recording of every packet in and out. It decides nothing: what to answer is [`crate::protocol`]'s.
//!
//! The pure pieces ([`LinkSpec::parse`], [`decode_datagram`], [`encode`], [`Peers`], [`read_tlog`]) take their
//! inputs as arguments; only [`BoundLink::bind`] and the [`Hub`] touch sockets.
//!
//! # Layout
//!
//! - `spec`: which endpoints to open ([`LinkSpec`], [`LinkRole`], PX4's ports) and how users connect to them.
//! - `counters`: what a link counts ([`LinkStats`], and live as [`LinkCounters`]).
//! - `decode`: datagrams → frames → messages, every dropped byte counted; [`encode`] back.
//! - `tlog`: the `.tlog` recording and its reader.
//! - [`fairness`]: the bounded peer table and the per-source rate limits.
//! - `hub`: every bound link of a run served by one reader thread and one writer thread ([`Hub`]), each link
//!   carrying one vehicle or several told apart by system id.
//!
//! Here: the bound socket ([`BoundLink`]), what a link hands the simulation ([`Inbound`]), its errors and clock.

use std::io;
use std::net::{SocketAddr, UdpSocket as StdUdpSocket};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;

use crate::protocol::LinkId;
use crate::signing::SharedSigning;

mod counters;
mod decode;
pub mod fairness;
mod hub;
mod spec;
mod tlog;

pub use counters::{LinkCounters, LinkStats};
pub use decode::{Decoded, Undecodable, decode_datagram, encode};
pub use fairness::{Heard, Peers};
pub use hub::{Batch, Endpoint, Hub, HubSender, OUTBOUND_QUEUE, PortSpec};
pub use spec::{API_BIND_PORT, API_REMOTE_PORT, GCS_BIND_PORT, GCS_REMOTE_PORT, LinkRole, LinkSpec, connect_help};
pub use tlog::{SharedTlog, Tlog, read_tlog};

/// A peer that has not sent a valid frame for this long is no longer answered (wall time, as
/// bluerobotics/mavlink-server's UDP server does).
pub const PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// Why a link could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A `--mavlink` URL that does not parse.
    #[error("bad MAVLink URL `{url}`: {why} (expected udpin:HOST:PORT or udpout:HOST:PORT)")]
    BadUrl {
        /// The URL as given.
        url: String,
        /// What is wrong with it.
        why: String,
    },
    /// A socket that cannot be bound (most often: the port is in use).
    #[error("cannot bind the {name} link to {addr}: {source}")]
    Bind {
        /// The link's name.
        name: String,
        /// The address asked for.
        addr: SocketAddr,
        /// The operating system's answer.
        source: io::Error,
    },
}

/// A bound UDP socket with what it was bound for: made in `main` (or a test) and handed to `serve`.
#[derive(Debug)]
pub struct BoundLink {
    spec: LinkSpec,
    socket: StdUdpSocket,
    local: SocketAddr,
    counters: Arc<LinkCounters>,
    /// The daemon's signing state: frames are verified against it and signed with it (none: neither).
    signing: Option<SharedSigning>,
}

impl BoundLink {
    /// Binds `spec.bind` (non-blocking, ready for tokio).
    ///
    /// # Errors
    ///
    /// [`LinkError::Bind`] naming the link and the address (e.g. the port is in use).
    pub fn bind(spec: LinkSpec) -> Result<BoundLink, LinkError> {
        let err = |source| LinkError::Bind { name: spec.name.clone(), addr: spec.bind, source };
        let socket = StdUdpSocket::bind(spec.bind).map_err(err)?;
        socket.set_nonblocking(true).map_err(err)?;
        // Rides out the link task's pauses under a flood (crate::link::fairness); the system may grant less.
        let _ = socket2::SockRef::from(&socket).set_recv_buffer_size(fairness::RECEIVE_BUFFER);
        let local = socket.local_addr().map_err(err)?;
        Ok(BoundLink { spec, socket, local, counters: Arc::default(), signing: None })
    }

    /// Binds every link, in order.
    ///
    /// # Errors
    ///
    /// The first [`LinkError::Bind`].
    pub fn bind_all(specs: Vec<LinkSpec>) -> Result<Vec<BoundLink>, LinkError> {
        specs.into_iter().map(BoundLink::bind).collect()
    }

    /// What the link was bound for.
    pub fn spec(&self) -> &LinkSpec {
        &self.spec
    }

    /// The address actually bound (with the port the system picked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The link's live counters.
    pub fn counters(&self) -> Arc<LinkCounters> {
        Arc::clone(&self.counters)
    }

    /// Verifies incoming frames against `state` and signs outgoing ones with it ([`crate::signing`]).
    pub fn set_signing(&mut self, state: SharedSigning) {
        self.signing = Some(state);
    }
}

/// Wall-clock time as Unix microseconds, as MAVProxy stamps `.tlog` records.
pub fn unix_time_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// A message received on a link, for the simulation thread.
#[derive(Debug, Clone)]
pub struct Inbound {
    /// The link it came in on.
    pub link: LinkId,
    /// The sender's header.
    pub header: MavHeader,
    /// What arrived.
    pub message: Received,
    /// Whether it was signed with the current key (SETUP_SIGNING's rules need to know).
    pub signed: bool,
}

/// What arrived in one frame.
// Nearly every frame decodes: boxing the large variant would allocate for each of them to spare the rare other.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Received {
    /// A decoded message.
    Message(MavMessage),
    /// A checksum-valid frame the dialect could not decode (an enum value it does not know), for the protocol to
    /// answer where it can: its message id and payload bytes.
    Undecodable {
        /// The message id.
        message_id: u32,
        /// The payload (as sent; a MAVLink 2 payload may be truncated).
        payload: Vec<u8>,
    },
}
