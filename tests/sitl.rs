//! End-to-end tests of the SITL daemon: started in-process on `127.0.0.1:0` at high speed through
//! [`daemon::run`] with a shutdown future, driven over a real UDP socket with the mavlink crate; the link layer's
//! peer table and a shared link's routing through [`link::Hub`]; and the `sitl` command itself (exit statuses, SIGTERM, records). No test
//! sleeps for a result: each loops receiving (or polling a counter) until the condition holds or a deadline passes.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use mavlink::Message;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavMissionResult,
    MavMissionType, MavModeFlag, MavProtocolCapability, MavResult, MavSeverity, MavState, MavType,
    PARAM_REQUEST_READ_DATA, STATUSTEXT_DATA,
};
use mavlink::{MavHeader, MavlinkReader};
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;
use tokio::time::{Instant, timeout};

mod common;

use common::{SYSTEM_ID, command_long, position_setpoint};
use supertwist::link::{self, BoundLink, Endpoint, Hub, LinkCounters, LinkError, LinkSpec, LinkStats, PortSpec};
use supertwist::sitl::{self, SitlConfig, SitlError, Speed, Summary, VehicleSpec};

const BIN: &str = env!("CARGO_BIN_EXE_supertwist");
/// Longest wait for anything the daemon should do (wall time); generous for loaded CI machines.
const PATIENCE: Duration = Duration::from_secs(20);

fn manifest_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn config(speed: Speed, log_dir: Option<PathBuf>) -> SitlConfig {
    common::sitl_config(speed, VehicleSpec { log_dir, ..common::vehicle_spec() })
}

/// A daemon running in this process on one `udpin:127.0.0.1:0` link.
struct Daemon {
    addr: SocketAddr,
    counters: Arc<LinkCounters>,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<Summary, SitlError>>,
}

impl Daemon {
    fn start(speed: Speed, log_dir: Option<PathBuf>) -> Daemon {
        let link = BoundLink::bind(LinkSpec::parse("udpin:127.0.0.1:0").unwrap()).unwrap();
        let addr = link.local_addr();
        let counters = link.counters();
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(sitl::run(config(speed, log_dir), vec![vec![link]], async {
            let _ = stopped.await;
        }));
        Daemon { addr, counters, stop: Some(stop), task }
    }

    async fn stop(mut self) -> Summary {
        let _ = self.stop.take().unwrap().send(());
        timeout(PATIENCE, self.task).await.expect("the daemon stops").expect("no panic").expect("clean shutdown")
    }

    /// Polls the link's counters until `cond` holds.
    async fn wait_for(&self, what: &str, cond: impl Fn(&LinkStats) -> bool) -> LinkStats {
        let deadline = Instant::now() + PATIENCE;
        loop {
            let s = self.counters.snapshot();
            if cond(&s) {
                return s;
            }
            assert!(Instant::now() < deadline, "timed out waiting for {what}; counters: {s}");
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
}

/// A ground station's heartbeat.
fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn frame(msg: &MavMessage, sequence: u8) -> Vec<u8> {
    let mut buf = Vec::new();
    let header = MavHeader { system_id: 255, component_id: 190, sequence };
    mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
    buf
}

/// Every message in one datagram.
fn decode(buf: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut reader = MavlinkReader::new(buf);
    let mut out = Vec::new();
    while let Ok(m) = reader.read_any_message::<MavMessage>() {
        out.push(m);
    }
    out
}

/// Sends a heartbeat every 100 ms (as a ground station does) and receives until a message matching `want` arrives
/// from our system.
async fn heartbeat_until(
    sock: &UdpSocket,
    to: SocketAddr,
    want: impl Fn(&MavMessage) -> bool,
) -> (MavHeader, MavMessage) {
    let deadline = Instant::now() + PATIENCE;
    let mut buf = vec![0u8; 65_536];
    let mut seq = 0u8;
    let mut next_beat = Instant::now();
    loop {
        let now = Instant::now();
        assert!(now < deadline, "timed out waiting for a message from the daemon");
        if now >= next_beat {
            sock.send_to(&frame(&gcs_heartbeat(), seq), to).await.unwrap();
            seq = seq.wrapping_add(1);
            next_beat = now + Duration::from_millis(100);
        }
        if let Ok(Ok((n, _))) = timeout(next_beat - Instant::now(), sock.recv_from(&mut buf)).await {
            for (h, m) in decode(&buf[..n]) {
                if h.system_id == u32::from(SYSTEM_ID) && want(&m) {
                    return (h, m);
                }
            }
        }
    }
}

async fn client() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.unwrap()
}

#[tokio::test]
async fn answers_a_heartbeat_with_its_own() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let sock = client().await;
    let (h, m) = heartbeat_until(&sock, d.addr, |m| matches!(m, MavMessage::HEARTBEAT(_))).await;
    assert_eq!(h.component_id, 1);
    let MavMessage::HEARTBEAT(hb) = m else { unreachable!() };
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    let s = d.stop().await;
    assert!(s.vehicles[0].links[0].1.messages_in >= 1);
    assert!(s.vehicles[0].links[0].1.messages_out >= 1);
}

#[tokio::test]
async fn malformed_bytes_are_counted_and_dropped() {
    let d = Daemon::start(Speed::Max, None);
    let sock = client().await;
    let good = frame(&gcs_heartbeat(), 1);
    let mut bad_crc = good.clone();
    let n = bad_crc.len();
    bad_crc[n - 2] ^= 0x55;
    let truncated = good[..good.len() - 3].to_vec();
    let mut mixed = b"\x00\x01garbage\xfd".to_vec();
    mixed.extend(&good);
    mixed.extend(&good[..5]);
    for datagram in [b"not mavlink at all".to_vec(), bad_crc, truncated, vec![0xfe], vec![0xfd; 300], mixed] {
        sock.send_to(&datagram, d.addr).await.unwrap();
    }
    let s = d.wait_for("six datagrams", |s| s.datagrams_in >= 6).await;
    assert_eq!(s.messages_in, 1, "{s}");
    assert_eq!(s.datagrams_without_message, 5, "{s}");
    assert!(s.garbage >= 2, "{s}");
    assert!(s.bad_crc >= 1, "{s}");
    assert!(s.truncated >= 3, "{s}");
    // Still decoding after all that: a clean frame is taken.
    sock.send_to(&frame(&gcs_heartbeat(), 2), d.addr).await.unwrap();
    d.wait_for("the clean frame", |s| s.messages_in >= 2).await;
    let s = d.stop().await;
    assert_eq!(s.vehicles[0].links[0].1.messages_in, 2);
}

#[tokio::test]
async fn keeps_answering_after_malformed_bytes() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let sock = client().await;
    let good = frame(&gcs_heartbeat(), 1);
    let mut bad_crc = good.clone();
    bad_crc[12] ^= 0xff;
    for datagram in [b"\xfd\xfe\xfd garbage".to_vec(), bad_crc, good[..6].to_vec()] {
        sock.send_to(&datagram, d.addr).await.unwrap();
    }
    heartbeat_until(&sock, d.addr, |m| matches!(m, MavMessage::HEARTBEAT(_))).await;
    let s = d.stop().await;
    assert!(s.vehicles[0].links[0].1.dropped() >= 3, "{}", s.vehicles[0].links[0].1);
}

#[test]
fn bad_urls_are_refused_with_a_reason() {
    for (url, says) in [
        ("tcp:127.0.0.1:5760", "unknown scheme"),
        ("udpin:127.0.0.1", "no port"),
        ("udpin:127.0.0.1:70000", "not a port"),
        ("udpout:127.0.0.1:0", "udpout needs"),
        ("udpin::14550", "no host"),
        ("14550", "no scheme"),
    ] {
        match LinkSpec::parse(url) {
            Err(e @ LinkError::BadUrl { .. }) => {
                let text = e.to_string();
                assert!(text.contains(url) && text.contains(says), "{url}: {text}");
            }
            other => panic!("{url}: {other:?}"),
        }
    }
}

#[test]
fn a_busy_port_is_an_error_that_names_it() {
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let spec = LinkSpec::parse(&format!("udpin:{addr}")).unwrap();
    let err = BoundLink::bind(spec).unwrap_err();
    assert!(matches!(err, LinkError::Bind { .. }));
    assert!(err.to_string().contains(&addr.to_string()), "{err}");
}

#[test]
fn the_command_exits_2_on_a_bad_url_or_a_busy_port() {
    let out = Command::new(BIN)
        .current_dir(manifest_dir())
        .args(["sitl", "--mavlink", "udpin:127.0.0.1:0", "--mavlink", "bogus:1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bogus:1"));

    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let out = Command::new(BIN)
        .current_dir(manifest_dir())
        .args(["sitl", "--mavlink", &format!("udpin:{addr}")])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&addr.to_string()), "{err}");
}

#[tokio::test]
async fn log_dir_gets_a_tlog_and_a_flight_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let d = Daemon::start(Speed::Factor(20.0), Some(tmp.path().to_path_buf()));
    let sock = client().await;
    let t0 = link::unix_time_us();
    for seq in 0..3 {
        sock.send_to(&frame(&gcs_heartbeat(), seq), d.addr).await.unwrap();
    }
    // And something sent: a tick has run, so `flight.csv` has a row (on a loaded machine the three can all arrive
    // before the first tick).
    d.wait_for("three messages and telemetry", |s| s.messages_in >= 3 && s.messages_out >= 1).await;
    let s = d.stop().await;
    let t1 = link::unix_time_us();

    let tlog = std::fs::read(tmp.path().join("mavlink.tlog")).unwrap();
    let records = link::read_tlog(&tlog).expect("every record is a timestamp and a frame");
    let ours = s.vehicles[0].links[0].1.messages_out as usize;
    assert_eq!(records.len(), 3 + ours);
    for (ts, _, _) in &records {
        assert!((t0..=t1).contains(ts), "timestamp {ts} outside [{t0}, {t1}]");
    }
    let from_gcs: Vec<u8> = records.iter().filter(|(_, h, _)| h.system_id == 255).map(|(_, h, _)| h.sequence).collect();
    assert_eq!(from_gcs, [0, 1, 2]);
    assert!(records.windows(2).all(|w| w[0].0 <= w[1].0), "timestamps in order");

    let csv = std::fs::read_to_string(tmp.path().join("flight.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(supertwist::report::csv::HEADER));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, s.ticks);
    assert!(rows.first().is_some_and(|r| r.starts_with("0.0,")), "{:?}", rows.first());
}

/// The link layer alone: a udpin link answers every peer heard from; a udpout link sends to its target unasked.
#[tokio::test]
async fn links_send_to_every_peer() {
    let listen = BoundLink::bind(LinkSpec::parse("udpin:127.0.0.1:0").unwrap()).unwrap();
    let addr = listen.local_addr();
    let (a, b, c) = (client().await, client().await, client().await);
    let out_link = BoundLink::bind(LinkSpec::parse(&format!("udpout:{}", c.local_addr().unwrap())).unwrap()).unwrap();
    let counters = listen.counters();
    let (in_tx, mut in_rx) = mpsc::channel(16);
    let port = |link, inbound| PortSpec { system_id: SYSTEM_ID, link, signing: None, tlog: None, inbound };
    let endpoints = vec![
        Endpoint { link: listen, ports: vec![port(0, in_tx.clone())] },
        Endpoint { link: out_link, ports: vec![port(1, in_tx)] },
    ];
    let (hub, sender) = Hub::start(endpoints).unwrap();
    let (p0, p1) = (hub.port(0, 0).unwrap(), hub.port(1, 0).unwrap());

    a.send_to(&frame(&gcs_heartbeat(), 0), addr).await.unwrap();
    b.send_to(&frame(&gcs_heartbeat(), 0), addr).await.unwrap();
    for _ in 0..2 {
        let m = timeout(PATIENCE, in_rx.recv()).await.unwrap().unwrap();
        assert_eq!(m.link, 0);
        assert_eq!(m.header.system_id, 255);
    }
    let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_INFO,
        text: "hello".into(),
        id: 0,
        chunk_seq: 0,
    });
    sender.send(vec![(p0, text.clone()), (p0, text.clone()), (p1, text)], |p| panic!("port {p} dropped"));
    let mut buf = vec![0u8; 2048];
    for (name, sock, expect) in [("a", &a, 2), ("b", &b, 2), ("c", &c, 1)] {
        let mut seqs = Vec::new();
        while seqs.len() < expect {
            let (n, from) = timeout(PATIENCE, sock.recv_from(&mut buf)).await.expect(name).unwrap();
            let msgs = decode(&buf[..n]);
            assert_eq!(msgs.len(), 1);
            let (h, m) = &msgs[0];
            assert_eq!((h.system_id, h.component_id), (1, 1));
            assert!(matches!(m, MavMessage::STATUSTEXT(_)));
            if name != "c" {
                assert_eq!(from, addr);
            }
            seqs.push(h.sequence);
        }
        if expect == 2 {
            assert_eq!(seqs[1], seqs[0].wrapping_add(1), "sequence per link");
        }
    }
    drop(sender);
    let stats = tokio::task::spawn_blocking(move || hub.finish()).await.unwrap();
    assert_eq!(stats[0].messages_out, 2);
    assert_eq!(stats[0].datagrams_out, 4);
    assert_eq!(stats[0].peers, 2);
    assert_eq!(counters.snapshot(), stats[0]);
    assert_eq!(stats[1].messages_out, 1);
}

/// A link shared by two vehicles (`--layout shared`): a message goes to the vehicle its target_system names, a
/// broadcast to both, one for no vehicle there to none (counted); each vehicle's frames carry its own system id
/// and its own sequence, to every peer of the link.
#[tokio::test]
async fn a_shared_link_routes_by_target_system() {
    let listen = BoundLink::bind(LinkSpec::parse("udpin:127.0.0.1:0").unwrap()).unwrap();
    let addr = listen.local_addr();
    let gcs = client().await;
    let (tx1, mut rx1) = mpsc::channel(16);
    let (tx2, mut rx2) = mpsc::channel(16);
    let port = |system_id, inbound| PortSpec { system_id, link: 0, signing: None, tlog: None, inbound };
    let (hub, sender) = Hub::start(vec![Endpoint { link: listen, ports: vec![port(1, tx1), port(2, tx2)] }]).unwrap();
    // A broadcast (a HEARTBEAT has no target), then a command for vehicle 2, then one for vehicle 7 (not here).
    gcs.send_to(&frame(&gcs_heartbeat(), 0), addr).await.unwrap();
    gcs.send_to(&command_frame(2, 1), addr).await.unwrap();
    gcs.send_to(&command_frame(7, 2), addr).await.unwrap();
    let got1 = timeout(PATIENCE, rx1.recv()).await.unwrap().unwrap();
    assert!(matches!(got1.message, link::Received::Message(MavMessage::HEARTBEAT(_))));
    let got2 = timeout(PATIENCE, rx2.recv()).await.unwrap().unwrap();
    assert!(matches!(got2.message, link::Received::Message(MavMessage::HEARTBEAT(_))));
    let got2 = timeout(PATIENCE, rx2.recv()).await.unwrap().unwrap();
    assert!(matches!(got2.message, link::Received::Message(MavMessage::COMMAND_LONG(ref c)) if c.target_system == 2));
    let counters = hub_counters_when(&hub, |s| s.not_routed == 1).await;
    assert_eq!(counters.messages_in, 3);
    assert!(rx1.try_recv().is_err(), "vehicle 1 got only the broadcast");

    let text = |s: &str| {
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_INFO,
            text: s.into(),
            id: 0,
            chunk_seq: 0,
        })
    };
    let (p1, p2) = (hub.port(0, 0).unwrap(), hub.port(0, 1).unwrap());
    sender.send(vec![(p1, text("one")), (p2, text("two")), (p2, text("two again"))], |p| panic!("{p} dropped"));
    let mut buf = vec![0u8; 2048];
    let mut seen = Vec::new();
    while seen.len() < 3 {
        let (n, _) = timeout(PATIENCE, gcs.recv_from(&mut buf)).await.unwrap().unwrap();
        for (h, _) in decode(&buf[..n]) {
            seen.push((h.system_id, h.sequence));
        }
    }
    assert_eq!(seen, [(1, 0), (2, 0), (2, 1)], "each vehicle's own system id and sequence");
    drop(sender);
    let stats = tokio::task::spawn_blocking(move || hub.finish()).await.unwrap();
    assert_eq!(stats[0].messages_out, 3);
}

/// A COMMAND_LONG (a request for AUTOPILOT_VERSION) for `target`, from the ground station.
fn command_frame(target: u8, sequence: u8) -> Vec<u8> {
    let mut c = command_long(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    if let MavMessage::COMMAND_LONG(d) = &mut c {
        d.target_system = target;
    }
    frame(&c, sequence)
}

/// The hub's first link's counters once `cond` holds (or after [`PATIENCE`]).
async fn hub_counters_when(hub: &Hub, cond: impl Fn(&LinkStats) -> bool) -> LinkStats {
    let deadline = Instant::now() + PATIENCE;
    loop {
        let s = hub.counters(0).expect("the hub has a first link");
        if cond(&s) || Instant::now() > deadline {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The real command: prints how to connect, runs until SIGTERM, exits 0 and leaves its records flushed.
#[cfg(unix)]
#[test]
fn sigterm_stops_the_command_cleanly() {
    use std::io::{BufRead, BufReader};
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(BIN)
        .current_dir(manifest_dir())
        .args(["sitl", "--speed", "20", "--mavlink", "udpin:127.0.0.1:0", "--log-dir"])
        .arg(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut text = String::new();
    while !text.contains("MAVSDK") {
        assert!(stdout.read_line(&mut text).unwrap() > 0, "stdout ended: {text}");
    }
    assert!(text.contains("system 1"), "{text}");
    assert!(text.contains("mavutil.mavlink_connection('udpout:127.0.0.1:"), "{text}");
    // Flying: a heartbeat sent to the daemon's port is answered (a SIGTERM before the first tick would leave a
    // flight.csv of its header alone, rightly).
    let port: u16 = text
        .split("mavutil.mavlink_connection('udpout:127.0.0.1:")
        .nth(1)
        .and_then(|rest| rest.split('\'').next())
        .and_then(|p| p.parse().ok())
        .expect("the banner names the port");
    let gcs = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    gcs.set_read_timeout(Some(PATIENCE)).unwrap();
    let mut frame = Vec::new();
    let header = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    mavlink::write_v2_msg(&mut frame, header, &gcs_heartbeat()).unwrap();
    gcs.send_to(&frame, ("127.0.0.1", port)).unwrap();
    let mut buf = [0u8; 512];
    assert!(gcs.recv_from(&mut buf).is_ok(), "no answer from the daemon");
    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let deadline = std::time::Instant::now() + PATIENCE;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(std::time::Instant::now() < deadline, "the daemon did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(status.code(), Some(0));
    let csv = std::fs::read_to_string(tmp.path().join("flight.csv")).unwrap();
    assert!(csv.lines().count() > 1);
    link::read_tlog(&std::fs::read(tmp.path().join("mavlink.tlog")).unwrap()).unwrap();
    assert!(Path::new(&tmp.path().join("mavlink.tlog")).exists());
}

/// A scripted ground station: heartbeats at 10 Hz and, while set, a setpoint stream at 200 Hz (wall time).
struct Gcs {
    sock: UdpSocket,
    to: SocketAddr,
    seq: u8,
    setpoint: Option<MavMessage>,
    next_beat: Instant,
    next_setpoint: Instant,
    buf: Vec<u8>,
}

impl Gcs {
    async fn new(to: SocketAddr) -> Gcs {
        let now = Instant::now();
        Gcs {
            sock: client().await,
            to,
            seq: 0,
            setpoint: None,
            next_beat: now,
            next_setpoint: now,
            buf: vec![0; 65_536],
        }
    }

    async fn send(&mut self, msg: &MavMessage) {
        self.sock.send_to(&frame(msg, self.seq), self.to).await.unwrap();
        self.seq = self.seq.wrapping_add(1);
    }

    /// Receives (keeping the heartbeat and setpoint streams going) until `pick` accepts a message from our system.
    async fn until<T>(&mut self, what: &str, mut pick: impl FnMut(&MavMessage) -> Option<T>) -> T {
        let deadline = Instant::now() + PATIENCE;
        loop {
            let now = Instant::now();
            assert!(now < deadline, "timed out waiting for {what}");
            if now >= self.next_beat {
                self.send(&gcs_heartbeat()).await;
                self.next_beat = now + Duration::from_millis(100);
            }
            if now >= self.next_setpoint
                && let Some(sp) = self.setpoint.clone()
            {
                self.send(&sp).await;
                self.next_setpoint = now + Duration::from_millis(5);
            }
            let wake = if self.setpoint.is_some() { self.next_beat.min(self.next_setpoint) } else { self.next_beat };
            if let Ok(Ok((n, _))) =
                timeout(wake.saturating_duration_since(Instant::now()), self.sock.recv_from(&mut self.buf)).await
            {
                for (h, m) in decode(&self.buf[..n]) {
                    if h.system_id == u32::from(SYSTEM_ID)
                        && let Some(t) = pick(&m)
                    {
                        return t;
                    }
                }
            }
        }
    }

    /// Sends a COMMAND_LONG and returns the result of its COMMAND_ACK.
    async fn command(&mut self, command: MavCmd, p: [f32; 7]) -> MavResult {
        self.send(&command_long(command, p)).await;
        self.until(&format!("the ACK of {command:?}"), |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
            _ => None,
        })
        .await
    }
}

/// PX4's custom_mode of a main mode and sub mode.
const fn px4_mode(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

/// Arm, take off, OFFBOARD 5 m north, hold when the setpoints stop, land, auto-disarm: over UDP at 20x.
#[tokio::test]
async fn flies_offboard_over_udp_and_lands() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let mut gcs = Gcs::new(d.addr).await;
    gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;

    assert_eq!(
        gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let takeoff = [0., 0., 0., f32::NAN, f32::NAN, f32::NAN, 488.0 + 2.5];
    assert_eq!(gcs.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff).await, MavResult::MAV_RESULT_ACCEPTED);
    gcs.until("2.3 m up", |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if p.z < -2.3 => Some(()),
        _ => None,
    })
    .await;

    // OFFBOARD needs the setpoint stream first, as PX4's does.
    gcs.setpoint = Some(position_setpoint(5.0, 0.0, -2.5, None));
    let offboard = [f32::from(1u8), 6.0, 0., 0., 0., 0., 0.];
    let deadline = Instant::now() + PATIENCE;
    while gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, offboard).await != MavResult::MAV_RESULT_ACCEPTED {
        assert!(Instant::now() < deadline, "OFFBOARD never accepted");
        gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;
    }
    gcs.until("OFFBOARD in the heartbeat", |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == px4_mode(6, 0) => Some(()),
        _ => None,
    })
    .await;
    let p = gcs
        .until("5 m north", |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if (p.x - 5.0).abs() < 0.2 && p.y.abs() < 0.2 => Some(p.clone()),
            _ => None,
        })
        .await;
    assert!((p.z + 2.5).abs() < 0.3, "{p:?}");

    // Setpoints stop: hold (AUTO.LOITER) after COM_OF_LOSS_T.
    gcs.setpoint = None;
    gcs.until("the setpoint-loss hold", |m| match m {
        MavMessage::HEARTBEAT(h) if h.custom_mode == px4_mode(4, 3) => Some(()),
        _ => None,
    })
    .await;

    assert_eq!(gcs.command(MavCmd::MAV_CMD_NAV_LAND, [0.; 7]).await, MavResult::MAV_RESULT_ACCEPTED);
    gcs.until("landed", |m| match m {
        MavMessage::EXTENDED_SYS_STATE(s) if s.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND => Some(()),
        _ => None,
    })
    .await;
    gcs.until("auto-disarm", |m| match m {
        MavMessage::HEARTBEAT(h) if !h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED) => Some(()),
        _ => None,
    })
    .await;
    let s = d.stop().await;
    assert_eq!(s.vehicles[0].protocol.setpoints_refused, 0);
    assert_eq!(s.vehicles[0].links[0].1.dropped(), 0);
}

/// A COMMAND_LONG frame whose command id the dialect's enum does not know, with a valid checksum.
fn unknown_command_frame(command: u16) -> Vec<u8> {
    let mut payload = vec![0u8; 33];
    payload[28..30].copy_from_slice(&command.to_le_bytes());
    payload[30] = SYSTEM_ID;
    payload[31] = 1;
    let mut f = vec![0xfd, payload.len() as u8, 0, 0, 0, 255, 190, 76, 0, 0];
    f.extend(&payload);
    let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(76));
    f.extend(crc.to_le_bytes());
    f
}

/// Unknown commands (known to the enum or not) get UNSUPPORTED; a parameter reads back.
#[tokio::test]
async fn unknown_commands_are_unsupported_and_parameters_read() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let mut gcs = Gcs::new(d.addr).await;
    gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;
    let r = gcs.command(MavCmd::MAV_CMD_DO_FLIGHTTERMINATION, [0.; 7]).await;
    assert!(matches!(r, MavResult::MAV_RESULT_UNSUPPORTED | MavResult::MAV_RESULT_DENIED), "{r:?}");

    // The ACK of a command the enum does not know cannot be decoded by the crate either: read its bytes.
    gcs.sock.send_to(&unknown_command_frame(54_321), d.addr).await.unwrap();
    let deadline = Instant::now() + PATIENCE;
    let mut buf = vec![0u8; 65_536];
    'wait: loop {
        assert!(Instant::now() < deadline, "no ACK for the unknown command");
        let (n, _) = timeout(PATIENCE, gcs.sock.recv_from(&mut buf)).await.unwrap().unwrap();
        let mut i = 0;
        while i + 12 <= n {
            let len = usize::from(buf[i + 1]);
            if buf[i] == 0xfd && buf[i + 7] == 77 && buf[i + 8] == 0 && buf[i + 9] == 0 {
                assert_eq!(&buf[i + 10..i + 10 + len.min(3)], &[0x31, 0xd4, 3][..len.min(3)]);
                break 'wait;
            }
            i += 12 + len;
        }
    }

    gcs.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: SYSTEM_ID,
        target_component: 1,
        param_id: "MIS_TAKEOFF_ALT".into(),
    }))
    .await;
    let v = gcs
        .until("PARAM_VALUE", |m| match m {
            MavMessage::PARAM_VALUE(p) if p.param_id.to_str().is_ok_and(|s| s == "MIS_TAKEOFF_ALT") => {
                Some(p.param_value)
            }
            _ => None,
        })
        .await;
    assert_eq!(v, 2.5);
    let s = d.stop().await;
    assert_eq!(s.vehicles[0].links[0].1.undecodable, 1);
}

/// A MISSION_ITEM_INT frame whose command the dialect's enum does not know, with a valid checksum.
fn unknown_mission_item_frame(command: u16) -> Vec<u8> {
    let item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        seq: 0,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        target_system: SYSTEM_ID,
        target_component: 1,
        x: 473_977_420,
        y: 85_455_940,
        z: 5.0,
        autocontinue: 1,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        current: 0,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    let mut payload = [0u8; 255];
    let n = mavlink::Message::ser(&item, mavlink::MavlinkVersion::V2, &mut payload);
    let mut payload = payload[..n.max(37)].to_vec();
    payload[30..32].copy_from_slice(&command.to_le_bytes());
    let mut f = vec![0xfd, payload.len() as u8, 0, 0, 0, 255, 190, 73, 0, 0];
    f.extend(&payload);
    let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(73));
    f.extend(crc.to_le_bytes());
    f
}

/// An upload whose item carries a command no dialect enum knows is refused UNSUPPORTED, not left to time out.
#[tokio::test]
async fn an_unknown_item_command_is_answered_unsupported() {
    let tmp = tempfile::tempdir().unwrap();
    let d = Daemon::start(Speed::Factor(20.0), Some(tmp.path().to_path_buf()));
    let mut gcs = Gcs::new(d.addr).await;
    gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;
    gcs.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 1,
        target_system: SYSTEM_ID,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }))
    .await;
    gcs.until("MISSION_REQUEST_INT 0", |m| match m {
        MavMessage::MISSION_REQUEST_INT(r) if r.seq == 0 => Some(()),
        _ => None,
    })
    .await;
    gcs.sock.send_to(&unknown_mission_item_frame(42_424), d.addr).await.unwrap();
    let result = gcs
        .until("the MISSION_ACK", |m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
        .await;
    assert_eq!(result, MavMissionResult::MAV_MISSION_UNSUPPORTED);
    let s = d.stop().await;
    assert_eq!(s.vehicles[0].links[0].1.undecodable, 1);
    // The .tlog has the frame as it came in, and still reads.
    let tlog = std::fs::read(tmp.path().join("mavlink.tlog")).unwrap();
    let frame = unknown_mission_item_frame(42_424);
    assert!(tlog.windows(frame.len()).any(|w| w == frame), "the undecodable frame is in the .tlog");
    assert!(!link::read_tlog(&tlog).unwrap().is_empty());
}

/// What QGroundControl and MAVSDK ask on connect: PROTOCOL_VERSION (MAV_CMD_REQUEST_PROTOCOL_VERSION, 519) and
/// AUTOPILOT_VERSION (REQUEST_MESSAGE 148), each after an ACCEPTED ACK, over UDP.
#[tokio::test]
#[allow(deprecated)] // PROTOCOL_VERSION, deprecated in common.xml and still asked for.
async fn answers_the_connect_handshake_of_a_ground_station() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let mut gcs = Gcs::new(d.addr).await;
    gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;

    gcs.send(&command_long(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION, [1.0, 0., 0., 0., 0., 0., 0.])).await;
    let mut acked = None;
    let v = gcs
        .until("PROTOCOL_VERSION", |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => {
                acked = Some(a.result);
                None
            }
            MavMessage::PROTOCOL_VERSION(v) => Some(v.clone()),
            _ => None,
        })
        .await;
    assert_eq!(acked, Some(MavResult::MAV_RESULT_ACCEPTED), "the ACK comes first");
    assert_eq!((v.version, v.min_version, v.max_version), (200, 100, 200));

    gcs.send(&command_long(MavCmd::MAV_CMD_REQUEST_MESSAGE, [148.0, 0., 0., 0., 0., 0., 0.])).await;
    let caps = gcs
        .until("AUTOPILOT_VERSION", |m| match m {
            MavMessage::AUTOPILOT_VERSION(v) => Some(v.capabilities),
            _ => None,
        })
        .await;
    for cap in [
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
    ] {
        assert!(caps.contains(cap), "{cap:?} missing from {caps:?}");
    }
    d.stop().await;
}

/// A geofence (an inclusion square and an exclusion circle) and two rally points uploaded over UDP with their
/// `mission_type`, then downloaded as they were sent, each reply carrying the plan type; a bad vertex count is
/// refused INVALID_PARAM1 and leaves the stored fence.
#[tokio::test]
async fn a_geofence_and_rally_points_upload_and_download_over_udp() {
    let d = Daemon::start(Speed::Factor(20.0), None);
    let mut gcs = Gcs::new(d.addr).await;
    gcs.until("a heartbeat", |m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(())).await;
    let item = |seq: u16, command, p1: f32, x: i32, y: i32, plan| MISSION_ITEM_INT_DATA {
        param1: p1,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x,
        y,
        z: 0.0,
        seq,
        command,
        target_system: SYSTEM_ID,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        current: 0,
        autocontinue: 1,
        mission_type: plan,
    };
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let rally = MavMissionType::MAV_MISSION_TYPE_RALLY;
    let (lat, lon, d_e7) = (473_977_420, 85_455_940, 3_000);
    let v = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
    let fence_items = vec![
        item(0, v, 4.0, lat - d_e7, lon - d_e7, fence),
        item(1, v, 4.0, lat - d_e7, lon + d_e7, fence),
        item(2, v, 4.0, lat + d_e7, lon + d_e7, fence),
        item(3, v, 4.0, lat + d_e7, lon - d_e7, fence),
        item(4, MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 6.0, lat + d_e7 / 2, lon, fence),
    ];
    let rally_items = vec![
        item(0, MavCmd::MAV_CMD_NAV_RALLY_POINT, 0.0, lat + d_e7, lon, rally),
        item(1, MavCmd::MAV_CMD_NAV_RALLY_POINT, 0.0, lat, lon + d_e7, rally),
    ];
    assert_eq!(upload_plan(&mut gcs, &fence_items).await, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(upload_plan(&mut gcs, &rally_items).await, MavMissionResult::MAV_MISSION_ACCEPTED);
    let mut bad = fence_items.clone();
    bad[2].param1 = 5.0;
    assert_eq!(upload_plan(&mut gcs, &bad).await, MavMissionResult::MAV_MISSION_INVALID_PARAM1);
    for sent in [fence_items, rally_items] {
        let got = download_plan(&mut gcs, sent[0].mission_type).await;
        assert_eq!(got, sent);
    }
    let s = d.stop().await;
    assert_eq!(s.vehicles[0].links[0].1.dropped(), 0);
}

/// Uploads `items` (all of one `mission_type`) and returns the MISSION_ACK's result.
async fn upload_plan(gcs: &mut Gcs, items: &[MISSION_ITEM_INT_DATA]) -> MavMissionResult {
    let plan = items[0].mission_type;
    gcs.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: SYSTEM_ID,
        target_component: 1,
        mission_type: plan,
        opaque_id: 0,
    }))
    .await;
    loop {
        let next = gcs
            .until("a request or the ACK", |m| match m {
                MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == plan => Some(Ok(r.seq)),
                MavMessage::MISSION_ACK(a) if a.mission_type == plan => Some(Err(a.mavtype)),
                _ => None,
            })
            .await;
        match next {
            Ok(seq) => gcs.send(&MavMessage::MISSION_ITEM_INT(items[usize::from(seq)].clone())).await,
            Err(result) => return result,
        }
    }
}

/// Downloads the plan of type `plan`, every reply of that type.
async fn download_plan(gcs: &mut Gcs, plan: MavMissionType) -> Vec<MISSION_ITEM_INT_DATA> {
    gcs.send(&MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: SYSTEM_ID,
        target_component: 1,
        mission_type: plan,
    }))
    .await;
    let count = gcs
        .until("MISSION_COUNT", |m| match m {
            MavMessage::MISSION_COUNT(c) if c.mission_type == plan => Some(c.count),
            _ => None,
        })
        .await;
    let mut items = Vec::new();
    for seq in 0..count {
        let req = MISSION_REQUEST_INT_DATA { seq, target_system: SYSTEM_ID, target_component: 1, mission_type: plan };
        gcs.send(&MavMessage::MISSION_REQUEST_INT(req)).await;
        let mut got = gcs
            .until("MISSION_ITEM_INT", |m| match m {
                MavMessage::MISSION_ITEM_INT(i) if i.seq == seq && i.mission_type == plan => Some(i.clone()),
                _ => None,
            })
            .await;
        // The vehicle addresses its items to us; ours were addressed to it.
        (got.target_system, got.target_component) = (SYSTEM_ID, 1);
        items.push(got);
    }
    gcs.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: SYSTEM_ID,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: plan,
        opaque_id: 0,
    }))
    .await;
    items
}
