//! The hub: every bound link of a run served by two threads, whatever the number of vehicles — one reader that
//! waits on every socket at once and reads each in batches, and one writer that signs, encodes and sends what the
//! simulation produced. Nothing per vehicle owns a thread or a receive buffer, so a swarm of hundreds of vehicles
//! costs two threads and one 2 MiB buffer.
//!
//! A link (one socket, [`BoundLink`]) serves one or more *ports*: a port is one vehicle on that link, with its own
//! system id, MAVLink sequence number, signing state, `.tlog` and inbound queue. In PX4's multi-instance layout each
//! socket has one port; in the shared layout ([`crate::sitl`]'s `--layout shared`) one socket has a port per vehicle,
//! and an incoming message goes to the vehicle its `target_system` names, or to every vehicle for a broadcast
//! (target 0, or a message with no target, such as a ground station's HEARTBEAT). The peers of a socket — ground
//! stations that sent it a valid frame, and its fixed target — are the socket's: they hear every vehicle on it.
//!
//! Why one thread reading, in batches: a flood on the link a ground station also uses is harmless only if the link
//! reads faster than the flood arrives, because what the kernel drops from a full socket buffer it drops at random,
//! the ground station's requests among them. Measured on a 2-core machine (`examples/flood.rs`): one `recv_from`
//! per datagram on a tokio thread read about 170 000 datagrams/s before the kernel dropped; batches of `recvmmsg(2)`
//! ([`quinn_udp::UdpSocketState::recv`], up to [`quinn_udp::BATCH_SIZE`] a call) on a thread of their own, away from
//! any runtime's poller, read as fast as the sender could send. The reader polls every socket, reads one batch from
//! each that is ready, and polls again (without waiting) while any socket filled its batch, so a flood on one
//! socket cannot starve another; while a source over its limit was read to the end of its queue, it sleeps
//! [`FLOOD_PAUSE`].
//!
//! With UDP GRO (which `quinn-udp` turns on) a sender's equal-sized datagrams may arrive coalesced in one buffer;
//! they are split again at the stride the kernel reports and each counted and limited as a datagram.
//!
//! The simulation thread hands the writer one batch per tick ([`HubSender::send`]); a port with
//! [`OUTBOUND_QUEUE`] messages not yet sent drops the next and counts it, so a link that cannot send holds no
//! more than that.

use std::io::{self, IoSliceMut};
use std::net::{SocketAddr, UdpSocket as StdUdpSocket};
use std::os::fd::AsFd;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, mpsc as std_mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, Message};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use quinn_udp::{RecvMeta, UdpSocketState};
use tokio::sync::mpsc;

use super::fairness::{FLOOD_PAUSE, Sources};
use super::{
    BoundLink, Decoded, Heard, Inbound, LinkCounters, LinkSpec, LinkStats, PEER_TIMEOUT, Peers, Received, SharedTlog,
    Undecodable, decode_datagram, unix_time_us,
};
use crate::protocol::{self, LinkId};
use crate::signing::{self, SharedSigning};

/// Room for one datagram (or one GRO-coalesced run of them) in a receive batch: the largest UDP payload.
const SLOT: usize = 65_536;

/// Datagrams read with one system call.
const BATCH: usize = quinn_udp::BATCH_SIZE;

/// How long the reader waits for a datagram before it looks whether the hub is stopping.
const STOP_POLL: Duration = Duration::from_millis(50);

/// Messages queued from the simulation thread for one port before new ones are dropped.
pub const OUTBOUND_QUEUE: usize = 4096;

/// One vehicle on one link, as the shell sets it up.
#[derive(Debug)]
pub struct PortSpec {
    /// The vehicle's MAVLink system id: what the port's frames carry and what a message's target is matched to.
    pub system_id: u8,
    /// The link's index among the vehicle's links: the signing link id of its frames, and what its inbound
    /// messages are tagged with.
    pub link: LinkId,
    /// The vehicle's signing state (none: frames are neither verified nor signed).
    pub signing: Option<SharedSigning>,
    /// The vehicle's `.tlog`.
    pub tlog: Option<SharedTlog>,
    /// Where the port's messages go to the simulation thread.
    pub inbound: mpsc::Sender<Inbound>,
}

/// A bound link and the vehicles it serves.
#[derive(Debug)]
pub struct Endpoint {
    /// The socket.
    pub link: BoundLink,
    /// Its vehicles (one in PX4's layout; every vehicle in the shared one). Their system ids must differ.
    pub ports: Vec<PortSpec>,
}

/// A port as both threads see it.
struct Port {
    system_id: u8,
    link: LinkId,
    link_id: u8,
    signing: Option<SharedSigning>,
    tlog: Option<SharedTlog>,
    inbound: mpsc::Sender<Inbound>,
    /// The port's MAVLink sequence number: one count for every frame it sends, from either thread.
    sequence: AtomicU8,
    /// Messages handed to the writer and not yet sent.
    queued: AtomicUsize,
    /// Its endpoint.
    endpoint: usize,
}

impl Port {
    fn record(&self, packet: &[u8]) {
        if let Some(t) = &self.tlog {
            t.lock().unwrap_or_else(|p| p.into_inner()).record(unix_time_us(), packet);
        }
    }

    /// The header of the next frame this port sends: the vehicle's system id, component 1, the next sequence
    /// number.
    fn next_header(&self) -> MavHeader {
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed);
        MavHeader { system_id: u32::from(self.system_id), component_id: 1, sequence }
    }
}

/// A socket as both threads see it.
struct Link {
    spec: LinkSpec,
    counters: Arc<LinkCounters>,
    peers: Mutex<Peers>,
    /// The socket, shared with the reader (one descriptor per socket, however large the swarm).
    sender: Arc<StdUdpSocket>,
    /// Its ports, as indices into the hub's ports.
    ports: Vec<usize>,
}

impl Link {
    fn peers(&self) -> std::sync::MutexGuard<'_, Peers> {
        self.peers.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Records `frame` in `port`'s tlog and sends it to each of `targets`, counting what went and what the kernel
    /// refused.
    fn send(&self, port: &Port, frame: &[u8], targets: &[SocketAddr]) {
        let c = &*self.counters;
        port.record(frame);
        LinkCounters::add(&c.messages_out, 1);
        for addr in targets {
            match self.sender.send_to(frame, addr) {
                Ok(_) => LinkCounters::add(&c.datagrams_out, 1),
                Err(e) => {
                    LinkCounters::add(&c.send_errors, 1);
                    tracing::debug!(link = %self.spec.name, %addr, "send error: {e}");
                }
            }
        }
    }
}

/// What the threads share.
struct Shared {
    links: Vec<Link>,
    ports: Vec<Port>,
    /// The ports the reader queued a message for since the simulation thread last looked.
    arrivals: Arrivals,
    stop: AtomicBool,
}

/// One bit per port, set by the reader after it queues a message for that port and cleared by the simulation
/// thread when it looks ([`HubSender::take_arrivals`]), so that a tick reads only the queues that have something.
/// Looking into an empty queue is cheap but touches the queue's memory: with hundreds of vehicles, a cache miss
/// each per tick (`perf record` of a 500-vehicle swarm: 4–6 % of the simulation thread in the queues' `try_recv`).
///
/// The reader sets a bit after its message is in the queue (release), and the simulation thread clears it before
/// it reads the queue (acquire): a message is never in a queue whose bit is clear. A message queued while its
/// vehicle's queue is being read may be read at once and leave its bit set: the next tick finds the queue empty.
struct Arrivals {
    words: Vec<AtomicU64>,
}

impl Arrivals {
    fn new(ports: usize) -> Arrivals {
        Arrivals { words: (0..ports.div_ceil(64)).map(|_| AtomicU64::new(0)).collect() }
    }

    fn ring(&self, port: usize) {
        if let Some(w) = self.words.get(port / 64) {
            w.fetch_or(1 << (port % 64), Ordering::Release);
        }
    }

    fn take(&self, mut arrived: impl FnMut(usize)) {
        for (i, w) in self.words.iter().enumerate() {
            if w.load(Ordering::Relaxed) == 0 {
                continue;
            }
            let mut bits = w.swap(0, Ordering::Acquire);
            while bits != 0 {
                arrived(i * 64 + bits.trailing_zeros() as usize);
                bits &= bits - 1;
            }
        }
    }
}

/// Messages of one tick: each for a port (its index in [`Hub::port`]'s numbering).
pub type Batch = Vec<(usize, MavMessage)>;

/// The running hub: its two threads, and what they count.
pub struct Hub {
    shared: Arc<Shared>,
    reader: JoinHandle<()>,
    writer: JoinHandle<()>,
    /// For each endpoint, in order, its ports' indices.
    numbering: Vec<Vec<usize>>,
}

/// The simulation thread's way to the writer.
pub struct HubSender {
    shared: Arc<Shared>,
    tx: std_mpsc::Sender<Batch>,
}

impl HubSender {
    /// Calls `arrived(port)` for every port the reader has queued a message for since the last call. A port not
    /// named has nothing in its queue, unless the message is being queued right now (then the next call names it).
    pub fn take_arrivals(&self, arrived: impl FnMut(usize)) {
        self.shared.arrivals.take(arrived);
    }

    /// Hands `batch` to the writer. A message for a port that already has [`OUTBOUND_QUEUE`] messages waiting is
    /// dropped and `dropped(port)` is called for it; so is one for a port that does not exist.
    pub fn send(&self, mut batch: Batch, mut dropped: impl FnMut(usize)) {
        batch.retain(|(port, _)| {
            let Some(p) = self.shared.ports.get(*port) else {
                dropped(*port);
                return false;
            };
            if p.queued.load(Ordering::Relaxed) >= OUTBOUND_QUEUE {
                dropped(*port);
                return false;
            }
            p.queued.fetch_add(1, Ordering::Relaxed);
            true
        });
        if batch.is_empty() {
            return;
        }
        if let Err(std_mpsc::SendError(batch)) = self.tx.send(batch) {
            // The writer has stopped (it only does so once every sender is gone, or it panicked).
            for (port, _) in batch {
                dropped(port);
            }
        }
    }
}

impl Hub {
    /// Starts the reader and the writer on `endpoints`. Returns the hub and the simulation thread's sender; the
    /// writer stops once the sender is dropped, and the reader with it.
    ///
    /// # Errors
    ///
    /// A socket that cannot be set up for batched reading, or a thread that cannot be started.
    pub fn start(endpoints: Vec<Endpoint>) -> io::Result<(Hub, HubSender)> {
        let mut links = Vec::with_capacity(endpoints.len());
        let mut ports = Vec::new();
        let mut readers = Vec::with_capacity(endpoints.len());
        let mut numbering = Vec::with_capacity(endpoints.len());
        for (e, endpoint) in endpoints.into_iter().enumerate() {
            let BoundLink { spec, socket, counters, .. } = endpoint.link;
            let state = UdpSocketState::new((&socket).into())?;
            let socket = Arc::new(socket);
            let sender = Arc::clone(&socket);
            let mut indices = Vec::with_capacity(endpoint.ports.len());
            for p in endpoint.ports {
                indices.push(ports.len());
                ports.push(Port {
                    system_id: p.system_id,
                    link: p.link,
                    link_id: u8::try_from(p.link).unwrap_or(u8::MAX),
                    signing: p.signing,
                    tlog: p.tlog,
                    inbound: p.inbound,
                    sequence: AtomicU8::new(0),
                    queued: AtomicUsize::new(0),
                    endpoint: e,
                });
            }
            numbering.push(indices.clone());
            readers.push(ReadSocket { socket, state, sources: Sources::standard(Instant::now()) });
            links.push(Link {
                peers: Mutex::new(Peers::new(spec.target, PEER_TIMEOUT)),
                spec,
                counters,
                sender,
                ports: indices,
            });
        }
        let arrivals = Arrivals::new(ports.len());
        let shared = Arc::new(Shared { links, ports, arrivals, stop: AtomicBool::new(false) });
        let (tx, rx) = std_mpsc::channel();
        let reader = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new().name("link-read".into()).spawn(move || Reader::new(shared, readers).run())?
        };
        let writer = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new().name("link-write".into()).spawn(move || write_loop(&shared, &rx))
        };
        let writer = match writer {
            Ok(w) => w,
            Err(e) => {
                shared.stop.store(true, Ordering::Relaxed);
                let _ = reader.join();
                return Err(e);
            }
        };
        let sender = HubSender { shared: Arc::clone(&shared), tx };
        Ok((Hub { shared, reader, writer, numbering }, sender))
    }

    /// The index of endpoint `endpoint`'s `k`-th port, as [`HubSender::send`] takes it.
    pub fn port(&self, endpoint: usize, k: usize) -> Option<usize> {
        self.numbering.get(endpoint).and_then(|p| p.get(k)).copied()
    }

    /// Link `endpoint`'s counters now.
    pub fn counters(&self, endpoint: usize) -> Option<LinkStats> {
        self.shared.links.get(endpoint).map(|l| l.counters.snapshot())
    }

    /// Waits for the writer to send what is queued (it stops once the [`HubSender`] is dropped) and for the reader
    /// to stop, and returns each endpoint's counters, in order. Blocks: call it off any async runtime's threads.
    pub fn finish(self) -> Vec<LinkStats> {
        if self.writer.join().is_err() {
            tracing::warn!("the link writer thread panicked");
        }
        self.shared.stop.store(true, Ordering::Relaxed);
        if self.reader.join().is_err() {
            tracing::warn!("the link reader thread panicked");
        }
        self.shared.links.iter().map(|l| l.counters.snapshot()).collect()
    }
}

/// The writer: takes each batch, numbers long STATUSTEXTs per port, signs, encodes and sends every message to its
/// link's current peers (looked up once per link per batch), until the sender is dropped.
fn write_loop(shared: &Shared, rx: &std_mpsc::Receiver<Batch>) {
    let mut frame = Vec::with_capacity(300);
    let mut text_ids = vec![protocol::statustext::TextIds::default(); shared.ports.len()];
    // Per link: its current peers, looked up at most once per batch.
    let mut targets: Vec<Option<Vec<SocketAddr>>> = vec![None; shared.links.len()];
    let mut spare: Vec<Vec<SocketAddr>> = Vec::new();
    while let Ok(batch) = rx.recv() {
        let now = Instant::now();
        let stamp = signing::timestamp_of_unix_us(unix_time_us());
        for (index, mut msg) in batch {
            let port = &shared.ports[index];
            port.queued.fetch_sub(1, Ordering::Relaxed);
            let link = &shared.links[port.endpoint];
            let peers = targets[port.endpoint].get_or_insert_with(|| {
                let mut t = spare.pop().unwrap_or_default();
                link.peers().current(now, &mut t);
                link.counters.peers.store(t.len() as u64, Ordering::Relaxed);
                t
            });
            // A long STATUSTEXT's chunks get this port's id for the text, as the frames get its sequence numbers.
            text_ids[index].number(&mut msg);
            if peers.is_empty() {
                LinkCounters::add(&link.counters.unsent_no_peer, 1);
                continue;
            }
            let header = port.next_header();
            signing::encode_for_link(port.signing.as_ref(), port.link_id, stamp, &mut frame, |raw| {
                raw.serialize_message(header, &msg)
            });
            link.send(port, &frame, peers);
        }
        for t in &mut targets {
            if let Some(v) = t.take() {
                spare.push(v);
            }
        }
    }
    // The simulation has stopped: nothing read from now on has anywhere to go.
    shared.stop.store(true, Ordering::Relaxed);
}

/// The reader's own part of a socket.
struct ReadSocket {
    socket: Arc<StdUdpSocket>,
    state: UdpSocketState,
    sources: Sources,
}

/// The reading thread.
struct Reader {
    shared: Arc<Shared>,
    sockets: Vec<ReadSocket>,
    bytes: Vec<u8>,
    meta: [RecvMeta; BATCH],
    decoded: Vec<Decoded>,
    undecodable: Vec<Undecodable>,
    /// Per port of the link being read: whether the frame at hand goes there, and signed or not.
    verdicts: Vec<Option<bool>>,
    frame: Vec<u8>,
    targets: Vec<SocketAddr>,
    /// A datagram's messages for the simulation, and its ACKs for commands the dialect cannot decode.
    queued: Vec<(usize, Inbound)>,
    acks: Vec<(usize, protocol::RawCommandAck)>,
}

/// Where a message goes on a link with several ports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    /// Every vehicle on the link.
    All,
    /// The vehicle with this system id.
    System(u8),
}

impl Route {
    /// The route of a message targeted at `target` (none or 0: every vehicle).
    fn of(target: Option<u8>) -> Route {
        match target {
            None | Some(0) => Route::All,
            Some(t) => Route::System(t),
        }
    }

    fn takes(self, system_id: u8) -> bool {
        match self {
            Route::All => true,
            Route::System(s) => s == system_id,
        }
    }
}

impl Reader {
    fn new(shared: Arc<Shared>, sockets: Vec<ReadSocket>) -> Reader {
        Reader {
            shared,
            sockets,
            // BATCH slots of SLOT bytes (2 MiB, of which a flood of small datagrams touches the first page of each).
            bytes: vec![0; SLOT * BATCH],
            meta: [RecvMeta::default(); BATCH],
            decoded: Vec::new(),
            undecodable: Vec::new(),
            verdicts: Vec::new(),
            frame: Vec::with_capacity(300),
            targets: Vec::new(),
            queued: Vec::new(),
            acks: Vec::new(),
        }
    }

    /// Reads until the hub stops: polls every socket (without waiting while one filled its last batch), reads one
    /// batch from each that is ready, and pauses [`FLOOD_PAUSE`] when a source over its limit was read to the end
    /// of its queue.
    fn run(mut self) {
        let mut ready = vec![false; self.sockets.len()];
        let mut busy = false;
        while !self.shared.stop.load(Ordering::Relaxed) {
            if self.sockets.is_empty() {
                std::thread::sleep(STOP_POLL);
                continue;
            }
            let timeout = if busy { Duration::ZERO } else { STOP_POLL };
            self.poll(timeout, &mut ready);
            busy = false;
            let mut paused = false;
            for (i, r) in ready.iter().enumerate() {
                if !*r {
                    continue;
                }
                match self.read(i) {
                    Some((filled, limited)) => {
                        busy |= filled == BATCH;
                        paused |= limited > 0 && filled < BATCH;
                    }
                    None => paused = true,
                }
            }
            if paused && !busy {
                std::thread::sleep(FLOOD_PAUSE);
            }
        }
    }

    /// Marks in `ready` the sockets with a datagram waiting, waiting at most `timeout` for one.
    fn poll(&self, timeout: Duration, ready: &mut [bool]) {
        let mut fds: Vec<PollFd<'_>> =
            self.sockets.iter().map(|s| PollFd::new(s.socket.as_fd(), PollFlags::POLLIN)).collect();
        let t = PollTimeout::try_from(timeout).unwrap_or(PollTimeout::MAX);
        if let Err(e) = poll(&mut fds, t) {
            tracing::debug!("poll: {e}");
        }
        for (r, fd) in ready.iter_mut().zip(&fds) {
            *r = fd.revents().is_some_and(|f| !f.is_empty());
        }
    }

    /// Reads one batch from socket `i` and handles it: how many datagrams were read and how many were over their
    /// source's limit; `None` on an error other than an empty queue.
    fn read(&mut self, i: usize) -> Option<(usize, u64)> {
        let s = &mut self.sockets[i];
        let mut slices: Vec<IoSliceMut<'_>> = self.bytes.chunks_mut(SLOT).map(IoSliceMut::new).collect();
        match s.state.recv((&*s.socket).into(), &mut slices, &mut self.meta) {
            Ok(filled) => {
                let limited = self.batch(i, filled);
                Some((filled, limited))
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Some((0, 0)),
            Err(e) => {
                tracing::debug!(link = %self.shared.links[i].spec.name, "receive error: {e}");
                None
            }
        }
    }

    /// Handles the datagrams of socket `link`'s first `filled` slots; returns how many were over their source's
    /// limit.
    fn batch(&mut self, link: usize, filled: usize) -> u64 {
        // One clock reading for the batch: the datagrams in it arrived within the same few microseconds.
        let now = Instant::now();
        let (mut read, mut limited) = (0u64, 0u64);
        for i in 0..filled.min(BATCH) {
            let m = self.meta[i];
            let start = i * SLOT;
            let len = m.len.min(SLOT);
            let stride = if m.stride == 0 { len.max(1) } else { m.stride };
            let mut at = start;
            while at < start + len {
                let end = (at + stride).min(start + len);
                read += 1;
                // Before anything else, so that a flood costs one lookup per datagram (crate::link::fairness).
                if self.sockets[link].sources.admit(m.addr, now) {
                    self.datagram(link, at..end, m.addr, now);
                } else {
                    limited += 1;
                }
                at = end;
            }
        }
        let c = &*self.shared.links[link].counters;
        LinkCounters::add(&c.datagrams_in, read);
        LinkCounters::add(&c.rate_limited, limited);
        limited
    }

    /// One admitted datagram of socket `link`, at `range` of the receive buffer, from `from`.
    fn datagram(&mut self, link: usize, range: std::ops::Range<usize>, from: SocketAddr, now: Instant) {
        let shared = &*self.shared;
        let l = &shared.links[link];
        let c = &*l.counters;
        let buf = &self.bytes[range];
        self.decoded.clear();
        self.undecodable.clear();
        let stats = decode_datagram(buf, &mut self.decoded, &mut self.undecodable);
        c.add_all(&stats);
        if self.decoded.is_empty() {
            LinkCounters::add(&c.datagrams_without_message, 1);
            tracing::debug!(link = %l.spec.name, %from, bytes = buf.len(), ?stats, "no message in a datagram");
        }
        if self.decoded.is_empty() && self.undecodable.is_empty() {
            return;
        }
        let signing_now = signing::timestamp_of_unix_us(unix_time_us());
        // A link with one port takes everything (the protocol counts what is not for its vehicle); with several,
        // a message goes to the port its target names, or to all.
        let single = l.ports.len() == 1;
        let routes = |target: Option<u8>| if single { Route::All } else { Route::of(target) };
        let mut accepted = false;
        // Reused across datagrams: a flood's admitted datagrams allocate nothing here.
        let mut queued = std::mem::take(&mut self.queued);
        queued.clear();
        for d in self.decoded.drain(..) {
            let frame = &buf[d.range.clone()];
            let route = routes(d.message.target_system_id());
            let id = d.message.message_id();
            self.verdicts.clear();
            let mut last = None;
            for (k, &p) in l.ports.iter().enumerate() {
                let port = &shared.ports[p];
                let verdict = if route.takes(port.system_id) {
                    // Every well-formed frame goes into the .tlog of each vehicle it is for, as it came in.
                    port.record(frame);
                    signing::admit(port.signing.as_ref(), frame, id, signing_now)
                } else {
                    None
                };
                if verdict.is_some() {
                    last = Some(k);
                }
                self.verdicts.push(verdict);
            }
            let Some(last) = last else {
                if !single && !l.ports.iter().any(|&p| route.takes(shared.ports[p].system_id)) {
                    LinkCounters::add(&c.not_routed, 1);
                }
                continue;
            };
            accepted = true;
            let mut message = Some(d.message);
            for (k, verdict) in self.verdicts.iter().enumerate() {
                let Some(signed) = *verdict else { continue };
                let port = &shared.ports[l.ports[k]];
                // The last port takes the message itself; the others a copy.
                let message = if k == last { message.take() } else { message.clone() };
                let Some(message) = message else { continue };
                let msg = Inbound { link: port.link, header: d.header, message: Received::Message(message), signed };
                queued.push((l.ports[k], msg));
            }
        }
        // A command the dialect cannot decode is still owed its COMMAND_ACK (UNSUPPORTED); a mission item goes on
        // to the protocol, whose upload answers it.
        let mut acks = std::mem::take(&mut self.acks);
        acks.clear();
        for u in &self.undecodable {
            let frame = &buf[u.frame.clone()];
            let payload = &buf[u.payload.clone()];
            let route = routes(undecodable_target(u.message_id, payload));
            for &p in &l.ports {
                let port = &shared.ports[p];
                if !route.takes(port.system_id) {
                    continue;
                }
                port.record(frame);
                let Some(signed) = signing::admit(port.signing.as_ref(), frame, u.message_id, signing_now) else {
                    continue;
                };
                accepted = true;
                if matches!(u.message_id, 39 | 73) {
                    let message = Received::Undecodable { message_id: u.message_id, payload: payload.to_vec() };
                    queued.push((p, Inbound { link: port.link, header: u.header, message, signed }));
                } else if let Some(ack) = protocol::ack_for_undecodable(port.system_id, u.message_id, payload) {
                    acks.push((p, ack));
                }
            }
        }
        if !accepted {
            (self.queued, self.acks) = (queued, acks);
            return;
        }
        match l.peers().heard(from, now) {
            Heard::Known | Heard::Added => {}
            Heard::Evicted(old) => {
                LinkCounters::add(&c.peers_evicted, 1);
                tracing::info!(link = %l.spec.name, %from, %old, "peer table full: {old} (silent) replaced");
            }
            Heard::Refused => LinkCounters::add(&c.peers_refused, 1),
        }
        for (p, msg) in queued.drain(..) {
            // A closed queue is a vehicle that has stopped (the run is ending), not a message lost to a full one.
            match shared.ports[p].inbound.try_send(msg) {
                Ok(()) => shared.arrivals.ring(p),
                Err(mpsc::error::TrySendError::Full(_)) => LinkCounters::add(&c.inbound_dropped, 1),
                Err(mpsc::error::TrySendError::Closed(_)) => {}
            }
        }
        for (p, ack) in acks.drain(..) {
            let port = &shared.ports[p];
            let header = port.next_header();
            signing::encode_for_link(port.signing.as_ref(), port.link_id, signing_now, &mut self.frame, |raw| {
                raw.serialize_message_data(header, &ack)
            });
            l.peers().current(Instant::now(), &mut self.targets);
            l.send(port, &self.frame, &self.targets);
        }
        (self.queued, self.acks) = (queued, acks);
    }
}

/// The target system of a frame the dialect could not decode, where its layout is known: COMMAND_LONG and
/// COMMAND_INT put it at byte 30, MISSION_ITEM (39) and MISSION_ITEM_INT (73) at byte 32 (a MAVLink 2 payload's
/// trailing zeros may be cut: a missing byte is 0, a broadcast).
fn undecodable_target(message_id: u32, payload: &[u8]) -> Option<u8> {
    let at = match message_id {
        76 | 75 => 30,
        39 | 73 => 32,
        _ => return None,
    };
    Some(payload.get(at).copied().unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_route_takes_its_system_or_everyone() {
        assert_eq!(Route::of(None), Route::All);
        assert_eq!(Route::of(Some(0)), Route::All);
        assert!(Route::of(Some(3)).takes(3));
        assert!(!Route::of(Some(3)).takes(4));
        assert!(Route::All.takes(7));
    }

    #[test]
    fn arrivals_name_each_rung_port_once_and_are_cleared_by_the_look() {
        let a = Arrivals::new(128);
        let look = |a: &Arrivals| {
            let mut seen = Vec::new();
            a.take(|p| seen.push(p));
            seen
        };
        assert!(look(&a).is_empty(), "nothing rung");
        for p in [127, 0, 64, 63, 0] {
            a.ring(p);
        }
        a.ring(128); // past the last word: ignored
        assert_eq!(look(&a), vec![0, 63, 64, 127]);
        assert!(look(&a).is_empty(), "a look clears what it saw");
    }

    #[test]
    fn an_undecodable_command_names_its_target_at_byte_30() {
        let mut payload = vec![0u8; 33];
        payload[30] = 5;
        assert_eq!(undecodable_target(76, &payload), Some(5));
        assert_eq!(undecodable_target(75, &payload[..20]), Some(0));
        assert_eq!(undecodable_target(0, &payload), None);
    }
}
