"""Benchmarks of the engine and the command line; prints a table, writes results/bench/bench.csv.

Run with ``make bench``. Figures, not assertions: the test suite never times anything.

Beside the engine at 1024 scenarios it times a scalar C program of the same model, compiled for
this machine (``reference_rk4.c``, see ``c_reference.py``), without noise and with normals drawn
in C, and prints their ratio: the distance from the engine to compiled code, measured in the
same run. Without a C compiler that part is skipped, with a message.

Besides the engine and the CLI, it times the alternatives a Python user would reach for
(``scipy.integrate.solve_ivp`` LSODA and RK45, python-control's ``input_output_response``) on the
same model, inputs and machine, in wall seconds per simulated second and as a ratio to the
engine on one scenario over the same horizon; see ``alternatives.py`` for how they are set up
and checked against the engine.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli.config import load_case, load_vehicle
from bluerov_cli.engines import engine
from bluerov_cli.environment import (
    BLOCK_STEPS,
    CurrentModel,
    scenario_stream_keys,
    window_steps,
)
from bluerov_cli.layout import N_INPUTS
from bluerov_cli.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script: the sibling module
import alternatives  # noqa: E402
import c_reference  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"


def engine_ns_per_scenario_step(n_scenarios: int, simulated_s: float, *, noise: bool = True,
                                vehicle=None, speed_mps=None) -> float:
    """Engine cost with noise (lv1) and the Gauss-Markov current (cv 0.1) on, steady state;
    with ``noise`` false, the noise off and the current constant (no random draws); the base
    case's vehicle and mean current speed unless ``vehicle`` or ``speed_mps`` is given.

    A first run of the same batch for a few seconds (the saturated start-up included) loads the
    compiled kernels that batch needs, numba's once-per-process cost, before the timed run.
    """
    case = load_case(BASE)
    template = case.scenarios()[0]
    if not noise:
        template = still(template)
    if vehicle is not None:
        template = replace(template, vehicle=vehicle)
    if speed_mps is not None:
        template = replace(template, current=replace(template.current, speed_mps=speed_mps))
    scenarios = [replace(template, duration_s=simulated_s, index=k, sample=k)
                 for k in range(n_scenarios)]
    simulate([replace(sc, duration_s=min(simulated_s, 2.0)) for sc in scenarios], signals=())
    start = time.perf_counter()
    simulate(scenarios, signals=())
    elapsed = time.perf_counter() - start
    return elapsed / (n_scenarios * scenarios[0].n_steps) * 1e9


def one_scenario_us_per_step(simulated_s: float, repeats: int = 5) -> float:
    """Median engine cost [µs per step] of ``repeats`` runs of the base case's one scenario over
    ``simulated_s``, recording every signal as ``bluerov run`` does (its compiled kernels
    loaded by a short run first)."""
    scenario = replace(load_case(BASE).scenarios()[0], duration_s=simulated_s)
    simulate([replace(scenario, duration_s=2.0)])
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate([scenario])
        walls.append(time.perf_counter() - start)
    return float(np.median(walls)) / scenario.n_steps * 1e6


def normals_ns_per_scenario_step(n_scenarios: int, simulated_s: float) -> float:
    """Cost of the five normal numbers of a scenario-step alone (the current's innovations and
    the measurement noise, lv1), as the engine computes them window by window into the packed
    inputs of ``n_scenarios`` base-case scenarios over ``simulated_s``, without the RK4."""
    scenario = load_case(BASE).scenarios()[0]
    n_steps = replace(scenario, duration_s=simulated_s).n_steps
    kernels = engine().current_kernels
    keys = scenario_stream_keys(scenario.seed, range(n_scenarios))
    sigma = np.repeat(np.reshape(scenario.noise_sigma, (3, 1)), n_scenarios, axis=1)
    scale = np.full((2, n_scenarios), 0.01)
    w = window_steps(BLOCK_STEPS, n_scenarios)
    innovation, packed = np.zeros((w, 2, n_scenarios)), np.zeros((w, N_INPUTS, n_scenarios))
    kernels.current_innovations(keys[0], 0, scale, innovation)  # load the compiled kernels
    kernels.measurement_noise(keys[1], 0, sigma, packed)
    start = time.perf_counter()
    for first in range(0, n_steps, w):
        kernels.current_innovations(keys[0], first, scale, innovation)
        kernels.measurement_noise(keys[1], first, sigma, packed)
    elapsed = time.perf_counter() - start
    return elapsed / (n_scenarios * len(range(0, n_steps, w)) * w) * 1e9


def still(scenario):
    """``scenario`` with the noise off and the current constant at its mean."""
    current = scenario.current
    return replace(scenario, noise_sigma=(0.0, 0.0, 0.0),
                   current=CurrentModel(current.speed_mps, current.heading_deg, cv=0.0,
                                        correlation_time_s=current.correlation_time_s))


HELD_SPEED_MPS = 0.5
"""A mean current the BlueROV2 Heavy holds in the base case's direction [m/s]; at the base
case's 1 m/s its thrusters stay at their limits and the noise moves them across the mixing's
kink on many steps, which the integrator splits."""


def vehicle_rows(n_scenarios: int, simulated_s: float, repeats: int = 3) -> list[dict]:
    """The engine on the paper's model and on the BlueROV2 Heavy (Fossen's form with Coriolis
    terms, its four thrusters mixed in the loop), the base case otherwise, at the base case's
    current and at :data:`HELD_SPEED_MPS`, each pair measured in turn ``repeats`` times in the
    same run (the fastest of each kept: the machine is shared), and their ratio."""
    heavy = load_vehicle(ROOT / "configs" / "vehicles" / "bluerov2-heavy.toml")
    rows = []
    for speed, label in ((None, "base case's current"), (HELD_SPEED_MPS,
                                                         f"{HELD_SPEED_MPS:g} m/s, held")):
        times = {"paper": [], "heavy": []}
        for _ in range(repeats):
            times["paper"].append(engine_ns_per_scenario_step(n_scenarios, simulated_s,
                                                              speed_mps=speed))
            times["heavy"].append(engine_ns_per_scenario_step(n_scenarios, simulated_s,
                                                              vehicle=heavy, speed_mps=speed))
        paper, allocated = min(times["paper"]), min(times["heavy"])
        case = f"{n_scenarios} scenarios, {label}"
        print(f"engine {case}: paper's model {paper:.0f} ns per scenario-step, BlueROV2 Heavy "
              f"with allocation {allocated:.0f} ns ({allocated / paper:.2f} x)", flush=True)
        rows += [{"benchmark": "engine, paper's model", "case": case, "value": paper,
                  "unit": "ns/scenario-step"},
                 {"benchmark": "engine, Heavy with allocation", "case": case,
                  "value": allocated, "unit": "ns/scenario-step"},
                 {"benchmark": "engine, Heavy with allocation", "case": case,
                  "value": allocated / paper, "unit": "x the paper's model"}]
    return rows


def c_reference_rows(n_scenarios: int, simulated_s: float, repeats: int = 3) -> list[dict]:
    """The engine beside the scalar C reference (``reference_rk4.c``): each with and without
    noise, ``n_scenarios`` base-case scenarios of ``simulated_s``, the five measured in turn
    ``repeats`` times in the same run and the fastest of each kept (the machine is shared);
    none without a C compiler."""
    if c_reference.compiler() is None:
        print("C reference skipped: no C compiler (cc, or $CC)", flush=True)
        return []
    scenario = replace(load_case(BASE).scenarios()[0], duration_s=simulated_s)
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        binary = c_reference.build(Path(tmp))
        c_reference.bench(binary, scenario, 16, noise=True)  # page the program in
        measures = {
            "c_noisy": lambda: c_reference.bench(binary, scenario, n_scenarios, noise=True)[0],
            "engine_noisy": lambda: engine_ns_per_scenario_step(n_scenarios, simulated_s),
            "c_still": lambda: c_reference.bench(binary, scenario, n_scenarios, noise=False)[0],
            "engine_still": lambda: engine_ns_per_scenario_step(n_scenarios, simulated_s,
                                                                noise=False),
            "normals": lambda: normals_ns_per_scenario_step(n_scenarios, simulated_s)}
        for _ in range(repeats):
            for name, measure in measures.items():
                times.setdefault(name, []).append(measure())
    c_noisy, engine_noisy, c_still, engine_still, normals = (
        min(times[name]) for name in measures)
    case = f"{n_scenarios} scenarios x {simulated_s:g} s"
    figures = [
        ("engine, noise and current on", engine_noisy, "ns/scenario-step"),
        ("engine, noise off, constant current", engine_still, "ns/scenario-step"),
        ("C reference, noise off, constant current", c_still, "ns/scenario-step"),
        ("C reference, noise and current on (xoshiro256+, Box-Muller)", c_noisy,
         "ns/scenario-step"),
        ("engine with noise / C without", engine_noisy / c_still, "x"),
        ("engine with noise / C with noise", engine_noisy / c_noisy, "x"),
        ("engine without noise / C without", engine_still / c_still, "x"),
        ("engine's normals and current (share of its cost)",
         (engine_noisy - engine_still) / engine_noisy, "fraction"),
        ("engine's five normals alone (Philox4x32-10, Box-Muller)", normals,
         "ns/scenario-step"),
        ("engine's normals alone (share of its cost with noise)", normals / engine_noisy,
         "fraction"),
        ("C's normals and current (share of its cost)", (c_noisy - c_still) / c_noisy,
         "fraction"),
    ]
    print(f"engine beside the C reference ({c_reference.version()}, "
          f"{' '.join(c_reference.FLAGS)}; scalar, scenario by scenario), {case}, fastest of "
          f"{repeats}:", flush=True)
    for label, value, unit in figures:
        shown = f"{value:.0f} ns per scenario-step" if unit.startswith("ns") else (
            f"{value:.2f} x" if unit == "x" else f"{100 * value:.0f} %")
        print(f"  {label}: {shown}", flush=True)
    return [{"benchmark": "engine vs C reference", "case": f"{case}, {label}", "value": value,
             "unit": unit} for label, value, unit in figures]


def cli_wall_time(*args, env=None) -> float:
    """Process start to exit of ``bluerov ARGS`` [s], in the environment ``env`` (this one's by
    default)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "bluerov_cli", *args, "--out", f"{tmp}/run",
                        "--quiet"], check=True, env=env)
        return time.perf_counter() - start


def cold_cache_wall_times(*args) -> tuple[float, float]:
    """Process start to exit of ``bluerov ARGS`` [s] with an empty numba cache (every kernel it
    needs compiled), then again with the cache that run filled."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        return cli_wall_time(*args, env=env), cli_wall_time(*args, env=env)


def throughput_sweep(folder: Path, n_scenarios: int, duration_s: float) -> Path:
    """A sweep file of ``n_scenarios`` base-case scenarios (10 x 10 grid x samples), no series."""
    samples = max(1, n_scenarios // 100)
    text = f"""
name = "throughput"
cases = ["{BASE}"]
samples = {samples}
seed = 3
timeseries = "none"
duration_s = {duration_s}

[objectives.paper]
gains = "{ROOT / 'configs' / 'gains' / 'paper-balanced.toml'}"

[grid]
speed_mps = [0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.05, 1.2, 1.35]
heading_deg = [0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0, 180.0]
"""
    path = folder / f"throughput-{n_scenarios}.toml"
    path.write_text(text)
    return path


def alternative_rows(noisy_s: float, slow_s: float, smooth_s: float) -> list[dict]:
    """The engine against solve_ivp and python-control on one scenario (``alternatives.py``).

    Each alternative is compared with the engine (and the reference) over its own horizon.

    Parameters
    ----------
    noisy_s : float
        Horizon of the noisy base case (noise lv1, Gauss-Markov current cv 0.1) for
        ``solve_ivp`` per step [s].
    slow_s : float
        Shorter horizon of the same case for the slowest ways: ``solve_ivp`` with the
        zero-order-hold lookup and ``input_output_response`` [s].
    smooth_s : float
        Horizon of the noise-free base case (noise off, constant current) [s].
    """
    import control
    import scipy

    alt = alternatives
    case = load_case(BASE)
    tolerances = f"rtol {alt.RTOL:g}, atol {alt.ATOL:g}"
    print(f"alternatives on one scenario ({tolerances}; inputs held over each "
          f"{case.dt_s:g} s step; scipy {scipy.__version__}, control {control.__version__}):",
          flush=True)
    smooth = alt.one_scenario(
        case, smooth_s, noise_sigma=(0.0, 0.0, 0.0),
        current=CurrentModel(case.current.speed_mps, case.current.heading_deg, cv=0.0,
                             correlation_time_s=case.current.correlation_time_s))
    plans = [
        (f"noisy (lv1, cv 0.1), {noisy_s:g} s", alt.one_scenario(case, noisy_s), 1,
         [lambda p, r: alt.per_step_run(p, "LSODA", repeats=r),
          lambda p, r: alt.per_step_run(p, "RK45", repeats=r)]),
        (f"noisy (lv1, cv 0.1), {slow_s:g} s", alt.one_scenario(case, slow_s), 1,
         [lambda p, r: alt.zoh_run(p, "LSODA", repeats=r),
          lambda p, r: alt.zoh_run(p, "RK45", repeats=r),
          lambda p, r: alt.control_run(p, "RK45", repeats=r)]),
        # Fast (tens of ms): the best of three, as for the engine.
        (f"noise-free (cv 0), {smooth_s:g} s", smooth, 3,
         [lambda p, r: alt.per_step_run(p, "LSODA", repeats=r)]),
    ]
    rows = []
    for label, scenario, repeats, runs in plans:
        problem = alt.build_problem(scenario)
        reference = alt.reference_run(problem)
        print(f"  {label}: {reference.name}: {reference.wall_s:.1f} s", flush=True)
        engine = alt.engine_run(scenario)
        error = alt.compare(engine, reference)
        rows += [
            {"benchmark": "engine, 1 scenario", "case": label,
             "value": engine.per_simulated_s, "unit": "s/simulated s"},
            {"benchmark": "engine, 1 scenario", "case": label,
             "value": error["trajectory_position"], "unit": "m, max |d x|,|d y| vs reference"},
        ]
        print(f"  {label}: engine (simulate, RK4 dt {scenario.dt_s:g} s) "
              f"{engine.per_simulated_s:.2e} s per simulated s\n    {alt.error_line(error)}",
              flush=True)
        for run_method in runs:
            run = run_method(problem, repeats)
            ratio = run.per_simulated_s / engine.per_simulated_s
            check, error = alt.compare(run, engine), alt.compare(run, reference)
            case_text = f"{label}, {tolerances}"
            rows += [
                {"benchmark": run.name, "case": case_text, "value": run.per_simulated_s,
                 "unit": "s/simulated s"},
                {"benchmark": run.name, "case": case_text, "value": ratio,
                 "unit": "x engine"},
                {"benchmark": run.name, "case": case_text, "value": check["worst"],
                 "unit": "final diff vs engine / check tol (<= 1 agrees)"},
                {"benchmark": run.name, "case": case_text,
                 "value": error["trajectory_position"], "unit": "m, max |d x|,|d y| vs reference"},
            ]
            evaluations = f", {run.evaluations} evaluations" if run.evaluations else ""
            print(f"  {label}: {run.name} {run.per_simulated_s:.2e} s per simulated s = "
                  f"{ratio:.3g} x engine ({run.wall_s:.2f} s{evaluations})\n"
                  f"    {alt.describe(check)}\n    {alt.error_line(error)}", flush=True)
    return rows


def timed(command) -> tuple[float, float]:
    """Wall time [s] and peak resident memory [MB] of a command (``/usr/bin/time -v``)."""
    wrapper = ["/usr/bin/time", "-v"] if Path("/usr/bin/time").exists() else []
    start = time.perf_counter()
    done = subprocess.run(wrapper + command, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    peak = float("nan")
    for line in done.stderr.splitlines():
        if "Maximum resident set size" in line:
            peak = float(line.split(":")[1]) / 1024.0
    return wall, peak


CAPABILITY_GRID = {"direction_step": 10.0, "speeds": 20, "samples": 8, "duration": 120.0}
"""The polar ``bluerov capability`` is timed on: 36 directions x 20 speeds x 8 samples x 120 s."""


def capability_rows(folder: Path, vehicle: Path) -> list[dict]:
    """Wall time and peak memory of ``bluerov capability`` of ``vehicle`` on
    :data:`CAPABILITY_GRID` (the static curves, then the dynamic batch of
    36 x 20 x 8 = 5760 scenarios)."""
    options = [f"--{key.replace('_', '-')}={value:g}" for key, value in CAPABILITY_GRID.items()]
    wall, peak = timed([sys.executable, "-m", "bluerov_cli", "capability", str(vehicle),
                        *options, "--out", str(folder / f"capability-{vehicle.stem}"),
                        "--quiet"])
    n = round(360.0 / CAPABILITY_GRID["direction_step"])
    case = (f"{vehicle.stem}: {n} directions x {CAPABILITY_GRID['speeds']} speeds x "
            f"{CAPABILITY_GRID['samples']} samples x {CAPABILITY_GRID['duration']:g} s")
    print(f"bluerov capability {case}: {wall:.2f} s (peak {peak:.0f} MB)", flush=True)
    return [{"benchmark": "bluerov capability", "case": case, "value": wall, "unit": "s"}]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter horizons")
    args = parser.parse_args(argv)
    scale = 1.0 / 3.0 if args.quick else 1.0
    rows = []

    # 60 s each: long enough that the start-up transient (every scenario saturating at once)
    # does not weigh on the per-step figure; the fastest of 3 (the machine is shared).
    for n in (1, 16, 64, 256, 1024, 4096):
        ns = min(engine_ns_per_scenario_step(n, 60.0 * scale) for _ in range(3))
        rows.append({"benchmark": "engine", "case": f"{n} scenarios", "value": ns,
                     "unit": "ns/scenario-step"})
        print(f"engine {n:>5} scenarios: {ns:10.0f} ns per scenario-step", flush=True)

    rows += c_reference_rows(1024, 60.0 * scale)
    rows += vehicle_rows(1024, 60.0 * scale)

    # The alternatives are slow on the noisy case: 60 s of it (20 s for the slowest), and
    # 600 s of the noise-free one.
    horizons = (20.0, 10.0, 200.0) if args.quick else (60.0, 20.0, 600.0)
    rows += alternative_rows(*horizons)

    us = one_scenario_us_per_step(600.0 * scale)
    rows.append({"benchmark": "engine, 1 scenario", "case": f"base case, {600 * scale:g} s, "
                 "every signal recorded, median of 5", "value": us, "unit": "µs/step"})
    print(f"engine, 1 scenario (base case, {600 * scale:g} s, every signal): {us:.3f} µs per "
          "step (median of 5)", flush=True)

    walls = [cli_wall_time("run", str(BASE)) for _ in range(5)]
    rows.append({"benchmark": "bluerov run", "case": "1-30-0.1-fx-lv1, 600 s, 1 sample, "
                 "median of 5", "value": float(np.median(walls)), "unit": "s"})
    print(f"bluerov run base case (600 s, dt 0.01 s, plots): {np.median(walls):.2f} s "
          f"(median of 5; {min(walls):.2f} to {max(walls):.2f} s)", flush=True)
    cold, second = cold_cache_wall_times("run", str(BASE))
    rows += [{"benchmark": "bluerov run", "case": f"1-30-0.1-fx-lv1, 600 s, {which}",
              "value": wall, "unit": "s"}
             for which, wall in (("first run, empty numba cache", cold),
                                 ("second run, that cache", second))]
    print(f"bluerov run base case, empty numba cache: {cold:.2f} s; the second run: "
          f"{second:.2f} s", flush=True)

    bluerov = [sys.executable, "-m", "bluerov_cli"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # --allow-miss: the timing does not depend on whether the bounds are met (exit 0).
        for label, extra in (("nonlinear selection", []), ("nonlinear selection + --refine",
                                                           ["--refine"])):
            gains_file = tmp / f"tune-{len(extra)}.toml"
            wall, _ = timed(bluerov + ["tune", str(BASE), "--objective", "balanced", "--out",
                                       str(tmp / f"tune-{len(extra)}"), "--gains-out",
                                       str(gains_file), "--allow-miss", "--quiet", *extra])
            simulated = tomllib.loads(gains_file.read_text())["provenance"]["selection"][
                "candidate_scenarios"]
            rows.append({"benchmark": "bluerov tune", "case": f"base case, balanced, {label}",
                         "value": wall, "unit": "s"})
            rows.append({"benchmark": "bluerov tune", "case": f"base case, balanced, {label}",
                         "value": simulated, "unit": "candidate-scenarios of 120 s"})
            print(f"bluerov tune base case --objective balanced ({label}): {wall:.2f} s, "
                  f"{simulated} candidate-scenarios of 120 s", flush=True)

        wall, _ = timed(bluerov + ["sweep", str(ROOT / "configs" / "sweeps" / "paper.toml"),
                                   "--out", str(tmp / "paper"), "--quiet"])
        rows.append({"benchmark": "bluerov sweep",
                     "case": "paper: 9 cases x 4 objectives x 32 samples, 600 s",
                     "value": wall, "unit": "s"})
        print(f"bluerov sweep configs/sweeps/paper.toml: {wall:.2f} s", flush=True)

        for vehicle in ("bluerov2-paper.toml", "bluerov2-heavy.toml"):
            rows += capability_rows(tmp, ROOT / "configs" / "vehicles" / vehicle)

        n, seconds = (2000, 60.0) if args.quick else (10000, 60.0)
        sweep_file = throughput_sweep(tmp, n, seconds)
        chunk_rates = {}
        for workers in (1, 2):
            wall, peak = timed(bluerov + ["sweep", str(sweep_file), "--out",
                                          str(tmp / f"tp{workers}"), "--workers", str(workers),
                                          "--quiet"])
            # The chunks' share of the wall time (what the workers divide between them); the
            # rest is start-up, expansion, the summary and the figures, done once.
            chunks_s = tomllib.loads((tmp / f"tp{workers}" / "manifest.toml").read_text())[
                "chunks_wall_time_s"]
            chunk_rates[workers] = n / chunks_s
            case = f"{n} x {seconds:g} s, {workers} worker(s)"
            rows += [{"benchmark": "sweep throughput", "case": case, "value": n / wall,
                      "unit": "scenarios/s, process start to exit"},
                     {"benchmark": "sweep throughput", "case": case, "value": n / chunks_s,
                      "unit": "scenarios/s, chunks only"}]
            print(f"sweep of {n} scenarios x {seconds:g} s, {workers} worker(s): "
                  f"{n / wall:.1f} scenarios/s ({wall:.1f} s, peak {peak:.0f} MB); chunks alone "
                  f"{n / chunks_s:.1f} scenarios/s ({chunks_s:.1f} s)", flush=True)
        scaling = chunk_rates[2] / chunk_rates[1]
        rows.append({"benchmark": "sweep scaling", "case": f"{n} x {seconds:g} s, chunks only",
                     "value": scaling, "unit": "x (2 workers / 1 worker)"})
        print(f"2 workers / 1 worker, chunks only: {scaling:.2f} x", flush=True)

        n_memory = 4000 if args.quick else 20000
        sweep_file = throughput_sweep(tmp, n_memory, 60.0)
        # In one process, so that /usr/bin/time's peak resident set is the whole footprint.
        wall, peak = timed(bluerov + ["sweep", str(sweep_file), "--out", str(tmp / "memory"),
                                      "--quiet"])
        rows.append({"benchmark": "sweep peak memory", "case": f"{n_memory} x 60 s, no series, "
                     "1 process", "value": peak, "unit": "MB"})
        print(f"peak memory of a {n_memory}-scenario sweep (one process, no series): "
              f"{peak:.0f} MB ({wall:.1f} s)", flush=True)

    frame = pd.DataFrame(rows)
    frame["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus"
    frame["python"] = platform.python_version()
    frame["numpy"] = np.__version__
    out = ROOT / "results" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out / "bench.csv", index=False, float_format="%.4g")
    print(f"\nwritten {out / 'bench.csv'}")
    # %.4g as in the CSV: the values span 1e-7 (m) to 1e4 (ns), one shared format would not do.
    print(frame[["benchmark", "case", "value", "unit"]].to_string(
        index=False, formatters={"value": "{:.4g}".format}))


if __name__ == "__main__":
    main()
