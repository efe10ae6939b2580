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
