"""The closed-loop vector field of the planar BlueROV2 model on batch arrays.

State ``(N_STATES, n_scenarios)``, one column per scenario, rows as declared in
:mod:`bluerov_cli.layout`, so that ``x, y, psi = state[ETA]`` works on a whole batch. The choice
of engine and the integrator's interface to it are in :mod:`bluerov_cli.engines`.

The physics is written once, in :func:`closed_loop_rates`, with arithmetic and NumPy ufuncs only.
The same function runs in two ways: NumPy evaluates it on whole rows of the batch (``state[U]``
is the surge velocity of every scenario), and, where numba is installed, it is compiled for the
numbers of one scenario and called in a loop over the scenarios that the compiler vectorises.
Both give the same trajectories to round-off (tests/test_engines.py); there is no second copy of
the physics.

Equations (DESIGN §2; paper Section 3 and 4.1):

* kinematics ``x' = u cos psi - v sin psi``, ``y' = u sin psi + v cos psi``, ``psi' = r``;
* relative velocity ``nu_r = nu - nu_c`` with the body-frame current
  ``u_c = U_c cos(beta_c - psi)``, ``v_c = U_c sin(beta_c - psi)``;
* drag ``D_i = -(d_lin_i + d_quad_i |nu_r_i|) nu_r_i`` (eq. 3-5);
* rigid body ``(m + m_A_i) nu_i' = tau_i + D_i`` (eq. 2; no Coriolis or restoring terms), or,
  for a vehicle of Fossen's general form (:attr:`bluerov_cli.vehicle.Vehicle.fossen_form`,
  :func:`fossen_rates`), ``M nu' = tau - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r
  - M_A S(r) nu_c``, the relative-velocity form with the current constant in the earth frame
  over the step (``nu_c' = -S(r) nu_c``);
* propulsion ``tau_f' = w_f (tau_cmd - tau_f)``, applied ``tau = clip(tau_f, +-limit)``, or,
  for a vehicle with thrusters (:attr:`bluerov_cli.vehicle.Vehicle.thrusters`,
  :func:`allocated_force`), ``tau = B u`` with ArduSub's mixing ``u = K tau_f / s``, ``s`` the
  largest ratio of a thrust to its forward or reverse limit, at least 1: ``tau = tau_f / s``,
  ``B K`` being the identity;
* PID on the earth-frame error ``e = eta_d - eta_meas`` (heading error wrapped to (-pi, pi]),
  Simulink's 2-DOF form with set-point weights ``b``, ``c`` (:mod:`bluerov_cli.pid`), outputs
  rotated into the body frame: ``tau_cmd = R(psi)^T u``; back-calculation sees the clip's
  excess ``R(psi) (tau - tau_f)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from bluerov_cli.layout import (
    I_CURRENT_X,
    I_CURRENT_Y,
    I_NOISE,
    INPUTS,
    MAX_THRUSTERS,
    P_ADDED,
    P_B,
    P_C,
    P_CLAMP,
    P_CROSS,
    P_D_LIN,
    P_D_QUAD,
    P_FOSSEN,
    P_INV_FORWARD,
    P_INV_INERTIA,
    P_INV_MASS,
    P_INV_REVERSE,
    P_KD,
    P_KI,
    P_KP,
    P_LIMIT,
    P_LOWPASS,
    P_MIXING,
    P_N,
    P_RIGID,
    P_SETPOINT,
    P_THRUSTERS,
    P_TRACKING,
    PARAMETERS,
    STATES,
    THRUSTER_SLOTS,
)
from bluerov_cli.pid import pid_step
from bluerov_cli.vehicle import Vehicle

TWO_PI = 2.0 * math.pi

# State rows by name, for the physics below (the layout: bluerov_cli.layout.STATES).
X, Y, PSI, U, V, R = (STATES.index(name) for name in ("x", "y", "psi", "u", "v", "r"))
Z_I_X, Z_I_Y, Z_I_PSI = (STATES.index(name) for name in ("z_i_x", "z_i_y", "z_i_psi"))
Z_D_X, Z_D_Y, Z_D_PSI = (STATES.index(name) for name in ("z_d_x", "z_d_y", "z_d_psi"))
TAU_F_U, TAU_F_V, TAU_F_R = (STATES.index(name)
                             for name in ("tau_f_surge", "tau_f_sway", "tau_f_yaw"))


def closed_loop_rates(x, u, p, fossen, thrusters):
    """``dx/dt`` of the closed loop, as a tuple of its rows.

    The physics, written once: arithmetic and ufuncs only, no memory of its own, so that it
    works on batch rows (NumPy; ``x[U]`` is then the surge velocity of every scenario) and on
    the scalars of one scenario (compiled by numba, where the loop over scenarios around it is
    vectorised) alike.

    Parameters
    ----------
    x : numpy.ndarray of shape (N_STATES, n), or a sequence of N_STATES numbers
        State (layout :data:`bluerov_cli.layout.STATES`).
    u : numpy.ndarray of shape (N_INPUTS, n), or a sequence of N_INPUTS numbers
        Inputs held over the step (layout :data:`bluerov_cli.layout.INPUTS`): earth-frame
        current velocity [m/s, m/s] and measurement noise [m, m, rad].
    p : numpy.ndarray of shape (N_PARAMETERS, n), or a sequence of N_PARAMETERS numbers
        Packed parameters (:meth:`BatchParameters.packed`, layout
        :data:`bluerov_cli.layout.PARAMETERS`).
    fossen : bool
        Whether any scenario has a vehicle of Fossen's general form (a constant of the batch,
        and of a compiled kernel, which then leaves the general model out): those scenarios
        get :func:`fossen_rates`, the others the paper's per-axis arithmetic, unchanged.
    thrusters : int
        The thruster slots the batch's vehicles use, 0 if none has thrusters
        (:func:`thruster_slots`; a constant as ``fossen``): the scenarios with thrusters get
        the thrust of :func:`allocated_force` of those slots instead of the per-axis clip.

    Returns
    -------
    tuple
        The derivatives of the state's rows, in the order of :data:`bluerov_cli.layout.STATES`.
    """
    c, s = cos_sin(x[PSI])
    # Velocity relative to the water, body frame: nu_r = nu - nu_c, nu_c = R(psi)^T v_current.
    uc = u[I_CURRENT_X] * c + u[I_CURRENT_Y] * s
    vc = u[I_CURRENT_Y] * c - u[I_CURRENT_X] * s
    ur = x[U] - uc
    vr = x[V] - vc
    rr = x[R]

    # Rigid body, eq. (2), with the drag of eq. (3)-(5) and the saturated thrust.
    lim_u, lim_v, lim_r = p[P_LIMIT], p[P_LIMIT + 1], p[P_LIMIT + 2]
    tau_u = saturate(x[TAU_F_U], lim_u)
    tau_v = saturate(x[TAU_F_V], lim_v)
    tau_r = saturate(x[TAU_F_R], lim_r)
    if thrusters:
        tau_u, tau_v, tau_r = thruster_force(x[TAU_F_U], x[TAU_F_V], x[TAU_F_R], p,
                                             tau_u, tau_v, tau_r, thrusters)
    du = (tau_u - (p[P_D_LIN] + p[P_D_QUAD] * np.abs(ur)) * ur) * p[P_INV_INERTIA]
    dv = (tau_v - (p[P_D_LIN + 1] + p[P_D_QUAD + 1] * np.abs(vr)) * vr) * p[P_INV_INERTIA + 1]
    dr = (tau_r - (p[P_D_LIN + 2] + p[P_D_QUAD + 2] * np.abs(rr)) * rr) * p[P_INV_INERTIA + 2]
    if fossen:
        du, dv, dr = fossen_rates(x[U], x[V], rr, ur, vr, uc, vc, tau_u, tau_v, tau_r, p,
                                  du, dv, dr)

    # The clip's excess u_applied - u, rotated into the earth frame of the controllers: the
    # saturated minus the unsaturated (filtered) thrust, R(psi) (tau - tau_f), for
    # back-calculation; zero wherever no thrust is at its limit.
    over_u, over_v = tau_u - x[TAU_F_U], tau_v - x[TAU_F_V]
    over_x, over_y = over_u * c - over_v * s, over_u * s + over_v * c

    # PID on the measured earth-frame error, the heading error wrapped to (-pi, pi]; the
    # set-point weights act on e - (1 - w) r, i.e. w r - y with the measured heading taken
    # within half a turn of the set-point, y = r - e.
    rx, ry, rp = p[P_SETPOINT], p[P_SETPOINT + 1], p[P_SETPOINT + 2]
    ex = rx - (x[X] + u[I_NOISE])
    ey = ry - (x[Y] + u[I_NOISE + 1])
    ep = wrap_angle(rp - (x[PSI] + u[I_NOISE + 2]))
    dzi_x, dzd_x, cmd_x = pid_step(ex, rx, x[Z_I_X], x[Z_D_X], p[P_KP], p[P_KI], p[P_KD],
                                   p[P_N], p[P_B], p[P_C], lim_u, p[P_CLAMP],
                                   p[P_TRACKING], over_x)
    dzi_y, dzd_y, cmd_y = pid_step(ey, ry, x[Z_I_Y], x[Z_D_Y], p[P_KP + 1], p[P_KI + 1],
                                   p[P_KD + 1], p[P_N + 1], p[P_B + 1], p[P_C + 1], lim_v,
                                   p[P_CLAMP + 1], p[P_TRACKING + 1], over_y)
    dzi_p, dzd_p, cmd_p = pid_step(ep, rp, x[Z_I_PSI], x[Z_D_PSI], p[P_KP + 2], p[P_KI + 2],
                                   p[P_KD + 2], p[P_N + 2], p[P_B + 2], p[P_C + 2], lim_r,
                                   p[P_CLAMP + 2], p[P_TRACKING + 2], tau_r - x[TAU_F_R])

    # Propulsion low-pass (Section 4.1) on tau_cmd = R(psi)^T u; the yaw moment passes.
    w_f = p[P_LOWPASS]
    return (  # in the order of the layout's blocks: eta, nu, z_i, z_d, tau_f
        # Kinematics: [x', y'] = R(psi) [u, v]; psi' = r.
        x[U] * c - x[V] * s, x[U] * s + x[V] * c, x[R],
        du, dv, dr,
        dzi_x, dzi_y, dzi_p, dzd_x, dzd_y, dzd_p,
        w_f * ((cmd_x * c + cmd_y * s) - x[TAU_F_U]),
        w_f * ((cmd_y * c - cmd_x * s) - x[TAU_F_V]),
        w_f * (cmd_p - x[TAU_F_R]),
    )


def fossen_rates(nu_u, nu_v, r, ur, vr, uc, vc, tau_u, tau_v, tau_r, p, du, dv, dr):
    """``nu'`` of Fossen's general model where the scenario's vehicle has that form, else the
    paper's ``(du, dv, dr)`` as given (bit for bit).

    ``M nu' = tau - n`` with ``n = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + M_A S(r) nu_c``:
    ``C_RB(nu) nu = (-m r v - m x_g r^2, m r u - m y_g r^2, m x_g r u + m y_g r v)`` (the
    parametrisation independent of the linear velocity, Fossen 2021 ch. 6),
    ``C_A(nu_r) nu_r = (-b r, a r, b u_r - a v_r)`` with ``(a, b)`` the surge and sway rows of
    ``M_A nu_r`` (Fossen 2021, ch. 6, in the plane; ``r_r = r``, the current being
    irrotational), and ``M_A nu_r' = M_A nu' + M_A S(r) nu_c``: the current is constant in the
    earth frame over a step, so that ``nu_c' = -S(r) nu_c`` with
    ``S(r) nu_c = (-r v_c, r u_c, 0)``. Arguments: the body velocity ``nu`` [m/s, m/s, rad/s],
    ``nu_r`` and ``nu_c`` [m/s], the applied thrust [N, N, N m], the packed parameters and the
    paper's rates; arithmetic and ufuncs only, as :func:`closed_loop_rates`.
    """
    m, m_xg, m_yg = p[P_RIGID], p[P_RIGID + 1], p[P_RIGID + 2]
    a_uu, a_uv, a_ur = p[P_ADDED], p[P_ADDED + 1], p[P_ADDED + 2]
    a_vv, a_vr = p[P_ADDED + 3], p[P_ADDED + 4]
    alpha = a_uu * ur + a_uv * vr + a_ur * r
    beta = a_uv * ur + a_vv * vr + a_vr * r
    s_u, s_v = -r * vc, r * uc  # S(r) nu_c
    n_u = (p[P_D_LIN] * ur + p[P_CROSS] * vr + p[P_CROSS + 1] * r
           + p[P_D_QUAD] * np.abs(ur) * ur
           - m * r * nu_v - m_xg * r * r - beta * r + a_uu * s_u + a_uv * s_v)
    n_v = (p[P_CROSS + 2] * ur + p[P_D_LIN + 1] * vr + p[P_CROSS + 3] * r
           + p[P_D_QUAD + 1] * np.abs(vr) * vr
           + m * r * nu_u - m_yg * r * r + alpha * r + a_uv * s_u + a_vv * s_v)
    n_r = (p[P_CROSS + 4] * ur + p[P_CROSS + 5] * vr + p[P_D_LIN + 2] * r
           + p[P_D_QUAD + 2] * np.abs(r) * r
           + m_xg * r * nu_u + m_yg * r * nu_v + beta * ur - alpha * vr
           + a_ur * s_u + a_vr * s_v)
    f_u, f_v, f_r = tau_u - n_u, tau_v - n_v, tau_r - n_r
    inv = P_INV_MASS
    general = p[P_FOSSEN]
    return (select(general, p[inv] * f_u + p[inv + 1] * f_v + p[inv + 2] * f_r, du),
            select(general, p[inv + 3] * f_u + p[inv + 4] * f_v + p[inv + 5] * f_r, dv),
            select(general, p[inv + 6] * f_u + p[inv + 7] * f_v + p[inv + 8] * f_r, dr))


def thruster_command(i, tau_u, tau_v, tau_r, p):
    """``(K tau)_i``: thruster ``i``'s share of the demand ``tau`` [N, N, N m] before scaling
    [N] (zero for an unused slot of the layout)."""
    row = P_MIXING + 3 * i
    return p[row] * tau_u + p[row + 1] * tau_v + p[row + 2] * tau_r


def mixing_ratio(tau_u, tau_v, tau_r, p, slots=MAX_THRUSTERS):
    """The largest ratio of a mixed thrust ``(K tau)_i`` to its own limit on its side, forward
    or reverse [-] (1: at the limit; 0 for a zero demand), over the first ``slots`` thruster
    slots (those beyond the vehicle's thrusters are zero and change nothing). Arithmetic and
    ufuncs only, as :func:`closed_loop_rates`."""
    ratio = 0.0 * tau_u
    for i in range(slots):
        command = thruster_command(i, tau_u, tau_v, tau_r, p)
        ratio = larger(ratio, larger(command * p[P_INV_FORWARD + i],
                                     -command * p[P_INV_REVERSE + i]))
    return ratio


def allocated_force(tau_u, tau_v, tau_r, p, slots=MAX_THRUSTERS):
    """The force [N, N, N m] of ArduSub's mixing of the demand ``tau``: ``B u`` with
    ``u = K tau / s``, ``s = max(1, mixing_ratio)``, so that no thrust exceeds its forward or
    reverse limit (:meth:`bluerov_cli.allocation.ThrusterLayout.mix`, rule ``scale``). ``B K``
    is the identity (``K = F (B F)^-1``), so the force is ``tau / s``: the demand's direction
    kept, computed so (three divisions, not the thrusts' sum, which equals it to round-off).
    ``slots`` as for :func:`mixing_ratio`."""
    scale = larger(1.0, mixing_ratio(tau_u, tau_v, tau_r, p, slots))
    return tau_u / scale, tau_v / scale, tau_r / scale


def thruster_force(tau_f_u, tau_f_v, tau_f_r, p, clip_u, clip_v, clip_r, slots):
    """The applied thrust [N, N, N m]: :func:`allocated_force` (over ``slots`` thruster
    slots) of the low-passed ``tau_f`` where the scenario's vehicle has thrusters, else the
    clipped ``(clip_u, clip_v, clip_r)`` as given (bit for bit)."""
    force_u, force_v, force_r = allocated_force(tau_f_u, tau_f_v, tau_f_r, p, slots)
    flag = p[P_THRUSTERS]
    return (select(flag, force_u, clip_u), select(flag, force_v, clip_v),
            select(flag, force_r, clip_r))


def saturation_margins(tau_f_u, tau_f_v, tau_f_r, p, thrusters):
    """The switching functions of the thrust's kinks: ``|tau_f| - limit`` per axis [N, N, N m]
    for the per-axis clip; for a vehicle with thrusters, ``mixing_ratio - 1`` [-], zero where
    the mixing starts or stops scaling, and -1 twice (no other kink).

    Parameters are those of :func:`closed_loop_rates` (``thrusters`` likewise the slots
    used, a constant); arithmetic and ufuncs only. Returns a tuple of three.
    """
    margin_u = np.abs(tau_f_u) - p[P_LIMIT]
    margin_v = np.abs(tau_f_v) - p[P_LIMIT + 1]
    margin_r = np.abs(tau_f_r) - p[P_LIMIT + 2]
    if thrusters:
        flag = p[P_THRUSTERS]
        margin_u = select(flag, mixing_ratio(tau_f_u, tau_f_v, tau_f_r, p, thrusters) - 1.0,
                          margin_u)
        margin_v = select(flag, -1.0, margin_v)
        margin_r = select(flag, -1.0, margin_r)
    return margin_u, margin_v, margin_r


def thruster_thrusts(vehicle: Vehicle, tau_f) -> np.ndarray:
    """Each thruster's thrust [N] that the simulation applies for the low-passed thrust
    ``tau_f``: the mixing of :func:`allocated_force`, evaluated by the same functions.

    Parameters
    ----------
    vehicle : Vehicle
        A vehicle with thrusters.
    tau_f : numpy.ndarray, shape (3, m)
        Recorded ``tau_f`` [N, N, N m].

    Returns
    -------
    numpy.ndarray, shape (n_thrusters, m)
    """
    tau_u, tau_v, tau_r = np.asarray(tau_f, dtype=float)
    p = _thruster_column(vehicle)
    scale = larger(1.0, mixing_ratio(tau_u, tau_v, tau_r, p))
    return np.array([thruster_command(i, tau_u, tau_v, tau_r, p) / scale
                     for i in range(len(vehicle.thrusters.thrusters))])


def applied_thrust(vehicle: Vehicle, tau_f) -> np.ndarray:
    """The thrust the simulation applies for the low-passed thrust ``tau_f`` (3, m)
    [N, N, N m]: the per-axis clip of ``thrust_limits``, or for a vehicle with thrusters
    :func:`allocated_force`; shape (3, m)."""
    tau = np.asarray(tau_f, dtype=float)
    if vehicle.thrusters is None:
        limits = np.asarray(vehicle.thrust_limits, dtype=float)[:, None]
        return saturate(tau, limits)
    return np.array(allocated_force(*tau, _thruster_column(vehicle)))


def _thruster_column(vehicle: Vehicle) -> np.ndarray:
    """One packed parameter column with the thrusters' rows of ``vehicle`` and zeros elsewhere
    (for the functions of the mixing, which read only those)."""
    rows = {block.name: np.zeros(len(block.rows)) for block in PARAMETERS.blocks}
    rows.update(_thruster_terms(vehicle.thrusters))
    return PARAMETERS.pack({name: np.reshape(value, (-1, 1)) for name, value in rows.items()},
                           1)[:, 0]


def larger(first, second):
    """The larger of two values, NaN if either is NaN (NumPy's ``maximum``). The compiled engine
    replaces it with the same choice written as comparisons."""
    return np.maximum(first, second)


def select(flag, if_set, otherwise):
    """``if_set`` where ``flag`` is non-zero, else ``otherwise`` (elementwise; each value
    unchanged). The compiled engine replaces it with the same choice on numbers."""
    return np.where(flag != 0.0, if_set, otherwise)


def has_thrusters(p) -> bool:
    """Whether any scenario of the packed parameters ``p`` (N_PARAMETERS, n) has a vehicle with
    thrusters in the loop."""
    return bool(np.any(p[P_THRUSTERS]))


def thruster_slots(p) -> int:
    """The thruster slots the physics evaluates for the packed parameters ``p``
    (N_PARAMETERS, n): 0 if no scenario has thrusters, else the first of
    :data:`~bluerov_cli.layout.THRUSTER_SLOTS` that holds every scenario's thrusters.

    A constant of the compiled kernels (:func:`closed_loop_rates`' ``thrusters``): the slots
    past a vehicle's thrusters are zero and add nothing to the force, only to the work, so a
    batch of four-thruster vehicles evaluates four, not :data:`MAX_THRUSTERS`.
    """
    if not has_thrusters(p):
        return 0
    used = np.zeros(MAX_THRUSTERS, dtype=bool)
    for start, per_slot in ((P_MIXING, 3), (P_INV_FORWARD, 1), (P_INV_REVERSE, 1)):
        block = p[start:start + per_slot * MAX_THRUSTERS].reshape(MAX_THRUSTERS, per_slot, -1)
        used |= np.any(block != 0.0, axis=(1, 2))
    needed = int(np.flatnonzero(used)[-1]) + 1 if used.any() else 0
    return next(slots for slots in THRUSTER_SLOTS if slots >= needed)


def has_fossen_form(p) -> bool:
    """Whether any scenario of the packed parameters ``p`` (N_PARAMETERS, n) has a vehicle of
    Fossen's general form."""
    return bool(np.any(p[P_FOSSEN]))


def vector_field(x, u, p, out):
    """Write :func:`closed_loop_rates` of the batch rows ``x`` (N_STATES, n) into ``out`` (NumPy).

    Parameters are those of :func:`closed_loop_rates`, as arrays; ``out`` is shaped like ``x``.
    """
    rates = closed_loop_rates(x, u, p, has_fossen_form(p), thruster_slots(p))
    for row, rate in enumerate(rates):
        out[row] = rate


def saturate(value, limit):
    """``value`` clipped to ``[-limit, limit]`` (``limit`` positive); NaN stays NaN.

    The compiled engine replaces it with the same clip written as two comparisons, which
    vectorises into fewer instructions than NumPy's NaN-aware ``minimum`` and ``maximum``.
    """
    return np.minimum(np.maximum(value, -limit), limit)


def cos_sin(angle):
    """``(cos angle, sin angle)``, NumPy's [rad].

    The compiled engine replaces it with its own polynomial (:func:`bluerov_cli._kernels.cos_sin`,
    within 2 ulp of these), which, unlike a call to the C library, vectorises.
    """
    return np.cos(angle), np.sin(angle)


def wrap_angle(angle):
    """Wrap angles to (-pi, pi] [rad]: ``angle + 2 pi floor(1/2 - angle/(2 pi))``.

    The correction is applied only to angles outside (-pi, pi], so angles inside come back bit
    for bit unchanged (also those a rounding of the floor would push across -pi), and each
    element is wrapped on its own.
    """
    outside = (angle > math.pi) + (angle <= -math.pi)
    return angle + outside * (TWO_PI * np.floor(0.5 - angle * (1.0 / TWO_PI)))


@dataclass(frozen=True)
class BatchParameters:
    """Per-scenario constants of the closed loop, as arrays of shape (3, n) or (1, n).

    Parameters
    ----------
    inertia : numpy.ndarray, shape (3, n)
        ``m + m_A`` per axis [kg, kg, kg m^2].
    linear_damping, quadratic_damping : numpy.ndarray, shape (3, n)
        ``d_lin`` [N s/m ...] and ``d_quad`` [N s^2/m^2 ...].
    lowpass_rad_s : numpy.ndarray, shape (1, n)
        Propulsion filter corner ``w_f`` [rad/s].
    thrust_limits : numpy.ndarray, shape (3, n)
        Symmetric saturation [N, N, N m].
    kp, ki, kd, n : numpy.ndarray, shape (3, n)
        PID gains per axis (rows x, y, heading).
    setpoint : numpy.ndarray, shape (3, n)
        ``eta_d`` [m, m, rad].
    b, c : numpy.ndarray, shape (3, n)
        Set-point weights of the proportional and derivative terms [-] (1: the paper's PID).
    clamp : numpy.ndarray of bool, shape (3, n)
        Where true, clamp the integrator (conditional integration): hold it while the output
        is at the thrust limit and the integral term and the error have the same sign.
    back_calculation_gain : numpy.ndarray, shape (3, n)
        ``Kb`` [1/s] where the anti-windup is back-calculation, 0 elsewhere.
    fossen_form : numpy.ndarray, shape (1, n)
        1 where the vehicle has Fossen's general form, 0 for the paper's.
    inverse_mass_matrix : numpy.ndarray, shape (9, n)
        ``(M_RB + M_A)^-1``, row by row.
    rigid_body_coriolis : numpy.ndarray, shape (3, n)
        ``m, m x_g, m y_g`` [kg, kg m, kg m] of ``C_RB``; 0 without it.
    added_mass_coriolis : numpy.ndarray, shape (5, n)
        ``M_A``'s ``uu, uv, ur, vv, vr`` entries; 0 without added-mass Coriolis terms.
    cross_damping : numpy.ndarray, shape (6, n)
        Off-diagonal ``D_L``: ``uv, ur, vu, vr, ru, rv``.
    thrusters : numpy.ndarray, shape (1, n)
        1 where the vehicle has thrusters in the loop, 0 for the per-axis clip.
    mixing_matrix : numpy.ndarray, shape (3 MAX_THRUSTERS, n)
        ``K`` thruster by thruster (its rows), zero in unused slots.
    inverse_forward_limits, inverse_reverse_limits : numpy.ndarray, shape (MAX_THRUSTERS, n)
        ``1 / forward_limit``, ``1 / reverse_limit`` [1/N], zero in unused slots.
    """

    inertia: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    lowpass_rad_s: np.ndarray
    thrust_limits: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    n: np.ndarray
    setpoint: np.ndarray
    b: np.ndarray
    c: np.ndarray
    clamp: np.ndarray
    back_calculation_gain: np.ndarray
    fossen_form: np.ndarray
    inverse_mass_matrix: np.ndarray
    rigid_body_coriolis: np.ndarray
    added_mass_coriolis: np.ndarray
    cross_damping: np.ndarray
    thrusters: np.ndarray
    mixing_matrix: np.ndarray
    inverse_forward_limits: np.ndarray
    inverse_reverse_limits: np.ndarray

    @property
    def n_scenarios(self) -> int:
        return self.kp.shape[1]

    @property
    def inverse_inertia(self) -> np.ndarray:
        return 1.0 / self.inertia

    @property
    def tracking(self) -> np.ndarray:
        """Back-calculation rate of the integrator states, ``Kb/Ki`` [m/N, m/N, rad/(N m)]: the
        integral term ``Ki z_i`` then gets ``Kb (u_applied - u)``; 0 where ``Ki = 0`` (no
        integral term to correct)."""
        ki = self.ki
        return np.divide(self.back_calculation_gain, ki, out=np.zeros_like(ki), where=ki != 0)

    def subset(self, columns) -> BatchParameters:
        """The parameters of the scenarios ``columns`` only."""
        return BatchParameters(**{field.name: getattr(self, field.name)[:, columns]
                                  for field in fields(self)})

    def packed(self) -> np.ndarray:
        """All parameters as one C-contiguous float array of shape (N_PARAMETERS, n): each
        block of :data:`bluerov_cli.layout.PARAMETERS` holds the field (or property) of its
        name, booleans as 1 and 0."""
        return PARAMETERS.pack({block.name: getattr(self, block.name)
                                for block in PARAMETERS.blocks}, self.n_scenarios)


def vehicle_parameters(vehicles) -> dict:
    """The :class:`BatchParameters` fields that come from the vehicles, one column each.

    Parameters
    ----------
    vehicles : sequence of Vehicle

    Returns
    -------
    dict of str to numpy.ndarray
        ``inertia``, ``linear_damping``, ``quadratic_damping``, ``lowpass_rad_s``,
        ``thrust_limits`` (:attr:`Vehicle.axis_thrust_limits`), the terms of Fossen's general
        model (zero for a vehicle of the paper's form, which does not use them) and those of
        the thrusters (zero without them), each C-contiguous, shape (rows, n).
    """

    def column(values):
        # C-contiguous: ufuncs mixing memory orders are several times slower.
        return np.ascontiguousarray(np.array(values, dtype=float).T)

    unique = {id(v): v for v in vehicles}  # the terms once per vehicle, not per scenario
    terms = {key: _fossen_terms(v) for key, v in unique.items()}
    fossen = [terms[id(v)] for v in vehicles]
    thruster_terms = {key: _thruster_terms(v.thrusters) for key, v in unique.items()}
    limits = {key: v.axis_thrust_limits for key, v in unique.items()}
    return dict(
        inertia=column([v.inertia for v in vehicles]),
        linear_damping=column([v.linear_damping for v in vehicles]),
        quadratic_damping=column([v.quadratic_damping for v in vehicles]),
        lowpass_rad_s=column([[v.lowpass_rad_s] for v in vehicles]),
        thrust_limits=column([limits[id(v)] for v in vehicles]),
        **{name: column([rows[i] for rows in fossen]) for i, name in enumerate(
            ("fossen_form", "inverse_mass_matrix", "rigid_body_coriolis", "added_mass_coriolis",
             "cross_damping"))},
        **{name: column([thruster_terms[id(v)][name] for v in vehicles])
           for name in THRUSTER_BLOCKS},
    )


THRUSTER_BLOCKS = ("thrusters", "mixing_matrix", "inverse_forward_limits",
                   "inverse_reverse_limits")
"""The parameter blocks of the thrusters in the loop."""


def _thruster_terms(thrusters) -> dict:
    """The packed rows of :data:`THRUSTER_BLOCKS` for one vehicle's
    :class:`~bluerov_cli.allocation.ThrusterLayout` (zeros for None): the flag, ``K`` and ``B``
    thruster by thruster, the inverse limits; unused slots zero."""
    rows = {"thrusters": np.zeros(1), "mixing_matrix": np.zeros((MAX_THRUSTERS, 3)),
            "inverse_forward_limits": np.zeros(MAX_THRUSTERS),
            "inverse_reverse_limits": np.zeros(MAX_THRUSTERS)}
    if thrusters is not None:
        n = len(thrusters.thrusters)
        rows["thrusters"][0] = 1.0
        rows["mixing_matrix"][:n] = thrusters.mixing_matrix
        rows["inverse_forward_limits"][:n] = 1.0 / thrusters.upper
        rows["inverse_reverse_limits"][:n] = -1.0 / thrusters.lower
    return {name: value.ravel() for name, value in rows.items()}


def _fossen_terms(vehicle: Vehicle):
    """The packed rows of Fossen's general model for one vehicle (zeros for the paper's form):
    the flag (1), ``M^-1`` (9), ``C_RB``'s ``m, m x_g, m y_g`` (3), ``M_A``'s
    ``uu, uv, ur, vv, vr`` (5), the off-diagonal ``D_L`` (6)."""
    if not vehicle.fossen_form:
        return np.zeros(1), np.zeros(9), np.zeros(3), np.zeros(5), np.zeros(6)
    m, (x_g, y_g) = vehicle.mass_kg, vehicle.center_of_gravity_m
    rigid = np.array([m, m * x_g, m * y_g]) if vehicle.rigid_body_coriolis else np.zeros(3)
    added = vehicle.added_mass_matrix
    added = (added[[0, 0, 0, 1, 1], [0, 1, 2, 1, 2]] if vehicle.added_mass_coriolis
             else np.zeros(5))
    cross = np.asarray(vehicle.cross_damping, dtype=float)[[0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]]
    return np.ones(1), np.linalg.inv(vehicle.mass_matrix).ravel(), rigid, added, cross


class StepInputs:
    """Exogenous inputs held over one integration step, packed in one (N_INPUTS, n) array
    (layout :data:`bluerov_cli.layout.INPUTS`).

    Parameters
    ----------
    current_x, current_y : numpy.ndarray, shape (n,)
        Earth-frame current velocity ``U_c cos beta_c``, ``U_c sin beta_c`` [m/s].
    noise : numpy.ndarray, shape (3, n)
        Measurement noise added to ``eta`` [m, m, rad].
    """

    def __init__(self, current_x, current_y, noise):
        current = np.vstack([np.atleast_2d(current_x), np.atleast_2d(current_y)])
        self.packed = INPUTS.pack({"current": current, "noise": np.atleast_2d(noise)},
                                  current.shape[1])

    @classmethod
    def from_packed(cls, packed: np.ndarray) -> StepInputs:
        """Wrap an existing (N_INPUTS, n) array without copying it."""
        inputs = cls.__new__(cls)
        inputs.packed = packed
        return inputs

    @property
    def current_x(self) -> np.ndarray:
        return self.packed[I_CURRENT_X]

    @property
    def current_y(self) -> np.ndarray:
        return self.packed[I_CURRENT_Y]

    @property
    def noise(self) -> np.ndarray:
        return self.packed[INPUTS["noise"]]

    def subset(self, columns) -> StepInputs:
        """The inputs of the scenarios ``columns`` only."""
        return StepInputs.from_packed(np.ascontiguousarray(self.packed[:, columns]))
