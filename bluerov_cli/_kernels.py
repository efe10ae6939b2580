"""The compiled engine: the physics of :mod:`bluerov_cli.dynamics` compiled by numba.

Imported only when numba is installed and the ``numba`` engine is in use. It compiles the one
copy of the physics, :func:`bluerov_cli.dynamics.closed_loop_rates` (not a second one), for the
numbers of one scenario, and the kernels below loop over the scenarios with it. LLVM vectorises
those loops, four scenarios per AVX2 instruction, because

* the rates keep a scenario's numbers in registers (tuples, no arrays of their own);
* cos and sin are a polynomial (:func:`cos_sin`) instead of calls into the C library;
* the kernels are compiled with their array arguments declared not to overlap
  (:class:`NoAliasCompiler`), which their callers guarantee.

The vector lanes and the scalar remainder of a loop perform the same IEEE operations (no
fast-math, so no fused multiply-adds), so a scenario gives the same bits wherever it falls in a
batch. Compiled code is cached on disk by numba, so only the first run pays for compiling.
"""

import math

import numpy as np
from numba import njit
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import NopythonTypeInference
from numba.extending import overload, register_jitable

from bluerov_cli import dynamics, environment, pid
from bluerov_cli.dynamics import TAU_F

TAU_F0 = TAU_F.start


@register_pass(mutates_CFG=False, analysis_only=True)
class _ArgumentsDoNotAlias(FunctionPass):
    """Declare the array arguments of the kernel being compiled not to overlap (LLVM
    ``noalias``): without it, LLVM would need a run-time overlap check for every pair of state
    rows, more than it allows, and would leave the loop over scenarios scalar."""

    _name = "bluerov_arguments_do_not_alias"

    def __init__(self):
        FunctionPass.__init__(self)

    def run_pass(self, state):
        state.flags.noalias = True
        return False


class NoAliasCompiler(CompilerBase):
    """numba's nopython pipeline, with the kernel's array arguments declared not to overlap.

    A kernel compiled with it must never be given two arrays that share memory.
    """

    def define_pipelines(self):
        pipeline = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pipeline.add_pass_after(_ArgumentsDoNotAlias, NopythonTypeInference)
        pipeline.finalize()
        return [pipeline]


# pi/2 in three parts of 33, 33 and 53 bits (fdlibm e_rem_pio2.c: pio2_1, pio2_2, pio2_3): for
# |n| < 2^20 the products n * part are exact, so the reduction loses nothing to rounding.
PIO2_1 = 1.57079632673412561417e+00
PIO2_2 = 6.07710050630396597660e-11
PIO2_3 = 2.02226624871116645580e-21
# Minimax polynomials of sin and cos on [-pi/4, pi/4] (fdlibm k_sin.c and k_cos.c).
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@register_jitable(inline="always")
def cos_sin(angle):
    """``(cos angle, sin angle)`` of a number, within 2 ulp of the C library for
    ``|angle| < 1.6e6`` rad (``2^20 pi/2``), NaN for infinite or NaN angles.

    Arithmetic and comparisons only, so that a loop over scenarios that calls it vectorises:
    the angle is reduced by the nearest multiple ``n`` of pi/2 (Cody-Waite, three parts), the
    polynomials are evaluated on the remainder, and the quadrant ``n mod 4`` picks their signs.
    """
    n = np.rint(angle * (2.0 / math.pi))
    r = ((angle - n * PIO2_1) - n * PIO2_2) - n * PIO2_3
    z = r * r
    sin_r = r + (z * r) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    half_z = 0.5 * z
    w = 1.0 - half_z
    cos_r = w + (((1.0 - w) - half_z)
                 + z * (z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))))
    quadrant = n - 4.0 * np.floor(n * 0.25)  # exact: 0, 1, 2 or 3
    if quadrant == 0.0:
        return cos_r, sin_r
    if quadrant == 1.0:
        return -sin_r, cos_r
    if quadrant == 2.0:
        return -cos_r, -sin_r
    return sin_r, -cos_r


@overload(dynamics.cos_sin)
def _cos_sin(angle):
    def polynomial(angle):
        return cos_sin(angle)

    return polynomial


@overload(dynamics.saturate)
def _saturate(value, limit):
    def clip(value, limit):
        # NaN fails both comparisons and comes back, as from NumPy's minimum and maximum.
        if value > limit:
            return limit
        if value < -limit:
            return -limit
        return value

    return clip


register_jitable(pid.pid_step)
register_jitable(dynamics.wrap_angle)
rates = njit(forceinline=True)(dynamics.closed_loop_rates)
current_step = njit(forceinline=True)(environment.current_step)


@njit(cache=True, pipeline_class=NoAliasCompiler)
def scale_draws(draws, scale, out):
    """``out[j, w, k] = draws[k, j, w] scale[w, k]``, as
    :func:`bluerov_cli.environment.scale_draws`, eight columns at a time so that each cache line
    of ``out`` is written whole."""
    n, b, width = draws.shape
    for first in range(0, n, 8):
        last = min(first + 8, n)
        for j in range(b):
            for w in range(width):
                for k in range(first, last):
                    out[j, w, k] = draws[k, j, w] * scale[w, k]


@njit(cache=True, pipeline_class=NoAliasCompiler)
def current_velocity(speed_deviation, heading_deviation, a, innovation, mean, packed):
    """:func:`bluerov_cli.environment.current_velocity`, scenario by scenario within each step
    (a loop that vectorises); no two of the arrays may share memory."""
    cx, cy = dynamics.I_CURRENT_X, dynamics.I_CURRENT_Y
    for j in range(innovation.shape[0]):
        for k in range(a.shape[0]):
            (speed_deviation[k], heading_deviation[k], packed[j, cx, k],
             packed[j, cy, k]) = current_step(speed_deviation[k], heading_deviation[k], a[k],
                                              innovation[j, 0, k], innovation[j, 1, k],
                                              mean[0, k], mean[1, k])


@njit(forceinline=True)
def _state(a, k):
    """Column ``k`` of a (15, n) state array, as a tuple."""
    return (a[0, k], a[1, k], a[2, k], a[3, k], a[4, k], a[5, k], a[6, k], a[7, k], a[8, k],
            a[9, k], a[10, k], a[11, k], a[12, k], a[13, k], a[14, k])


@njit(forceinline=True)
def _inputs(a, k):
    """Column ``k`` of a (5, n) packed-inputs array, as a tuple."""
    return (a[0, k], a[1, k], a[2, k], a[3, k], a[4, k])


@njit(forceinline=True)
def _parameters(a, k):
    """Column ``k`` of a (31, n) packed-parameters array, as a tuple."""
    return (a[0, k], a[1, k], a[2, k], a[3, k], a[4, k], a[5, k], a[6, k], a[7, k], a[8, k],
            a[9, k], a[10, k], a[11, k], a[12, k], a[13, k], a[14, k], a[15, k], a[16, k],
            a[17, k], a[18, k], a[19, k], a[20, k], a[21, k], a[22, k], a[23, k], a[24, k],
            a[25, k], a[26, k], a[27, k], a[28, k], a[29, k], a[30, k])


@njit(forceinline=True)
def _store(out, k, v):
    """Write the 15 numbers ``v`` into column ``k`` of ``out``."""
    out[0, k], out[1, k], out[2, k], out[3, k], out[4, k] = v[0], v[1], v[2], v[3], v[4]
    out[5, k], out[6, k], out[7, k], out[8, k], out[9, k] = v[5], v[6], v[7], v[8], v[9]
    out[10, k], out[11, k], out[12, k], out[13, k], out[14, k] = v[10], v[11], v[12], v[13], v[14]


@njit(forceinline=True)
def _stage(x, rate, h):
    """``rate h + x`` of 15 numbers: the state at an inner stage of RK4."""
    return (rate[0] * h + x[0], rate[1] * h + x[1], rate[2] * h + x[2], rate[3] * h + x[3],
            rate[4] * h + x[4], rate[5] * h + x[5], rate[6] * h + x[6], rate[7] * h + x[7],
            rate[8] * h + x[8], rate[9] * h + x[9], rate[10] * h + x[10],
            rate[11] * h + x[11], rate[12] * h + x[12], rate[13] * h + x[13],
            rate[14] * h + x[14])


@njit(forceinline=True)
def _rk4_column(x, u, p, h):
    """One classical RK4 step of one scenario's state ``x`` (15 numbers).

    The operations and their order are those of :func:`bluerov_cli.integrate.rk4`'s NumPy
    step: ``x + ((k1 + k4) + (k2 + k3) 2) h/6``.
    """
    sixth = h / 6.0
    k1 = rates(x, u, p)
    k2 = rates(_stage(x, k1, 0.5 * h), u, p)
    k3 = rates(_stage(x, k2, 0.5 * h), u, p)
    k4 = rates(_stage(x, k3, h), u, p)
    k2 = _sum(k2, k3, 2.0)  # (k2 + k3) 2
    k1 = _sum(k1, k4, 1.0)  # k1 + k4
    return _stage(x, _sum(k1, k2, 1.0), sixth)


@njit(forceinline=True)
def _sum(a, b, factor):
    """``(a + b) factor`` of 15 numbers (``factor`` 1 or 2: exact)."""
    return ((a[0] + b[0]) * factor, (a[1] + b[1]) * factor, (a[2] + b[2]) * factor,
            (a[3] + b[3]) * factor, (a[4] + b[4]) * factor, (a[5] + b[5]) * factor,
            (a[6] + b[6]) * factor, (a[7] + b[7]) * factor, (a[8] + b[8]) * factor,
            (a[9] + b[9]) * factor, (a[10] + b[10]) * factor, (a[11] + b[11]) * factor,
            (a[12] + b[12]) * factor, (a[13] + b[13]) * factor, (a[14] + b[14]) * factor)


@njit(cache=True, pipeline_class=NoAliasCompiler)
def batch_field(x, u, p, out):
    """``closed_loop_rates`` of every column of ``x`` (15, n) into ``out``, with the inputs ``u``
    (5, n) and the packed parameters ``p`` (31, n); no two of them may share memory."""
    for k in range(x.shape[1]):
        _store(out, k, rates(_state(x, k), _inputs(u, k), _parameters(p, k)))


@njit(cache=True, pipeline_class=NoAliasCompiler)
def rk4_step(x, u, p, h, out):
    """One classical RK4 step of every column of ``x`` into ``out``; no two of the arrays may
    share memory."""
    for k in range(x.shape[1]):
        _store(out, k, _rk4_column(_state(x, k), _inputs(u, k), _parameters(p, k), h))


@njit(cache=True)
def rk4_steps(x, u_steps, p, h, side, check_side, limits, work):
    """Up to ``len(u_steps)`` RK4 steps of every column, in place on ``x``.

    Step ``j`` holds the inputs ``u_steps[j]`` (5, n). With ``check_side``, the run stops
    before the first step in which any column's thrust crosses its saturation limit ``limits``
    (3, n): ``side`` (3, n) holds ``|tau_f| - limit > 0`` before the run, the switching
    functions of :meth:`bluerov_cli.dynamics.ClosedLoop.saturation_margin`, so that the caller
    can take that step split at the kink. ``work`` is a scratch array like ``x``; no two of
    ``x``, ``u_steps``, ``p`` and ``work`` may share memory.

    Returns
    -------
    int
        Steps taken; ``x`` holds the state after them.
    """
    current, following = x, work
    taken = 0
    for j in range(u_steps.shape[0]):
        rk4_step(current, u_steps[j], p, h, following)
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
