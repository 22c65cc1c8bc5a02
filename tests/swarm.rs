//! A swarm in one process (`sitl --vehicles N`), run in-process: determinism across speeds, faults that stay with
//! the vehicle they hit, collisions, and the swarm file. The wire protocol of a swarm, from pymavlink and MAVSDK,
//! is tested in `tests/python/test_swarm.py`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use supertwist::config::load_airframe;
use supertwist::control::ControllerKind;
use supertwist::geo::GeoHome;
use supertwist::link::{BoundLink, LinkSpec};
use supertwist::sim::Rates;
use supertwist::sitl::launch::{self, Layout, SwarmArgs};
use supertwist::sitl::swarm::{Defaults, VehiclesArg};
use supertwist::sitl::{self, Links, Speed, Summary};
use supertwist::world::WorldSpec;

/// Longest a run may take (wall): the runs here end by themselves (`--exit-on-land`).
const PATIENCE: Duration = Duration::from_secs(120);

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A short mission: take off to 3 m, fly 5 m north, land there.
fn short_mission(dir: &Path) -> PathBuf {
    mission_to(dir, "short.waypoints", 5.0, 0.0)
}

/// Take off to 3 m, fly to `north`, `east` (m) of home, land there.
fn mission_to(dir: &Path, name: &str, north: f64, east: f64) -> PathBuf {
    let path = dir.join(name);
    let home = GeoHome::default();
    let (lat, lon) = home.to_geo(&nalgebra::Vector3::new(north, -east, 0.0));
    let rows = [
        format!("0\t1\t3\t22\t0\t0\t0\tNaN\t{}\t{}\t3\t1", home.lat_deg, home.lon_deg),
        format!("1\t0\t3\t16\t0\t0\t0\tNaN\t{lat:.7}\t{lon:.7}\t3\t1"),
        format!("2\t0\t3\t21\t0\t0\t0\tNaN\t{lat:.7}\t{lon:.7}\t0\t1"),
    ];
    std::fs::write(&path, format!("QGC WPL 110\n{}\n", rows.join("\n"))).unwrap();
    path
}

fn args(vehicles: VehiclesArg, mission: &Path, log_dir: &Path, speed: Speed) -> SwarmArgs {
    let airframe = load_airframe(&root().join("sitl/x500.toml")).unwrap();
    let mission = supertwist::mission::load(mission).unwrap();
    SwarmArgs {
        vehicles,
        layout: Layout::Shared,
        no_api: false,
        instance: 0,
        mavlink: vec![LinkSpec::parse("udpin:127.0.0.1:0").unwrap()],
        per_vehicle: Vec::new(),
        log_dir: Some(log_dir.to_path_buf()),
        data_dir: None,
        signing_key: None,
        auto_start: true,
        exit_on_land: true,
        speed,
        sim_threads: 1,
        rates: Rates { physics_hz: 1000, control_hz: 1000 },
        defaults: Defaults {
            airframe,
            controller: ControllerKind::StSmc,
            world: WorldSpec::realistic(),
            home: GeoHome::default(),
            mission: Some(mission),
            seed: Some(7),
        },
    }
}

/// Runs a launched swarm to its end on a runtime of its own (with `links` in place of the launch's, if given).
fn fly(args: SwarmArgs, links: Option<Links>) -> Summary {
    let l = launch::launch(args).expect("the swarm launches");
    let links = links.unwrap_or(l.links);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async { sitl::run_links(l.config, links, tokio::time::sleep(PATIENCE)).await }).expect("the swarm runs")
}

fn csv(dir: &Path, vehicle: usize) -> Vec<u8> {
    std::fs::read(launch::vehicle_folder(dir, vehicle).join("flight.csv")).unwrap()
}

/// 50 vehicles flying their missions write the same `flight.csv`, byte for byte, at `--speed 1`, `20` and `max`
/// (stepped on two threads): the vehicles are stepped in lockstep on simulated time, nothing in the flight reads the
/// wall clock, and the vehicles of a tick do not depend on each other.
#[test]
fn fifty_vehicles_fly_the_same_at_every_speed() {
    let tmp = tempfile::tempdir().unwrap();
    let mission = short_mission(tmp.path());
    let speeds = [("1", Speed::Factor(1.0)), ("20", Speed::Factor(20.0)), ("max", Speed::Max)];
    let runs: Vec<(PathBuf, Summary)> = std::thread::scope(|s| {
        let handles: Vec<_> = speeds
            .iter()
            .map(|(name, speed)| {
                let dir = tmp.path().join(name);
                let mut a = args(VehiclesArg::Count(50), &mission, &dir, *speed);
                // Unpaced, the vehicles are stepped on two threads: the same flight.
                a.sim_threads = if *speed == Speed::Max { 2 } else { 1 };
                s.spawn(move || (dir, fly(a, None)))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (dir, summary) in &runs {
        assert_eq!(summary.vehicles.len(), 50);
        assert!(
            summary.vehicles.iter().all(|v| v.mission.as_ref().is_some_and(|m| m.completed)),
            "{}: every vehicle completes",
            dir.display()
        );
        assert_eq!(summary.separation.collisions, 0);
        // 3 m apart on the grid, flying the same plan side by side (5 m north: a vehicle may come up behind the
        // one ahead of it, but not within a rotor disc).
        let sep = summary.separation.min_separation_m.expect("two vehicles flew at once");
        assert!(sep > 2.0 * 1.5 * 0.246, "minimum separation {sep} m");
    }
    let (first, _) = &runs[0];
    for v in 0..50 {
        let a = csv(first, v);
        assert!(a.len() > 10_000, "vehicle {v} logged its flight");
        for (dir, _) in &runs[1..] {
            assert!(a == csv(dir, v), "vehicle {v}: {} and {} differ", first.display(), dir.display());
        }
    }
    // Each vehicle drew its own noise: two vehicles' rows differ.
    assert_ne!(csv(first, 0), csv(first, 1));
    let ticks: Vec<u64> = runs.iter().map(|(_, s)| s.ticks).collect();
    assert!(ticks.windows(2).all(|w| w[0] == w[1]), "{ticks:?}");
}

/// Sockets of their own per vehicle (the PX4 layout's shape, on free ports).
fn own_links(n: usize) -> (Links, Vec<std::net::SocketAddr>) {
    let sets: Vec<Vec<BoundLink>> =
        (0..n).map(|_| vec![BoundLink::bind(LinkSpec::parse("udpin:127.0.0.1:0").unwrap()).unwrap()]).collect();
    let addrs = sets.iter().map(|s| s[0].local_addr()).collect();
    (Links::PerVehicle(sets), addrs)
}

/// Whether two `flight.csv` logs hold the same rows for as long as both ran, and that is more than 10 000 rows (10 s
/// of the log's 1 kHz; the short mission's flight lasts 16 s, its take-off 6 s). A
/// swarm ends with its last vehicle, and a vehicle that landed before logs on, idle on the ground, until then: when
/// vehicle 0 crashes early, the others' logs end when the last of them lands, not when vehicle 0 would have.
fn same_rows_while_both_ran(a: &[u8], b: &[u8]) -> bool {
    let rows = |x: &[u8]| x.split(|c| *c == b'\n').filter(|r| !r.is_empty()).count();
    let n = rows(a).min(rows(b));
    n > 10_000 && a.split(|c| *c == b'\n').take(n).eq(b.split(|c| *c == b'\n').take(n))
}

/// A flood of malformed datagrams on one vehicle's port, or one vehicle crashing, leaves every other vehicle's
/// flight as it was: the same `flight.csv` rows (while both swarms flew, when one vehicle crashed; below).
#[test]
fn a_flood_or_a_crash_stays_with_its_vehicle() {
    let tmp = tempfile::tempdir().unwrap();
    let mission = short_mission(tmp.path());
    let n = 4;
    let speed = Speed::Factor(10.0);

    let calm = tmp.path().join("calm");
    let (links, _) = own_links(n);
    let calm_run = fly(args(VehiclesArg::Count(n), &mission, &calm, speed), Some(links));

    // Garbage at vehicle 0's port as fast as one thread can send it, while the swarm flies.
    let flooded = tmp.path().join("flooded");
    let (links, addrs) = own_links(n);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let flood_run = std::thread::scope(|s| {
        let flooder = s.spawn(|| {
            let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let junk = [0xFDu8, 9, 0, 0, 0, 1, 1, 0, 0, 0, 0xAA, 0xBB, 0xCC];
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                if sock.send_to(&junk, addrs[0]).is_ok() {
                    sent += 1;
                }
            }
            sent
        });
        let r = fly(args(VehiclesArg::Count(n), &mission, &flooded, speed), Some(links));
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let sent = flooder.join().unwrap();
        assert!(sent > 1000, "the flood sent {sent} datagrams");
        r
    });
    let hit = &flood_run.vehicles[0].links[0].1;
    assert!(hit.datagrams_in + hit.rate_limited > 1000, "vehicle 0's link read the flood: {hit}");
    for v in 0..n {
        assert!(csv(&calm, v) == csv(&flooded, v), "vehicle {v}'s flight changed under the flood");
    }
    assert!(calm_run.vehicles.iter().all(|v| v.mission.as_ref().is_some_and(|m| m.completed)));

    // Vehicle 0 loses a motor at 4 s and crashes; the others fly on as before.
    let world = tmp.path().join("motor-out.toml");
    std::fs::write(
        &world,
        "[world]\nbase = \"realistic\"\n[[world.faults]]\nat_s = 4.0\nunit = \"motor\"\ntype = \"off\"\ninstance = 1\n",
    )
    .unwrap();
    let file = tmp.path().join("swarm.toml");
    std::fs::write(
        &file,
        format!("vehicles = {n}\n[[vehicle]]\nindex = 0\nworld = {:?}\n", world.display().to_string()),
    )
    .unwrap();
    let crashed = tmp.path().join("crashed");
    let (links, _) = own_links(n);
    let crash_run = fly(args(VehiclesArg::File(file), &mission, &crashed, speed), Some(links));
    let m0 = crash_run.vehicles[0].mission.as_ref().unwrap();
    assert!(!m0.completed, "vehicle 0 lost a motor and did not complete");
    assert!(csv(&calm, 0) != csv(&crashed, 0));
    for v in 1..n {
        let (a, b) = (csv(&calm, v), csv(&crashed, v));
        assert!(same_rows_while_both_ran(&a, &b), "vehicle {v}'s flight changed when vehicle 0 crashed");
        assert!(crash_run.vehicles[v].mission.as_ref().unwrap().completed);
    }
}

/// Two vehicles sent to the same point collide: both crash, the run says so, and neither completes.
#[test]
fn vehicles_whose_rotor_discs_overlap_collide() {
    let tmp = tempfile::tempdir().unwrap();
    let mission = short_mission(tmp.path());
    // Vehicle 1 stands 0.8 m east of vehicle 0 and flies to vehicle 0's waypoint.
    let toward = mission_to(tmp.path(), "toward.waypoints", 5.0, -0.8);
    let file = tmp.path().join("swarm.toml");
    let text = format!(
        "vehicles = 2\n[[vehicle]]\nindex = 1\noffset_m = [0.0, 0.8]\nmission = {:?}\n",
        toward.display().to_string()
    );
    std::fs::write(&file, text).unwrap();
    let mut a = args(VehiclesArg::File(file), &mission, tmp.path(), Speed::Max);
    a.defaults.world = WorldSpec::ideal();
    let s = fly(a, None);
    assert!(s.separation.collisions >= 1, "{:?}", s.separation);
    assert!(s.vehicles.iter().all(|v| v.collided));
    assert!(s.vehicles.iter().all(|v| !v.mission.as_ref().unwrap().completed));
}
