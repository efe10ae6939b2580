"""Short runs on the compiled engine: the records and divergence checks of runs of steps are
done inside the compiled loop (``_kernels.rk4_booked_steps``), with the same bits as the
integrator's own bookkeeping between single steps."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import ROOT

from bluerov_cli import engines, integrate
from bluerov_cli.environment import BatchEnvironment, CurrentModel
from bluerov_cli.simulate import batch_parameters, initial_states, simulate

numba = pytest.importorskip("numba")


def _environment(scenarios, numba_engine):
    return BatchEnvironment([sc.current for sc in scenarios],
                            np.array([sc.noise_sigma for sc in scenarios]).T, seed=0,
                            indices=range(len(scenarios)), dt=scenarios[0].dt_s,
                            kernels=numba_engine.current_kernels)


def _saturating(base_case, n):
    """``n`` noisy scenarios of the base case whose far set-point saturates the thrusts."""
    return [replace(base_case.scenarios(first_index=k)[0], current=CurrentModel(1.0, 30.0, 0.15),
                    setpoint=(5.0, -5.0, 2.0), sample=k) for k in range(n)]


def _reference_bookkeeping(field, x, blocks, h, first_step, book):
    """What ``rk4_booked_steps`` does, step by step: one compiled step at a time (no kinks
    checked), then the integrator's divergence check and record in NumPy."""
    work = np.empty_like(x)
    done = first_step
    for j in range(blocks.shape[0]):
        field.runs(x, blocks[j:j + 1], h, None, work)
        done += 1
        if done % book.check_every == 0 or done == book.n_steps:
            integrate._mark_diverged(x, book.t0 + done * h, book.diverged_at)
        if book.recorder is not None and done % book.recorder.every == 0:
            book.recorder.record(done // book.recorder.every, x)


@pytest.mark.parametrize(("first_step", "check_every", "every"), [(3, 4, 6), (0, 5, 5),
                                                                  (7, 3, None)])
def test_booked_kernel_checks_and_records_as_the_integrator(base_case, first_step, check_every,
                                                            every):
    """From a step that is not a multiple of either interval, with checks and records at other
    intervals (or no recorder), a column that overflows to infinity and one that starts NaN:
    the same states, records and divergence times, bit for bit, as the integrator's NumPy
    bookkeeping after single compiled steps; the last step of the whole run is checked."""
    numba_engine = engines.engine("numba")
    scenarios = _saturating(base_case, 3)
    m, n_steps = 40, first_step + 40
    blocks = _environment(scenarios, numba_engine).block(0)[:m].copy()
    x0 = initial_states(scenarios)
    x0[12, 1] = 1e308  # overflows within a few steps
    x0[3, 2] = np.nan
    results = []
    for booked in (True, False):
        field = numba_engine.closed_loop(batch_parameters(scenarios))
        recorder = (integrate.Recorder(rows=(0, 1, 2, 12, 13), every=every, n_steps=n_steps,
                                       n_scenarios=3) if every else None)
        if recorder is not None:
            recorder.data[:] = -1.0  # rows never recorded stay so
        book = integrate.Bookkeeping(t0=0.5, n_steps=n_steps, check_every=check_every,
                                     diverged_at=np.full(3, np.nan), recorder=recorder)
        x = x0.copy()
        if booked:
            assert field.runs(x, blocks, 0.01, None, np.empty_like(x), first_step, book) == m
        else:
            _reference_bookkeeping(field, x, blocks, 0.01, first_step, book)
        results.append((x, book.diverged_at, None if recorder is None else recorder.data))
    (x, diverged_at, records), (x_ref, diverged_ref, records_ref) = results
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_array_equal(diverged_at, diverged_ref)
    assert np.isnan(diverged_at[0]) and np.isfinite(diverged_at[1:]).all()
    assert np.isnan(x[:, 1:]).all() and np.isfinite(x[:, 0]).all()
    if every:
        np.testing.assert_array_equal(records, records_ref)
        assert (records[first_step // every + 1] != -1.0).all()


def test_runs_split_the_kinked_steps_as_the_step_by_step_path(base_case):
    """Checking the saturation side, a run takes every step of its block, those in which a
    thrust crosses its limit split at the crossing in the compiled loop: the state and the sides
    after it are those of the generic path's steps one by one (``Backend.step`` and
    ``integrate._split_kinked_steps``), bit for bit, and the booked kernel's too, with every
    record made."""
    numba_engine = engines.engine("numba")
    scenarios = _saturating(base_case, 2)
    environment = _environment(scenarios, numba_engine)
    field = numba_engine.closed_loop(batch_parameters(scenarios))
    x0 = initial_states(scenarios)
    x1 = field.step(0.0, x0, environment(0), 0.01, np.empty_like(x0))  # past the first kick
    blocks = environment.block(1)[:200].copy()
    side = field.saturation_margin(x1) > 0
    reference, reference_side, kinked = x1.copy(), side.copy(), 0
    for j in range(len(blocks)):
        t, u = 0.01 * (1 + j), environment(1 + j)
        after = field.step(t, reference, u, 0.01, np.empty_like(reference))
        before = reference_side
        reference_side = integrate._split_kinked_steps(field, field.kinks, t, reference, after,
                                                       u, 0.01, before)
        kinked += bool((reference_side != before).any())
        reference = after
    assert kinked >= 1  # a thrust reaches its limit within the block
    plain, plain_side = x1.copy(), side.copy()
    assert field.runs(plain, blocks, 0.01, plain_side, np.empty_like(plain)) == len(blocks)
    np.testing.assert_array_equal(plain, reference)
    np.testing.assert_array_equal(plain_side, reference_side)
    recorder = integrate.Recorder(rows=range(15), every=10, n_steps=201, n_scenarios=2)
    recorder.data[:] = -1.0
    book = integrate.Bookkeeping(0.0, 201, 10, np.full(2, np.nan), recorder)
    booked, booked_side = x1.copy(), side.copy()
    assert field.runs(booked, blocks, 0.01, booked_side, np.empty_like(booked), 1,
                      book) == len(blocks)
    np.testing.assert_array_equal(booked, reference)
    assert (recorder.data[1:] != -1.0).all()


def test_one_scenario_returns_to_python_once_per_window_of_inputs(base_case, monkeypatch):
    """At one scenario without progress reports, runs of steps come back to Python only at the
    end of each window of inputs (the steps that cross a kink split in the runs); the records
    and divergence times are those of the generic loop that books and splits every step in
    NumPy, with progress reports or without."""
    scenario = replace(base_case.scenarios()[0], duration_s=60.0)
    calls = []
    runs = engines.CompiledClosedLoop.runs

    def counted(self, x, input_steps, *args):
        taken = runs(self, x, input_steps, *args)
        calls.append((len(input_steps), taken))
        return taken

    monkeypatch.setattr(engines.CompiledClosedLoop, "runs", counted)
    monkeypatch.setattr(engines, "ENGINE", "numba")
    fast = simulate([scenario])
    windows = scenario.n_steps // BatchEnvironment([scenario.current], np.zeros((3, 1)), seed=0,
                                                   indices=[0], dt=scenario.dt_s).window_steps
    assert all(taken == asked for asked, taken in calls)
    assert len(calls) == windows  # one full run per window, none per record or kink
    assert len(calls) < scenario.n_steps // scenario.record_every / 10

    with_reports = simulate([scenario], progress=lambda done, total: None)
    monkeypatch.setattr(engines.CompiledClosedLoop, "takes_runs", False)
    slow = simulate([scenario])
    for other in (with_reports, slow):
        np.testing.assert_array_equal(fast.data, other.data)
        np.testing.assert_array_equal(fast.diverged_at_s, other.diverged_at_s)


CLOSURE_KEYS = """
import hashlib
from numba.core.caching import dumps
from numba.core.registry import CPUDispatcher
from bluerov_cli import _kernels
for name in sorted(vars(_kernels)):
    value = getattr(_kernels, name)
    kernels = value.values() if isinstance(value, dict) else [value]
    for kernel in kernels:
        if isinstance(kernel, CPUDispatcher) and kernel.py_func.__closure__:
            cells = tuple(cell.cell_contents for cell in kernel.py_func.__closure__)
            print(name, kernel.py_func.__name__, hashlib.sha256(dumps(cells)).hexdigest())
"""


def test_cached_kernels_have_the_same_cache_keys_in_every_process():
    """numba keys a cached kernel's closure by the pickle of its values: they must pickle to the
    same bytes in two processes (with different hash seeds), or every run compiles afresh."""
    import subprocess
    import sys

    keys = [subprocess.run([sys.executable, "-c", CLOSURE_KEYS], capture_output=True, text=True,
                           check=True, env={**__import__("os").environ,
                                            "PYTHONHASHSEED": str(seed)}).stdout
            for seed in (1, 2)]
    assert keys[0] == keys[1]
    assert "rk4_booked_steps" in keys[0] and "rk4_steps" in keys[0]


KIND_STEPS = """
import hashlib, sys
import numpy as np
from bluerov_cli import _kernels, engines
from bluerov_cli.config import load_case
from bluerov_cli.layout import N_INPUTS
from bluerov_cli.simulate import batch_parameters, initial_states
for request in sys.argv[1:]:
    case, order = request.split(":")
    scenarios = load_case(case).scenarios()[:1] * 3
    field = engines.engine("numba").closed_loop(batch_parameters(scenarios))
    x = initial_states(scenarios) + 0.1
    out = np.empty(x.shape[::-1]).T if order == "F" else np.empty_like(x)
    _kernels.rk4_step(x, np.zeros((N_INPUTS, 3)), field._packed, np.full(3, 0.01), out,
                      field._kind)
    print(request, hashlib.sha256(np.ascontiguousarray(out).tobytes()).hexdigest())
"""


def test_kernels_of_two_kinds_cached_by_two_processes_keep_their_own_code(tmp_path):
    """The same kernel of two kinds of batch (the paper's vehicle, the Heavy with thrusters),
    compiled with one signature by two processes into one cache and both loaded by a third:
    each runs its own physics (the Heavy's step equals its step compiled afresh for another
    layout of the output). numba names a compiled function by its qualified name and a counter
    of the process: kernels of one name could share a symbol, and one run the other's code."""
    import subprocess
    import sys

    paper = str(ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml")
    heavy = str(ROOT / "configs" / "cases" / "transfer" / "heavy-1-30-0.1-tn-lv1.toml")
    environment = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path)}

    def run(*requests):
        done = subprocess.run([sys.executable, "-c", KIND_STEPS, *requests], capture_output=True,
                              text=True, check=True, env=environment)
        return dict(line.split() for line in done.stdout.splitlines())

    run(f"{paper}:F")
    run(f"{heavy}:F")
    digests = run(f"{paper}:F", f"{heavy}:F", f"{heavy}:C")
    assert digests[f"{heavy}:F"] == digests[f"{heavy}:C"]
    assert digests[f"{paper}:F"] != digests[f"{heavy}:F"]
