"""Fossen's 3-DOF horizontal model (Fossen 2021, Handbook of Marine Craft Hydrodynamics and
Motion Control, 2nd ed., ch. 6-7): the paper's vehicle as its bit-identical special case, the
skew-symmetry of the Coriolis matrices, energy conservation, drift in a current, the holding
thrust, the linearisation against the numerical Jacobian, and the shipped vehicle files."""

import hashlib
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import BASE_CASE, ROOT
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from bluerov_cli import engines
from bluerov_cli.config import ConfigError, dump_toml, load_case, load_vehicle, read_toml
from bluerov_cli.dynamics import StepInputs
from bluerov_cli.engines import closed_loop
from bluerov_cli.environment import CurrentModel
from bluerov_cli.layout import ETA, N_STATES, NU, TAU_F
from bluerov_cli.linearize import (
    OperatingPoint,
    analytic_state_space,
    axis_damping,
    equilibrium_residual,
    numerical_linearisation,
    operating_point,
)
from bluerov_cli.pid import GainSet, PIDGains
from bluerov_cli.simulate import batch_parameters, simulate
from bluerov_cli.vehicle import Vehicle

VEHICLES = ROOT / "configs" / "vehicles"
ENGINES = ("numpy", "numba")

# sha256 of SimulationResult.data (float64, C order) of the run in _paper_reference_run,
# computed with the code before the general model was added (the paper's model only), on each
# engine, and recorded again when the random streams changed to version 2 (Philox4x64) and to
# version 3 (Philox4x32; the model unchanged each time). Bits depend on NumPy's cos and sin
# (pinned in requirements.lock).
PAPER_RUN_SHA256 = {
    "numpy": "a63982e6e39d83e2e3e3eabeadd8f267337a60c72fc03b8169b230757428671f",
    "numba": "43974b45656372d6636db4d9c2120a470eea7e4e6b0527cb3a4a6a72b4ee1989",
}


def _engine_or_skip(name):
    if name == "numba":
        pytest.importorskip("numba")
    return name


def _paper_reference_scenarios():
    case = load_case(BASE_CASE)
    first = case.scenarios()[0]
    return [replace(case.scenarios(first_index=k)[0], current=CurrentModel(speed, heading, 0.15),
                    duration_s=60.0, sample=k,
                    setpoint=(5.0, -5.0, 2.0) if k == 2 else first.setpoint)
            for k, (speed, heading) in enumerate([(1.0, 30.0), (1.5, 45.0), (2.5, 90.0)])]


def _digest(run) -> str:
    return hashlib.sha256(np.ascontiguousarray(run.data).tobytes()).hexdigest()


@pytest.mark.parametrize("engine", ENGINES)
def test_paper_vehicle_trajectories_are_bit_identical_to_before(engine, monkeypatch):
    """Noisy, varying-current runs with saturation of the paper's vehicle: the same bits as the
    code before the general model."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    assert _digest(simulate(_paper_reference_scenarios())) == PAPER_RUN_SHA256[engine]


@pytest.mark.parametrize("engine", ENGINES)
def test_paper_vehicle_keeps_its_bits_beside_a_fossen_vehicle(engine, monkeypatch):
    """In a batch with a vehicle of the general form the paper's scenarios still take the
    paper's arithmetic, and a scenario gives the same bits alone as in the batch."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    paper = _paper_reference_scenarios()
    heavy = replace(paper[0], vehicle=load_vehicle(VEHICLES / "bluerov2-heavy.toml"), sample=7)
    mixed = simulate([paper[0], heavy, paper[1], paper[2]])
    alone = simulate(paper)
    assert np.array_equal(mixed.data[:, :, [0, 2, 3]], alone.data)
    heavy_alone = simulate([heavy])
    assert np.array_equal(mixed.data[:, :, 1], heavy_alone.data[:, :, 0])


def _general_form_parameters(params):
    """``params`` of paper-form vehicles rewritten for the general model's arithmetic, with no
    Coriolis terms, cross damping or centre-of-gravity offset."""
    n = params.n_scenarios
    inverse = np.zeros((9, n))
    inverse[[0, 4, 8]] = 1.0 / params.inertia
    return replace(params, fossen_form=np.ones((1, n)), inverse_mass_matrix=inverse)


def test_the_paper_model_is_the_general_model_without_its_terms(still_base_scenario):
    """The general model's arithmetic with the paper's vehicle gives the paper's vector field
    (to round-off): the paper's model is its special case."""
    rng = np.random.default_rng(5)
    n = 64
    params = batch_parameters([still_base_scenario] * n)
    state = rng.normal(size=(N_STATES, n)) * 2.0
    inputs = StepInputs(rng.normal(size=n), rng.normal(size=n), np.zeros((3, n)))
    paper = closed_loop(params, "numpy")(0.0, state, inputs)
    general = closed_loop(_general_form_parameters(params), "numpy")(0.0, state, inputs)
    assert_allclose(general, paper, rtol=1e-14, atol=1e-13)


def _vehicle_with_every_term(**changes) -> Vehicle:
    """A vehicle with every term of the general model: a centre of gravity off the origin,
    off-diagonal added mass, cross damping and both Coriolis matrices (numbers of the Heavy's
    order, the cross terms made up)."""
    vehicle = Vehicle(name="every term", mass_kg=13.5, yaw_inertia_kg_m2=0.37,
                      added_mass=(6.36, 7.12, 0.222), linear_damping=(13.7, 4.0, 0.5),
                      quadratic_damping=(141.0, 217.0, 1.5), lowpass_cutoff_hz=1.0,
                      thrust_limits=(86.0, 86.0, 23.0), center_of_gravity_m=(0.02, -0.01),
                      added_mass_coupling=(0.4, 0.15, -0.2),
                      cross_damping=((0.0, 0.3, 0.1), (-0.2, 0.0, 0.6), (0.05, 0.4, 0.0)),
                      rigid_body_coriolis=True, added_mass_coriolis=True)
    return replace(vehicle, **changes)


_velocity = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(nu=st.tuples(_velocity, _velocity, _velocity),
       x_g=st.floats(-0.05, 0.05), y_g=st.floats(-0.05, 0.05),
       coupling=st.tuples(*(st.floats(-0.5, 0.5),) * 3))
def test_coriolis_matrices_are_skew_symmetric(nu, x_g, y_g, coupling):
    """``C(nu) = -C(nu)^T``, so ``nu^T C(nu) nu = 0`` (Fossen 2021, ch. 6): the Coriolis
    and centripetal terms do no work."""
    vehicle = _vehicle_with_every_term(center_of_gravity_m=(x_g, y_g),
                                       added_mass_coupling=coupling)
    nu = np.array(nu)
    for matrix in (vehicle.rigid_body_coriolis_matrix(nu),
                   vehicle.added_mass_coriolis_matrix(nu)):
        assert_allclose(matrix, -matrix.T, atol=0)
        assert abs(nu @ matrix @ nu) <= 1e-12 * max(1.0, np.abs(matrix).max() * nu @ nu)


@settings(max_examples=100, deadline=None)
@given(nu=st.tuples(_velocity, _velocity, _velocity), psi=st.floats(-math.pi, math.pi))
def test_the_simulated_coriolis_terms_do_no_work(nu, psi):
    """The engine's own arithmetic: without damping, thrust or current, ``nu^T M nu' = 0``."""
    vehicle = _vehicle_with_every_term(linear_damping=(0.0,) * 3, quadratic_damping=(0.0,) * 3,
                                       cross_damping=((0.0,) * 3,) * 3)
    field, state, inputs = _free_vehicle(vehicle, np.array(nu), psi)
    rates = field(0.0, state, inputs)[NU, 0]
    power = np.array(nu) @ vehicle.mass_matrix @ rates
    assert abs(power) <= 1e-12 * max(1.0, np.abs(vehicle.mass_matrix @ rates).max()
                                     * np.abs(nu).max())


def _free_vehicle(vehicle, nu, psi, current=(0.0, 0.0)):
    """The closed-loop field of one uncontrolled scenario (zero gains, no thrust) at ``nu``."""
    scenario = _uncontrolled(vehicle, CurrentModel(0.0, 0.0))
    state = np.zeros((N_STATES, 1))
    state[ETA.start + 2, 0] = psi
    state[NU, 0] = nu
    inputs = StepInputs(np.array([current[0]]), np.array([current[1]]), np.zeros((3, 1)))
    return closed_loop(batch_parameters([scenario])), state, inputs


def _uncontrolled(vehicle, current, initial_state=(0.0,) * 6, duration_s=100.0, dt_s=0.01):
    """A scenario without control (all gains zero, so no thrust) or noise."""
    off = PIDGains(0.0, 0.0, 0.0, 10.0)
    return replace(load_case(BASE_CASE).scenarios()[0], vehicle=vehicle, current=current,
                   gains=GainSet(off, off, off), noise_sigma=(0.0, 0.0, 0.0),
                   initial_state=initial_state, duration_s=duration_s, dt_s=dt_s,
                   record_interval_s=1.0)


def _body_current(run, current):
    """``nu_c = R(psi)^T v_c`` of each record [m/s], shape (records, 3)."""
    psi = run.signal("psi")[:, 0]
    vx, vy = current.mean_velocity
    return np.stack([np.cos(psi) * vx + np.sin(psi) * vy, -np.sin(psi) * vx + np.cos(psi) * vy,
                     np.zeros_like(psi)], axis=1)


def _velocities(run):
    return np.stack([run.signal(name)[:, 0] for name in ("u", "v", "r")], axis=1)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("current", [CurrentModel(0.0, 0.0), CurrentModel(0.6, 40.0)])
def test_kinetic_energy_is_conserved_without_damping(engine, current, monkeypatch):
    """No damping, no thrust: ``1/2 nu_r^T M nu_r`` is conserved over 100 s, to RK4's accuracy
    (relative error near 1e-9 at dt = 0.01 s, shrinking 16-fold as the step halves: the
    integrator's error, not the model's). Without current that is
    ``1/2 nu^T M nu``; in a constant current it holds because the added mass acts on ``nu_r'``
    with ``nu_c' = -S(r) nu_c`` (Fossen 2021, Property 8.1)."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    vehicle = _vehicle_with_every_term(linear_damping=(0.0,) * 3, quadratic_damping=(0.0,) * 3,
                                       cross_damping=((0.0,) * 3,) * 3)
    mass = vehicle.mass_matrix
    errors = []
    for dt in (0.02, 0.01):
        run = simulate([_uncontrolled(vehicle, current, (0.0, 0.0, 0.3, 0.4, -0.3, 0.8),
                                      dt_s=dt)], signals=("u", "v", "r"))
        nu_r = _velocities(run) - _body_current(run, current)
        energy = 0.5 * np.einsum("ti,ij,tj->t", nu_r, mass, nu_r)
        assert np.ptp(_velocities(run)[:, 2]) > 0.1  # it turns: the Coriolis terms act
        errors.append(np.max(np.abs(energy / energy[0] - 1.0)))
    assert errors[1] < 1e-8
    assert errors[1] < errors[0] / 8.0  # fourth order (16 in theory)


@pytest.mark.parametrize("engine", ENGINES)
def test_without_thrust_the_vehicle_drifts_with_a_constant_current(engine, monkeypatch):
    """The BlueROV2 (linear damping on every axis) spinning and moving, thrust off, current
    0.5 m/s toward 40 deg: the relative velocity decays (``V = 1/2 nu_r^T M nu_r`` decreases
    as ``-nu_r^T D nu_r``) and after 300 s the vehicle moves with the water, earth-frame
    velocity = current, at rest relative to it."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    vehicle = load_vehicle(VEHICLES / "bluerov2.toml")
    current = CurrentModel(0.5, 40.0)
    run = simulate([_uncontrolled(vehicle, current, (0.0, 0.0, 0.0, 0.5, -0.4, 1.0),
                                  duration_s=300.0)])
    nu_r = _velocities(run) - _body_current(run, current)
    assert_allclose(nu_r[-1], 0.0, atol=1e-12)
    psi = run.signal("psi")[-1, 0]
    earth = [run.signal("u")[-1, 0] * math.cos(psi) - run.signal("v")[-1, 0] * math.sin(psi),
             run.signal("u")[-1, 0] * math.sin(psi) + run.signal("v")[-1, 0] * math.cos(psi)]
    assert_allclose(earth, current.mean_velocity, atol=1e-12)
    kinetic = 0.5 * np.einsum("ti,ij,tj->t", nu_r, vehicle.mass_matrix, nu_r)
    assert np.all(np.diff(kinetic) <= 1e-15)


@pytest.mark.parametrize("engine", ENGINES)
def test_surge_drift_follows_the_closed_form(engine, monkeypatch):
    """Current along the heading, no turning: the relative surge velocity obeys
    ``M u_r' = -(d_l + d_q |u_r|) u_r`` (the Coriolis terms vanish with r = 0 and v_r = 0), whose
    solution from ``w0 > 0`` is ``w(t) = d_l w0 e / (d_l + d_q w0 (1 - e))``,
    ``e = exp(-d_l t / M)``."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    vehicle = load_vehicle(VEHICLES / "bluerov2-heavy.toml")
    current = CurrentModel(0.4, 0.0)
    run = simulate([_uncontrolled(vehicle, current, (0.0, 0.0, 0.0, 1.2, 0.0, 0.0),
                                  duration_s=20.0)], signals=("u", "v", "r"))
    mass = vehicle.mass_kg + vehicle.added_mass[0]
    d_l, d_q, w0 = vehicle.linear_damping[0], vehicle.quadratic_damping[0], 1.2 - 0.4
    decay = np.exp(-d_l * run.time_s / mass)
    expected = d_l * w0 * decay / (d_l + d_q * w0 * (1.0 - decay))
    assert_allclose(run.signal("u")[:, 0] - 0.4, expected, rtol=1e-6, atol=1e-12)  # RK4: 4e-8
    assert_allclose(_velocities(run)[:, 1:], 0.0, atol=0)


@pytest.mark.parametrize("name", ["bluerov2-heavy.toml", "bluerov2.toml"])
def test_holding_thrust_is_the_damping_and_the_munk_moment(name):
    """At rest against a constant current the thrust balances ``D(nu_r) nu_r`` and, in yaw, the
    Munk moment ``(m_A,v - m_A,u) u_r v_r`` of ``C_A(nu_r) nu_r`` (closed form for a diagonal
    ``M_A``): the full model's derivative there is zero."""
    vehicle = load_vehicle(VEHICLES / name)
    heading = math.radians(10.0)
    op = operating_point(vehicle, CurrentModel(0.5, 40.0), heading)
    u_r, v_r = -0.5 * math.cos(math.radians(30.0)), -0.5 * math.sin(math.radians(30.0))
    (d_u, d_v, _), (q_u, q_v, _) = vehicle.linear_damping, vehicle.quadratic_damping
    munk = (vehicle.added_mass[1] - vehicle.added_mass[0]) * u_r * v_r
    assert_allclose(op.thrust, [(d_u + q_u * abs(u_r)) * u_r, (d_v + q_v * abs(v_r)) * v_r, munk],
                    rtol=1e-12)
    assert_allclose(equilibrium_residual(vehicle, op), 0.0, atol=1e-12)


def _points(vehicle):
    """Operating points against currents at angles (within the thrust limits, where the plant
    sees the thrust), and a moving, turning state with current."""
    points = [operating_point(vehicle, CurrentModel(speed, heading), math.radians(10.0))
              for speed, heading in ((0.5, 30.0), (0.4, -120.0))]
    nu = np.array([0.2, -0.1, 0.3])
    current = np.array([0.3, 0.2])
    psi = 0.4
    nu_c = np.array([math.cos(psi) * current[0] + math.sin(psi) * current[1],
                     -math.sin(psi) * current[0] + math.cos(psi) * current[1], 0.0])
    nu_r = nu - nu_c
    thrust = vehicle.damping_force(nu_r)
    points.append(OperatingPoint("snapshot", psi, current, nu_r, thrust, velocity=nu, time_s=1.0))
    return points


@pytest.mark.parametrize("vehicle", [load_vehicle(VEHICLES / "bluerov2-heavy.toml"),
                                     load_vehicle(VEHICLES / "bluerov2.toml"),
                                     _vehicle_with_every_term()],
                         ids=["heavy", "bluerov2", "every-term"])
def test_numerical_jacobian_agrees_with_the_linearised_model(vehicle):
    """Central differences of the full closed-loop vector field against (a) the per-axis plants'
    entries and (b) the whole linearised velocity dynamics ``-M^-1 J`` and ``M^-1``, to 1e-6."""
    for op in _points(vehicle):
        numerical = numerical_linearisation(vehicle, op)
        a, b = analytic_state_space(vehicle, op)
        nonzero = a != 0
        assert_allclose(numerical.a[nonzero], a[nonzero], rtol=1e-6, atol=0)
        assert_allclose(np.diag(numerical.b[6:9]), np.diag(b[6:9]), rtol=1e-6)
        inverse = np.linalg.inv(vehicle.mass_matrix)
        jacobian = vehicle.velocity_jacobian(op.velocity, op.velocity - op.relative_velocity)
        velocity_block = numerical.a[3:6, 3:6]
        assert_allclose(velocity_block, -inverse @ jacobian, rtol=1e-6,
                        atol=1e-6 * np.abs(velocity_block).max())
        assert_allclose(numerical.a[3:6, 6:9], inverse, rtol=1e-6, atol=1e-9)


def test_per_axis_plants_carry_the_coriolis_and_added_mass_terms():
    """The per-axis damping of a turning vehicle includes the Coriolis terms' own-axis slopes:
    in yaw ``m x_g u + m y_g v + a_vr u_r - a_ur v_r - a_ur v_c + a_vr u_c`` besides the drag's
    ``d_lin + 2 d_quad |r|`` (diagonal mass matrix here)."""
    vehicle = _vehicle_with_every_term(center_of_gravity_m=(0.0, 0.0),
                                       added_mass_coupling=(0.0, 0.0, 0.0))
    nu, nu_r = np.array([0.2, -0.1, 0.3]), np.array([0.1, 0.05, 0.3])
    op = OperatingPoint("snapshot", 0.0, np.array([0.1, -0.15]), nu_r, np.zeros(3), velocity=nu)
    damping = axis_damping(vehicle, op)
    drag = np.asarray(vehicle.linear_damping) + 2 * np.asarray(vehicle.quadratic_damping) * 0.3
    assert_allclose(damping[2], drag[2], rtol=1e-15)  # the Coriolis yaw slopes vanish here
    with_offset = replace(vehicle, added_mass_coupling=(0.0, 0.0, 0.2))
    a_vr, nu_c = 0.2, nu - nu_r
    expected = drag[2] + a_vr * nu_r[0] + a_vr * nu_c[0]
    inverse = np.linalg.inv(with_offset.mass_matrix)
    jacobian = with_offset.velocity_jacobian(nu, nu_c)
    assert_allclose(jacobian[2, 2], expected, rtol=1e-12)
    assert_allclose(axis_damping(with_offset, op)[2],
                    (inverse @ jacobian)[2, 2] / inverse[2, 2], rtol=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_shipped_vehicles_load_and_simulate(engine, monkeypatch):
    """The BlueROV2 and the Heavy run the base case with the paper's gains (noise, a varying
    current) for 120 s, in a current of 0.4 m/s that their thrust can hold (the base case's
    1 m/s needs about 118 N of surge thrust from the Heavy, beyond its 86 N): finite; and, in
    the constant mean current, closing on the set-point over the last minute (slowly: the gains
    are the paper's vehicle's, whose drag is an order of magnitude lower; the Heavy's error
    shrinks by 5 %, less than the varying current moves it, by up to +-35 % over samples)."""
    monkeypatch.setattr(engines, "ENGINE", _engine_or_skip(engine))
    base = load_case(BASE_CASE).scenarios()[0]
    scenarios = [replace(base, vehicle=load_vehicle(VEHICLES / name), duration_s=120.0,
                         sample=k, current=replace(base.current, speed_mps=0.4))
                 for k, name in enumerate(("bluerov2.toml", "bluerov2-heavy.toml"))]
    run = simulate(scenarios)
    assert list(run.status) == ["ok", "ok"]
    assert np.all(np.isfinite(run.data))
    steady = simulate([replace(sc, current=replace(sc.current, cv=0.0)) for sc in scenarios])
    tail = steady.time_s >= 60.0
    error = np.hypot(steady.signal("x")[tail] - base.setpoint[0],
                     steady.signal("y")[tail] - base.setpoint[1])
    assert np.all(error[-1] < error[0])


def test_engines_agree_on_fossen_vehicles():
    """The compiled and NumPy vector fields of a batch of general-form and paper vehicles
    agree to round-off (the compiled engine's own cos and sin)."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(11)
    base = load_case(BASE_CASE).scenarios()[0]
    vehicles = [_vehicle_with_every_term(), load_vehicle(VEHICLES / "bluerov2-heavy.toml"),
                base.vehicle]
    n = 90
    params = batch_parameters([replace(base, vehicle=vehicles[k % 3]) for k in range(n)])
    state = rng.normal(size=(N_STATES, n)) * np.array(
        [3, 3, 4, 1, 1, 1, 50, 50, 1, 20, 20, 1, 120, 120, 30])[:, None]
    inputs = StepInputs(rng.normal(size=n), rng.normal(size=n), 0.01 * rng.normal(size=(3, n)))
    by_numpy = closed_loop(params, "numpy")(0.0, state, inputs)
    by_numba = closed_loop(params, "numba")(0.0, state, inputs)
    assert_allclose(by_numba, by_numpy, rtol=1e-13, atol=1e-11)
    assert not np.array_equal(by_numpy[NU, 0::3], closed_loop(
        batch_parameters([replace(base, vehicle=replace(vehicles[0], rigid_body_coriolis=False,
                                                       added_mass_coriolis=False))] * 30),
        "numpy")(0.0, state[:, 0::3], inputs.subset(np.arange(0, n, 3)))[NU])
    assert np.all(np.isfinite(by_numpy[TAU_F]))


def test_vehicle_files_state_their_coefficients():
    """The files' numbers are the cited ones (the comments in each file give table and file)."""
    heavy = load_vehicle(VEHICLES / "bluerov2-heavy.toml")
    assert (heavy.mass_kg, heavy.yaw_inertia_kg_m2, heavy.added_mass, heavy.linear_damping,
            heavy.quadratic_damping) == (13.5, 0.37, (6.36, 7.12, 0.222), (13.7, 0.0, 0.0),
                                         (141.0, 217.0, 1.5))
    base = load_vehicle(VEHICLES / "bluerov2.toml")
    assert (base.mass_kg, base.yaw_inertia_kg_m2, base.added_mass, base.linear_damping,
            base.quadratic_damping) == (11.5, 0.16, (5.5, 12.7, 0.12), (4.03, 6.22, 0.07),
                                        (18.18, 21.66, 1.55))
    for vehicle in (heavy, base):
        assert vehicle.rigid_body_coriolis and vehicle.added_mass_coriolis
        assert vehicle.fossen_form
        # Four T200 of 30.4 N at 45 deg, moment arm (0.156 + 0.111)/sqrt(2) m.
        assert_allclose(vehicle.thrust_limits, [4 * 30.4 / math.sqrt(2)] * 2
                        + [4 * 30.4 * 0.267 / math.sqrt(2)], rtol=2e-4)
    paper = load_vehicle(VEHICLES / "bluerov2-paper.toml")
    assert not paper.fossen_form
    assert paper.thrust_limits == (88.3, 88.3, 17.5)


def _vehicle_document(**changes):
    document = read_toml(VEHICLES / "bluerov2-heavy.toml")
    for key, value in changes.items():
        table, _, name = key.rpartition(".")
        (document[table] if table else document)[name] = value
    return document


@pytest.mark.parametrize(("changes", "message"), [
    ({"added_mass.surge_sway_kg": 8.0}, "added_mass: the added-mass matrix must be positive "
                                        "semi-definite"),
    ({"center_of_gravity_m": [0.3, 0.0]}, "yaw_inertia_kg_m2: the mass matrix M_RB + M_A must "
                                          "be positive definite"),
    ({"damping.cross": {"sway_yaw": 30.0}}, "damping.cross: the symmetric part of the linear "
                                            "damping matrix must be positive semi-definite"),
    ({"coriolis.centripetal": True}, "coriolis.centripetal"),
    ({"propulsion.sway_force_limit_n": None}, "propulsion.sway_force_limit_n: missing value"),
])
def test_vehicle_file_checks(tmp_path, changes, message):
    changes = {key: value for key, value in changes.items()}
    document = _vehicle_document(**{k: v for k, v in changes.items() if v is not None})
    for key in (k for k, v in changes.items() if v is None):
        table, _, name = key.rpartition(".")
        del document[table][name]
    path = tmp_path / "vehicle.toml"
    path.write_text(dump_toml(document))
    with pytest.raises(ConfigError, match="vehicle.toml") as error:
        load_vehicle(path)
    assert message in str(error.value)


def test_separate_surge_and_sway_limits_and_cross_damping_load(tmp_path):
    document = _vehicle_document(**{"propulsion.surge_force_limit_n": 70.0,
                                    "damping.linear": [13.7, 2.0, 0.5],
                                    "damping.cross": {"sway_yaw": 0.4, "yaw_sway": -0.1}})
    del document["coriolis"]
    path = tmp_path / "vehicle.toml"
    path.write_text(dump_toml(document))
    vehicle = load_vehicle(path)
    assert vehicle.thrust_limits == (70.0, 85.98, 22.96)
    assert_allclose(vehicle.linear_damping_matrix,
                    [[13.7, 0, 0], [0, 2.0, 0.4], [0, -0.1, 0.5]])
    assert not vehicle.rigid_body_coriolis and not vehicle.added_mass_coriolis
    assert vehicle.fossen_form  # the cross damping needs the general model


def test_heavy_case_plants_follow_the_closed_form(tmp_path):
    """A case with the Heavy at 0.4 m/s, current 30 deg, heading 10 deg: the per-axis plants
    ``w_f / (M s^3 + (d + M w_f) s^2 + d w_f s)`` with ``M = m + m_A`` and
    ``d = d_lin + 2 d_quad |nu_r|`` (diagonal mass, no turning: the Coriolis terms add nothing
    to the own-axis slopes), and the Munk moment's slopes reported among the coupling terms."""
    from bluerov_cli import tuning

    text = BASE_CASE.read_text().replace("speed_mps = 1.0", "speed_mps = 0.4").replace(
        "../vehicles/bluerov2-paper.toml", str(VEHICLES / "bluerov2-heavy.toml")).replace(
        '"../gains/', f'"{ROOT / "configs" / "gains"}/')
    path = tmp_path / "heavy.toml"
    path.write_text(text)
    case = load_case(path)
    assert case.vehicle.name.startswith("BlueROV2 Heavy")
    plants = tuning.case_plants(case, "operating-point")
    w_f = 2 * math.pi
    relative = 0.4 * np.array([math.cos(math.radians(20.0)), math.sin(math.radians(20.0)), 0.0])
    for i, axis in enumerate(("surge", "sway", "yaw")):
        mass = case.vehicle.inertia[i]
        d = case.vehicle.linear_damping[i] + 2 * case.vehicle.quadratic_damping[i] * relative[i]
        assert_allclose(plants[axis].den[0][0], [mass, d + mass * w_f, d * w_f, 0.0],
                        rtol=1e-12)
    terms = {(state, source) for state, source, _ in tuning.coupling_terms(case,
                                                                          "operating-point")}
    assert {("r", "u"), ("r", "v")} <= terms  # d/du and d/dv of (m_A,v - m_A,u) u_r v_r


@pytest.mark.parametrize("name", ["bluerov2-heavy.toml", "bluerov2.toml"])
def test_numerical_jacobian_through_the_thrusters_mixing(name):
    """With the thrusters in the loop, the full model's Jacobian in the low-passed thrust is
    ``M^-1 B K = M^-1`` at operating points inside the mixing's reach (central differences of
    the whole vector field, to 1e-6), as the linearised plants take it; the loop does mix (the
    vehicle has thrusters and the per-axis clip's limits are not the mixing's)."""
    vehicle = load_vehicle(VEHICLES / name)
    assert vehicle.thrusters is not None
    assert vehicle.axis_thrust_limits != tuple(vehicle.thrust_limits)
    inverse = np.linalg.inv(vehicle.mass_matrix)
    for op in _points(vehicle):
        assert vehicle.thrusters.mixing_scale(op.thrust) > 1.0  # inside the reach
        numerical = numerical_linearisation(vehicle, op)
        assert_allclose(numerical.a[3:6, 6:9], inverse, rtol=1e-6,
                        atol=1e-6 * np.abs(inverse).max())
