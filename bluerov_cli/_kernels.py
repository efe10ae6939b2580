"""The compiled engine: :func:`bluerov_cli.dynamics.vector_field` compiled by numba.

Imported only when numba is installed and the ``numba`` engine is in use. It compiles the one
copy of the physics in :mod:`bluerov_cli.dynamics` (not a second one): its helpers are
registered as jit-able, the field is compiled inline, and the batch kernels loop over the
scenarios. Compiled code is cached on disk by numba, so only the first run pays for compiling.
"""

import numpy as np
from numba import njit
from numba.extending import register_jitable

from bluerov_cli import dynamics, environment, pid
from bluerov_cli.dynamics import N_INPUTS, N_STATES, TAU_F

register_jitable(pid.pid_step)
register_jitable(dynamics.wrap_angle)
column = njit(cache=True, inline="always")(dynamics.vector_field)

TAU_F0 = TAU_F.start
current_velocity = njit(cache=True)(environment.current_velocity)


@njit(cache=True)
def batch_field(x, u, p_t, out):
    """``vector_field`` of every column of ``x`` (15, n); ``p_t`` is the packed parameters
    transposed to (n, 31)."""
    xl = np.empty(N_STATES)
    ul = np.empty(N_INPUTS)
    dl = np.empty(N_STATES)
    for k in range(x.shape[1]):
        for i in range(N_STATES):
            xl[i] = x[i, k]
        for i in range(N_INPUTS):
            ul[i] = u[i, k]
        column(xl, ul, p_t[k], dl)
        for i in range(N_STATES):
            out[i, k] = dl[i]


@njit(cache=True, inline="always")
def _step_column(x, u, k, p, h, out, xl, ul, stage, k1, k2, k3, k4):
    """One classical RK4 step of column ``k`` of ``x`` into column ``k`` of ``out``.

    The operations and their order are those of :func:`bluerov_cli.integrate.rk4`'s NumPy step.
    """
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(N_STATES):
        xl[i] = x[i, k]
    for i in range(N_INPUTS):
        ul[i] = u[i, k]
    column(xl, ul, p, k1)
    for i in range(N_STATES):
        stage[i] = k1[i] * half + xl[i]
    column(stage, ul, p, k2)
    for i in range(N_STATES):
        stage[i] = k2[i] * half + xl[i]
    column(stage, ul, p, k3)
    for i in range(N_STATES):
        stage[i] = k3[i] * h + xl[i]
    column(stage, ul, p, k4)
    for i in range(N_STATES):
        out[i, k] = xl[i] + ((k1[i] + k4[i]) + (k2[i] + k3[i]) * 2.0) * sixth


@njit(cache=True)
def rk4_step(x, u, p_t, h, out):
    """One classical RK4 step of every column of ``x`` into ``out``."""
    xl, ul, stage = np.empty(N_STATES), np.empty(N_INPUTS), np.empty(N_STATES)
    k1, k2, k3, k4 = (np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES),
                      np.empty(N_STATES))
    for k in range(x.shape[1]):
        _step_column(x, u, k, p_t[k], h, out, xl, ul, stage, k1, k2, k3, k4)


@njit(cache=True)
def rk4_steps(x, u_steps, p_t, h, side, check_side, limits, work):
    """Up to ``len(u_steps)`` RK4 steps of every column, in place on ``x``.

    Step ``j`` holds the inputs ``u_steps[j]`` (5, n). With ``check_side``, the run stops
    before the first step in which any column's thrust crosses its saturation limit ``limits``
    (3, n): ``side`` (3, n) holds ``|tau_f| - limit > 0`` before the run, the switching
    functions of :meth:`bluerov_cli.dynamics.ClosedLoop.saturation_margin`, so that the caller
    can take that step split at the kink. ``work`` is a scratch array like ``x``.

    Returns
    -------
    int
        Steps taken; ``x`` holds the state after them.
    """
    xl, ul, stage = np.empty(N_STATES), np.empty(N_INPUTS), np.empty(N_STATES)
    k1, k2, k3, k4 = (np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES),
                      np.empty(N_STATES))
    current, following = x, work
    taken = 0
    for j in range(u_steps.shape[0]):
        u = u_steps[j]
        for k in range(x.shape[1]):
            _step_column(current, u, k, p_t[k], h, following, xl, ul, stage, k1, k2, k3, k4)
        if check_side:  # row by row, in a loop the compiler vectorises
            changed = 0
            for i in range(3):
                thrust, limit, before = following[TAU_F0 + i], limits[i], side[i]
                for k in range(x.shape[1]):
                    changed += (abs(thrust[k]) - limit[k] > 0.0) != before[k]
            if changed:
                break
        current, following = following, current
        taken += 1
    if taken % 2 == 1:  # the state is in the scratch array
        x[:, :] = current
    return taken
