"""Operating points and per-axis plants against the numerical Jacobian of the nonlinear model."""

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from bluerov_cli.environment import CurrentModel
from bluerov_cli.linearize import (
    LINEARISATIONS,
    analytic_state_space,
    axis_damping,
    axis_plant,
    case_operating_point,
    equilibrium_residual,
    numerical_linearisation,
    operating_point,
    parse_linearisation,
)


@pytest.mark.parametrize("kind", LINEARISATIONS[:2])
@pytest.mark.parametrize(("speed", "heading"), [(1.0, 30.0), (1.5, 30.0), (1.0, 45.0),
                                                (0.7, -120.0)])
def test_analytic_and_numerical_linearisation_agree(base_case, kind, speed, heading):
    vehicle = base_case.vehicle
    op = operating_point(vehicle, CurrentModel(speed, heading), math.radians(10.0), kind)
    assert_allclose(equilibrium_residual(vehicle, op), 0.0, atol=1e-12)
    numerical = numerical_linearisation(vehicle, op)
    a, b = analytic_state_space(vehicle, op)
    nonzero = a != 0
    assert_allclose(numerical.a[nonzero], a[nonzero], rtol=1e-6, atol=0)
    assert_allclose(numerical.b, b, rtol=1e-6, atol=1e-8)  # entries are 0 or w_f = 6.28
    # Everything else the numerical Jacobian finds is reported as a coupling term.
    reported = {(r, c) for r, c, _ in numerical.coupling_terms(vehicle, op)}
    names = ("p_surge", "p_sway", "psi", "u", "v", "r", "tau_f_surge", "tau_f_sway", "tau_f_yaw")
    scale = np.max(np.abs(numerical.a))
    for (r, c), value in np.ndenumerate(numerical.a):
        if not nonzero[r, c] and abs(value) > 1e-6 * scale:
            assert (names[r], names[c]) in reported


def test_operating_point_damping_is_the_drag_slope(base_case):
    """d_i = 2 * 1/2 rho C_D A_i |nu_r,i| with nu_r = -(cos 20 deg, sin 20 deg) m/s."""
    vehicle = base_case.vehicle
    op = operating_point(vehicle, CurrentModel(1.0, 30.0), math.radians(10.0))
    rho, cd = 1025.0, 0.5
    expected = [2 * 0.5 * rho * cd * 0.048 * math.cos(math.radians(20.0)),
                2 * 0.5 * rho * cd * 0.10 * math.sin(math.radians(20.0)), 0.0]
    assert_allclose(axis_damping(vehicle, op), expected, rtol=1e-12, atol=1e-12)
    still = operating_point(vehicle, CurrentModel(1.0, 30.0), math.radians(10.0), "still-water")
    assert_allclose(axis_damping(vehicle, still), 0.0, atol=0)


def test_coupling_found_where_current_meets_vehicle_at_an_angle(base_case):
    vehicle = base_case.vehicle
    op = operating_point(vehicle, CurrentModel(1.0, 30.0), math.radians(10.0))
    found = numerical_linearisation(vehicle, op).coupling_terms(vehicle, op)
    terms = {(r, c): v for r, c, v in found}
    assert ("u", "psi") in terms and ("v", "psi") in terms
    aligned = operating_point(vehicle, CurrentModel(1.0, 10.0), math.radians(10.0), "still-water")
    assert numerical_linearisation(vehicle, aligned).coupling_terms(vehicle, aligned) == []


def test_axis_plant_frequency_response(base_case):
    """G(jw) = w_f/(jw + w_f) / (jw (M jw + d)) evaluated by hand."""
    vehicle = base_case.vehicle
    op = operating_point(vehicle, CurrentModel(1.0, 30.0), math.radians(10.0))
    w = np.array([0.1, 1.0, 10.0])
    for i, axis in enumerate(("surge", "sway", "yaw")):
        g = axis_plant(vehicle, op, axis)
        m, d, wf = vehicle.inertia[i], axis_damping(vehicle, op)[i], vehicle.lowpass_rad_s
        expected = wf / (1j * w + wf) / (1j * w * (m * 1j * w + d))
        assert_allclose(control.evalfr(g, 1j * w[0]), expected[0], rtol=1e-12)
        assert_allclose(g(1j * w), expected, rtol=1e-12)


# --- snapshot: the simulated state at time T ---------------------------------------------------


def _reference_current(case, step):
    """The case's first-sample current at ``step``, from the recursion of the environment's
    docstring on the Philox blocks of the stream ``SeedSequence(seed, spawn_key=(0, 0))``:
    the (speed, direction) standard normals of step s are the Box-Muller pair of words 0, 1
    (s even) or 2, 3 (s odd) of block s // 2."""
    from bluerov_cli.normals import block_words, box_muller

    stream = np.random.SeedSequence(case.seed, spawn_key=(0, 0)).generate_state(2, np.uint64)
    s0, s1 = stream[:, None]  # one-element arrays: NumPy's scalars warn where arrays wrap
    blocks = np.stack(block_words(s0, s1, np.arange(step // 2 + 1, dtype=np.uint64)), axis=1)
    words = blocks.reshape(-1, 2)[: step + 1]  # rows: (w0, w1), (w2, w3) of each block
    draws = np.stack(box_muller(words[:, 0], words[:, 1]), axis=1)
    mean = np.array([case.current.speed_mps, math.radians(case.current.heading_deg)])
    sigma = case.current.cv * np.abs(mean)
    a = math.exp(-case.dt_s / case.current.correlation_time_s)
    deviation = sigma * draws[0]
    for j in range(1, step + 1):
        deviation = a * deviation + sigma * math.sqrt(1 - a * a) * draws[j]
    speed, direction = mean + deviation
    return speed * np.array([math.cos(direction), math.sin(direction)])


@pytest.fixture(scope="module")
def snapshot(base_case):
    """The base case's snapshot at 450 s, and its first sample's run recorded every 0.1 s."""
    from bluerov_cli.simulate import simulate

    op = case_operating_point(base_case, "snapshot")
    run = simulate([base_case.scenarios()[0]], signals=("u", "v", "r"))
    return op, run


def test_snapshot_damping_is_the_drag_slope_of_the_simulated_state_at_t(base_case, snapshot):
    """d_i = d_lin,i + 2 d_quad,i |nu_r,i(T)|, nu_r = nu(T) - R(psi(T))^T v_c(T), from the run
    of `bluerov run` (sample 0) at T = 450 s and the current recomputed from its stream."""
    op, run = snapshot
    k = int(np.flatnonzero(np.isclose(run.time_s, 450.0))[0])
    psi = run.signal("psi")[k, 0]
    nu = np.array([run.signal(name)[k, 0] for name in ("u", "v", "r")])
    current = _reference_current(base_case, 45000)
    c, s = math.cos(psi), math.sin(psi)
    nu_r = nu - np.array([c * current[0] + s * current[1], -s * current[0] + c * current[1], 0])
    vehicle = base_case.vehicle
    expected = (np.asarray(vehicle.linear_damping)
                + 2 * np.asarray(vehicle.quadratic_damping) * np.abs(nu_r))
    assert op.kind == "snapshot" and op.time_s == 450.0 and op.heading_rad == psi
    assert_allclose(op.current_velocity, current, rtol=1e-12)
    assert_allclose(axis_damping(vehicle, op), expected, rtol=1e-10)
    assert_allclose(op.relative_velocity, nu_r, rtol=1e-10, atol=1e-15)
    # The current at T is not the mean (cv 0.1): the snapshot is another plant.
    mean = operating_point(vehicle, base_case.current, base_case.setpoint[2])
    assert np.abs(axis_damping(vehicle, op) - axis_damping(vehicle, mean))[:2].min() > 0.1
    for i, axis in enumerate(("surge", "sway", "yaw")):
        denominator = axis_plant(vehicle, op, axis).den[0][0]
        m, wf = vehicle.inertia[i], vehicle.lowpass_rad_s
        assert_allclose(denominator, [m, expected[i] + m * wf, expected[i] * wf, 0.0],
                        rtol=1e-10)


def test_numerical_jacobian_at_the_snapshot_agrees_with_the_per_axis_plants(base_case,
                                                                           snapshot):
    op, _ = snapshot
    vehicle = base_case.vehicle
    numerical = numerical_linearisation(vehicle, op)
    a, b = analytic_state_space(vehicle, op)
    nonzero = a != 0
    assert_allclose(numerical.a[nonzero], a[nonzero], rtol=1e-6, atol=0)
    assert_allclose(numerical.b, b, rtol=1e-6, atol=1e-8)
    assert np.abs(equilibrium_residual(vehicle, op)).max() > 0  # a snapshot is no equilibrium


def test_plant_readings_parse_and_refuse_a_snapshot_after_the_run(base_case, tmp_path):
    from bluerov_cli.errors import ConfigError
    from bluerov_cli.studies.common import check_linearisation

    assert parse_linearisation("snapshot") == ("snapshot", 450.0)
    assert parse_linearisation("snapshot:12.5") == ("snapshot", 12.5)
    assert parse_linearisation("still-water") == ("still-water", None)
    for bad in ("snapshot:", "snapshot:-3", "snapshot:0", "snap", "operating-point:3"):
        with pytest.raises(ValueError):
            parse_linearisation(bad)
    with pytest.raises(ConfigError, match="--linearisation: snapshot at 700 s is after"):
        check_linearisation("snapshot:700", base_case.duration_s)
    with pytest.raises(ConfigError, match="0.005 s is not a whole number of steps of 0.01 s"):
        check_linearisation("snapshot:0.005", base_case.duration_s, base_case.dt_s)
    check_linearisation("snapshot:12.34", base_case.duration_s, base_case.dt_s)
    with pytest.raises(ValueError, match="within the run"):
        case_operating_point(base_case.with_overrides(duration_s=100.0), "snapshot")


def test_a_case_file_snapshot_after_its_run_is_refused(tmp_path):
    import shutil

    from conftest import ROOT

    from bluerov_cli.config import load_case
    from bluerov_cli.errors import ConfigError

    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    path = tmp_path / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
    text = path.read_text().replace('anti_windup = "none"',
                                    'anti_windup = "none"\nlinearisation = "snapshot:700"')
    path.write_text(text)
    with pytest.raises(ConfigError, match="control.linearisation.*700 s is after"):
        load_case(path)
    path.write_text(text.replace("snapshot:700", "snapshot:300"))
    assert load_case(path).linearisation == "snapshot:300"
