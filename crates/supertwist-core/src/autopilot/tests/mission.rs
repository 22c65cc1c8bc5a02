//! AUTO.MISSION flown: items reached in order, the path followed within bounds without stopping where no item asks
//! for it, pause and resume, landing and disarm at the end, atomic replacement.

use nalgebra::Vector3;

use super::vehicle;
use crate::autopilot::*;
use crate::control::ControllerKind;
use crate::geo::GeoHome;
use crate::mission::{Mission, MissionItem, cmd, frame};

/// A waypoint `north`, `west` metres from the default home at `alt` m above it.
fn wp(north: f64, west: f64, alt: f32) -> MissionItem {
    let (lat, lon) = GeoHome::default().to_geo(&Vector3::new(north, west, 0.0));
    MissionItem::waypoint(lat, lon, alt)
}

fn item(command: u16, params: [f32; 4]) -> MissionItem {
    MissionItem { command, frame: frame::MISSION, params, x: 0.0, y: 0.0, z: 0.0, autocontinue: true }
}

fn takeoff(alt: f32) -> MissionItem {
    MissionItem {
        command: cmd::NAV_TAKEOFF,
        frame: frame::GLOBAL_RELATIVE_ALT,
        z: alt,
        ..item(cmd::NAV_TAKEOFF, [0.0; 4])
    }
}

fn land_here() -> MissionItem {
    MissionItem { frame: frame::GLOBAL_RELATIVE_ALT, z: 0.0, ..item(cmd::NAV_LAND, [0.0, 0.0, 0.0, f32::NAN]) }
}

/// What a flight of the mission recorded.
struct Flown {
    reached: Vec<u16>,
    finished: bool,
    max_path_error: f64,
    /// Slowest reference speed within 1 m of each pass-through waypoint (m/s).
    slowest_near: Vec<f64>,
    max_ref_acc: f64,
    max_ref_jerk: f64,
    disarmed: bool,
}

/// Flies the mission from the ground until disarmed or `max_s`; `path` is the planned polyline, `through` the
/// waypoints that should be flown through without a stop.
fn fly_mission(v: &mut Vehicle, max_s: f64, path: &[Vector3<f64>], through: &[Vector3<f64>]) -> Flown {
    let mut f = Flown {
        reached: Vec::new(),
        finished: false,
        max_path_error: 0.0,
        slowest_near: vec![f64::INFINITY; through.len()],
        max_ref_acc: 0.0,
        max_ref_jerk: 0.0,
        disarmed: false,
    };
    let dt = v.control_dt();
    let mut last_acc: Option<Vector3<f64>> = None;
    let end = v.time_s() + max_s;
    while v.time_s() < end {
        v.step();
        let tm = v.telemetry();
        for e in v.take_events() {
            match e {
                Event::MissionItemReached(i) => f.reached.push(i),
                Event::MissionFinished => f.finished = true,
                Event::Disarmed(_) => f.disarmed = true,
                _ => {}
            }
        }
        if f.disarmed {
            break;
        }
        if tm.landed == LandedState::InAir && tm.state.position.z > 4.5 {
            f.max_path_error = f.max_path_error.max(path_distance(&tm.state.position, path));
        }
        for (k, w) in through.iter().enumerate() {
            if (tm.reference.position - w).norm() < 1.0 {
                f.slowest_near[k] = f.slowest_near[k].min(tm.reference.velocity.norm());
            }
        }
        let a = tm.reference.acceleration;
        f.max_ref_acc = f.max_ref_acc.max(a.xy().norm());
        if let Some(prev) = last_acc {
            f.max_ref_jerk = f.max_ref_jerk.max((a - prev).amax() / dt);
        }
        last_acc = Some(a);
    }
    f
}

#[test]
fn a_waypoint_tour_is_flown_in_order_without_stopping_and_lands_disarmed() {
    let mut v = vehicle();
    let speed = item(cmd::DO_CHANGE_SPEED, [1.0, 3.0, -1.0, 0.0]);
    let mut hold = wp(20.0, -20.0, 5.0);
    hold.params[0] = 2.0; // hold 2 s
    let mission = Mission {
        items: vec![takeoff(5.0), speed, wp(20.0, 0.0, 5.0), hold, wp(0.0, -20.0, 5.0), wp(0.0, 0.0, 5.0), land_here()],
    };
    v.set_mission(mission.clone()).unwrap();
    assert_eq!(v.mission(), &mission);
    v.start_mission(None).unwrap();
    assert_eq!(v.mode(), FlightMode::Mission);
    v.arm(false).unwrap();
    let home = Vector3::new(0.0, 0.0, 5.0);
    let corners = [Vector3::new(20.0, 0.0, 5.0), Vector3::new(20.0, -20.0, 5.0), Vector3::new(0.0, -20.0, 5.0)];
    let path = [home, corners[0], corners[1], corners[2], home];
    let f = fly_mission(&mut v, 120.0, &path, &[corners[0], corners[2]]);
    assert_eq!(f.reached, (0..7).collect::<Vec<u16>>(), "items reached in order");
    assert!(f.finished, "mission finished");
    assert!(f.disarmed, "disarmed after landing");
    assert_eq!(v.telemetry().landed, LandedState::OnGround);
    assert!(f.max_path_error < 1.0, "path error {:.3} m", f.max_path_error);
    for (k, s) in f.slowest_near.iter().enumerate() {
        assert!(*s > 0.3, "the reference stopped at pass-through waypoint {k}: {s:.3} m/s");
    }
    let lim = v.limits();
    assert!(f.max_ref_acc <= lim.acc_xy * 1.42 + 1e-9, "reference acceleration {:.3}", f.max_ref_acc);
    assert!(f.max_ref_jerk <= lim.jerk * 1.001, "reference jerk {:.3}", f.max_ref_jerk);
    let p = v.telemetry().state.position;
    assert!(p.xy().norm() < 0.5, "landed at {p:?}");
}

#[test]
fn hold_pauses_the_mission_and_auto_mission_resumes_it() {
    let mut v = vehicle();
    v.set_mission(Mission { items: vec![takeoff(4.0), wp(30.0, 0.0, 4.0), land_here()] }).unwrap();
    v.start_mission(None).unwrap();
    v.arm(false).unwrap();
    // Fly until on the way to the waypoint, then pause.
    let mut t = 0.0;
    while v.telemetry().state.position.x < 10.0 {
        v.step();
        t += v.control_dt();
        assert!(t < 60.0, "never got going");
    }
    assert_eq!(v.mission_current(), 1);
    v.set_mode(FlightMode::Loiter).unwrap();
    let mut max_x: f64 = 0.0;
    for _ in 0..15_000 {
        v.step();
        max_x = max_x.max(v.telemetry().state.position.x);
    }
    let paused = v.telemetry().state.position;
    assert!(v.telemetry().state.velocity.norm() < 0.05, "not holding: {:?}", v.telemetry().state.velocity);
    assert!(paused.x < 20.0 && max_x - paused.x < 0.2, "a hold brakes ahead and stays: max {max_x}, now {paused:?}");
    assert_eq!(v.mission_current(), 1, "a pause keeps the current item");
    v.take_events();
    v.set_mode(FlightMode::Mission).unwrap();
    let f = fly_mission(&mut v, 90.0, &[paused, Vector3::new(30.0, 0.0, 4.0)], &[]);
    assert_eq!(f.reached, vec![1, 2]);
    assert!(f.finished && f.disarmed);
    assert!(
        (v.telemetry().state.position.xy() - Vector3::new(30.0, 0.0, 0.0).xy()).norm() < 0.5,
        "{:?}",
        v.telemetry().state.position
    );
}

#[test]
fn a_mission_started_on_the_ground_takes_off_first_and_returns_home() {
    let mut v = vehicle();
    let rtl = item(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4]);
    v.set_mission(Mission { items: vec![wp(10.0, 5.0, 6.0), rtl] }).unwrap();
    v.arm(false).unwrap();
    v.start_mission(None).unwrap();
    let mut reached = Vec::new();
    let mut left_ground_vertically = true;
    let mut rtl_seen = false;
    for _ in 0..120_000 {
        v.step();
        let tm = v.telemetry();
        if tm.state.position.z < 2.0 && tm.state.position.xy().norm() > 0.3 && tm.mode == FlightMode::Mission {
            left_ground_vertically = false;
        }
        rtl_seen |= tm.mode == FlightMode::Rtl;
        for e in v.take_events() {
            if let Event::MissionItemReached(i) = e {
                reached.push(i);
            }
        }
        if !tm.armed {
            break;
        }
    }
    assert!(left_ground_vertically, "climbed to MIS_TAKEOFF_ALT before leaving");
    assert_eq!(reached, vec![0, 1]);
    assert!(rtl_seen, "NAV_RETURN_TO_LAUNCH hands over to AUTO.RTL");
    let tm = v.telemetry();
    assert!(!tm.armed && tm.landed == LandedState::OnGround && tm.state.position.xy().norm() < 0.5, "{tm:?}");
}

#[test]
fn a_bad_mission_leaves_the_old_one_in_place() {
    let mut v = vehicle();
    let good = Mission { items: vec![takeoff(3.0), wp(5.0, 0.0, 3.0)] };
    v.set_mission(good.clone()).unwrap();
    let mut off_planet = wp(5.0, 0.0, 3.0);
    off_planet.x = 95.0;
    let e = v.set_mission(Mission { items: vec![takeoff(3.0), off_planet] }).unwrap_err();
    assert_eq!(e.item, 1);
    assert_eq!(v.mission(), &good);
    let far = Mission { items: vec![takeoff(3.0), wp(6000.0, 0.0, 3.0)] };
    assert_eq!(v.set_mission(far).unwrap_err().field, crate::mission::Field::Param(5));
    let high = Mission { items: vec![takeoff(3.0), wp(10.0, 0.0, 200.0)] };
    assert_eq!(v.set_mission(high).unwrap_err().field, crate::mission::Field::Param(7));
    assert_eq!(v.mission(), &good);
    assert!(v.set_mission_current(2).is_err());
    v.set_mission_current(1).unwrap();
    assert_eq!(v.mission_current(), 1);
    assert!(v.take_events().contains(&Event::MissionCurrent(1)));
    v.clear_mission();
    assert!(v.mission().is_empty());
    assert!(matches!(v.start_mission(None), Err(Reject::Denied(_))));
}

#[test]
fn a_loiter_holds_for_its_time() {
    let mut v = vehicle();
    let mut loiter = wp(5.0, 0.0, 3.0);
    loiter.command = cmd::NAV_LOITER_TIME;
    loiter.params = [6.0, 0.0, 0.0, 0.0];
    v.set_mission(Mission { items: vec![takeoff(3.0), loiter, wp(10.0, 0.0, 3.0)] }).unwrap();
    v.start_mission(None).unwrap();
    v.arm(false).unwrap();
    let (mut arrived, mut left) = (None, None);
    for _ in 0..60_000 {
        v.step();
        let tm = v.telemetry();
        if arrived.is_none() && (tm.state.position - Vector3::new(5.0, 0.0, 3.0)).norm() < 2.0 {
            arrived = Some(tm.t);
        }
        for e in v.take_events() {
            if e == Event::MissionItemReached(1) {
                left = Some(tm.t);
            }
        }
        if left.is_some() {
            break;
        }
    }
    let (a, l) = (arrived.unwrap(), left.expect("loiter item never reached"));
    assert!((l - a - 6.0).abs() < 0.05, "loitered {:.3} s", l - a);
}

/// The distance to the planned path, as the mission metrics take it (one square root, at the nearest segment), is
/// the minimum of the distances to each segment to the last bit, on paths with repeated points and from points
/// near and far.
#[test]
fn path_distance_is_the_nearest_segments_distance_bit_for_bit() {
    fn by_segment(p: &Vector3<f64>, points: &[Vector3<f64>]) -> f64 {
        points
            .windows(2)
            .map(|w| {
                let ab = w[1] - w[0];
                let t = if ab.norm_squared() > 0.0 {
                    ((p - w[0]).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (w[0] + ab * t - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let mut next = move || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 200.0 - 100.0
    };
    for n in 2..12 {
        let mut path: Vec<Vector3<f64>> = (0..n).map(|_| Vector3::new(next(), next(), next() * 0.1)).collect();
        path.insert(n / 2, path[n / 2 - 1]);
        for _ in 0..200 {
            let p = Vector3::new(next(), next(), next());
            assert_eq!(path_distance(&p, &path).to_bits(), by_segment(&p, &path).to_bits(), "{p:?} on {path:?}");
        }
    }
    assert_eq!(path_distance(&Vector3::zeros(), &[]), f64::INFINITY);
    // The polyline that skips the segments whose boxes are too far gives the same bits, for a point that wanders
    // (as a vehicle does, so the nearest segment of last time is a good first guess), one that jumps, one on the
    // path (a vertex, a point inside a segment) and one at a segment's end.
    for n in 1..12 {
        let mut path: Vec<Vector3<f64>> = (0..n).map(|_| Vector3::new(next(), next(), next() * 0.1)).collect();
        if n > 2 {
            path.insert(n / 2, path[n / 2 - 1]);
        }
        let mut line = Polyline::new(path.clone());
        let mut p = Vector3::new(next(), next(), next());
        for k in 0..400 {
            p = match k % 4 {
                0 => Vector3::new(next(), next(), next()),
                1 => path[k % path.len()],
                2 if path.len() > 1 => path[0] + (path[1] - path[0]) * 0.37,
                _ => p + Vector3::new(next(), next(), next()) * 0.01,
            };
            assert_eq!(line.distance(&p).to_bits(), path_distance(&p, &path).to_bits(), "{p:?} on {path:?}");
        }
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert_eq!(line.distance(&nan).to_bits(), path_distance(&nan, &path).to_bits());
    }
    // A vehicle-like walk along a survey-like path, long enough for the bounds to restart twice, and again after a
    // NaN and after a jump far off.
    let path: Vec<Vector3<f64>> =
        (0..18).map(|i| Vector3::new(f64::from(i / 2) * 10.0, if i % 4 < 2 { 0.0 } else { 40.0 }, 10.0)).collect();
    let mut line = Polyline::new(path.clone());
    let mut p = Vector3::new(-3.0, -2.0, 0.0);
    for k in 0..140_000 {
        let wobble = Vector3::new(next(), next(), next()) * 1e-4;
        p += wobble + (path[(k / 8000) % path.len()] - p) * 1e-3;
        if k == 50_000 {
            p = Vector3::new(f64::NAN, 1.0, 1.0);
        } else if k == 50_001 {
            p = Vector3::new(20.0, 20.0, 10.0);
        } else if k == 90_000 {
            p = Vector3::new(3e3, -4e3, 10.0);
        }
        assert_eq!(line.distance(&p).to_bits(), path_distance(&p, &path).to_bits(), "step {k}: {p:?}");
    }
    assert!(Polyline::new(Vec::new()).distance(&Vector3::zeros()).is_infinite());
}

/// PX4's mission trajectory waits for a vehicle that falls behind it (MPC_XY_ERR_MAX): flown by the PID, whose
/// position loop lags the reference by up to 0.8 m at cruise speed, a smaller MPC_XY_ERR_MAX holds the lag near
/// it and the mission takes longer (10 m, the largest PX4 allows, waits least: a clock at 0.9 for 1 m of lag).
/// ST-SMC, which tracks its reference within centimetres, flies the same mission in the same time either way.
#[test]
fn the_mission_trajectory_waits_for_a_vehicle_behind_it() {
    let fly = |kind: ControllerKind, err_max: f32| {
        let mut v = super::vehicle_with(kind);
        v.set_param("MPC_XY_ERR_MAX", err_max).unwrap();
        v.set_mission(Mission { items: vec![takeoff(5.0), wp(40.0, 0.0, 5.0), wp(40.0, -30.0, 5.0), land_here()] })
            .unwrap();
        v.start_mission(None).unwrap();
        v.arm(false).unwrap();
        let (mut lag, mut finished_at) = (0.0_f64, None);
        for _ in 0..90_000 {
            v.step();
            let tm = v.telemetry();
            if v.take_events().iter().any(|e| matches!(e, Event::MissionFinished)) {
                finished_at = Some(v.time_s());
            }
            if tm.landed == LandedState::InAir && tm.state.position.z > 4.5 {
                lag = lag.max((tm.reference.position - tm.state.position).xy().norm());
            }
            if !tm.armed {
                break;
            }
        }
        (lag, finished_at.expect("the mission finishes"))
    };
    let (lag_loose, t_loose) = fly(ControllerKind::Pid, 10.0);
    let (lag_def, t_def) = fly(ControllerKind::Pid, 2.0);
    let (lag_wait, t_wait) = fly(ControllerKind::Pid, 0.5);
    assert!(lag_wait < lag_def && lag_def < lag_loose, "PID lag {lag_loose:.3} / {lag_def:.3} / {lag_wait:.3} m");
    assert!(lag_wait < 0.55, "the trajectory stops at MPC_XY_ERR_MAX 0.5 m: lag {lag_wait:.3} m");
    assert!(t_wait > t_def && t_def > t_loose, "PID mission ends at {t_loose:.2} / {t_def:.2} / {t_wait:.2} s");
    let (st_loose, st_t_loose) = fly(ControllerKind::StSmc, 10.0);
    let (st_wait, st_t_wait) = fly(ControllerKind::StSmc, 0.5);
    assert!(st_loose < 0.05 && st_wait < 0.05, "ST-SMC lag {st_loose:.3} / {st_wait:.3} m");
    assert!((st_t_wait - st_t_loose).abs() < 0.1, "ST-SMC mission ends at {st_t_loose:.2} / {st_t_wait:.2} s");
}

/// A mission's take-off climbs to its altitude without a creep at the end: the carrot is held to the take-off ramp
/// the shaper follows, so the reference leaves the ramp where the carrot is, and does not stop short of the altitude
/// and crawl up its last half-metre (as it did when the carrot climbed away during the ramp: the reference stalled
/// at 9.55 m, and the survey's take-off was done 2 s later than now).
#[test]
fn a_mission_take_off_climbs_to_its_altitude_without_creeping() {
    for kind in [ControllerKind::StSmc, ControllerKind::Pid] {
        let mut v = super::vehicle_with(kind);
        v.set_mission(Mission { items: vec![takeoff(10.0), wp(30.0, 0.0, 10.0), land_here()] }).unwrap();
        v.start_mission(None).unwrap();
        v.arm(false).unwrap();
        let (mut done, mut slowest) = (None, f64::INFINITY);
        while done.is_none() && v.time_s() < 30.0 {
            v.step();
            let r = v.telemetry().reference;
            if (2.0..9.7).contains(&r.position.z) {
                slowest = slowest.min(r.velocity.z);
            }
            if v.take_events().iter().any(|e| matches!(e, Event::MissionItemReached(0))) {
                done = Some(v.time_s());
            }
        }
        let done = done.expect("the take-off was done");
        assert!(slowest > 0.5, "{kind}: the reference climbed at {slowest:.3} m/s at its slowest below 9.7 m");
        // The 1 s spool-up, the take-off ramp's first half-metre, 10 m at up to 3 m/s and the carrot's braking: 6.1 s.
        assert!(done < 7.0, "{kind}: take-off done at {done:.2} s");
    }
}
