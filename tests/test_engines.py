"""The compiled (numba) and NumPy engines evaluate the same source and give the same numbers, but
for the last bits of cos and sin (the compiled engine's polynomial)."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from bluerov_cli import dynamics, engines
from bluerov_cli.dynamics import StepInputs
from bluerov_cli.engines import closed_loop
from bluerov_cli.environment import CurrentModel
from bluerov_cli.pid import GainSet
from bluerov_cli.simulate import batch_parameters, simulate

numba = pytest.importorskip("numba")


def test_vector_field_is_the_same_in_both_engines(still_base_scenario):
    rng = np.random.default_rng(3)
    n = 200
    methods = ("none", "clamp", "back-calculation")
    params = batch_parameters([replace(
        still_base_scenario, anti_windup=methods[k % 3],
        gains=GainSet(*(replace(g, b=b, c=c, kb=kb) for g in still_base_scenario.gains.axes)))
        for k, (b, c, kb) in enumerate(rng.uniform(0.0, 1.0, size=(n, 3)) * (1, 1, 3))])
    state = rng.normal(size=(15, n)) * np.array([3, 3, 4, 1, 1, 1, 50, 50, 1, 20, 20, 1, 120,
                                                 120, 30])[:, None]
    inputs = StepInputs(rng.normal(size=n), rng.normal(size=n), 0.01 * rng.normal(size=(3, n)))
    by_numpy = closed_loop(params, "numpy")(0.0, state, inputs)
    by_numba = closed_loop(params, "numba")(0.0, state, inputs)
    assert_allclose(by_numba, by_numpy, rtol=1e-14, atol=1e-12)


def test_trajectories_agree_to_1e_12(base_case, monkeypatch):
    """A noisy, varying-current batch of 60 s, with saturation, each anti-windup and set-point
    weights other than 1 in it, run by both engines: the same trajectories within 1e-12
    (relative to their scale)."""
    weighted = GainSet(*(replace(g, b=0.6, c=0.0, kb=1.5) for g in base_case.gains.axes))
    scenarios = []
    for k, (speed, heading, method) in enumerate([(1.0, 30.0, "none"), (1.5, 45.0, "none"),
                                                  (0.5, 170.0, "clamp"),
                                                  (1.5, 45.0, "back-calculation"),
                                                  (2.5, 90.0, "back-calculation")]):
        sc = base_case.scenarios(first_index=k)[0]
        scenarios.append(replace(sc, current=CurrentModel(speed, heading, 0.15), duration_s=60.0,
                                 anti_windup=method, sample=k,
                                 gains=sc.gains if k < 3 else weighted,
                                 setpoint=(5.0, -5.0, 2.0) if k == 4 else sc.setpoint))
    runs = {}
    for engine in ("numpy", "numba"):
        monkeypatch.setattr(engines, "ENGINE", engine)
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
                         current=CurrentModel(speed, heading, 0.15),
                         anti_windup="clamp" if k == 2 else "none",
                         sample=k, setpoint=(5.0, -5.0, 2.0))
                 for k, (speed, heading) in enumerate([(1.0, 30.0), (1.5, 45.0), (0.5, 170.0),
                                                       (2.5, 90.0)])]

    numba_engine = engines.engine("numba")

    def run(compiled):
        field = numba_engine.closed_loop(batch_parameters(scenarios))
        environment = BatchEnvironment([sc.current for sc in scenarios],
                                       np.array([sc.noise_sigma for sc in scenarios]).T,
                                       seed=0, indices=range(4), dt=0.01,
                                       kernels=numba_engine.current_kernels)
        recorder = (integrate.Recorder(rows=range(15), every=every, n_steps=n_steps,
                                       n_scenarios=4) if every else None)
        x0 = initial_states(scenarios)
        x0[3, 1] = np.nan
        x0[12, 3] = 1e308
        calls, runs = [], []
        compiled_runs = field.runs
        field.runs = lambda *args: runs.append(compiled_runs(*args)) or runs[-1]
        field.takes_runs = compiled  # without runs: compiled steps, one at a time
        outcome = integrate.rk4(field, x0, t0=0.0, dt=0.01, n_steps=n_steps,
                                inputs=environment, recorder=recorder, check_every=check_every,
                                progress=calls.append)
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


def test_compiled_cos_sin_within_two_ulp_of_the_c_library():
    """The compiled engine's polynomial cos and sin against NumPy's (the C library): within
    2 ulp over headings of many turns, at the quadrant boundaries (multiples of pi/4) and up
    to the documented 1.6e6 rad; NaN for NaN and infinite angles; exact at 0."""
    from numba import njit

    from bluerov_cli._kernels import cos_sin

    @njit
    def both(angles):
        cos, sin = np.empty_like(angles), np.empty_like(angles)
        for i in range(angles.size):
            cos[i], sin[i] = cos_sin(angles[i])
        return cos, sin

    rng = np.random.default_rng(7)
    quarter_turns = np.arange(-64, 65) * (np.pi / 4)
    angles = np.concatenate([rng.uniform(-20.0, 20.0, 200_000), rng.uniform(-1.6e6, 1.6e6, 20_000),
                             quarter_turns, np.nextafter(quarter_turns, np.inf),
                             np.nextafter(quarter_turns, -np.inf), [1e-300, -1e-300]])
    cos, sin = both(angles)
    for mine, reference in ((cos, np.cos(angles)), (sin, np.sin(angles))):
        ulps = np.abs(mine - reference) / np.spacing(np.maximum(np.abs(reference), 1e-300))
        # a sin or cos that is itself nearly 0 is judged against the scale of the angle
        near_zero = np.abs(reference) < 1e-8
        scale = np.spacing(np.abs(angles[near_zero]) + 1.0)
        assert np.all(np.abs(mine - reference)[near_zero] <= 4 * scale)
        assert ulps[~near_zero].max() <= 2.0
    assert both(np.array([0.0]))[0][0] == 1.0 and both(np.array([0.0]))[1][0] == 0.0
    special_cos, special_sin = both(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(special_cos).all() and np.isnan(special_sin).all()


def test_compiled_saturation_is_numpys_clip_bit_for_bit():
    """The clip the compiled engine uses gives NumPy's minimum/maximum bits, NaN, infinities
    and signed zeros included."""
    from numba import njit

    @njit
    def clip(values, limit):
        out = np.empty_like(values)
        for i in range(values.size):
            out[i] = dynamics.saturate(values[i], limit)
        return out

    values = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 5.0, -5.0, 71.0, -71.0, 70.999,
                       1e308, -1e-308])
    expected = dynamics.saturate(values, 71.0)
    assert np.array_equal(clip(values, 71.0), expected, equal_nan=True)
    assert np.array_equal(np.signbit(clip(values, 71.0)), np.signbit(expected))


def test_a_column_gives_the_same_bits_in_any_lane_of_a_batch(still_base_scenario):
    """The compiled loops are vectorised over scenarios (SIMD lanes and a scalar remainder):
    a column's RK4 step and rates are the same bits alone and at any place in a batch of 13."""
    from bluerov_cli import _kernels

    rng = np.random.default_rng(5)
    n = 13
    params = batch_parameters([replace(still_base_scenario, anti_windup=("none", "clamp")[k % 2])
                               for k in range(n)]).packed()
    state = rng.normal(size=(15, n)) * np.array([3, 3, 4, 1, 1, 1, 50, 50, 1, 20, 20, 1, 120,
                                                 120, 30])[:, None]
    inputs = rng.normal(size=(5, n)) * 0.1
    batch_step, batch_rates = np.empty_like(state), np.empty_like(state)
    _kernels.rk4_step(state, inputs, params, 0.01, batch_step)
    _kernels.batch_field(state, inputs, params, batch_rates)
    for k in range(n):
        column = (np.ascontiguousarray(state[:, [k]]), np.ascontiguousarray(inputs[:, [k]]),
                  np.ascontiguousarray(params[:, [k]]))
        alone_step, alone_rates = np.empty((15, 1)), np.empty((15, 1))
        _kernels.rk4_step(*column, 0.01, alone_step)
        _kernels.batch_field(*column, alone_rates)
        assert np.array_equal(alone_step[:, 0], batch_step[:, k])
        assert np.array_equal(alone_rates[:, 0], batch_rates[:, k])


def test_a_compiled_step_per_column_is_the_numpy_step_bit_for_bit(still_base_scenario):
    """The kink search's sub-steps, a step per column, taken by the compiled kernel give the
    bits of :meth:`bluerov_cli.integrate.Backend.step` (NumPy's RK4 arithmetic around the
    compiled field), for a batch of the paper's vehicle and the Heavy, with its thrusters."""
    from bluerov_cli.config import load_vehicle
    from bluerov_cli.integrate import Backend
    from bluerov_cli.shipped import CONFIGS

    heavy = load_vehicle(CONFIGS / "vehicles" / "bluerov2-heavy.toml")
    rng = np.random.default_rng(12)
    n = 11
    loop = closed_loop(batch_parameters([replace(still_base_scenario, vehicle=heavy)
                                         if k % 3 else still_base_scenario for k in range(n)]),
                       "numba")
    state = rng.normal(size=(15, n)) * np.array([3, 3, 4, 1, 1, 1, 50, 50, 1, 20, 20, 1, 120,
                                                 120, 30])[:, None]
    inputs = StepInputs(rng.normal(size=n), rng.normal(size=n), 0.01 * rng.normal(size=(3, n)))
    h = rng.uniform(0.0, 0.01, size=n)
    compiled, by_numpy = np.empty_like(state), np.empty_like(state)
    loop.step(0.0, state, inputs, h, compiled)
    Backend.step(loop, 0.0, state, inputs, h, by_numpy)
    assert np.array_equal(compiled, by_numpy)
    assert not np.array_equal(compiled, loop.step(0.0, state, inputs, 0.01, by_numpy))


def test_compiled_kernels_refuse_arrays_that_share_memory(still_base_scenario):
    field = closed_loop(batch_parameters([still_base_scenario] * 2), "numba")
    state = np.zeros((15, 2))
    inputs = StepInputs(np.zeros(2), np.zeros(2), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="share memory"):
        field(0.0, state, inputs, out=state)
    with pytest.raises(ValueError, match="share memory"):
        field.step(0.0, state, inputs, 0.01, state)
    with pytest.raises(ValueError, match="share memory"):
        field.runs(state, np.zeros((3, 5, 2)), 0.01, None, state)


def test_a_constant_current_gives_the_same_bits_beside_a_varying_one(base_case):
    """The velocity of a constant current comes from the same function as a varying one's, so
    a scenario does not change when a varying-current scenario joins its batch."""
    still = replace(base_case.scenarios()[0], current=CurrentModel(1.0, 30.0, 0.0),
                    duration_s=5.0)
    varying = replace(still, current=CurrentModel(0.5, 100.0, 0.2), index=1)
    alone, together = simulate([still]), simulate([still, varying])
    assert np.array_equal(alone.data[:, :, 0], together.data[:, :, 0])


def test_compiled_current_velocity_equals_numpys():
    """Same deviations bit for bit (the AR(1) recursion), velocities within the 2 ulp of the
    compiled cos and sin; a column's numbers do not depend on its lane."""
    from bluerov_cli import _kernels, environment

    rng = np.random.default_rng(5)
    n, b = 13, 40
    a = np.exp(-0.01 / rng.uniform(1.0, 60.0, n))
    innovation = rng.normal(size=(b, 2, n)) * np.array([0.01, 0.02])[:, None]
    mean = np.stack([rng.uniform(0.0, 2.0, n), rng.uniform(-np.pi, 2 * np.pi, n)])
    start = rng.normal(size=(2, n)) * 0.1
    runs = {}
    for name, kernel in (("numpy", environment.current_velocity),
                         ("numba", _kernels.current_velocity)):
        deviation, packed = (start[0].copy(), start[1].copy()), np.zeros((b, 5, n))
        kernel(*deviation, a, innovation, mean, packed)
        runs[name] = deviation, packed
    assert np.array_equal(runs["numpy"][0], runs["numba"][0])
    speed = np.abs(mean[0]).max() + 0.5  # above every speed of the run [m/s]
    assert_allclose(runs["numba"][1], runs["numpy"][1], rtol=0,
                    atol=4 * np.finfo(float).eps * speed)
    assert not runs["numpy"][1][:, 2:].any()  # the noise rows are left alone
    for k in range(n):  # a column alone: the same bits as in any lane of the batch
        deviation = start[0, k:k + 1].copy(), start[1, k:k + 1].copy()
        packed = np.zeros((b, 5, 1))
        _kernels.current_velocity(*deviation, a[k:k + 1], innovation[:, :, k:k + 1].copy(),
                                  mean[:, k:k + 1].copy(), packed)
        assert np.array_equal(packed[:, :, 0], runs["numba"][1][:, :, k])


@pytest.mark.parametrize("engine_name", ["numpy", "numba"])
def test_columns_sharing_streams_give_the_bits_each_gives_alone(base_case, monkeypatch,
                                                                engine_name):
    """The tuner's candidates share their samples' streams: a batch draws each shared stream's
    numbers once and scales them per column (``environment.shared_streams``), which must change
    no number: each column as it is when run alone (its own draws)."""
    monkeypatch.setattr(engines, "ENGINE", engine_name)
    template = replace(base_case.scenarios()[0], current=CurrentModel(1.0, 30.0, 0.15),
                       duration_s=3.0)
    softer = GainSet(*(replace(g, kp=0.5 * g.kp) for g in template.gains.axes))
    batch = [replace(template, gains=gains, index=sample, sample=sample,
                     noise_sigma=tuple(f * s for s in template.noise_sigma))
             for gains in (template.gains, softer) for sample in (0, 1)
             for f in ((1.0, 2.0) if sample == 0 else (1.0,))]
    batch.append(replace(template, index=7, sample=7))  # a stream of its own
    together = simulate(batch)
    assert together.data.shape[2] == 7
    for k, scenario in enumerate(batch):
        assert np.array_equal(simulate([scenario]).data[:, :, 0], together.data[:, :, k]), k
