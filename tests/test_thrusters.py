"""Thrusters in the loop: ArduSub's mixing of the low-passed thrust in the one copy of the physics
(bluerov_cli.dynamics.allocated_force) against the allocation module's
(bluerov_cli.allocation.ThrusterLayout.mix, an independent matrix form of the same rule), its
kinks, the limits on every step of a run, and the two engines."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from bluerov_cli import dynamics, engines, integrate, tables
from bluerov_cli.config import load_vehicle
from bluerov_cli.dynamics import StepInputs
from bluerov_cli.environment import BatchEnvironment, CurrentModel
from bluerov_cli.layout import MAX_THRUSTERS, THRUST_COLUMNS
from bluerov_cli.shipped import CONFIGS
from bluerov_cli.simulate import batch_parameters, initial_states, simulate

VEHICLES = CONFIGS / "vehicles"
VECTORED = load_vehicle(VEHICLES / "bluerov2-vectored.toml")
HEAVY = load_vehicle(VEHICLES / "bluerov2-heavy.toml")


def packed_columns(vehicle, n):
    """The packed parameters of ``n`` scenarios of ``vehicle`` (the physics reads only the
    vehicle's rows here)."""
    params = dynamics.vehicle_parameters([vehicle] * n)
    rows = {block.name: np.zeros((len(block.rows), n)) for block in dynamics.PARAMETERS.blocks}
    rows.update({name: params[name] for name in dynamics.THRUSTER_BLOCKS})
    return dynamics.PARAMETERS.pack(rows, n)


def demands(n, seed):
    """Random directions of (X, Y, N) on the unit sphere, yaw scaled by the moment arm."""
    d = np.random.default_rng(seed).normal(size=(3, n))
    return d / np.linalg.norm(d, axis=0) * np.array([[1.0], [1.0], [0.2]])


def mixing_ratio_of(layout, demand):
    """``max_i`` of each thrust of ``mix`` before scaling over its limit (the allocation
    module's own arithmetic)."""
    return layout._ratios(layout.mixing_matrix @ demand).max(axis=0)


def compiled_allocated_force():
    numba = pytest.importorskip("numba")
    from bluerov_cli import _kernels  # noqa: F401  (the compiled engine's overloads)

    @numba.njit
    def force(tau, p, out):
        for k in range(tau.shape[1]):
            column = p[:, k]
            out[0, k], out[1, k], out[2, k] = dynamics.allocated_force(
                tau[0, k], tau[1, k], tau[2, k], column)

    return force


def allocated_force(engine, tau, p):
    """``dynamics.allocated_force`` of the demands ``tau`` (3, n) with the packed parameters
    ``p``, on the NumPy arrays or by the compiled loop."""
    if engine == "numpy":
        return np.array(dynamics.allocated_force(*tau, p))
    force = np.empty_like(tau)
    compiled_allocated_force()(tau, p, force)
    return force


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_demands_inside_the_mixings_reach_are_reproduced(engine):
    """Inside the set the mixing reaches unscaled, B K tau = tau to 1e-9 N, and the force
    agrees with allocation.mix to round-off (the two evaluate K and B in other orders)."""
    layout = VECTORED.thrusters
    d = demands(500, 1)
    tau = d * np.array([layout.mixing_scale(column) for column in d.T]) * \
        np.random.default_rng(2).uniform(0.0, 0.999, size=500)
    assert np.all(mixing_ratio_of(layout, tau) < 1.0)
    p = packed_columns(VECTORED, tau.shape[1])
    force = allocated_force(engine, tau, p)
    assert_allclose(force, tau, rtol=0, atol=1e-9)
    assert_allclose(force, layout.mix(tau).achieved, rtol=0, atol=1e-12)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("vehicle", [VECTORED, HEAVY], ids=["vectored", "heavy"])
def test_demands_outside_keep_their_direction(engine, vehicle):
    """Beyond the reach, the force is the demand divided by the largest thrust-to-limit ratio
    (so it keeps the demand's direction), no thrust exceeds its own forward or reverse limit,
    and the force is allocation.mix's to round-off."""
    layout = vehicle.thrusters
    tau = demands(400, 3) * np.random.default_rng(4).uniform(150.0, 1000.0, size=400)
    ratio = mixing_ratio_of(layout, tau)
    assert np.all(ratio > 1.0)
    p = packed_columns(vehicle, tau.shape[1])
    force = allocated_force(engine, tau, p)
    assert_allclose(force * ratio, tau, rtol=1e-12, atol=1e-9)
    assert_allclose(force, layout.mix(tau).achieved, rtol=1e-12, atol=1e-12)
    thrust = dynamics.thruster_thrusts(vehicle, tau)
    assert np.all(thrust <= layout.upper[:, None] * (1 + 1e-15))
    assert np.all(thrust >= layout.lower[:, None] * (1 + 1e-15))
    # each demand drives at least one thruster to a limit, forward or reverse
    at_limit = np.isclose(thrust, layout.upper[:, None], rtol=1e-12) | np.isclose(
        thrust, layout.lower[:, None], rtol=1e-12)
    assert at_limit.any(axis=0).all()


def test_unused_slots_and_more_thrusters_than_the_layout_holds():
    from bluerov_cli.allocation import ThrusterLayout

    rows = dynamics._thruster_terms(HEAVY.thrusters)
    n = len(HEAVY.thrusters.thrusters)
    assert not rows["mixing_matrix"].reshape(MAX_THRUSTERS, 3)[n:].any()
    assert not rows["inverse_forward_limits"][n:].any()
    with pytest.raises(ValueError, match="at most"):
        ThrusterLayout(HEAVY.thrusters.thrusters * 2)


def test_the_slots_past_the_thrusters_change_no_bit():
    """The physics evaluates the thruster slots of :func:`dynamics.thruster_slots` (four for
    the Heavy's four thrusters, all for a layout of more, none without thrusters), and the
    force and the switching function over those are those over every slot, bit for bit."""
    from bluerov_cli.allocation import ThrusterLayout

    six = replace(HEAVY, thrusters=ThrusterLayout(HEAVY.thrusters.thrusters
                                                   + HEAVY.thrusters.thrusters[:2]))
    assert dynamics.thruster_slots(packed_columns(HEAVY, 3)) == 4
    assert dynamics.thruster_slots(packed_columns(six, 3)) == MAX_THRUSTERS
    assert dynamics.thruster_slots(packed_columns(replace(HEAVY, thrusters=None), 3)) == 0
    tau = demands(300, 8) * np.random.default_rng(9).uniform(0.0, 600.0, size=300)
    p = packed_columns(HEAVY, tau.shape[1])
    for used, every in ((dynamics.allocated_force(*tau, p, 4),
                         dynamics.allocated_force(*tau, p, MAX_THRUSTERS)),
                        (dynamics.saturation_margins(*tau, p, 4),
                         dynamics.saturation_margins(*tau, p, MAX_THRUSTERS))):
        np.testing.assert_array_equal(np.array(used), np.array(every))


def test_switching_function_crosses_zero_where_the_mixing_starts_scaling():
    """``saturation_margins``' first row is mixing_ratio - 1: zero on the boundary of the
    mixing's reach (allocation.mixing_scale, computed apart), negative inside, positive
    outside; the other rows never change sign for a thruster vehicle."""
    layout = HEAVY.thrusters
    d = demands(100, 5)
    edge = d * np.array([layout.mixing_scale(column) for column in d.T])
    p = packed_columns(HEAVY, d.shape[1])
    for factor, sign in ((1.0, 0), (0.99, -1), (1.01, 1)):
        margins = np.array(dynamics.saturation_margins(*(factor * edge), p,
                                                       dynamics.thruster_slots(p)))
        if sign == 0:
            assert_allclose(margins[0], 0.0, atol=1e-13)
        else:
            assert np.all(np.sign(margins[0]) == sign)
        assert np.all(margins[1:] == -1.0)


@pytest.fixture(scope="module")
def strong_current_scenarios(base_case):
    """The base case's gains on thruster vehicles in a current that saturates them, and a
    vehicle of the paper's form in the same batch."""
    base = base_case.scenarios()[0]
    return [replace(base, vehicle=vehicle, current=CurrentModel(speed, heading, 0.1), sample=k,
                    duration_s=40.0, record_interval_s=base.dt_s)
            for k, (vehicle, speed, heading) in enumerate(
                [(VECTORED, 1.5, 30.0), (HEAVY, 1.0, 120.0), (HEAVY, 0.6, -60.0),
                 (base.vehicle, 1.5, 30.0)])]


def test_asymmetric_limits_hold_on_every_step(strong_current_scenarios):
    """Recording every step, each thruster's thrust stays within its own reverse and forward
    limit (39.9 N and 51.5 N), and the runs do reach the reverse limit, so the check bites."""
    result = simulate(strong_current_scenarios)
    frame = tables.timeseries_frame(result)
    reached = False
    for scenario in strong_current_scenarios[:3]:
        layout = scenario.vehicle.thrusters
        rows = frame[frame["sample"] == scenario.sample]
        assert len(rows) == round(scenario.duration_s / scenario.dt_s) + 1
        thrust = rows[list(THRUST_COLUMNS[:len(layout.thrusters)])].to_numpy().T
        assert np.all(thrust <= layout.upper[:, None] * (1 + 1e-15))
        assert np.all(thrust >= layout.lower[:, None] * (1 + 1e-15))
        reached |= bool(np.any(np.isclose(thrust, layout.lower[:, None], rtol=1e-12)))
    assert reached
    paper = frame[frame["sample"] == strong_current_scenarios[3].sample]
    assert paper[list(THRUST_COLUMNS[:4])].isna().all().all()  # no thrusters, no thrusts


def test_paper_vehicle_has_no_thrust_columns(base_case):
    case = base_case.with_overrides(duration_s=2.0)
    frame = tables.timeseries_frame(simulate(case.scenarios()))
    assert not set(THRUST_COLUMNS) & set(frame.columns)


def test_applied_force_is_the_mixing_of_tau_f(strong_current_scenarios):
    """The rates of a thruster vehicle see B u of the mixing, not the per-axis clip: the
    velocity derivative of the loop equals M^-1 (B u - n(nu)) from the vehicle's own matrices
    (bluerov_cli.vehicle, computed apart), at states far beyond the reach."""
    scenario = replace(strong_current_scenarios[1], current=CurrentModel(0.0, 0.0, 0.0))
    params = batch_parameters([scenario])
    rng = np.random.default_rng(7)
    state = initial_states([scenario]).repeat(50, axis=1)
    state[3:6] = rng.normal(size=(3, 50)) * 0.3
    state[12:15] = rng.normal(size=(3, 50)) * [[300.0], [300.0], [60.0]]
    params = params.subset([0] * 50)
    zeros = np.zeros(50)
    rates = engines.closed_loop(params, "numpy")(0.0, state, StepInputs(zeros, zeros,
                                                                         np.zeros((3, 50))))
    vehicle = scenario.vehicle
    inverse = np.linalg.inv(vehicle.mass_matrix)
    for k in range(50):
        nu, tau_f = state[3:6, k], state[12:15, k]
        applied = vehicle.thrusters.mix(tau_f).achieved
        opposing = (vehicle.rigid_body_coriolis_matrix(nu) @ nu
                    + vehicle.added_mass_coriolis_matrix(nu) @ nu + vehicle.damping_force(nu))
        assert_allclose(rates[3:6, k], inverse @ (applied - opposing), rtol=1e-11, atol=1e-11)


def test_engines_agree_for_thruster_vehicles(strong_current_scenarios, monkeypatch):
    """NumPy and compiled engines, a batch of thruster vehicles and one of the paper's form:
    the same trajectories within 1e-12 (relative to their scale); the paper's scenario gives
    the bits it gives alone."""
    pytest.importorskip("numba")
    scenarios = [replace(sc, record_interval_s=0.1) for sc in strong_current_scenarios]
    runs = {}
    for engine in ("numpy", "numba"):
        monkeypatch.setattr(engines, "ENGINE", engine)
        runs[engine] = simulate(scenarios)
    scale = np.maximum(np.max(np.abs(runs["numpy"].data), axis=0, keepdims=True), 1.0)
    assert_allclose(runs["numba"].data / scale, runs["numpy"].data / scale, rtol=0, atol=1e-12)
    alone = simulate(scenarios[3:])
    np.testing.assert_array_equal(runs["numba"].data[:, :, 3], alone.data[:, :, 0])


@pytest.fixture(scope="module")
def saturated_heavy_scenarios(base_case):
    """48 BlueROV2 Heavy scenarios in 1 m/s from every direction: beyond what it holds, its
    thrusters at the mixing's limit, the noise moving them across it (steps split in two, three
    and more sub-steps, some up to ``MAX_SPLITS``)."""
    base = base_case.scenarios()[0]
    return [replace(base, vehicle=HEAVY, current=CurrentModel(1.0, 7.5 * k, 0.15), sample=k,
                    duration_s=30.0) for k in range(48)]


@pytest.mark.parametrize(("batch", "at_least"), [("strong_current_scenarios", 1),
                                                 ("saturated_heavy_scenarios", 40)])
def test_compiled_runs_split_at_the_mixings_kinks_as_the_step_by_step_path(request, batch,
                                                                           at_least):
    """Compiled runs of steps split, in the compiled loop, the steps in which the mixing starts
    or stops scaling, and give the same bits as the generic one-step-at-a-time loop, which
    splits them in NumPy; the runs do cross such kinks (``at_least`` columns' steps split)."""
    pytest.importorskip("numba")
    numba_engine = engines.engine("numba")
    scenarios = request.getfixturevalue(batch)
    n_steps = 3000

    def run(compiled, monkeypatch):
        field = numba_engine.closed_loop(batch_parameters(scenarios))
        environment = BatchEnvironment([sc.current for sc in scenarios],
                                       np.array([sc.noise_sigma for sc in scenarios]).T,
                                       seed=0, indices=range(len(scenarios)), dt=0.01,
                                       kernels=numba_engine.current_kernels)
        runs, splits = [], []
        compiled_runs, split = field.runs, integrate._split_step
        field.runs = lambda *args: runs.append(compiled_runs(*args)) or runs[-1]
        field.takes_runs = compiled
        with monkeypatch.context() as patch:
            patch.setattr(integrate, "_split_step",
                          lambda *args: splits.append(args[3].shape[1]) or split(*args))
            outcome = integrate.rk4(field, initial_states(scenarios), t0=0.0, dt=0.01,
                                    n_steps=n_steps, inputs=environment, check_every=10)
        return outcome, runs, splits

    with pytest.MonkeyPatch.context() as monkeypatch:
        (fast, runs, fast_splits), (slow, _, slow_splits) = (run(True, monkeypatch),
                                                             run(False, monkeypatch))
    np.testing.assert_array_equal(fast.state, slow.state)
    assert sum(runs) == n_steps and not fast_splits  # every step in the runs, kinks too
    assert sum(slow_splits) >= at_least  # columns whose steps the step-by-step loop split


def test_applied_reach_is_the_mixings_and_within_the_optimal_one():
    """capability's ``applied`` propulsion of a thruster vehicle is the mixing's reach: the
    largest multiple of a direction the loop applies unscaled (its thrusts then touch a limit),
    never beyond the optimal allocation's linear programme; the clip's without thrusters."""
    from bluerov_cli import capability
    from bluerov_cli.allocation import AxisClip

    reach = capability.force_limits(HEAVY, "applied")
    layout = HEAVY.thrusters
    for d in demands(20, 8).T:
        s = reach.attainable_scale(d)
        assert s <= layout.attainable_scale(d) * (1 + 1e-9)
        thrust = dynamics.thruster_thrusts(HEAVY, (s * d)[:, None])[:, 0]
        touching = np.isclose(thrust, layout.upper) | np.isclose(thrust, layout.lower)
        assert touching.any()
    assert reach.axis_limits()["surge+"] == pytest.approx(4 * 39.913 * np.cos(np.pi / 4))
    paper = load_vehicle(VEHICLES / "bluerov2-paper.toml")
    assert capability.force_limits(paper, "applied") == AxisClip(tuple(paper.thrust_limits))


def test_applied_thrust_is_the_clip_or_the_mixing():
    tau = demands(50, 9) * 300.0
    paper = load_vehicle(VEHICLES / "bluerov2-paper.toml")
    limits = np.asarray(paper.thrust_limits)[:, None]
    np.testing.assert_array_equal(dynamics.applied_thrust(paper, tau), np.clip(tau, -limits,
                                                                              limits))
    assert_allclose(dynamics.applied_thrust(HEAVY, tau), HEAVY.thrusters.mix(tau).achieved,
                    rtol=1e-12, atol=1e-12)


def test_compiled_switching_functions_equal_numpys(strong_current_scenarios):
    """The compiled loop of ``saturation_margins`` (the integrator's kink search on the numba
    engine) gives NumPy's numbers bit for bit, for all columns and for a subset."""
    pytest.importorskip("numba")
    params = batch_parameters(strong_current_scenarios * 30)
    rng = np.random.default_rng(11)
    state = rng.normal(size=(15, params.n_scenarios)) * 100.0
    by_numpy = engines.closed_loop(params, "numpy").saturation_margin
    by_numba = engines.closed_loop(params, "numba").saturation_margin
    np.testing.assert_array_equal(by_numba(state), by_numpy(state))
    columns = np.array([1, 3, 7, 60])
    np.testing.assert_array_equal(by_numba(state[:, columns], columns),
                                  by_numpy(state[:, columns], columns))
