//! Flood the SITL daemon and measure what an honest peer still gets.
//!
//! ```text
//! cargo run --release --example flood -- check --bin target/release/supertwist      # every scenario, a table
//! cargo run --release --example flood -- send --to 127.0.0.1:14580 --rate 500000 --kind heartbeat --seconds 10
//! cargo run --release --example flood -- victim --to 127.0.0.1:14580 --seconds 10 --pid 1234
//! ```
//!
//! `send` sends datagrams of one kind (valid HEARTBEAT or PARAM_REQUEST_LIST frames, garbage, HEARTBEATs with a bad
//! CRC) at a paced rate from one or more source ports and threads. `victim` is an honest ground station: a HEARTBEAT
//! each second, and at `--hz` requests alternately PARAM_REQUEST_READ (by index, in the upper half of the list, which
//! a PARAM_REQUEST_LIST flood restarting the list never reaches) and COMMAND_LONG MAV_CMD_REQUEST_MESSAGE
//! (AUTOPILOT_VERSION), timing each reply (PARAM_VALUE of that index; COMMAND_ACK, in order); a request unanswered
//! after 2 s is lost. It counts the ATTITUDE messages it receives per second against the 50 Hz × speed the daemon
//! streams, and reads the daemon's VmHWM from /proc. `check` starts the daemon (`--speed 1`, two `udpin` links) for
//! each scenario — no flood, then each kind on the victim's link and on the other link — and prints one row each,
//! with the daemon's own counters from its exit summary and the kernel's drops on its sockets (/proc/net/udp).

use std::collections::{HashMap, VecDeque};
use std::io::IoSlice;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand, ValueEnum};
use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType,
    PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
};
use nix::sys::socket::{ControlMessage, MsgFlags, MultiHeaders, SockaddrIn, sendmmsg};
use supertwist::link::decode_datagram;

/// A request unanswered for this long is lost.
const LOST_AFTER: Duration = Duration::from_secs(2);
/// ATTITUDE's default rate (Hz, simulated).
const ATTITUDE_HZ: f64 = 50.0;

#[derive(Parser)]
#[command(about = "Flood the supertwist SITL daemon and measure what an honest peer still gets")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Send datagrams of one kind at a paced rate.
    Send(SendArgs),
    /// Act as an honest ground station and measure its replies and telemetry.
    Victim(VictimArgs),
    /// Start the daemon for each scenario and print the figures.
    Check(CheckArgs),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Kind {
    /// Valid MAVLink 2 HEARTBEAT frames.
    Heartbeat,
    /// Valid PARAM_REQUEST_LIST frames addressed to the vehicle.
    ParamList,
    /// 40 bytes that hold no frame.
    Garbage,
    /// HEARTBEAT frames with a wrong checksum.
    BadCrc,
}

#[derive(clap::Args, Clone)]
struct SendArgs {
    /// Where to send (the daemon's link).
    #[arg(long)]
    to: SocketAddr,
    /// Datagrams per second in all (up to 500 000 and more, as far as the machine goes).
    #[arg(long, default_value_t = 500_000)]
    rate: u64,
    /// What to send.
    #[arg(long, value_enum, default_value_t = Kind::Heartbeat)]
    kind: Kind,
    /// Sending threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Source ports per thread, used in turn.
    #[arg(long, default_value_t = 1)]
    sources: usize,
    /// Datagrams per system call (`sendmmsg(2)`; each still a datagram of its own on the wire, so the daemon reads
    /// them one by one). 1: one `send_to` each.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// How long (wall s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
}

#[derive(clap::Args, Clone)]
struct VictimArgs {
    /// The daemon's link.
    #[arg(long)]
    to: SocketAddr,
    /// Requests per second (alternately PARAM_REQUEST_READ and COMMAND_LONG).
    #[arg(long, default_value_t = 20.0)]
    hz: f64,
    /// How long (wall s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// The daemon's `--speed` (for the expected telemetry rate).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// The daemon's process id, to read its memory.
    #[arg(long)]
    pid: Option<u32>,
}

#[derive(clap::Args, Clone)]
struct CheckArgs {
    /// The daemon's binary.
    #[arg(long, default_value = "target/release/supertwist")]
    bin: PathBuf,
    /// Length of each scenario (wall s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// The flood's rate (datagrams/s).
    #[arg(long, default_value_t = 500_000)]
    rate: u64,
    /// Flooding threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Datagrams per system call of the flood (`sendmmsg(2)`; 1: one `send_to` each).
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// The victim's request rate (Hz).
    #[arg(long, default_value_t = 20.0)]
    hz: f64,
    /// Only these kinds (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    kinds: Vec<Kind>,
}

fn header(sequence: u8) -> MavHeader {
    MavHeader { system_id: 254, component_id: 190, sequence }
}

fn frame(msg: &MavMessage, sequence: u8) -> Vec<u8> {
    let mut b = Vec::new();
    mavlink::write_v2_msg(&mut b, header(sequence), msg).expect("a dialect message encodes");
    b
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// 256 datagrams of `kind` (one per sequence number), sent in turn.
fn datagrams(kind: Kind) -> Vec<Vec<u8>> {
    (0..=255u8)
        .map(|seq| match kind {
            Kind::Heartbeat => frame(&heartbeat(), seq),
            Kind::ParamList => frame(
                &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA { target_system: 1, target_component: 1 }),
                seq,
            ),
            Kind::Garbage => (0..40u8).map(|i| i.wrapping_mul(37).wrapping_add(seq) & 0x7f).collect(),
            Kind::BadCrc => {
                let mut f = frame(&heartbeat(), seq);
                let n = f.len();
                f[n - 1] ^= 0x5a;
                f
            }
        })
        .collect()
}

/// Sends at `rate` in all for `seconds`; returns the datagrams sent and the send errors.
/// Sends `k` datagrams from `grams` (starting at the `n`-th, in turn) to `to` with one `sendmmsg(2)` (one
/// `send_to` when `k` is 1); returns how many the system took.
fn send_batch(sock: &UdpSocket, grams: &[Vec<u8>], n: u64, k: u64, to: SocketAddr) -> u64 {
    if k == 1 {
        return u64::from(sock.send_to(&grams[n as usize % grams.len()], to).is_ok());
    }
    let SocketAddr::V4(v4) = to else {
        // sendmmsg is only wired for IPv4 here; IPv6 goes one by one.
        return (0..k).filter(|i| sock.send_to(&grams[(n + i) as usize % grams.len()], to).is_ok()).count() as u64;
    };
    let slices: Vec<[IoSlice<'_>; 1]> =
        (0..k).map(|i| [IoSlice::new(&grams[(n + i) as usize % grams.len()])]).collect();
    let addrs = vec![Some(SockaddrIn::from(v4)); slices.len()];
    let mut headers = MultiHeaders::<SockaddrIn>::preallocate(slices.len(), None);
    let cmsgs: [ControlMessage<'_>; 0] = [];
    match sendmmsg(sock.as_raw_fd(), &mut headers, &slices, &addrs, cmsgs, MsgFlags::empty()) {
        Ok(r) => r.count() as u64,
        Err(_) => 0,
    }
}

fn send(args: &SendArgs, stop: &AtomicBool) -> (u64, u64) {
    let sent = Arc::new(AtomicU64::new(0));
    let errors = Arc::new(AtomicU64::new(0));
    let per_thread = args.rate as f64 / args.threads.max(1) as f64;
    let deadline = Duration::from_secs_f64(args.seconds);
    std::thread::scope(|s| {
        for _ in 0..args.threads.max(1) {
            let (sent, errors) = (Arc::clone(&sent), Arc::clone(&errors));
            s.spawn(move || {
                let socks: Vec<UdpSocket> = (0..args.sources.max(1))
                    .map(|_| UdpSocket::bind("127.0.0.1:0").expect("a local UDP socket"))
                    .collect();
                let grams = datagrams(args.kind);
                let start = Instant::now();
                let mut n: u64 = 0;
                let mut bad = 0;
                while !stop.load(Ordering::Relaxed) {
                    let t = start.elapsed();
                    if t >= deadline {
                        break;
                    }
                    let due = (t.as_secs_f64() * per_thread) as u64;
                    if n >= due {
                        std::thread::sleep(Duration::from_micros(100));
                        continue;
                    }
                    // Catch up in batches, checking the clock every 64 datagrams.
                    let mut left = (due - n).min(64);
                    while left > 0 {
                        let sock = &socks[n as usize % socks.len()];
                        let k = left.min(args.batch.max(1) as u64);
                        let sent = send_batch(sock, &grams, n, k, args.to);
                        bad += k - sent;
                        n += k;
                        left -= k;
                    }
                }
                sent.fetch_add(n, Ordering::Relaxed);
                errors.fetch_add(bad, Ordering::Relaxed);
            });
        }
    });
    (sent.load(Ordering::Relaxed), errors.load(Ordering::Relaxed))
}

/// What the victim measured.
#[derive(Debug, Default)]
struct Victim {
    /// Reply delays (ms), every request answered.
    delays_ms: Vec<f64>,
    /// Requests never answered.
    lost: u64,
    /// ATTITUDE messages per whole wall second.
    attitude_per_s: Vec<u64>,
    /// The expected ATTITUDE rate (/s).
    attitude_expected: f64,
    /// The daemon's VmHWM and VmRSS at the end (kB).
    vm_hwm_kb: Option<u64>,
    vm_rss_kb: Option<u64>,
}

impl Victim {
    fn quantile(&self, q: f64) -> f64 {
        let mut d = self.delays_ms.clone();
        d.sort_by(f64::total_cmp);
        d.get(((d.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN)
    }
}

fn proc_status(pid: u32, key: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The honest ground station: see the module's doc.
fn victim(args: &VictimArgs) -> std::io::Result<Victim> {
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    let mut seq = 0u8;
    let mut send = |msg: &MavMessage| {
        seq = seq.wrapping_add(1);
        sock.send_to(&frame(msg, seq), args.to)
    };
    let mut buf = vec![0u8; 65_536];
    let mut decoded = Vec::new();
    let mut undecodable = Vec::new();
    let mut out = Victim { attitude_expected: ATTITUDE_HZ * args.speed, ..Victim::default() };
    let mut pending_params: HashMap<u16, VecDeque<Instant>> = HashMap::new();
    let mut pending_cmds: VecDeque<Instant> = VecDeque::new();
    let mut param_count: Option<u16> = None;
    let period = Duration::from_secs_f64(1.0 / args.hz.max(0.1));
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(args.seconds);
    let mut next_request = start;
    let mut next_beat = start;
    let mut k: u64 = 0;
    let mut window = 0u64;
    let mut window_start = start;
    loop {
        let now = Instant::now();
        if now >= next_beat {
            send(&heartbeat())?;
            next_beat += Duration::from_secs(1);
        }
        if now >= window_start + Duration::from_secs(1) {
            out.attitude_per_s.push(window);
            window = 0;
            window_start += Duration::from_secs(1);
        }
        if now < end && now >= next_request {
            next_request += period;
            k += 1;
            match (k % 2, param_count) {
                (0, Some(count)) if count >= 4 => {
                    // The upper half of the list, where a restarted PARAM_REQUEST_LIST does not get.
                    let half = count / 2;
                    let index = half + (k / 2 % u64::from(count - half)) as u16;
                    send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                        param_index: index as i16,
                        target_system: 1,
                        target_component: 1,
                        param_id: "".into(),
                    }))?;
                    pending_params.entry(index).or_default().push_back(now);
                }
                (0, _) => {
                    // The list's length comes with the first PARAM_VALUE: ask for index 0, untimed.
                    send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                        param_index: 0,
                        target_system: 1,
                        target_component: 1,
                        param_id: "".into(),
                    }))?;
                }
                _ => {
                    send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                        param1: 148.0,
                        param2: 0.0,
                        param3: 0.0,
                        param4: 0.0,
                        param5: 0.0,
                        param6: 0.0,
                        param7: 0.0,
                        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
                        target_system: 1,
                        target_component: 1,
                        confirmation: 0,
                    }))?;
                    pending_cmds.push_back(now);
                }
            }
        }
        // Requests given up on.
        let expired = |t: &Instant| now.saturating_duration_since(*t) > LOST_AFTER;
        while pending_cmds.front().is_some_and(expired) {
            pending_cmds.pop_front();
            out.lost += 1;
        }
        for q in pending_params.values_mut() {
            while q.front().is_some_and(expired) {
                q.pop_front();
                out.lost += 1;
            }
        }
        let waiting = !pending_cmds.is_empty() || pending_params.values().any(|q| !q.is_empty());
        if now >= end && !waiting {
            break;
        }
        let wake = [next_beat, next_request, window_start + Duration::from_secs(1), now + Duration::from_millis(20)]
            .into_iter()
            .min()
            .unwrap_or(now);
        sock.set_read_timeout(Some(wake.saturating_duration_since(now).max(Duration::from_micros(100))))?;
        let Ok((n, _)) = sock.recv_from(&mut buf) else { continue };
        let got = Instant::now();
        decoded.clear();
        undecodable.clear();
        decode_datagram(&buf[..n], &mut decoded, &mut undecodable);
        for d in &decoded {
            if d.header.system_id != 1 {
                continue;
            }
            match &d.message {
                MavMessage::ATTITUDE(_) => window += 1,
                MavMessage::PARAM_VALUE(p) => {
                    param_count.get_or_insert(p.param_count);
                    if let Some(t) = pending_params.get_mut(&p.param_index).and_then(VecDeque::pop_front) {
                        out.delays_ms.push((got - t).as_secs_f64() * 1e3);
                    }
                }
                MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                    if let Some(t) = pending_cmds.pop_front() {
                        out.delays_ms.push((got - t).as_secs_f64() * 1e3);
                    }
                }
                _ => {}
            }
        }
    }
    if let Some(pid) = args.pid {
        out.vm_hwm_kb = proc_status(pid, "VmHWM:");
        out.vm_rss_kb = proc_status(pid, "VmRSS:");
    }
    Ok(out)
}

/// The kernel's count of datagrams dropped on a full receive buffer, for the local UDP port `port`.
fn kernel_drops(port: u16) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/net/udp").ok()?;
    let hex = format!(":{port:04X}");
    text.lines().skip(1).find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        (f.get(1)?.ends_with(&hex)).then(|| f.last()?.parse().ok())?
    })
}

/// Each CPU's stolen time so far (USER_HZ ticks: the time the hypervisor ran something else on it, /proc/stat).
fn steal_ticks() -> Vec<u64> {
    let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    text.lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .map(|l| l.split_whitespace().nth(8).and_then(|v| v.parse().ok()).unwrap_or(0))
        .collect()
}

/// Until `stop`: the most time (ms) any one CPU had stolen within a 200 ms window. A stolen vCPU stops whatever
/// runs on it (the daemon's reader or simulation thread) while the other goes on (the flood): what no code in the
/// daemon can make up for.
fn watch_steal(stop: &AtomicBool) -> f64 {
    const SAMPLE: Duration = Duration::from_millis(20);
    const WINDOW: usize = 10;
    let ms_per_tick = 10.0; // USER_HZ is 100 on Linux
    let mut history: VecDeque<Vec<u64>> = VecDeque::new();
    let mut worst = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let now = steal_ticks();
        if let Some(old) = history.front() {
            worst = worst.max(now.iter().zip(old).map(|(n, o)| n.saturating_sub(*o)).max().unwrap_or(0));
        }
        history.push_back(now);
        if history.len() > WINDOW {
            history.pop_front();
        }
        std::thread::sleep(SAMPLE);
    }
    worst as f64 * ms_per_tick
}

/// The daemon's exit summary: how late (ms) its worst simulation tick started.
fn worst_tick_late(stderr: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(stderr).ok()?;
    let at = text.find("worst start ")? + "worst start ".len();
    text[at..].split(' ').next()?.parse().ok()
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map(|a| a.port()).expect("a free UDP port")
}

/// A number after `label` in `line` ("12 rate-limited" → label " rate-limited", the number before it).
fn number_before(line: &str, label: &str) -> Option<u64> {
    let at = line.find(label)?;
    line[..at].rsplit(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
}

/// The daemon's per-link counters from its exit summary: (inbound dropped, rate-limited, outbound dropped).
fn link_summary(stderr: &Path, port: u16) -> Option<(u64, u64, u64, u64)> {
    let f = std::fs::File::open(stderr).ok()?;
    let key = format!("link udpin:127.0.0.1:{port}:");
    let line = BufReader::new(f).lines().map_while(Result::ok).find(|l| l.contains(&key))?;
    Some((
        number_before(&line, " datagrams, ")?,
        number_before(&line, " inbound queue full")?,
        number_before(&line, " rate-limited")?,
        number_before(&line, " dropped on a full queue")?,
    ))
}

fn start_daemon(bin: &Path, ports: [u16; 2], stderr: &Path) -> std::io::Result<Child> {
    Command::new(bin)
        .args(["sitl", "--speed", "1"])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{}", ports[0])])
        .args(["--mavlink", &format!("udpin:127.0.0.1:{}", ports[1])])
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(stderr)?)
        .spawn()
}

fn stop_daemon(child: &mut Child) {
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn check(args: &CheckArgs) -> std::io::Result<bool> {
    let kinds = if args.kinds.is_empty() {
        vec![Kind::Heartbeat, Kind::ParamList, Kind::Garbage, Kind::BadCrc]
    } else {
        args.kinds.clone()
    };
    let mut scenarios: Vec<(Option<Kind>, bool)> = vec![(None, true)];
    for k in kinds {
        scenarios.push((Some(k), true));
        scenarios.push((Some(k), false));
    }
    let dir = std::env::temp_dir().join(format!("supertwist-flood-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    println!(
        "flood: {} datagrams/s offered for {} s per scenario, {} thread(s); victim {} Hz; daemon --speed 1; {} cores",
        args.rate,
        args.seconds,
        args.threads,
        args.hz,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!(
        "| flood | link | sent/s | read/s | rate-limited | kernel drops | replies | p50 ms | p99 ms | max ms | lost \
         | ATTITUDE/s min (of {:.0}) | VmHWM MB | out dropped | in dropped | tick late max ms | vCPU stolen ms |",
        ATTITUDE_HZ
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut ok = true;
    for (i, (kind, same)) in scenarios.iter().enumerate() {
        let ports = [free_port(), free_port()];
        let stderr = dir.join(format!("daemon-{i}.stderr"));
        let mut child = start_daemon(&args.bin, ports, &stderr)?;
        let victim_to: SocketAddr = ([127, 0, 0, 1], ports[0]).into();
        let flood_to: SocketAddr = ([127, 0, 0, 1], if *same { ports[0] } else { ports[1] }).into();
        // Wait until the daemon answers before timing anything.
        let warm = victim(&VictimArgs { to: victim_to, hz: 20.0, seconds: 1.0, speed: 1.0, pid: None })?;
        if warm.delays_ms.is_empty() {
            stop_daemon(&mut child);
            eprintln!("the daemon did not answer; its log: {}", stderr.display());
            return Ok(false);
        }
        let stop = AtomicBool::new(false);
        let vargs = VictimArgs { to: victim_to, hz: args.hz, seconds: args.seconds, speed: 1.0, pid: Some(child.id()) };
        let (v, (sent, _errors), stolen) = std::thread::scope(|s| {
            let steal = s.spawn(|| watch_steal(&stop));
            let flood = s.spawn(|| match kind {
                Some(k) => send(
                    &SendArgs {
                        to: flood_to,
                        rate: args.rate,
                        kind: *k,
                        threads: args.threads,
                        sources: 1,
                        batch: args.batch,
                        seconds: args.seconds,
                    },
                    &stop,
                ),
                None => (0, 0),
            });
            let v = victim(&vargs);
            stop.store(true, Ordering::Relaxed);
            (v, flood.join().unwrap_or((0, 0)), steal.join().unwrap_or(f64::NAN))
        });
        let v = v?;
        let drops = kernel_drops(flood_to.port());
        stop_daemon(&mut child);
        let flood_link = link_summary(&stderr, flood_to.port());
        let victim_link = link_summary(&stderr, victim_to.port());
        let other = link_summary(&stderr, if *same { ports[1] } else { ports[0] });
        let out_dropped = victim_link.map_or(0, |l| l.3) + other.map_or(0, |l| l.3);
        let p99 = v.quantile(0.99);
        let min_att = v.attitude_per_s.iter().skip(1).copied().min().unwrap_or(0);
        let hwm_mb = v.vm_hwm_kb.map_or(f64::NAN, |k| k as f64 / 1024.0);
        let in_dropped = victim_link.map_or(u64::MAX, |l| l.1);
        let late = worst_tick_late(&stderr).unwrap_or(f64::NAN);
        println!(
            "| {} | {} | {:.0} | {:.0} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.1} | {} | {} | {:.1} | {:.0} |",
            kind.map_or("none".to_string(), |k| format!("{k:?}").to_lowercase()),
            if kind.is_none() {
                "-"
            } else if *same {
                "same"
            } else {
                "other"
            },
            sent as f64 / args.seconds,
            flood_link.map_or(f64::NAN, |l| l.0 as f64 / (args.seconds + 1.0)),
            flood_link.map_or(0, |l| l.2),
            drops.map_or("?".into(), |d| d.to_string()),
            v.delays_ms.len(),
            v.quantile(0.5),
            p99,
            v.quantile(1.0),
            v.lost,
            min_att,
            hwm_mb,
            out_dropped,
            in_dropped,
            late,
            stolen
        );
        ok &= p99 <= 50.0
            && v.lost == 0
            && hwm_mb <= 30.0
            && out_dropped == 0
            && in_dropped == 0
            && (min_att as f64) >= v.attitude_expected * 0.9;
    }
    println!(
        "(read/s: datagrams the daemon read from the flooded socket over the scenario and its 1 s warm-up; tick late: \
         the daemon's worst simulation tick start after its deadline; vCPU stolen: the most time one CPU was taken \
         by the hypervisor within 200 ms, /proc/stat)"
    );
    println!(
        "targets: p99 <= 50 ms, no reply lost, VmHWM <= 30 MB, no telemetry dropped: {}",
        if ok { "met" } else { "NOT met" }
    );
    Ok(ok)
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::Send(a) => {
            let (n, e) = send(&a, &AtomicBool::new(false));
            println!("sent {n} datagrams ({:.0}/s), {e} send errors", n as f64 / a.seconds);
            Ok(true)
        }
        Cmd::Victim(a) => victim(&a).map(|v| {
            println!(
                "{} replies: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; {} lost; ATTITUDE/s {:?} (expected {:.0}); \
                 VmHWM {:?} kB, VmRSS {:?} kB",
                v.delays_ms.len(),
                v.quantile(0.5),
                v.quantile(0.99),
                v.quantile(1.0),
                v.lost,
                v.attitude_per_s,
                v.attitude_expected,
                v.vm_hwm_kb,
                v.vm_rss_kb
            );
            v.lost == 0
        }),
        Cmd::Check(a) => check(&a),
    };
    match result {
        Ok(true) => std::process::ExitCode::SUCCESS,
        Ok(false) => std::process::ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
