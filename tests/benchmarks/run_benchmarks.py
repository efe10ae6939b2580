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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter horizons")
    args = parser.parse_args(argv)
    scale = 0.25 if args.quick else 1.0
    rows = []

    # Simulated seconds per size: about the same number of scenario-steps for each.
    sizes = {1: 60.0, 16: 60.0, 64: 60.0, 256: 30.0, 1024: 15.0, 4096: 5.0}
    for n, seconds in sizes.items():
        ns = engine_ns_per_scenario_step(n, seconds * scale)
        rows.append({"benchmark": "engine", "case": f"{n} scenarios", "value": ns,
                     "unit": "ns/scenario-step"})
        print(f"engine {n:>5} scenarios: {ns:10.0f} ns per scenario-step", flush=True)

    wall = cli_wall_time("run", str(BASE))
    rows.append({"benchmark": "bluerov run", "case": "1-30-0.1-fx-lv1, 600 s, 1 sample",
                 "value": wall, "unit": "s"})
    print(f"bluerov run base case (600 s, dt 0.01 s, plots): {wall:.2f} s", flush=True)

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
