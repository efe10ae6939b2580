"""The compiled engine: :func:`bluerov_cli.dynamics.vector_field` compiled by numba.

Imported only when numba is installed and the ``numba`` engine is in use. It compiles the one
copy of the physics in :mod:`bluerov_cli.dynamics` (not a second one): its helpers are
registered as jit-able, the field is compiled inline, and two batch kernels loop over the
scenarios. Compiled code is cached on disk by numba, so only the first run pays for compiling.
"""

import numpy as np
from numba import njit
from numba.extending import register_jitable

from bluerov_cli import dynamics, pid
from bluerov_cli.dynamics import N_INPUTS, N_STATES

register_jitable(pid.pid_step)
register_jitable(dynamics.wrap_angle)
column = njit(cache=True, inline="always")(dynamics.vector_field)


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


@njit(cache=True)
def rk4_step(x, u, p_t, h, out):
    """One classical RK4 step of every column, its stages kept in local arrays.

    The operations and their order are those of :func:`bluerov_cli.integrate.rk4`'s NumPy step.
    """
    xl = np.empty(N_STATES)
    ul = np.empty(N_INPUTS)
    stage = np.empty(N_STATES)
    k1 = np.empty(N_STATES)
    k2 = np.empty(N_STATES)
    k3 = np.empty(N_STATES)
    k4 = np.empty(N_STATES)
    half = 0.5 * h
    sixth = h / 6.0
    for k in range(x.shape[1]):
        for i in range(N_STATES):
            xl[i] = x[i, k]
        for i in range(N_INPUTS):
            ul[i] = u[i, k]
        p = p_t[k]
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
