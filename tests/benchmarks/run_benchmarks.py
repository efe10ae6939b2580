"""Benchmarks of the engine and the command line; prints a table, writes results/bench/bench.csv.

Run with ``make bench``. Figures, not assertions: the test suite never times anything.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli.config import load_case
from bluerov_cli.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"


def engine_ns_per_scenario_step(n_scenarios: int, simulated_s: float) -> float:
    """Engine cost with noise (lv1) and the Gauss-Markov current (cv 0.1) on."""
    case = load_case(BASE)
    template = case.scenarios()[0]
    scenarios = [replace(template, duration_s=simulated_s, index=k, sample=k)
                 for k in range(n_scenarios)]
    start = time.perf_counter()
    simulate(scenarios, signals=())
    elapsed = time.perf_counter() - start
    return elapsed / (n_scenarios * scenarios[0].n_steps) * 1e9


def cli_wall_time(*args) -> float:
    """Process start to exit of ``bluerov ARGS`` [s]."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "bluerov_cli", *args, "--out", f"{tmp}/run",
                        "--quiet"], check=True)
        return time.perf_counter() - start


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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter horizons")
    args = parser.parse_args(argv)
    scale = 1.0 / 3.0 if args.quick else 1.0
    rows = []

    engine_ns_per_scenario_step(2, 1.0)  # warm-up: numba's cache load is not a per-step cost
    # 60 s each: long enough that the start-up transient (every scenario saturating at once)
    # does not weigh on the per-step figure.
    for n in (1, 16, 64, 256, 1024, 4096):
        ns = engine_ns_per_scenario_step(n, 60.0 * scale)
        rows.append({"benchmark": "engine", "case": f"{n} scenarios", "value": ns,
                     "unit": "ns/scenario-step"})
        print(f"engine {n:>5} scenarios: {ns:10.0f} ns per scenario-step", flush=True)

    wall = cli_wall_time("run", str(BASE))
    rows.append({"benchmark": "bluerov run", "case": "1-30-0.1-fx-lv1, 600 s, 1 sample",
                 "value": wall, "unit": "s"})
    print(f"bluerov run base case (600 s, dt 0.01 s, plots): {wall:.2f} s", flush=True)

    bluerov = [sys.executable, "-m", "bluerov_cli"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        wall, _ = timed(bluerov + ["tune", str(BASE), "--objective", "balanced", "--results",
                                   str(tmp / "tune"), "--quiet"])
        rows.append({"benchmark": "bluerov tune", "case": "base case, balanced, verified",
                     "value": wall, "unit": "s"})
        print(f"bluerov tune base case --objective balanced (with verification): {wall:.2f} s",
              flush=True)

        wall, _ = timed(bluerov + ["sweep", str(ROOT / "configs" / "sweeps" / "paper.toml"),
                                   "--out", str(tmp / "paper"), "--quiet"])
        rows.append({"benchmark": "bluerov sweep", "case": "paper: 9 cases x 2 objectives, 600 s",
                     "value": wall, "unit": "s"})
        print(f"bluerov sweep configs/sweeps/paper.toml: {wall:.2f} s", flush=True)

        n, seconds = (2000, 60.0) if args.quick else (10000, 60.0)
        sweep_file = throughput_sweep(tmp, n, seconds)
        for workers in (1, 2):
            wall, peak = timed(bluerov + ["sweep", str(sweep_file), "--out",
                                          str(tmp / f"tp{workers}"), "--workers", str(workers),
                                          "--quiet"])
            rows.append({"benchmark": "sweep throughput", "case": f"{n} x {seconds:g} s, "
                         f"{workers} worker(s)", "value": n / wall, "unit": "scenarios/s"})
            print(f"sweep of {n} scenarios x {seconds:g} s, {workers} worker(s): "
                  f"{n / wall:.1f} scenarios/s ({wall:.1f} s, peak {peak:.0f} MB)", flush=True)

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
    print(frame[["benchmark", "case", "value", "unit"]].to_string(index=False))


if __name__ == "__main__":
    main()
