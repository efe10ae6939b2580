"""The compiled (numba) and NumPy engines evaluate the same source and give the same numbers."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from bluerov_cli import dynamics
from bluerov_cli.dynamics import ClosedLoop, StepInputs
from bluerov_cli.environment import CurrentModel
from bluerov_cli.simulate import batch_parameters, simulate

numba = pytest.importorskip("numba")


def test_vector_field_is_the_same_in_both_engines(still_base_scenario):
    rng = np.random.default_rng(3)
    n = 200
    params = batch_parameters([replace(still_base_scenario, anti_windup=bool(k % 2))
                               for k in range(n)])
    state = rng.normal(size=(15, n)) * np.array([3, 3, 4, 1, 1, 1, 50, 50, 1, 20, 20, 1, 120,
                                                 120, 30])[:, None]
    inputs = StepInputs(rng.normal(size=n), rng.normal(size=n), 0.01 * rng.normal(size=(3, n)))
    by_numpy = ClosedLoop(params, engine="numpy")(0.0, state, inputs)
    by_numba = ClosedLoop(params, engine="numba")(0.0, state, inputs)
    assert_allclose(by_numba, by_numpy, rtol=1e-14, atol=1e-12)


def test_trajectories_agree_to_1e_12(base_case, monkeypatch):
    """A noisy, varying-current batch of 60 s, with saturation and anti-windup in it, run by
    both engines: the same trajectories within 1e-12 (relative to their scale)."""
    scenarios = []
    for k, (speed, heading) in enumerate([(1.0, 30.0), (1.5, 45.0), (0.5, 170.0)]):
        sc = base_case.scenarios(first_index=k)[0]
        scenarios.append(replace(sc, current=CurrentModel(speed, heading, 0.15), duration_s=60.0,
                                 anti_windup=k == 2, sample=k))
    runs = {}
    for engine in ("numpy", "numba"):
        monkeypatch.setattr(dynamics, "ENGINE", engine)
        runs[engine] = simulate(scenarios)
    scale = np.max(np.abs(runs["numpy"].data), axis=0, keepdims=True)
    assert_allclose(runs["numba"].data / np.maximum(scale, 1.0),
                    runs["numpy"].data / np.maximum(scale, 1.0), rtol=0, atol=1e-12)


@pytest.mark.parametrize(("n_steps", "every", "check_every"),
                         [(2503, 7, 10), (1999, 1500, 10), (3001, None, 13)])
def test_compiled_runs_equal_the_step_by_step_path(base_case, monkeypatch, n_steps, every,
                                                   check_every):
    """Runs of compiled steps between records, stopping before steps that cross a saturation
    kink, give the same bits as the generic one-step-at-a-time loop: states, records,
    divergence times and progress calls, with a record interval that does not divide the block
    of random draws, a NaN column and a column that overflows."""
    from bluerov_cli import integrate
    from bluerov_cli.environment import BatchEnvironment
    from bluerov_cli.simulate import initial_states

    scenarios = [replace(base_case.scenarios(first_index=k)[0],
                         current=CurrentModel(speed, heading, 0.15), anti_windup=k == 2,
                         sample=k, setpoint=(5.0, -5.0, 2.0))
                 for k, (speed, heading) in enumerate([(1.0, 30.0), (1.5, 45.0), (0.5, 170.0),
                                                       (2.5, 90.0)])]

    def run(compiled):
        field = ClosedLoop(batch_parameters(scenarios), engine="numba")
        environment = BatchEnvironment([sc.current for sc in scenarios],
                                       np.array([sc.noise_sigma for sc in scenarios]).T,
                                       seed=0, indices=range(4), dt=0.01)
        recorder = (integrate.Recorder(rows=range(15), every=every, n_steps=n_steps,
                                       n_scenarios=4) if every else None)
        x0 = initial_states(scenarios)
        x0[3, 1] = np.nan
        x0[12, 3] = 1e308
        calls, runs = [], []
        compiled_runs = field.rk4_steps
        field.rk4_steps = lambda *args: runs.append(compiled_runs(*args)) or runs[-1]
        with monkeypatch.context() as patch:
            if not compiled:
                patch.setattr(integrate, "_takes_compiled_runs", lambda *args: False)
            outcome = integrate.rk4(field, x0, t0=0.0, dt=0.01, n_steps=n_steps,
                                    inputs=environment, recorder=recorder, kinks=field.kinks(),
                                    check_every=check_every, progress=calls.append)
        # the compiled path ran and took nearly every step; the other never used it
        assert (sum(runs) > 0.9 * n_steps) if compiled else not runs
        return outcome, recorder, calls

    (fast, fast_record, fast_calls), (slow, slow_record, slow_calls) = run(True), run(False)
    np.testing.assert_array_equal(fast.state, slow.state)
    np.testing.assert_array_equal(fast.diverged_at, slow.diverged_at)
    assert np.isfinite(fast.diverged_at[[1, 3]]).all() and np.isnan(fast.diverged_at[[0, 2]]).all()
    if every:
        np.testing.assert_array_equal(fast_record.data, slow_record.data)
    assert fast_calls == slow_calls
