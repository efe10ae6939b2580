"""The engine against an independent reference, and its batch and seed invariances."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from reference_model import reference_rhs
from scipy.integrate import solve_ivp

from bluerov_cli.environment import CurrentModel
from bluerov_cli.simulate import simulate


def reference_solution(sc, t_eval):
    """DOP853 at rtol 1e-10 on tests/reference_model.py (an independent transcription)."""
    v = sc.vehicle
    kwargs = dict(M=v.inertia, d_lin=v.linear_damping, d_quad=v.quadratic_damping,
                  w_f=v.lowpass_rad_s, limits=v.thrust_limits,
                  gains=[g.as_tuple() for g in sc.gains.axes], setpoint=sc.setpoint,
                  current=tuple(sc.current.mean_velocity))
    x0 = np.zeros(15)
    x0[:6] = sc.initial_state
    sol = solve_ivp(lambda t, s: reference_rhs(t, s, **kwargs), (0.0, t_eval[-1]), x0,
                    method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    assert sol.success
    return sol.y


def test_base_case_matches_solve_ivp_over_600_s(still_base_scenario):
    """Base case, paper balanced gains, noise off, cv = 0, the full 600 s: within 1e-6 m and 1e-6
    rad of DOP853 (rtol 1e-10).

    dt = 0.002 s: at the default 0.01 s the set-point step's derivative kick (N dt = 1.1 for the
    filter mode) is resolved to about 1e-3 m only; see the next test and the README.
    """
    sc = replace(still_base_scenario, dt_s=0.002)
    result = simulate([sc])
    reference = reference_solution(sc, result.time_s)
    for i, name in enumerate(("x", "y", "psi")):
        assert_allclose(result.signal(name)[:, 0], reference[i], rtol=0, atol=1e-6,
                        err_msg=name)


def test_default_step_accuracy_and_convergence(still_base_scenario):
    """At the default dt = 0.01 s the positions are within 1e-3 m of the reference; halving the
    step twice shrinks the error at RK4's fourth order (the saturation kinks are split)."""
    errors = []
    for dt in (0.01, 0.005, 0.0025):
        sc = replace(still_base_scenario, dt_s=dt, duration_s=20.0)
        result = simulate([sc])
        reference = reference_solution(sc, result.time_s)
        errors.append(max(np.max(np.abs(result.signal(n)[:, 0] - reference[i]))
                          for i, n in enumerate(("x", "y", "psi"))))
    assert errors[0] < 1e-3
    assert errors[1] / errors[2] > 2**3.5, errors


@pytest.fixture(scope="module")
def noisy_batch(base_case):
    """Eight scenarios with noise and a varying current, different currents and gains, 30 s."""
    scenarios = []
    for k, (speed, heading) in enumerate([(1.0, 30.0), (1.5, 30.0), (0.5, 120.0), (1.0, 45.0),
                                          (0.0, 0.0), (1.2, -60.0), (0.8, 200.0), (1.0, 30.0)]):
        sc = base_case.scenarios(first_index=k)[0]
        scenarios.append(replace(sc, current=CurrentModel(speed, heading, 0.15),
                                 duration_s=30.0, sample=k))
    return scenarios


def test_batch_equals_scenarios_run_one_by_one(noisy_batch):
    batch = simulate(noisy_batch)
    for k, sc in enumerate(noisy_batch):
        alone = simulate([sc])
        assert_allclose(batch.data[:, :, k], alone.data[:, :, 0], rtol=1e-12, atol=1e-12)


def test_scenario_does_not_change_when_others_join_its_batch(noisy_batch):
    small = simulate(noisy_batch[:2])
    large = simulate(noisy_batch[1:] + noisy_batch[:1])
    assert np.array_equal(small.data[:, :, 0], large.data[:, :, -1])
    assert np.array_equal(small.data[:, :, 1], large.data[:, :, 0])


def test_same_seed_same_trajectories_other_seed_other_noise(noisy_batch):
    first = simulate(noisy_batch[:3])
    again = simulate(noisy_batch[:3])
    assert np.array_equal(first.data, again.data)
    reseeded = simulate([replace(sc, seed=sc.seed + 1) for sc in noisy_batch[:3]])
    assert not np.array_equal(first.data, reseeded.data)


def test_identical_scenarios_on_different_streams_differ(noisy_batch):
    twins = [noisy_batch[0], replace(noisy_batch[0], index=99)]
    result = simulate(twins)
    assert not np.array_equal(result.data[:, :, 0], result.data[:, :, 1])


def test_scenario_streams_are_the_spawned_children_of_the_scenario_stream():
    """DESIGN §3: scenario k draws from SeedSequence(seed, spawn_key=(k,)); its current and
    noise streams are that sequence's two spawned children, as NumPy's Philox keys them. The
    keys are computed for all scenarios at once, so this checks them against NumPy's own over
    seeds of one to seven 32-bit words and indices up to 2^32 - 1 (and past it, where NumPy's
    path is taken)."""
    from bluerov_cli.environment import scenario_stream_keys

    def assert_numpys_streams(seed, indices):
        keys = scenario_stream_keys(seed, indices)
        for column, k in enumerate(indices):
            for child, sequence in enumerate(np.random.SeedSequence(seed,
                                                                    spawn_key=(k,)).spawn(2)):
                expected = np.random.Philox(sequence).random_raw(4)
                got = np.random.Philox(key=keys[child, :, column]).random_raw(4)
                np.testing.assert_array_equal(got, expected)

    for seed in [0, 1, 7, 123456, 2**32 - 1, 2**32, 2**64 + 5, 2**127, 2**128 + 3, 2**200 + 9]:
        assert_numpys_streams(seed, [0, 1, 12, 4095, 2**31, 2**32 - 1])
    assert_numpys_streams(3, [5, 2**32 + 7])


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("window_bytes", [1600, 5000])  # 5 scenarios: 8, 25 steps
def test_the_window_of_prepared_inputs_does_not_change_a_number(noisy_batch, monkeypatch,
                                                                window_bytes, engine):
    """Inputs prepared 8 or 25 steps at a time (instead of a whole block of 1000), across 2.5
    blocks of draws: the same bits, for varying and constant currents, with and without noise.
    Batches of different sizes get different windows."""
    from bluerov_cli import engines, environment

    if engine == "numba":
        pytest.importorskip("numba")
    monkeypatch.setattr(engines, "ENGINE", engine)
    scenarios = [replace(sc, duration_s=25.0) for sc in noisy_batch[:3]]
    scenarios.append(replace(scenarios[0], current=CurrentModel(1.0, 30.0, 0.0), index=20))
    scenarios.append(replace(scenarios[1], noise_sigma=(0.0, 0.0, 0.0), index=21))
    whole = simulate(scenarios)
    monkeypatch.setattr(environment, "WINDOW_BYTES", window_bytes)
    assert environment.window_steps(1000, 5) == window_bytes // 200
    windowed = simulate(scenarios)
    assert np.array_equal(whole.data, windowed.data)


def test_inputs_out_of_order_are_refused():
    """The current's recursion only goes forward: skipping a window or going back is an error,
    not other numbers."""
    from bluerov_cli.environment import BatchEnvironment

    def environment():
        return BatchEnvironment([CurrentModel(1.0, 30.0, 0.1)], np.full((3, 1), 1e-3), seed=1,
                                indices=[0], dt=0.01, block_steps=40)

    inputs = environment()
    assert inputs.window_steps == 40
    inputs(0), inputs(39), inputs(40), inputs(45), inputs(41)  # in order, or within a window
    with pytest.raises(ValueError, match="out of order"):
        inputs(0)
    with pytest.raises(ValueError, match="out of order"):
        environment()(40)


def test_window_steps_divide_the_block_and_fit_the_memory_bound():
    from bluerov_cli.environment import WINDOW_BYTES, window_steps

    for n in (1, 3, 16, 1024, 4096, 10**6):
        w = window_steps(1000, n)
        assert 1000 % w == 0
        assert w * 5 * n * 8 <= WINDOW_BYTES or w == 1
        larger = [d for d in range(w + 1, 1001) if 1000 % d == 0]
        assert not larger or larger[0] * 5 * n * 8 > WINDOW_BYTES
    assert window_steps(1000, 1) == 1000
    assert window_steps(1000, 1024) == 25  # 25 x 5 x 1024 x 8 B = 1.0e6 B <= 1 MiB
