//! End-to-end tests of the `supertwist` binary: `fly` and `compare` on short scenarios written into temporary
//! directories, the files they write, and the exit statuses for rejected configuration files (2) and diverged
//! flights (3); `sitl` and `fly MISSION` run from a directory outside the repository on the built-in airframe.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_supertwist");

/// Length of the short test flights (s).
const DURATION_S: f64 = 3.0;
/// Control rate of the short test flights (Hz).
const CONTROL_HZ: usize = 1000;

/// The figures `fly` draws (`report::plot::FILES`).
const FIGURES: [&str; 8] = [
    "path3d.png",
    "position.png",
    "attitude.png",
    "position_error.png",
    "attitude_error.png",
    "inputs.png",
    "inputs_zoom.png",
    "rates.png",
];

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// `mission/ramp.toml` with `@DURATION@`, `@AIRFRAME@` and `@EXTRA@` (top-level keys) to fill in.
const RAMP: &str = r#"name = "ramp"
description = "a straight climbing ramp from the ground"
airframe = "@AIRFRAME@"
controllers = ["st-smc", "smc", "it2-fuzzy", "pid", "ast-smc"]
duration_s = @DURATION@
@EXTRA@

[rates]
physics_hz = 1000
control_hz = 1000

[initial]
position = [0.0, 0.0, 0.0]

[reference]
kind = "segments"
start = [0.5, 0.5, 1.0]
yaw = 0.0
blend_s = 2.0

[[reference.segments]]
name = "ramp"
duration_s = 40.0
velocity = [0.1, 0.1, 0.1]
"#;

fn repo_file(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join(rel)
}

fn paper_airframe() -> PathBuf {
    repo_file("sitl/paper.toml")
}

/// The ramp scenario text with the given top-level `duration_s` value (TOML), airframe path and extra lines.
fn ramp_text(duration: &str, airframe: &Path, extra: &str) -> String {
    RAMP.replace("@DURATION@", duration)
        .replace("@AIRFRAME@", &airframe.display().to_string().replace('\\', "/"))
        .replace("@EXTRA@", extra)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    fs::write(&path, text).expect("write test file");
    path
}

/// A short ramp scenario flying the repository's paper airframe.
fn short_ramp(dir: &Path) -> PathBuf {
    write(dir, "short.toml", &ramp_text(&DURATION_S.to_string(), &paper_airframe(), ""))
}

/// `text` with the first line assigning `key` replaced by `key = value`.
fn set_key(text: &str, key: &str, value: &str) -> String {
    let mut found = false;
    let lines: Vec<String> = text
        .lines()
        .map(|line| {
            let t = line.trim_start();
            let assigns = t.strip_prefix(key).is_some_and(|rest| rest.trim_start().starts_with('='));
            if !found && assigns {
                found = true;
                format!("{key} = {value}")
            } else {
                line.to_string()
            }
        })
        .collect();
    assert!(found, "no line assigns `{key}`");
    lines.join("\n") + "\n"
}

/// A copy of the repository airframe `name` with `key` set to `value`, written into `dir`.
fn airframe_copy(dir: &Path, name: &str, key: &str, value: &str) -> PathBuf {
    let text = fs::read_to_string(repo_file(&format!("sitl/{name}"))).expect("read airframe");
    write(dir, &format!("bad-{name}"), &set_key(&text, key, value))
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).env("RUST_LOG", "warn").output().expect("run supertwist")
}

fn arg(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read_json(path: &Path) -> Value {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Checks `flight.csv`'s shape and returns its number of data rows.
fn csv_rows(path: &Path) -> usize {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("a header");
    assert!(header.starts_with("t_s,"), "header: {header}");
    let columns = header.split(',').count();
    let mut rows = 0;
    for (i, line) in lines.enumerate() {
        assert_eq!(line.split(',').count(), columns, "row {} of {}: {line}", i + 1, path.display());
        rows += 1;
    }
    rows
}

fn partial_files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in fs::read_dir(dir).expect("read dir") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            found.extend(partial_files(&path));
        } else if path.to_string_lossy().ends_with(".partial") {
            found.push(path);
        }
    }
    found
}

#[test]
fn fly_writes_csv_metrics_and_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = short_ramp(tmp.path());
    let out = tmp.path().join("out");
    let o = run(&["fly", arg(&scenario), "--controller", "st-smc", "--out", arg(&out)]);
    assert!(o.status.success(), "status {:?}, stderr:\n{}", o.status, stderr(&o));

    let so = stdout(&o);
    let lines: Vec<&str> = so.lines().collect();
    assert_eq!(lines.len(), 1, "stdout:\n{so}");
    assert!(lines[0].starts_with("st-smc on ramp"), "summary: {}", lines[0]);

    assert_eq!(csv_rows(&out.join("flight.csv")), DURATION_S as usize * CONTROL_HZ);

    let m = read_json(&out.join("metrics.json"));
    for key in [
        "controller",
        "airframe",
        "scenario",
        "duration_s",
        "dt_s",
        "steps",
        "rms_position_error_m",
        "max_position_error_m",
        "final_position_error_m",
        "rms_yaw_error_rad",
        "settling_time_s",
        "chattering",
        "diverged",
        "wall_time_s",
        "steps_per_second",
    ] {
        assert!(m.get(key).is_some(), "metrics.json lacks `{key}`: {m}");
    }
    for key in ["uz", "uphi", "utheta", "upsi"] {
        assert!(m["chattering"][key].is_number(), "chattering lacks `{key}`: {m}");
    }
    assert_eq!(m["controller"], "st-smc");
    assert_eq!(m["airframe"], "paper");
    assert_eq!(m["scenario"], "ramp");
    assert_eq!(m["diverged"], false);
    assert_eq!(m["steps"].as_u64(), Some((DURATION_S as usize * CONTROL_HZ) as u64));
    let duration = m["duration_s"].as_f64().unwrap();
    assert!((duration - DURATION_S).abs() < 1e-9, "duration_s {duration}");
    let dt = m["dt_s"].as_f64().unwrap();
    assert!((dt - 1.0 / CONTROL_HZ as f64).abs() < 1e-12, "dt_s {dt}");
    for key in ["rms_position_error_m", "max_position_error_m", "final_position_error_m", "rms_yaw_error_rad"] {
        let v = m[key].as_f64().unwrap_or_else(|| panic!("`{key}` not a number: {m}"));
        assert!(v.is_finite() && v >= 0.0, "`{key}` = {v}");
    }

    for name in FIGURES {
        let bytes = fs::read(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(bytes.starts_with(&PNG_SIGNATURE), "{name} is not a PNG");
    }
    assert_eq!(partial_files(&out), Vec::<PathBuf>::new());
}

#[test]
fn fly_is_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = short_ramp(tmp.path());
    let logs: Vec<(Vec<u8>, Vec<u8>)> = ["a", "b"]
        .iter()
        .map(|name| {
            let out = tmp.path().join(name);
            let o = run(&["fly", arg(&scenario), "--controller", "st-smc", "--no-figures", "--out", arg(&out)]);
            assert!(o.status.success(), "status {:?}, stderr:\n{}", o.status, stderr(&o));
            assert!(!out.join("path3d.png").exists(), "--no-figures drew figures");
            (fs::read(out.join("flight.csv")).unwrap(), fs::read(out.join("flight.ulg")).unwrap())
        })
        .collect();
    assert!(!logs[0].0.is_empty());
    assert!(logs[0].0 == logs[1].0, "two flights of the same scenario wrote different flight.csv");
    assert!(logs[0].1.starts_with(b"ULog\x01\x12\x35\x01"), "flight.ulg is not a ULog file");
    assert!(logs[0].1 == logs[1].1, "two flights of the same scenario wrote different flight.ulg");
}

#[test]
fn compare_writes_each_flight_and_the_comparison() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = short_ramp(tmp.path());
    let out = tmp.path().join("cmp");
    let o = run(&["compare", arg(&scenario), "--controllers", "st-smc,smc", "--no-figures", "--out", arg(&out)]);
    assert!(o.status.success(), "status {:?}, stderr:\n{}", o.status, stderr(&o));
    assert!(stdout(&o).contains("comparison:"), "stdout:\n{}", stdout(&o));

    let cmp = read_json(&out.join("comparison.json"));
    let rows = cmp.as_array().expect("comparison.json is an array");
    let names: Vec<&str> = rows.iter().map(|r| r["controller"].as_str().unwrap()).collect();
    assert_eq!(names, ["st-smc", "smc"]);
    assert!(rows.iter().all(|r| r["diverged"] == false), "{cmp}");

    let md = fs::read_to_string(out.join("comparison.md")).unwrap();
    for name in ["st-smc", "smc"] {
        let row = format!("| {name} |");
        assert_eq!(md.lines().filter(|l| l.starts_with(&row)).count(), 1, "no single row for {name}:\n{md}");
        assert_eq!(csv_rows(&out.join(name).join("flight.csv")), DURATION_S as usize * CONTROL_HZ);
        assert!(out.join(name).join("metrics.json").is_file());
    }
    assert_eq!(partial_files(&out), Vec::<PathBuf>::new());
}

/// Runs `fly` on `scenario` and checks it is rejected as a configuration error naming `file` and each of `needles`,
/// without creating the output directory.
fn assert_rejected(scenario: &Path, file: &Path, needles: &[&str]) {
    let out = scenario.with_file_name("never-written");
    let o = run(&["fly", arg(scenario), "--out", arg(&out), "--no-figures"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "status {:?}, stderr:\n{err}", o.status);
    let file_name = file.file_name().unwrap().to_str().unwrap();
    assert!(err.contains(file_name), "stderr does not name {file_name}:\n{err}");
    for needle in needles {
        assert!(err.contains(needle), "stderr does not mention {needle}:\n{err}");
    }
    assert!(!out.exists(), "a rejected file created {}", out.display());
}

/// A short ramp scenario on `airframe`, written into `dir` under `name`.
fn ramp_on(dir: &Path, name: &str, airframe: &Path) -> PathBuf {
    write(dir, name, &ramp_text(&DURATION_S.to_string(), airframe, ""))
}

#[test]
fn rejects_negative_mass() {
    let tmp = tempfile::tempdir().unwrap();
    let af = airframe_copy(tmp.path(), "paper.toml", "mass_kg", "-1.0");
    let sc = ramp_on(tmp.path(), "neg-mass.toml", &af);
    assert_rejected(&sc, &af, &["`airframe.mass_kg`", "-1"]);
}

#[test]
fn rejects_nan_mass() {
    let tmp = tempfile::tempdir().unwrap();
    let af = airframe_copy(tmp.path(), "paper.toml", "mass_kg", "nan");
    let sc = ramp_on(tmp.path(), "nan-mass.toml", &af);
    assert_rejected(&sc, &af, &["`airframe.mass_kg`", "NaN"]);
}

#[test]
fn rejects_zero_inertia() {
    let tmp = tempfile::tempdir().unwrap();
    let af = airframe_copy(tmp.path(), "paper.toml", "inertia_kg_m2", "[1.22, 0.0, 2.2]");
    let sc = ramp_on(tmp.path(), "zero-inertia.toml", &af);
    assert_rejected(&sc, &af, &["`airframe.inertia_kg_m2[1]`"]);
}

#[test]
fn rejects_rotors_too_slow_to_hover() {
    let tmp = tempfile::tempdir().unwrap();
    let af = airframe_copy(tmp.path(), "x500.toml", "omega_max_rad_s", "500.0");
    let sc = ramp_on(tmp.path(), "slow-rotors.toml", &af);
    assert_rejected(&sc, &af, &["`airframe.actuators.omega_max_rad_s`", "hover"]);
}

#[test]
fn rejects_unknown_scenario_key() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = write(tmp.path(), "unknown-key.toml", &ramp_text("3.0", &paper_airframe(), "foo = 1"));
    assert_rejected(&sc, &sc, &["foo"]);
}

#[test]
fn rejects_missing_duration() {
    let tmp = tempfile::tempdir().unwrap();
    let text = ramp_text("3.0", &paper_airframe(), "").replacen("duration_s = 3.0\n", "", 1);
    assert!(text.contains("duration_s = 40.0"), "only the top-level duration is removed");
    let sc = write(tmp.path(), "no-duration.toml", &text);
    assert_rejected(&sc, &sc, &["`duration_s`"]);
}

#[test]
fn rejects_duration_of_wrong_type() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = write(tmp.path(), "string-duration.toml", &ramp_text("\"long\"", &paper_airframe(), ""));
    assert_rejected(&sc, &sc, &["`duration_s`"]);
}

#[test]
fn rejects_missing_scenario_file() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = tmp.path().join("no-such-scenario.toml");
    assert_rejected(&sc, &sc, &["cannot read"]);
}

#[test]
fn rejects_unknown_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = short_ramp(tmp.path());
    let out = tmp.path().join("never-written");
    let o = run(&["fly", arg(&scenario), "--controller", "foo", "--out", arg(&out)]);
    assert_eq!(o.status.code(), Some(2), "status {:?}, stderr:\n{}", o.status, stderr(&o));
    assert!(stderr(&o).contains("foo"), "stderr:\n{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn diverged_flight_exits_3_and_keeps_its_record() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = write(tmp.path(), "boxed.toml", &ramp_text("3.0", &paper_airframe(), "position_bound_m = 0.2"));
    let out = tmp.path().join("out");
    let o = run(&["fly", arg(&sc), "--controller", "st-smc", "--no-figures", "--out", arg(&out)]);
    assert_eq!(o.status.code(), Some(3), "status {:?}, stderr:\n{}", o.status, stderr(&o));
    assert!(stdout(&o).contains("DIVERGED"), "stdout:\n{}", stdout(&o));

    let m = read_json(&out.join("metrics.json"));
    assert_eq!(m["diverged"], true, "{m}");
    assert_eq!(m["divergence"], "out_of_bounds", "{m}");
    let rows = csv_rows(&out.join("flight.csv"));
    assert!(rows > 0 && rows < DURATION_S as usize * CONTROL_HZ, "{rows} rows");
    assert_eq!(m["steps"].as_u64(), Some(rows as u64));
    assert_eq!(partial_files(&out), Vec::<PathBuf>::new());
}

/// The binary run from a directory that holds nothing of the repository.
fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN).current_dir(dir).args(args).env("RUST_LOG", "warn").output().expect("run supertwist")
}

/// A headless daemon flight that exits by itself once the preloaded mission has landed.
const HEADLESS: [&str; 8] =
    ["sitl", "--speed", "max", "--mavlink", "udpin:127.0.0.1:0", "--auto-start", "--exit-on-land", "--mission"];

#[test]
fn sitl_runs_from_anywhere_on_the_built_in_airframe() {
    let tmp = tempfile::tempdir().unwrap();
    let mission = repo_file("mission/tour.waypoints");
    let mut args = HEADLESS.to_vec();
    args.push(arg(&mission));
    let o = run_in(tmp.path(), &args);
    assert_eq!(o.status.code(), Some(0), "stderr:\n{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.lines().next().unwrap_or("") == "airframe: x500 (built in; --airframe FILE to fly another)", "{out}");
    assert!(out.contains("Connect with:") && out.contains(", completed"), "{out}");
    assert_eq!(fs::read_dir(tmp.path()).unwrap().count(), 0, "nothing written without --log-dir");

    let given = repo_file("sitl/x500.toml");
    args.extend(["--airframe", arg(&given)]);
    let o = run_in(tmp.path(), &args);
    assert_eq!(o.status.code(), Some(0), "stderr:\n{}", stderr(&o));
    assert!(stdout(&o).starts_with(&format!("airframe: x500 from {}\n", given.display())), "{}", stdout(&o));
}

#[test]
fn an_airframe_file_that_cannot_be_read_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(tmp.path(), &["sitl", "--mavlink", "udpin:127.0.0.1:0", "--airframe", "sitl/x500.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("sitl/x500.toml: cannot read"), "{}", stderr(&o));
    assert_eq!(stdout(&o), "", "no banner for a daemon that does not start");
}

#[test]
fn fly_mission_runs_from_anywhere_on_the_built_in_airframe() {
    let tmp = tempfile::tempdir().unwrap();
    let mission = repo_file("mission/tour.waypoints");
    let o = run_in(tmp.path(), &["fly", arg(&mission), "--no-figures", "--out", "tour"]);
    assert_eq!(o.status.code(), Some(0), "stderr:\n{}", stderr(&o));
    let m = read_json(&tmp.path().join("tour/metrics.json"));
    assert_eq!(m["airframe"], "x500", "{m}");
    assert_eq!(m["completed"], true, "{m}");
}

#[test]
fn a_fenced_plan_flies_inside_its_fence_and_returns_to_the_closest_rally_point() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fenced");
    let o = run(&["fly", arg(&repo_file("mission/fenced.plan")), "--out", arg(&out), "--no-figures"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = fs::read_to_string(out.join("flight.csv")).unwrap();
    let last: Vec<f64> = csv.lines().last().unwrap().split(',').take(4).map(|v| v.parse().unwrap()).collect();
    // The rally point is 40 m north and 10.4 m east of home: closer to the last waypoint than home is.
    assert!((last[1] - 40.0).abs() < 0.5 && (last[2] + 10.4).abs() < 0.5 && last[3] < 0.05, "landed at {last:?}");
}

#[test]
fn a_plan_whose_fence_is_malformed_or_left_by_its_mission_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = fs::read_to_string(repo_file("mission/fenced.plan")).unwrap();
    let bad = write(dir.path(), "bad-fence.plan", &text.replace("\"radius\": 8", "\"radius\": 0"));
    assert_rejected(&bad, &bad, &["geoFence.circles[0].circle.radius", "a radius > 0 m"]);
    // The second waypoint moved 100 m north, outside the inclusion polygon; an exclusion circle around home. The
    // vehicle refuses these as it refuses a mission item out of range: the message names the mission by its stem.
    let outside = text.replace("47.398012,\n                    8.545324", "47.398912,\n                    8.545324");
    let home =
        text.replace("47.397542,\n                        8.546094", "47.397742,\n                        8.545594");
    for (name, bad, needle) in [
        (
            "outside",
            outside,
            "outside: item 2: param5 (latitude): a position inside the geofence; this one is outside the inclusion polygon from item 0",
        ),
        ("home", home, "home: item 4: param5 (latitude): Geofence invalid, doesn't contain Home position"),
    ] {
        let path = write(dir.path(), &format!("{name}.plan"), &bad);
        let out = dir.path().join(format!("{name}-out"));
        let o = run(&["fly", arg(&path), "--out", arg(&out), "--no-figures"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{}", stderr(&o));
        assert!(!out.exists(), "a refused plan created {}", out.display());
    }
}

#[test]
fn a_mission_flight_whose_vehicle_crashes_ends_when_the_wreck_is_down_and_says_so() {
    // A motor that stops 20 s in cannot be flown (docs/world.md): the vehicle meets the ground faster than 3 m/s,
    // its failure detector cuts it, and the flight ends there rather than writing an hour of a wreck at rest.
    let dir = tempfile::tempdir().unwrap();
    let world = write(
        dir.path(),
        "motor-off.toml",
        "[world]\nbase = \"realistic\"\n\n[[world.faults]]\nat_s = 20.0\nunit = \"motor\"\ntype = \"off\"\ninstance = 1\n",
    );
    let out = dir.path().join("survey");
    let mission = repo_file("mission/survey.plan");
    let o =
        run(&["fly", arg(&mission), "--world", arg(&world), "--controller", "pid", "--out", arg(&out), "--no-figures"]);
    assert_eq!(o.status.code(), Some(4), "stderr:\n{}", stderr(&o));
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(summary.contains("NOT completed, crashed"), "{summary}");
    let m = read_json(&out.join("metrics.json"));
    assert_eq!(m["completed"], false, "{m}");
    let flown = m["duration_s"].as_f64().unwrap();
    assert!(flown > 20.0 && flown < 60.0, "the flight lasted {flown} s: {m}");
}
