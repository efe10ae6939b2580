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
    equilibrium_residual,
    numerical_linearisation,
    operating_point,
)


@pytest.mark.parametrize("kind", LINEARISATIONS)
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
