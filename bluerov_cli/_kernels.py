"""The compiled engine: the physics of :mod:`bluerov_cli.dynamics` compiled by numba.

Imported only when numba is installed and the ``numba`` engine is in use. It compiles the one
copy of the physics, :func:`bluerov_cli.dynamics.closed_loop_rates` (not a second one), for the
numbers of one scenario, and the kernels below loop over the scenarios with it. LLVM vectorises
those loops (eight scenarios at a time on AVX2 and AVX-512, :data:`VECTOR_LANES`; the normals
sixteen on AVX-512), because

* the rates keep a scenario's numbers in registers (tuples, no arrays of their own);
* cos and sin are a polynomial (:func:`cos_sin`) instead of calls into the C library;
* the kernels are compiled with their array arguments declared not to overlap
  (:class:`NoAliasCompiler`), which their callers guarantee;
* they are compiled with the vectoriser told how many lanes to use (:class:`KernelCompiler`).

The vector lanes and the scalar remainder of a loop perform the same IEEE operations (no
fast-math, so no fused multiply-adds), so a scenario gives the same bits wherever it falls in a
batch. Compiled code is cached on disk by numba, so only the first run pays for compiling.
"""

import hashlib
import math
import os
import re
import sys
import tempfile
from contextlib import contextmanager
from functools import partial
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.core.caching import FunctionCache
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.dispatcher import Dispatcher
from numba.core.runtime import rtsys
from numba.core.typed_passes import NopythonTypeInference
from numba.extending import overload, register_jitable

from bluerov_cli import dynamics, environment, integrate, layout, normals, pid
from bluerov_cli.layout import I_CURRENT_X, I_CURRENT_Y, N_INPUTS, N_PARAMETERS, N_STATES, TAU_F

TAU_F0, N_THRUSTS = TAU_F.start, TAU_F.stop - TAU_F.start

def _vector_lanes_of_host() -> int:
    """8 on a processor with AVX2, else 0 (LLVM's own choice): see :data:`VECTOR_LANES`."""
    return 8 if llvm.get_host_cpu_features().get("avx2", False) else 0


VECTOR_LANES = _vector_lanes_of_host()
"""Scenarios the kernels' loops take at a time (0: as many as LLVM chooses). On AVX2, LLVM's
cost model picks 4 float64 lanes (one register) and no interleaving for loop bodies as long as
these; with 8 (two registers a value) two groups of four scenarios are in flight at once, so
each one's chains of dependent divisions, square roots and products wait less. On a processor
with AVX-512, where LLVM's own choice keeps to 256-bit registers, the 8 lanes are one 512-bit
register (``zmm`` in the kernels' machine code): measured there (README "Engine"), the engine
10-20 % cheaper per scenario-step, its normals 25 % (the normals take 16,
:data:`bluerov_cli._normals_kernels.NORMALS_LANES`). Elsewhere (not measured: 8 float64 are
four registers of 128-bit vector units) LLVM chooses. The width
changes no number: lanes and scalar remainder perform the same IEEE operations, and the
kernels are compiled with floating-point reductions kept in order (:func:`_vector_lanes`)."""

# numba's disk cache notices edits to this file only, not to what a kernel compiles from other
# files (its documented limitation): each cached kernel that compiles the layout or the physics
# is a closure over a digest of their sources, and a closure's values are part of its cache key,
# so an edit there compiles the kernels afresh rather than loading stale ones; the digest also
# holds the vectoriser's lanes, which depend on the processor, not on a file.
SOURCES_DIGEST = hashlib.sha256(b"".join(
    Path(module.__file__).read_bytes()
    for module in (layout, dynamics, pid, environment, normals, integrate))
    + f"lanes {VECTOR_LANES}".encode()).hexdigest()


def _keyed_by_sources(build):
    """The kernel that ``build(sources)`` defines and compiles with ``cache=True``, a closure over
    ``sources`` = :data:`SOURCES_DIGEST` (unused by its code, a key of its cache)."""
    return build(SOURCES_DIGEST)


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


_LANES_DEPTH = [0]  # compilations under way with the lanes set: a kernel compiles its callees

_VECTORISER_REMARK = re.compile(rb"^remark: [^\n]*loop not vectori[sz]ed[^\n]*(?:\n|$)",
                                re.MULTILINE)


@contextmanager
def _vector_lanes(lanes: int):
    """LLVM's loop vectoriser set to ``lanes`` (its ``-force-vector-width``) while the kernels
    compile, nested compilations included (their callees, numba's own helpers compiled on the
    way), and back to LLVM's own choice (0) after them; ``lanes`` 0 changes nothing.

    A forced width also lets the vectoriser reorder floating-point sums (LLVM's
    ``-hints-allow-reordering``, on by default): that is turned off meanwhile, so that a
    reduction keeps its order and its bits. And with the width forced LLVM writes a remark to
    the standard error for every loop it cannot vectorise (the steps' loops, the
    bookkeeping's), whatever the remark options say: those lines are dropped
    (:func:`_without_vectoriser_remarks`).
    """
    if lanes == 0:
        yield
        return
    if _LANES_DEPTH[0] > 0:
        _LANES_DEPTH[0] += 1
        try:
            yield
        finally:
            _LANES_DEPTH[0] -= 1
        return
    with _without_vectoriser_remarks():
        llvm.set_option("", f"--force-vector-width={lanes}")
        llvm.set_option("", "--hints-allow-reordering=false")
        _LANES_DEPTH[0] = 1
        try:
            yield
        finally:
            _LANES_DEPTH[0] = 0
            llvm.set_option("", "--force-vector-width=0")
            llvm.set_option("", "--hints-allow-reordering=true")


@contextmanager
def _without_vectoriser_remarks():
    """The standard error (file descriptor 2, where LLVM writes) held in a file meanwhile, then
    passed on without LLVM's remarks that a loop was not vectorised. What others write to it
    meanwhile (another thread, a warning) comes out when the compilation ends, and is lost if
    the process dies in it."""
    try:
        saved = os.dup(2)
    except OSError:  # no standard error to hold
        yield
        return
    with tempfile.TemporaryFile() as held:
        sys.stderr.flush()
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            text = memoryview(_VECTORISER_REMARK.sub(b"", held.read()))
            while text:
                text = text[os.write(2, text):]


class KernelCompiler(CompilerBase):
    """numba's nopython pipeline, with the loops vectorised :attr:`lanes` lanes wide
    (:func:`_vector_lanes`; numba compiles under its global lock, so the setting reaches only
    this compilation and those nested in it)."""

    lanes = VECTOR_LANES
    """Scenarios a loop takes at a time (0: LLVM's choice); a subclass may set its own, which
    the functions compiled inside its compilation (a kernel's callees) take too."""

    def define_pipelines(self):
        pipeline = DefaultPassBuilder.define_nopython_pipeline(self.state)
        self._add_passes(pipeline)
        pipeline.finalize()
        return [pipeline]

    def _add_passes(self, pipeline):
        """Passes of a kind of kernel added to the pipeline (none here)."""

    def _compile_core(self):
        with _vector_lanes(self.lanes):
            return super()._compile_core()


inlined = partial(njit, forceinline=True, pipeline_class=KernelCompiler)
"""``njit`` of a function the kernels call and LLVM inlines in them (``@inlined``,
``@inlined(error_model=...)``, ``inlined(function)``)."""


class NoAliasCompiler(KernelCompiler):
    """:class:`KernelCompiler`, with the kernel's array arguments declared not to overlap.

    A kernel compiled with it must never be given two arrays that share memory.
    """

    def _add_passes(self, pipeline):
        pipeline.add_pass_after(_ArgumentsDoNotAlias, NopythonTypeInference)


class _KernelCache(FunctionCache):
    """numba's disk cache of a kernel, loading a compiled kernel without first loading every
    implementation numba can compile.

    numba refreshes its compiler's registries before it loads a cached function: at a process's
    first load about 0.2 s, half of it importing ``scipy.linalg`` for a BLAS check, a fifth of a
    ``bluerov run``. Running compiled code needs none of them but numba's reference-counting
    runtime, initialised here; a compilation refreshes them itself (``CompilerBase``), so a
    kernel compiled later in the process (a new signature, a cache miss) finds them loaded.
    """

    def load_overload(self, sig, target_context):
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)


def cached_kernel(pipeline_class=KernelCompiler, **options):
    """``njit(cache=True, pipeline_class=pipeline_class, **options)``, its cache a
    :class:`_KernelCache`: the decorator of every kernel the engine calls from Python."""
    def compile_kernel(function):
        kernel = njit(pipeline_class=pipeline_class, **options)(function)
        if isinstance(kernel, Dispatcher):  # not the function itself (NUMBA_DISABLE_JIT)
            kernel._cache = _KernelCache(kernel.py_func)  # what cache=True would set
        return kernel

    return compile_kernel


# pi/2 in three parts of 33, 33 and 53 bits (fdlibm e_rem_pio2.c: pio2_1, pio2_2, pio2_3): for
# |n| < 2^20 the products n * part are exact, so the reduction loses nothing to rounding.
PIO2_1 = 1.57079632673412561417e+00
PIO2_2 = 6.07710050630396597660e-11
PIO2_3 = 2.02226624871116645580e-21

register_jitable(inline="always")(normals.reduced_cos_sin)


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
    cos_r, sin_r = normals.reduced_cos_sin(r)  # fdlibm's polynomials, as the normals use them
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


@overload(dynamics.larger)
def _larger(first, second):
    def choose(first, second):
        # NaN in either comes back, as from NumPy's maximum.
        if first > second or first != first:
            return first
        return second

    return choose


@overload(dynamics.select)
def _select(flag, if_set, otherwise):
    def choose(flag, if_set, otherwise):
        return if_set if flag != 0.0 else otherwise

    return choose


register_jitable(pid.pid_step)
register_jitable(dynamics.wrap_angle)
register_jitable(dynamics.fossen_rates)
for _function in (dynamics.thruster_command, dynamics.mixing_ratio, dynamics.allocated_force,
                  dynamics.thruster_force):
    register_jitable(inline="always")(_function)
rates = inlined(dynamics.closed_loop_rates)
margins = inlined(dynamics.saturation_margins)
current_step = inlined(environment.current_step)


@_keyed_by_sources
def current_velocity(sources):
    @cached_kernel(NoAliasCompiler)
    def current_velocity(speed_deviation, heading_deviation, a, innovation, mean, packed):
        """:func:`bluerov_cli.environment.current_velocity`, scenario by scenario within each
        step (a loop that vectorises); no two of the arrays may share memory."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        cx, cy = I_CURRENT_X, I_CURRENT_Y
        for j in range(innovation.shape[0]):
            for k in range(a.shape[0]):
                (speed_deviation[k], heading_deviation[k], packed[j, cx, k],
                 packed[j, cy, k]) = current_step(speed_deviation[k], heading_deviation[k], a[k],
                                                  innovation[j, 0, k], innovation[j, 1, k],
                                                  mean[0, k], mean[1, k])

    return current_velocity


@_keyed_by_sources
def scale_shared_normals(sources):
    @cached_kernel(NoAliasCompiler)
    def scale_shared_normals(source, stream_of, scale, out, first_row, add_zero):
        """:func:`bluerov_cli.environment.scale_shared_normals`, column by column within each
        row (a loop that vectorises); no two of the arrays may share memory."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        for j in range(out.shape[0]):
            for i in range(scale.shape[0]):
                row = first_row + i
                if add_zero:
                    for k in range(out.shape[2]):
                        out[j, row, k] = source[j, row, stream_of[k]] * scale[i, k] + 0.0
                else:
                    for k in range(out.shape[2]):
                        out[j, row, k] = source[j, row, stream_of[k]] * scale[i, k]

    return scale_shared_normals


def _unrolled(source: str):
    """The function defined by ``source``, compiled to be inlined: numba keeps the tuples a
    scenario's numbers travel in, row by row, in registers, where a loop over rows would not."""
    namespace = {}
    exec(source, namespace)  # the source is built below from the layout, never from input
    (function,) = (value for name, value in namespace.items() if name != "__builtins__")
    return inlined(function)


def _tuple(size: int, item: str) -> str:
    """``(item(0), item(1), ...)`` of ``size`` items, as source text."""
    return "(" + "".join(item.format(i=i) + ", " for i in range(size)) + ")"


# The unrolled tuples of the kernels, one item per row of the layout (bluerov_cli.layout).
_state = _unrolled(f"def _state(a, k):\n    return {_tuple(N_STATES, 'a[{i}, k]')}\n")
_state.__doc__ = "Column ``k`` of a (N_STATES, n) state array, as a tuple."
_inputs = _unrolled(f"def _inputs(a, k):\n    return {_tuple(N_INPUTS, 'a[{i}, k]')}\n")
_inputs.__doc__ = "Column ``k`` of a (N_INPUTS, n) packed-inputs array, as a tuple."
_parameters = _unrolled(
    f"def _parameters(a, k):\n    return {_tuple(N_PARAMETERS, 'a[{i}, k]')}\n")
_parameters.__doc__ = "Column ``k`` of a (N_PARAMETERS, n) packed-parameters array, as a tuple."
_store = _unrolled("def _store(out, k, v):\n"
                   + "".join(f"    out[{i}, k] = v[{i}]\n" for i in range(N_STATES)))
_store.__doc__ = "Write the N_STATES numbers ``v`` into column ``k`` of ``out``."
_stage = _unrolled(
    f"def _stage(x, rate, h):\n    return {_tuple(N_STATES, 'rate[{i}] * h + x[{i}]')}\n")
_stage.__doc__ = "``rate h + x`` of N_STATES numbers: the state at an inner stage of RK4."
_sum = _unrolled(
    f"def _sum(a, b, factor):\n    return {_tuple(N_STATES, '(a[{i}] + b[{i}]) * factor')}\n")
_sum.__doc__ = "``(a + b) factor`` of N_STATES numbers (``factor`` 1 or 2: exact)."


@inlined
def _rk4_column(x, u, p, h, fossen, thrusters):
    """One classical RK4 step of one scenario's state ``x`` (N_STATES numbers).

    The operations and their order are those of :func:`bluerov_cli.integrate.rk4`'s NumPy
    step: ``x + ((k1 + k4) + (k2 + k3) 2) h/6``. ``fossen`` and ``thrusters`` are constants of
    the kernel (see :func:`bluerov_cli.dynamics.closed_loop_rates`).
    """
    sixth = h / 6.0
    k1 = rates(x, u, p, fossen, thrusters)
    k2 = rates(_stage(x, k1, 0.5 * h), u, p, fossen, thrusters)
    k3 = rates(_stage(x, k2, 0.5 * h), u, p, fossen, thrusters)
    k4 = rates(_stage(x, k3, h), u, p, fossen, thrusters)
    k2 = _sum(k2, k3, 2.0)  # (k2 + k3) 2
    k1 = _sum(k1, k4, 1.0)  # k1 + k4
    return _stage(x, _sum(k1, k2, 1.0), sixth)


@inlined
def _switching(x, p, limits, k, thrusters):
    """The switching functions of the state ``x`` (N_STATES numbers) of column ``k``: those
    of :meth:`bluerov_cli.engines.ClosedLoop.saturation_margin`, ``|tau_f| - limit`` per axis
    (``limits`` (N_THRUSTS, n)), or with thrusters (a constant)
    :func:`bluerov_cli.dynamics.saturation_margins` of the parameters ``p`` of the column."""
    if thrusters:
        return margins(x[TAU_F0], x[TAU_F0 + 1], x[TAU_F0 + 2], p, thrusters)
    return (abs(x[TAU_F0]) - limits[0, k], abs(x[TAU_F0 + 1]) - limits[1, k],
            abs(x[TAU_F0 + 2]) - limits[2, k])


@inlined
def _clip_fraction(value):
    """NumPy's ``clip(value, 0, 1)`` (NaN and -0.0 kept)."""
    value = 0.0 if value < 0.0 else value
    return 1.0 if value > 1.0 else value


@inlined
def _first_crossing(g0, g1):
    """``(crossed, which, fraction)`` of one column, as :func:`bluerov_cli.integrate._split_step`
    computes them: whether a switching function changes side over the step, and the first
    (smallest linear estimate of the fraction of the step; NumPy's ``argmin``, which takes the
    first NaN) of those that do."""
    crossed = False
    which, best = 0, math.inf
    for i in range(N_THRUSTS):
        if (g0[i] > 0.0) != (g1[i] > 0.0):  # g0 - g1 is not zero then
            crossed = True
            linear = g0[i] / (g0[i] - g1[i])
        else:
            linear = math.inf
        if i == 0 or (not math.isnan(best) and (math.isnan(linear) or linear < best)):
            which, best = i, linear
    return crossed, which, best


@inlined
def _split_column(x, u, p, limits, k, h, fossen, thrusters):
    """The RK4 step ``h`` of column ``k`` (state ``x``, inputs ``u``, parameters ``p``: its
    numbers) split where a switching function crosses zero, the operations of
    :func:`bluerov_cli.integrate._split_step` for one column (the crossing's fraction of the
    step by the secant method, at most ``MAX_SPLITS`` sub-steps): the same numbers."""
    current, remaining = x, h
    for _ in range(integrate.MAX_SPLITS):
        end = _rk4_column(current, u, p, remaining, fossen, thrusters)
        g0 = _switching(current, p, limits, k, thrusters)
        crossed, which, linear = _first_crossing(g0, _switching(end, p, limits, k, thrusters))
        if not crossed:
            return end
        f_prev, g_prev = 0.0, g0[which]
        fraction = _clip_fraction(linear)
        for _ in range(integrate.SECANT_ITERATIONS):
            trial = _rk4_column(current, u, p, fraction * remaining, fossen, thrusters)
            g = _switching(trial, p, limits, k, thrusters)[which]
            slope = g - g_prev
            # NumPy's guess is not finite where the slope is zero: the fraction is kept
            guess = fraction - g * (fraction - f_prev) / slope if slope != 0.0 else math.nan
            f_prev, g_prev = fraction, g
            if math.isfinite(guess):
                fraction = _clip_fraction(guess)
        current = _rk4_column(current, u, p, fraction * remaining, fossen, thrusters)
        remaining = remaining * (1.0 - fraction)
    return _rk4_column(current, u, p, remaining, fossen, thrusters)


@inlined
def _split_crossed(current, following, u, p, h, side, limits, fossen, thrusters):
    """After the step ``h`` of every column from ``current`` to ``following``: the step of each
    column whose switching functions changed side (``side`` (N_THRUSTS, n) holds their sides
    before) taken again, split at the crossing (:func:`_split_column`), and its sides after it
    written into ``side``; as :func:`bluerov_cli.integrate._split_kinked_steps` does."""
    # Most steps cross none: first a count of the changes alone, as cheap as it can be.
    changed = 0
    if thrusters:  # column by column, the margins of the mixing
        for k in range(following.shape[1]):
            after = margins(following[TAU_F0, k], following[TAU_F0 + 1, k],
                            following[TAU_F0 + 2, k], _parameters(p, k), thrusters)
            for i in range(N_THRUSTS):
                changed += (after[i] > 0.0) != side[i, k]
    else:  # row by row, in a loop the compiler vectorises
        for i in range(N_THRUSTS):
            thrust, limit, before = following[TAU_F0 + i], limits[i], side[i]
            for k in range(following.shape[1]):
                changed += (abs(thrust[k]) - limit[k] > 0.0) != before[k]
    if not changed:
        return
    for k in range(following.shape[1]):
        params = _parameters(p, k)
        after = _switching(_state(following, k), params, limits, k, thrusters)
        crossed = False
        for i in range(N_THRUSTS):
            crossed = crossed or ((after[i] > 0.0) != side[i, k])
        if crossed:
            end = _split_column(_state(current, k), _inputs(u, k), params, limits, k, h, fossen,
                                thrusters)
            _store(following, k, end)
            after = _switching(end, params, limits, k, thrusters)
            for i in range(N_THRUSTS):
                side[i, k] = after[i] > 0.0


# Each kernel below is compiled for each kind of batch, ``(fossen, thrusters)``: with or without
# vehicles of Fossen's general form, and the thruster slots the batch evaluates
# (:func:`bluerov_cli.dynamics.thruster_slots`, 0 without vehicles with thrusters), constants of
# the closure; ``(False, 0)``, the paper's, leaves both out. A kernel that calls one of another
# kind picks it by the kind's position ``which`` in KINDS, a constant too: numba compiles only
# the branch taken.
KINDS = tuple((fossen, slots) for slots in (0, *layout.THRUSTER_SLOTS)
              for fossen in (False, True))


def _column_h(h, k):
    """The step [s] of column ``k``: ``h`` itself, or ``h[k]`` of a step per column."""


@overload(_column_h, inline="always")
def _column_h_overload(h, k):
    if isinstance(h, types.Array):
        return lambda h, k: h[k]
    return lambda h, k: h


def _kind_kernel(which, **options):
    """``cached_kernel(**options)`` of a kernel of the kind
    ``KINDS[which]``, renamed ``NAME_kindWHICH``. numba names a compiled function after its
    qualified name and a counter of the process that compiles it: closures of one name compiled
    and cached by two processes can get the same symbol, and once both are loaded from the cache
    into one process a call of one runs the other's code (one kind's physics in another's
    batch). Each kind's kernel has a name of its own."""
    def compile_kernel(function):
        function.__name__ = f"{function.__name__}_kind{which}"
        function.__qualname__ = f"{function.__qualname__}_kind{which}"
        return cached_kernel(**options)(function)

    return compile_kernel


def _batch_field(sources, fossen, thrusters):
    @_kind_kernel(KINDS.index((fossen, thrusters)), pipeline_class=NoAliasCompiler)
    def batch_field(x, u, p, out):
        """``closed_loop_rates`` of every column of ``x`` (N_STATES, n) into ``out``, with the
        inputs ``u`` (N_INPUTS, n) and the packed parameters ``p`` (N_PARAMETERS, n); no two of
        them may share memory."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        for k in range(x.shape[1]):
            _store(out, k, rates(_state(x, k), _inputs(u, k), _parameters(p, k), fossen,
                                 thrusters))

    return batch_field


def _rk4_step(sources, fossen, thrusters):
    @_kind_kernel(KINDS.index((fossen, thrusters)), pipeline_class=NoAliasCompiler)
    def rk4_step(x, u, p, h, out):
        """One classical RK4 step of every column of ``x`` into ``out``, of ``h`` [s] or of
        ``h[k]`` for column ``k``; no two of the arrays may share memory."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        for k in range(x.shape[1]):
            _store(out, k, _rk4_column(_state(x, k), _inputs(u, k), _parameters(p, k),
                                       _column_h(h, k), fossen, thrusters))

    return rk4_step


# Globals, not closure values, of the kernels that call them: a closure's values are pickled into
# its cache key, and a kernel's pickle differs from process to process.
_field_0, _field_1, _field_2, _field_3, _field_4, _field_5 = (
    _batch_field(SOURCES_DIGEST, *kind) for kind in KINDS)
_step_0, _step_1, _step_2, _step_3, _step_4, _step_5 = (
    _rk4_step(SOURCES_DIGEST, *kind) for kind in KINDS)


def _batch_field_entry(sources, which):
    @_kind_kernel(which)
    def batch_field(x, u, p, out):
        """``_batch_field``'s kernel of kind ``which``, called from compiled code: there LLVM
        vectorises its loop over the scenarios, which it leaves scalar in a kernel called
        from Python."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        if which == 0:
            _field_0(x, u, p, out)
        elif which == 1:
            _field_1(x, u, p, out)
        elif which == 2:
            _field_2(x, u, p, out)
        elif which == 3:
            _field_3(x, u, p, out)
        elif which == 4:
            _field_4(x, u, p, out)
        else:
            _field_5(x, u, p, out)

    return batch_field


def _rk4_step_entry(sources, which):
    @_kind_kernel(which)
    def rk4_step(x, u, p, h, out):
        """``_rk4_step``'s kernel of kind ``which``, called from compiled code (as
        ``_batch_field_entry``)."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        if which == 0:
            _step_0(x, u, p, h, out)
        elif which == 1:
            _step_1(x, u, p, h, out)
        elif which == 2:
            _step_2(x, u, p, h, out)
        elif which == 3:
            _step_3(x, u, p, h, out)
        elif which == 4:
            _step_4(x, u, p, h, out)
        else:
            _step_5(x, u, p, h, out)

    return rk4_step


BATCH_FIELD = {kind: _batch_field_entry(SOURCES_DIGEST, which)
               for which, kind in enumerate(KINDS)}
RK4_STEP = {kind: _rk4_step_entry(SOURCES_DIGEST, which) for which, kind in enumerate(KINDS)}


def _rk4_steps(sources, which):
    fossen, thrusters = KINDS[which]

    @_kind_kernel(which)
    def rk4_steps(x, u_steps, p, h, side, check_side, limits, work):
        """Up to ``len(u_steps)`` RK4 steps of every column, in place on ``x``.

        Step ``j`` holds the inputs ``u_steps[j]`` (N_INPUTS, n). With ``check_side``, a
        column's step in which its thrust crosses its saturation limit ``limits``
        (N_THRUSTS, n) is taken split at the crossing (:func:`_split_crossed`): ``side``
        (N_THRUSTS, n) holds ``|tau_f| - limit > 0`` before the run, the switching functions
        of :meth:`bluerov_cli.engines.ClosedLoop.saturation_margin` (with thrusters, those of
        :func:`bluerov_cli.dynamics.saturation_margins`), and after it. ``work`` is a scratch
        array like ``x``; no two of ``x``, ``u_steps``, ``p`` and ``work`` may share memory.

        Returns
        -------
        int
            Steps taken (all of them); ``x`` holds the state after them.
        """
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        current, following = x, work
        taken = 0
        for j in range(u_steps.shape[0]):
            u = u_steps[j]
            if which == 0:
                _step_0(current, u, p, h, following)
            elif which == 1:
                _step_1(current, u, p, h, following)
            elif which == 2:
                _step_2(current, u, p, h, following)
            elif which == 3:
                _step_3(current, u, p, h, following)
            elif which == 4:
                _step_4(current, u, p, h, following)
            else:
                _step_5(current, u, p, h, following)
            if check_side:
                _split_crossed(current, following, u, p, h, side, limits, fossen, thrusters)
            current, following = following, current
            taken += 1
        if taken % 2 == 1:  # the state is in the scratch array
            x[:, :] = current
        return taken

    return rk4_steps


RK4_STEPS = {kind: _rk4_steps(SOURCES_DIGEST, which) for which, kind in enumerate(KINDS)}
_steps_0, _steps_1, _steps_2, _steps_3, _steps_4, _steps_5 = RK4_STEPS.values()  # globals


@cached_kernel()
def _book_step(x, done, t0, dt, n_steps, check_every, records, rows, record_every,
               diverged_at):
    """The bookkeeping after step ``done`` of a run, as :func:`bluerov_cli.integrate.rk4`
    does it: at every ``check_every``-th step and the last, each column found non-finite is
    noted in ``diverged_at`` (the time [s] of its first such check) and set to NaN; at every
    ``record_every``-th step (none if 0) the rows ``rows`` of ``x`` are recorded into
    ``records[done // record_every]``."""
    if done % check_every == 0 or done == n_steps:
        t = t0 + done * dt
        for k in range(x.shape[1]):
            finite = True
            for i in range(x.shape[0]):
                finite = finite and math.isfinite(x[i, k])
            if not finite:
                if math.isnan(diverged_at[k]):
                    diverged_at[k] = t
                for i in range(x.shape[0]):
                    x[i, k] = np.nan
    if record_every and done % record_every == 0:
        index = done // record_every
        for r in range(rows.shape[0]):  # element by element: no array views made
            for k in range(x.shape[1]):
                records[index, r, k] = x[rows[r], k]


def _rk4_booked_steps(sources, which):
    @_kind_kernel(which)
    def rk4_booked_steps(x, u_steps, p, h, side, check_side, limits, work, first_step, t0,
                         n_steps, check_every, records, rows, record_every, diverged_at):
        """``rk4_steps`` (same arguments first) of steps ``first_step`` onwards, with the
        bookkeeping of each step taken (``_book_step``, the remaining arguments) done here:
        runs of steps between records and checks, without returning to Python.

        Steps that cross a saturation kink are split here, as ``rk4_steps`` splits them.

        Returns
        -------
        int
            Steps taken; ``x`` holds the state after them, checked and recorded.
        """
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        end = first_step + u_steps.shape[0]
        done = first_step
        while done < end:
            upto = min(end, (done // check_every + 1) * check_every)
            if record_every:
                upto = min(upto, (done // record_every + 1) * record_every)
            run = u_steps[done - first_step:upto - first_step]
            if which == 0:
                taken = _steps_0(x, run, p, h, side, check_side, limits, work)
            elif which == 1:
                taken = _steps_1(x, run, p, h, side, check_side, limits, work)
            elif which == 2:
                taken = _steps_2(x, run, p, h, side, check_side, limits, work)
            elif which == 3:
                taken = _steps_3(x, run, p, h, side, check_side, limits, work)
            elif which == 4:
                taken = _steps_4(x, run, p, h, side, check_side, limits, work)
            else:
                taken = _steps_5(x, run, p, h, side, check_side, limits, work)
            done += taken  # all of the run's steps: rk4_steps splits the kinked ones itself
            _book_step(x, done, t0, h, n_steps, check_every, records, rows, record_every,
                       diverged_at)
        return done - first_step

    return rk4_booked_steps


RK4_BOOKED_STEPS = {kind: _rk4_booked_steps(SOURCES_DIGEST, which)
                    for which, kind in enumerate(KINDS)}


def _batch_margins(sources):
    @cached_kernel()
    def batch_margins(x, p, slots, out):
        """:func:`bluerov_cli.dynamics.saturation_margins` of every column of ``x``
        (N_STATES, n) of a batch with thrusters into ``out`` (N_THRUSTS, n), with the packed
        parameters ``p`` (N_PARAMETERS, n) and the batch's thruster slots ``slots``."""
        sources  # noqa: B018  (the key of its cache, see _keyed_by_sources)
        for k in range(x.shape[1]):
            margin = margins(x[TAU_F0, k], x[TAU_F0 + 1, k], x[TAU_F0 + 2, k],
                             _parameters(p, k), slots)
            for i in range(N_THRUSTS):
                out[i, k] = margin[i]

    return batch_margins


batch_margins = _batch_margins(SOURCES_DIGEST)


def kind(p) -> tuple[bool, int]:
    """The kind of batch of the packed parameters ``p``: ``(fossen, thrusters)``, the key of
    the kernels compiled for it (``thrusters``: :func:`bluerov_cli.dynamics.thruster_slots`)."""
    return dynamics.has_fossen_form(p), dynamics.thruster_slots(p)


def batch_field(x, u, p, out, batch_kind=None):
    """``closed_loop_rates`` of every column of ``x`` into ``out`` (see ``_batch_field``), by
    the kernel compiled for the batch's vehicles (``batch_kind``, :func:`kind` of ``p`` if
    None)."""
    BATCH_FIELD[batch_kind or kind(p)](x, u, p, out)


def rk4_step(x, u, p, h, out, batch_kind=None):
    """One classical RK4 step of every column of ``x`` into ``out`` (see ``_rk4_step``), by the
    kernel compiled for the batch's vehicles (``batch_kind`` as for :func:`batch_field`)."""
    RK4_STEP[batch_kind or kind(p)](x, u, p, h, out)


def rk4_steps(x, u_steps, p, h, side, check_side, limits, work, batch_kind=None):
    """Up to ``len(u_steps)`` RK4 steps of every column, in place on ``x`` (see
    ``_rk4_steps``), by the kernel compiled for the batch's vehicles (``batch_kind`` as for
    :func:`batch_field`); returns the steps taken."""
    return RK4_STEPS[batch_kind or kind(p)](x, u_steps, p, h, side, check_side, limits, work)


def rk4_booked_steps(x, u_steps, p, h, side, check_side, limits, work, first_step, t0, n_steps,
                     check_every, records, rows, record_every, diverged_at, batch_kind=None):
    """Runs of RK4 steps with their records and divergence checks (see ``_rk4_booked_steps``),
    by the kernel compiled for the batch's vehicles (``batch_kind`` as for
    :func:`batch_field`); returns the steps taken."""
    return RK4_BOOKED_STEPS[batch_kind or kind(p)](
        x, u_steps, p, h, side, check_side, limits, work, first_step, t0, n_steps, check_every,
        records, rows, record_every, diverged_at)
