#!/usr/bin/env python3
"""Speed of supertwist from Python, beside the Rust core's own figure and beside RotorPy, in one run.

    .venv-test/bin/python scripts/bench_python.py [--quick] [--install]
    .venv-test/bin/python scripts/bench_python.py --json out/bench-python.json
    .venv-test/bin/python scripts/bench_python.py --rotorpy-python /path/to/venv/bin/python
    .venv-test/bin/python scripts/bench_python.py --no-rotorpy

It needs the `supertwist` package installed into the interpreter that runs it (`.venv-test`). A full run takes about
20 s on 2 cores (`--quick`: smaller sizes, a few seconds, for a smoke run); `--install` first creates
`.venv-bench` beside the repository's root with RotorPy in it (a minute or so, once). Nothing is built: for the
criterion figures run `cargo bench --bench flight -- step` beforehand; this script only reads what that wrote.

A "step" is one 1 ms control tick of one vehicle (x500, ST-SMC, hovering 2 m up), the plant's physics substeps
included: what `Sim.step()` advances. The figures, each in both worlds, `ideal` (the controller flies the true
state) and `realistic` (sensors at PX4 SIH's noise through the estimator, the battery; much costlier):

1. Batch throughput: `supertwist.Batch(1024, world=W).step(1000)` in vehicle-steps per wall second, timed in a
   child process of this script with RAYON_NUM_THREADS=1 and then =2 (the variable is read when the thread pool
   starts, so each count needs its own process). The 1-thread figure is the per-core throughput; the 2-thread one
   over 2 the per-core throughput when both cores work; their quotient the scaling (2.00x is perfect). Each child
   also reports its CPU time: vehicle-steps per CPU second, and "% of N cores" (below 100 % other processes took
   the cores meanwhile, or the threads waited).
2. The Rust core's own figure: `supertwist.Sim(world=W).step(200000)`, one call, so the loop over the ticks is in
   Rust with no Python per tick: ns per step and steps/s. And, when `target/criterion/step/<bench>/new/
   estimates.json` exists (`benches/flight.rs`: `step/x500_st_smc_1khz` and `step/x500_st_smc_1khz_realistic_world`,
   written by `cargo bench --bench flight -- step`), criterion's estimate of one `Sim::step` (its slope, else its
   mean) with the file's date; "not run" when it does not. The ratios Batch-per-core / Sim.step(n) and
   Batch-per-core / criterion: target >= 0.8 (Batch(1024).step(1000) on one core at least 0.8x the core's
   steps/s). The flight.rs targets themselves (>= 2,000,000 steps/s ideal, >= 1,500,000 realistic, one core) are
   shown beside the core's figures.
3. Per-call overhead: `sim.step()` called 20000 times from a Python loop against `sim.step(20000)`, the same
   number of ticks in one call, on the ideal world: (t_loop - t_bulk) / 20000 in us per call, the cost of
   crossing into Rust once (argument parsing, the lock, releasing and taking the GIL). Target: <= 2 us.
4. RotorPy (`rotorpy` from PyPI, pure Python on numpy/scipy): `rotorpy.simulate.simulate` on the objects
   `rotorpy.environments.Environment` builds (exactly what `Environment.run` calls, without its plotting), with its
   default quadrotor (`vehicles.crazyflie_params`, `Multirotor`, RK45 via scipy's solve_ivp every step), its
   `SE3Control`, the default mocap/IMU/null estimator and no wind, flying its default `ThreeDCircularTraj` (1 m
   radius, 0.2 Hz, from on the circle at its velocity) for 10 s at Environment's default rate of 100 Hz (a step is
   10 ms of simulated time there), and the same circle at 1 kHz and a hover at 100 Hz beside it. It runs in its
   own interpreter, `--rotorpy-python` or `.venv-bench/bin/python`, with one BLAS/OpenMP thread and with
   OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset (they slow a current numpy; the kernel it then picks is reported when
   threadpoolctl is there). Reported: its steps/s, and the speed ratios supertwist/RotorPy in steps per second
   (per core: Sim.step(n) ideal and realistic over RotorPy's circle at 100 Hz; and the 2-core Batch total) and in
   simulated seconds per wall second (supertwist's 1 ms step against RotorPy's 10 ms one). The issue expects
   >= 10000x. Without RotorPy (and without `--install`) the script says how to get it and goes on.

Each timed figure is the median of a few repeats (`--repeats`); the JSON (`--json FILE`) keeps every sample, the
load average before and after, and the machine. A load average well above 0 before the run means something else
was using the cores: the figures are then low, the CPU-time ones less so.
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH_VENV = REPO / ".venv-bench"
ROTORPY_SPEC = "rotorpy==3.0.0"
WORLDS = ("ideal", "realistic")
CRITERION = {"ideal": "x500_st_smc_1khz", "realistic": "x500_st_smc_1khz_realistic_world"}
# benches/flight.rs: plant steps per second on one core.
CORE_TARGET = {"ideal": 2_000_000, "realistic": 1_500_000}
RATIO_TARGET = 0.8
OVERHEAD_TARGET_US = 2.0
ROTORPY_TARGET = 10_000


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------------------------
# Child processes: one Batch measurement under a RAYON_NUM_THREADS, and RotorPy in its own interpreter. Each prints
# one JSON line on stdout. These parts use the standard library only at import time, so that the RotorPy child can
# run this same file under an interpreter without supertwist.


def inner_batch(world, n, k, repeats):
    import supertwist

    b = supertwist.Batch(n, world=world)
    b.step(50)  # lift-off transients, first-touch of every vehicle's memory
    walls, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        b.step(k)
        t1, c1 = time.perf_counter(), time.process_time()
        walls.append(t1 - t0)
        cpus.append(c1 - c0)
    diverged = int(b.diverged.sum())
    return {
        "world": world,
        "vehicles": n,
        "ticks_per_call": k,
        "threads_env": os.environ.get("RAYON_NUM_THREADS"),
        "wall_s": walls,
        "cpu_s": cpus,
        "diverged": diverged,
        "sim_time_s": float(b.times.max()),
    }


def _rotorpy_case(traj_name, rate_hz, t_final):
    import numpy as np
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.simulate import simulate
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    traj = ThreeDCircularTraj() if traj_name == "circle" else HoverTraj()
    start = traj.update(0.0)
    # Multirotor's default initial state (hovering rotor speeds), moved onto the trajectory at its velocity.
    initial = {
        "x": np.array(start["x"], dtype=float),
        "v": np.array(start["x_dot"], dtype=float),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.array([1788.53, 1788.53, 1788.53, 1788.53]),
    }
    env = Environment(
        vehicle=Multirotor(quad_params, initial_state=initial),
        controller=SE3Control(quad_params),
        trajectory=traj,
        sim_rate=rate_hz,
    )
    # What Environment.run(t_final, terminate=False) calls, without building its Plotter.
    c0, t0 = time.process_time(), time.perf_counter()
    out = simulate(
        env.world, env.vehicle.initial_state, env.vehicle, env.controller, env.trajectory, env.wind_profile, env.imu,
        env.mocap, env.estimator, t_final, 1.0 / rate_hz, env.safety_margin, False, terminate=False,
    )
    t1, c1 = time.perf_counter(), time.process_time()
    t, state, flat, exit_status = out[0], out[1], out[3], out[8]
    err = np.linalg.norm(state["x"] - flat["x"], axis=1)
    return {
        "trajectory": traj_name,
        "rate_hz": rate_hz,
        "t_final_s": t_final,
        "steps": int(len(t) - 1),
        "sim_time_s": float(t[-1]),
        "wall_s": t1 - t0,
        "cpu_s": c1 - c0,
        "exit": getattr(exit_status, "name", str(exit_status)),
        "pos_err_max_m": float(err.max()),
        "pos_err_last_s_mean_m": float(err[t >= t[-1] - 1.0].mean()),
    }


def inner_rotorpy(t_final, cases):
    info = {"python": platform.python_version()}
    try:
        from importlib.metadata import version

        info["rotorpy"] = version("rotorpy")
        info["numpy"] = version("numpy")
        info["scipy"] = version("scipy")
    except Exception as e:  # noqa: BLE001
        info["version_error"] = repr(e)
    try:
        import numpy  # noqa: F401
        from threadpoolctl import threadpool_info

        info["blas"] = [
            {k: p.get(k) for k in ("internal_api", "version", "architecture", "num_threads")} for p in threadpool_info()
        ]
    except ImportError:
        info["blas"] = "threadpoolctl not installed"
    _rotorpy_case("circle", 100, 0.2)  # warm-up: imports, first calls
    results = []
    for traj_name, rate in cases:
        try:
            results.append(_rotorpy_case(traj_name, rate, t_final))
        except Exception as e:  # noqa: BLE001
            results.append({"trajectory": traj_name, "rate_hz": rate, "error": f"{type(e).__name__}: {e}"})
    info["cases"] = results
    return info


# ---------------------------------------------------------------------------------------------------------------
# The parent.


def run_child(cmd, env, timeout):
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        raise RuntimeError(f"exit {p.returncode}: {p.stderr.strip()[-2000:]}")
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"no JSON on stdout: {p.stdout[-500:]} {p.stderr[-1000:]}")
    return json.loads(lines[-1])


def bench_batch(world, threads, n, k, repeats):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--inner", "batch", "--world", world,
           "--n", str(n), "--k", str(k), "--repeats", str(repeats)]
    r = run_child(cmd, env, timeout=1800)
    wall = statistics.median(r["wall_s"])
    cpu = statistics.median(r["cpu_s"])
    steps = n * k
    r.update(
        threads=threads,
        steps_per_s=steps / wall,
        steps_per_s_per_core=steps / wall / threads,
        steps_per_cpu_s=steps / cpu,
        cpu_percent_of_threads=100.0 * cpu / wall / threads,
    )
    return r


def bench_sim_bulk(world, n, repeats):
    import supertwist

    sim = supertwist.Sim(world=world)
    sim.step(1000)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = sim.step(n)
        samples.append((time.perf_counter() - t0) / done)
        if done != n:
            break
    per = statistics.median(samples)
    return {
        "world": world,
        "ticks_per_call": n,
        "s_per_step": samples,
        "ns_per_step": per * 1e9,
        "steps_per_s": 1.0 / per,
        "diverged": sim.diverged,
    }


def bench_overhead(calls, repeats):
    import supertwist

    sim = supertwist.Sim(world="ideal")
    sim.step(1000)
    loops, bulks, overheads = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            sim.step()
        t_loop = time.perf_counter() - t0
        t0 = time.perf_counter()
        done = sim.step(calls)
        t_bulk = time.perf_counter() - t0
        loops.append(t_loop)
        bulks.append(t_bulk)
        overheads.append((t_loop - t_bulk) / calls * 1e6)
        if done != calls:
            break
    return {
        "calls": calls,
        "t_loop_s": loops,
        "t_bulk_s": bulks,
        "us_per_call_samples": overheads,
        "us_per_call": statistics.median(overheads),
        "loop_ns_per_step": statistics.median(loops) / calls * 1e9,
        "bulk_ns_per_step": statistics.median(bulks) / calls * 1e9,
        "diverged": sim.diverged,
    }


def read_criterion(root):
    out = {}
    for world, name in CRITERION.items():
        path = root / "step" / name / "new" / "estimates.json"
        if not path.is_file():
            out[world] = {"bench": f"step/{name}", "status": "not run", "path": str(path)}
            continue
        try:
            est = json.loads(path.read_text())
            which = "slope" if est.get("slope") else "mean"
            ns = float(est[which]["point_estimate"])
            out[world] = {
                "bench": f"step/{name}",
                "status": "read",
                "path": str(path),
                "estimate": which,
                "ns_per_step": ns,
                "steps_per_s": 1e9 / ns,
                "written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(path.stat().st_mtime)),
            }
        except (OSError, ValueError, KeyError, TypeError) as e:
            out[world] = {"bench": f"step/{name}", "status": f"unreadable: {e}", "path": str(path)}
    return out


def rotorpy_python(args):
    """The interpreter to run RotorPy in, installing it there first with --install; (path, None) or (None, why)."""
    py = Path(args.rotorpy_python) if args.rotorpy_python else BENCH_VENV / "bin" / "python"

    def imports(module):
        if not py.exists():
            return False
        return subprocess.run([str(py), "-c", f"import {module}"], capture_output=True).returncode == 0

    if not args.install:
        if imports("rotorpy"):
            return py, None
        if args.rotorpy_python:
            return None, (f"RotorPy does not import in --rotorpy-python {py}: rerun with --install to pip-install "
                          f"{ROTORPY_SPEC} there, or pass an interpreter that has it")
        return None, (f"RotorPy is not installed in {BENCH_VENV}: rerun with --install (creates it and pip-installs "
                      f"{ROTORPY_SPEC} there), or pass --rotorpy-python PATH of an interpreter that has it")
    try:
        if not args.rotorpy_python and not py.exists():
            log(f"creating {BENCH_VENV} ...")
            base = getattr(sys, "_base_executable", None) or sys.executable
            subprocess.run([base, "-m", "venv", str(BENCH_VENV)], check=True)
        missing = [spec for module, spec in (("rotorpy", ROTORPY_SPEC), ("threadpoolctl", "threadpoolctl"))
                   if not imports(module)]
        if missing:
            log(f"installing {' '.join(missing)} into {py} ...")
            subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *missing],
                           check=True)
    except (subprocess.CalledProcessError, OSError) as e:
        return None, f"installing RotorPy failed: {e}"
    if not imports("rotorpy"):
        return None, f"RotorPy installed into {py} but does not import"
    return py, None


def bench_rotorpy(py, t_final, cases):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("OPENBLAS_CORETYPE", None)
    env.pop("OPENBLAS_L2_SIZE", None)
    spec = ",".join(f"{t}@{r}" for t, r in cases)
    cmd = [str(py), str(Path(__file__).resolve()), "--inner", "rotorpy", "--t-final", str(t_final), "--cases", spec]
    r = run_child(cmd, env, timeout=3600)
    r["interpreter"] = str(py)
    for c in r["cases"]:
        if "wall_s" in c:
            c["steps_per_s"] = c["steps"] / c["wall_s"]
            c["sim_s_per_wall_s"] = c["sim_time_s"] / c["wall_s"]
    return r


# ---------------------------------------------------------------------------------------------------------------
# The report.


def fmt_rate(x):
    if x is None:
        return "—"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def fmt_ratio(x):
    if x is None:
        return "—"
    if x >= 100:
        return f"{x:,.0f}×"
    return f"{x:.2f}×"


def verdict(ok):
    return "" if ok is None else ("ok" if ok else "**MISSED**")


def table(res):
    rows = []

    def add(figure, value, target="", ok=None, note=""):
        rows.append((figure, value, target, verdict(ok), note))

    sim = res["sim_bulk"]
    crit = res["criterion"]
    for w in WORLDS:
        b1 = res["batch"].get(f"{w}/1")
        b2 = res["batch"].get(f"{w}/2")
        if b1:
            add(f"Batch({b1['vehicles']}).step({b1['ticks_per_call']}) {w}, 1 thread",
                f"{fmt_rate(b1['steps_per_s'])} steps/s", "", None,
                f"{fmt_rate(b1['steps_per_cpu_s'])}/CPU-s, {b1['cpu_percent_of_threads']:.0f} % of 1 core"
                + (f", {b1['diverged']} diverged" if b1["diverged"] else ""))
        if b2:
            sc = b2["steps_per_s"] / b1["steps_per_s"] if b1 else None
            add(f"Batch({b2['vehicles']}).step({b2['ticks_per_call']}) {w}, 2 threads",
                f"{fmt_rate(b2['steps_per_s'])} steps/s ({fmt_rate(b2['steps_per_s_per_core'])}/core)",
                "scaling 2.00×", None,
                f"scaling {sc:.2f}×, {b2['cpu_percent_of_threads']:.0f} % of 2 cores"
                + (f", {b2['diverged']} diverged" if b2["diverged"] else ""))
        s = sim.get(w)
        if s:
            add(f"Sim.step({s['ticks_per_call']}) {w} (Rust loop)",
                f"{s['ns_per_step']:.0f} ns = {fmt_rate(s['steps_per_s'])} steps/s",
                f"≥ {fmt_rate(CORE_TARGET[w])} steps/s", s["steps_per_s"] >= CORE_TARGET[w])
        c = crit[w]
        if c["status"] == "read":
            add(f"criterion {c['bench']}", f"{c['ns_per_step']:.0f} ns = {fmt_rate(c['steps_per_s'])} steps/s",
                f"≥ {fmt_rate(CORE_TARGET[w])} steps/s", c["steps_per_s"] >= CORE_TARGET[w],
                f"{c['estimate']}, written {c['written']}")
        else:
            add(f"criterion {c['bench']}", c["status"], f"≥ {fmt_rate(CORE_TARGET[w])} steps/s", None,
                "cargo bench --bench flight -- step")
        if b1 and s:
            r = b1["steps_per_s"] / s["steps_per_s"]
            add(f"{w}: Batch 1 thread / Sim.step(n)", fmt_ratio(r), f"≥ {RATIO_TARGET}×", r >= RATIO_TARGET)
        if b2 and s:
            r = b2["steps_per_s_per_core"] / s["steps_per_s"]
            add(f"{w}: Batch 2 threads per core / Sim.step(n)", fmt_ratio(r), f"≥ {RATIO_TARGET}×",
                r >= RATIO_TARGET)
        if b1 and c["status"] == "read":
            r = b1["steps_per_s"] / c["steps_per_s"]
            add(f"{w}: Batch 1 thread / criterion", fmt_ratio(r), f"≥ {RATIO_TARGET}×", r >= RATIO_TARGET)
    o = res.get("overhead")
    if o:
        add(f"Sim.step() per-call overhead ({o['calls']} calls)", f"{o['us_per_call']:.3f} µs",
            f"≤ {OVERHEAD_TARGET_US} µs", o["us_per_call"] <= OVERHEAD_TARGET_US,
            f"loop {o['loop_ns_per_step']:.0f} ns/tick, bulk {o['bulk_ns_per_step']:.0f} ns/tick")
    rp = res.get("rotorpy")
    if rp and rp.get("cases"):
        for cse in rp["cases"]:
            name = f"RotorPy {rp.get('rotorpy', '?')} {cse['trajectory']} @ {cse['rate_hz']} Hz"
            if "error" in cse:
                add(name, "failed", "", None, cse["error"][:120])
                continue
            add(name, f"{cse['steps_per_s']:.0f} steps/s", "", None,
                f"{cse['steps']} steps in {cse['wall_s']:.2f} s; {cse['sim_s_per_wall_s']:.2f}× real time; "
                f"exit {cse['exit']}; max pos err {cse['pos_err_max_m']:.3f} m")
        for key, label in (("sim_ideal", "Sim.step(n) ideal / RotorPy"),
                           ("sim_realistic", "Sim.step(n) realistic / RotorPy"),
                           ("batch_ideal_2", "Batch ideal 2 threads (total) / RotorPy (1 core)"),
                           ("realtime_sim_ideal", "real-time factor: Sim.step(n) ideal / RotorPy")):
            r = res.get("speedup", {}).get(key)
            if r is not None:
                tgt = f"≥ {ROTORPY_TARGET:,}×" if not key.startswith("realtime") else ""
                add(label, fmt_ratio(r), tgt, (r >= ROTORPY_TARGET) if tgt else None,
                    "steps/s, RotorPy circle @ 100 Hz" if not key.startswith("realtime")
                    else "sim s per wall s (1 ms vs 10 ms steps)")
    else:
        add("RotorPy", "not run", f"≥ {ROTORPY_TARGET:,}×", None, (rp or {}).get("skipped", "")[:300])

    out = ["| figure | value | target | met | note |", "| --- | --- | --- | --- | --- |"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes: a smoke run of a few seconds")
    ap.add_argument("--json", metavar="FILE", help="write every figure and sample as JSON")
    ap.add_argument("--install", action="store_true", help=f"create {BENCH_VENV.name} with RotorPy when missing")
    ap.add_argument("--rotorpy-python", metavar="PATH", help="an interpreter with rotorpy (default .venv-bench)")
    ap.add_argument("--no-rotorpy", action="store_true", help="skip RotorPy")
    ap.add_argument("--repeats", type=int, help="repeats of each timed figure (median); default 3, --quick 1")
    ap.add_argument("--criterion-dir", default=str(REPO / "target" / "criterion"), help=argparse.SUPPRESS)
    # Child-process modes.
    ap.add_argument("--inner", choices=("batch", "rotorpy"), help=argparse.SUPPRESS)
    ap.add_argument("--world", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--k", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--t-final", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--cases", help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.inner == "batch":
        print(json.dumps(inner_batch(args.world, args.n, args.k, args.repeats)))
        return 0
    if args.inner == "rotorpy":
        cases = [(c.split("@")[0], int(c.split("@")[1])) for c in args.cases.split(",")]
        print(json.dumps(inner_rotorpy(args.t_final, cases)))
        return 0

    try:
        import supertwist
    except ImportError as e:
        sys.exit(f"supertwist does not import in {sys.executable} ({e}): run this with .venv-test/bin/python")

    q = args.quick
    repeats = args.repeats or (1 if q else 3)
    n_batch, k_batch = (256, 200) if q else (1024, 1000)
    n_bulk = 20_000 if q else 200_000
    calls = 5_000 if q else 20_000
    t_final = 2.0 if q else 10.0
    rp_cases = [("circle", 100), ("hover", 100), ("circle", 1000)]

    res = {
        "quick": q,
        "repeats": repeats,
        "machine": {
            "cores": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "supertwist": getattr(supertwist, "__version__", "?"),
            "extension": supertwist._supertwist.__file__,
            "extension_built": time.strftime(
                "%Y-%m-%d %H:%M UTC", time.gmtime(os.path.getmtime(supertwist._supertwist.__file__))),
            "loadavg_before": os.getloadavg(),
        },
        "batch": {},
        "sim_bulk": {},
    }
    try:
        res["machine"]["git"] = subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty"],
                                               capture_output=True, text=True).stdout.strip()
    except OSError:
        pass
    if res["machine"]["loadavg_before"][0] > 0.5:
        log(f"warning: load average {res['machine']['loadavg_before'][0]:.2f} before the run: the cores are not idle")

    # Find (or install) RotorPy first, so that an install does not run between the timed parts.
    rp_py, rp_why = (None, "--no-rotorpy") if args.no_rotorpy else rotorpy_python(args)

    for w in WORLDS:
        for threads in (1, 2):
            log(f"Batch({n_batch}).step({k_batch}) {w}, RAYON_NUM_THREADS={threads} ...")
            try:
                res["batch"][f"{w}/{threads}"] = bench_batch(w, threads, n_batch, k_batch, repeats)
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                log(f"  failed: {e}")
    for w in WORLDS:
        log(f"Sim.step({n_bulk}) {w} ...")
        res["sim_bulk"][w] = bench_sim_bulk(w, n_bulk, max(repeats, 3))
    res["criterion"] = read_criterion(Path(args.criterion_dir))
    log(f"Sim.step() x {calls} vs Sim.step({calls}) ...")
    res["overhead"] = bench_overhead(calls, max(repeats, 3))

    if rp_py is None:
        log(f"RotorPy: not run: {rp_why}")
        res["rotorpy"] = {"skipped": rp_why}
    else:
        log(f"RotorPy in {rp_py}: {', '.join(f'{t} @ {r} Hz' for t, r in rp_cases)}, {t_final:g} s each ...")
        try:
            res["rotorpy"] = bench_rotorpy(rp_py, t_final, rp_cases)
        except (RuntimeError, subprocess.TimeoutExpired, OSError) as e:
            log(f"  RotorPy failed: {e}")
            res["rotorpy"] = {"skipped": f"failed: {e}"}
        ref = next((c for c in res["rotorpy"].get("cases", [])
                    if c.get("trajectory") == "circle" and c.get("rate_hz") == 100 and "steps_per_s" in c), None)
        if ref:
            sp = {
                "rotorpy_reference": "circle @ 100 Hz",
                "sim_ideal": res["sim_bulk"]["ideal"]["steps_per_s"] / ref["steps_per_s"],
                "sim_realistic": res["sim_bulk"]["realistic"]["steps_per_s"] / ref["steps_per_s"],
                "realtime_sim_ideal": res["sim_bulk"]["ideal"]["steps_per_s"] * 1e-3 / ref["sim_s_per_wall_s"],
            }
            b2 = res["batch"].get("ideal/2")
            if b2:
                sp["batch_ideal_2"] = b2["steps_per_s"] / ref["steps_per_s"]
            res["speedup"] = sp

    res["machine"]["loadavg_after"] = os.getloadavg()
    md = table(res)
    print()
    print(f"supertwist {res['machine']['supertwist']} ({res['machine'].get('git', '?')}), "
          f"extension built {res['machine']['extension_built']}, {res['machine']['cores']} cores, "
          f"load average {res['machine']['loadavg_before'][0]:.2f} before / "
          f"{res['machine']['loadavg_after'][0]:.2f} after" + (" (--quick)" if q else ""))
    print()
    print(md)
    res["table_markdown"] = md
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2, default=str) + "\n")
        log(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
