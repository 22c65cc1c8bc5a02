//! Speed of the flying core: one `Sim::step` (in the ideal world and in the realistic one `sitl` flies), and a whole
//! 100 s flight with and without the flight CSV.
//! Target: at least 2,000,000 plant steps per second on one core for x500 + ST-SMC at 1 kHz (1,500,000 in the
//! realistic world: `step/x500_st_smc_1khz_realistic_world`), and CSV logging
//! slowing a 100 s flight by at most 2× (`x500_st_smc_csv` against `x500_st_smc_no_log`), and writing `flight.ulg`
//! beside it costing at most 20 % more (`x500_st_smc_csv_ulog` against `x500_st_smc_csv`). The same-thread writer,
//! the formatting alone and the ULog alone are there to show where the time goes. `path/…`: the mission metric's
//! distance to the planned path, asked every tick of every vehicle (`path_distance` against the pruned `Polyline`,
//! which gives the same bits), on a survey-like path of 17 segments. Run: `cargo bench --bench flight`.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use supertwist::autopilot::{Polyline, Vehicle, VehicleConfig, path_distance};
use supertwist::config::{Scenario, load_scenario};
use supertwist::control::ControllerKind;
use supertwist::model::Plant;
use supertwist::report::csv::{CsvLogger, CsvWriter, row};
use supertwist::report::ulog_topics::{FlightLog, LogVehicle, Status};
use supertwist::sim::{OnCrash, Sim};
use supertwist::world::WorldSpec;

fn x500_scenario() -> Scenario {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = load_scenario(&root.join("mission/paper.toml"), Some(&root.join("sitl/x500.toml"))).unwrap();
    assert_eq!(sc.rates.physics_hz, 1000);
    assert_eq!(sc.rates.control_hz, 1000);
    sc
}

fn step(c: &mut Criterion) {
    let sc = x500_scenario();
    let mut g = c.benchmark_group("step");
    g.throughput(Throughput::Elements(1));
    // One `Sim::step` as `fly` steps it, its divergence check included: in the ideal world the controller flies
    // the true state; in the realistic world `sitl` flies, sensors at PX4 SIH's noise go through the estimator and
    // the battery drains, and the controller flies the estimate.
    let mut cases = vec![
        ("x500_st_smc_1khz", ControllerKind::StSmc, WorldSpec::ideal()),
        ("x500_st_smc_1khz_realistic_world", ControllerKind::StSmc, WorldSpec::realistic()),
        ("x500_pid_1khz_realistic_world", ControllerKind::Pid, WorldSpec::realistic()),
    ];
    // The adaptive law's cost beside the ST-SMC's, on the same estimate.
    cases.push(("x500_ast_smc_1khz_realistic_world", ControllerKind::AstSmc, WorldSpec::realistic()));
    for (name, kind, world) in cases {
        let plant = supertwist::world::plant_for(&world, &sc.airframe.airframe);
        let ctrl = kind.build(&sc.airframe.airframe, &sc.airframe.gains);
        let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
        let mut sim = Sim::new(plant, &world, 1, ctrl, sc.rates, sc.initial_state(), on_crash);
        g.bench_function(name, |b| {
            b.iter(|| {
                let r = sc.reference.sample(sim.time_s() % sc.duration_s);
                std::hint::black_box(sim.step(&r));
            })
        });
    }
    g.finish();
}

fn flight(c: &mut Criterion) {
    let sc = x500_scenario();
    let plant = Plant::new(sc.airframe.airframe.clone());
    let ticks = (sc.duration_s * f64::from(sc.rates.control_hz)) as u64;
    let mut g = c.benchmark_group("flight_100s");
    g.sample_size(10);
    g.throughput(Throughput::Elements(ticks));
    let run = |sink: &mut dyn FnMut(&supertwist::sim::Record)| {
        let ctrl = ControllerKind::StSmc.build(&sc.airframe.airframe, &sc.airframe.gains);
        let on_crash = OnCrash::Diverge { position_bound_m: sc.position_bound_m };
        let ideal = WorldSpec::ideal();
        let mut sim = Sim::new(plant.clone(), &ideal, 0, ctrl, sc.rates, sc.initial_state(), on_crash);
        let out = sim.fly(&sc.reference, sc.duration_s, sink);
        assert!(out.diverged.is_none());
    };
    g.bench_function("x500_st_smc_no_log", |b| {
        b.iter(|| {
            run(&mut |r| {
                std::hint::black_box(r);
            })
        })
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flight.csv");
    // What `fly` and the daemon do: rows formatted and written on a logging thread.
    // Each flight writes a new file; removing the last one is not part of logging this one.
    let fresh = || {
        let _ = std::fs::remove_file(&path);
        File::create(&path).unwrap()
    };
    g.bench_function("x500_st_smc_csv", |b| {
        b.iter_batched(
            fresh,
            |file| {
                let mut w = CsvLogger::new(file).unwrap();
                run(&mut |r| w.write(r).unwrap());
                w.finish().unwrap();
            },
            BatchSize::PerIteration,
        )
    });
    // `fly` and the daemon: flight.csv on its logging thread, and flight.ulg encoded on the flight's thread.
    let table = Vehicle::new(VehicleConfig {
        airframe: sc.airframe.clone(),
        controller: ControllerKind::StSmc,
        rates: sc.rates,
        world: supertwist::world::WorldSpec::ideal(),
    });
    let vehicle = LogVehicle {
        system_id: 1,
        thrust_max: sc.airframe.airframe.thrust_max(),
        omega_max: table.telemetry().omega_max,
        geo: table.geo_origin(),
        params: table.params(),
    };
    let status = Status::scenario(ControllerKind::StSmc);
    let ulg = dir.path().join("flight.ulg");
    let fresh_ulg = || {
        let _ = std::fs::remove_file(&ulg);
        File::create(&ulg).unwrap()
    };
    g.bench_function("x500_st_smc_csv_ulog", |b| {
        b.iter_batched(
            || (fresh(), fresh_ulg()),
            |(csv, ulog)| {
                let mut w = CsvLogger::new(csv).unwrap();
                let mut u = FlightLog::new(ulog, &vehicle).unwrap();
                run(&mut |r| {
                    w.write(r).unwrap();
                    u.write(r, status).unwrap();
                });
                w.finish().unwrap();
                u.finish().unwrap();
            },
            BatchSize::PerIteration,
        )
    });
    // flight.ulg alone.
    g.bench_function("x500_st_smc_ulog", |b| {
        b.iter_batched(
            fresh_ulg,
            |ulog| {
                let mut u = FlightLog::new(ulog, &vehicle).unwrap();
                run(&mut |r| u.write(r, status).unwrap());
                u.finish().unwrap();
            },
            BatchSize::PerIteration,
        )
    });
    // The same rows formatted and written on the flight's own thread.
    g.bench_function("x500_st_smc_csv_same_thread", |b| {
        b.iter_batched(
            fresh,
            |file| {
                let mut w = CsvWriter::new(BufWriter::with_capacity(1 << 20, file)).unwrap();
                run(&mut |r| w.write(r).unwrap());
                w.finish().unwrap();
            },
            BatchSize::PerIteration,
        )
    });
    // The text alone: the same flight's 100 000 rows formatted into memory, without the flight or the disk.
    let mut rows = Vec::with_capacity(ticks as usize);
    run(&mut |r| rows.push(row(r)));
    g.bench_function("format_rows_only", |b| {
        b.iter(|| {
            let mut w = CsvWriter::new(Vec::with_capacity(64 << 20)).unwrap();
            for r in &rows {
                w.write_row(r).unwrap();
            }
            std::hint::black_box(w.finish().unwrap().len())
        })
    });
    // The ULog alone: the same flight's records encoded into memory.
    let mut records = Vec::with_capacity(ticks as usize);
    run(&mut |r| records.push(*r));
    g.bench_function("encode_ulog_only", |b| {
        b.iter(|| {
            let mut u = FlightLog::new(Vec::with_capacity(16 << 20), &vehicle).unwrap();
            for r in &records {
                u.write(r, status).unwrap();
            }
            std::hint::black_box(u.finish().unwrap().len())
        })
    });
    g.finish();
}

/// A lawnmower of seven 70 m legs 8 m apart at 10 m, with the climb and the return: the survey's shape.
fn survey_like_path() -> Vec<Vector3<f64>> {
    let mut path = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 10.0)];
    for i in 0..7 {
        let y = -8.0 * f64::from(i);
        let (a, b) = if i % 2 == 0 { (0.0, 70.0) } else { (70.0, 0.0) };
        path.push(Vector3::new(a, y, 10.0));
        path.push(Vector3::new(b, y, 10.0));
    }
    path.push(Vector3::new(0.0, 0.0, 10.0));
    path.push(Vector3::new(0.0, 0.0, 0.0));
    path
}

fn path(c: &mut Criterion) {
    let path = survey_like_path();
    // 10 000 points along the path, 0.2 m off it, as a vehicle tracking it passes them.
    let n = 10_000;
    let points: Vec<Vector3<f64>> = (0..n)
        .map(|k| {
            let s = k as f64 / n as f64 * (path.len() - 1) as f64;
            let i = (s as usize).min(path.len() - 2);
            path[i] + (path[i + 1] - path[i]) * (s - i as f64) + Vector3::new(0.1 * (k as f64).sin(), 0.2, 0.05)
        })
        .collect();
    let mut g = c.benchmark_group("path");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("path_distance", |b| b.iter(|| points.iter().map(|p| path_distance(p, &path)).sum::<f64>()));
    g.bench_function("polyline", |b| {
        let mut line = Polyline::new(path.clone());
        b.iter(|| points.iter().map(|p| line.distance(p)).sum::<f64>())
    });
    g.finish();
}

criterion_group!(benches, step, flight, path);
criterion_main!(benches);
