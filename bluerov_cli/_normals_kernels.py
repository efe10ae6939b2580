"""The compiled normal numbers: :mod:`bluerov_cli.normals` compiled by numba.

Imported only with the ``numba`` engine. The functions of :mod:`bluerov_cli.normals` are
compiled for one scenario's numbers (its bit casts become LLVM bit casts, its square root the
``llvm.sqrt`` instruction), and the kernels below loop over the scenarios of each step with
them, in a loop that LLVM vectorises, writing each step's numbers where the steps read them.
The kernels use NumPy's error model: numba's default checks every division for a zero divisor,
a branch that keeps LLVM from vectorising the loop (``log``'s ``f / (2 + f)`` never divides by
zero). Their operations are those NumPy performs on
arrays (no fast-math, so no fused multiply-adds), so both engines, and the vector lanes and the
scalar remainder of a loop, give the same bits.
"""

import hashlib
from pathlib import Path

import numpy as np
from llvmlite import binding as llvm
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload, register_jitable

from bluerov_cli import _kernels, layout, normals
from bluerov_cli._kernels import VECTOR_LANES, NoAliasCompiler, cached_kernel, inlined
from bluerov_cli.layout import I_NOISE


def _normals_lanes_of_host() -> int:
    """Twice :data:`bluerov_cli._kernels.VECTOR_LANES` on a processor with AVX-512, else the
    same: see :data:`NORMALS_LANES`."""
    return 2 * VECTOR_LANES if llvm.get_host_cpu_features().get("avx512f", False) else VECTOR_LANES


NORMALS_LANES = _normals_lanes_of_host()
"""Scenarios the normals' loops take at a time. On AVX-512 eight float64 fill one register, so
the kernels' eight lanes keep one group of scenarios in flight (two on AVX2, in registers of
four: :data:`bluerov_cli._kernels.VECTOR_LANES`); a scenario's normals are chains
of dependent divisions, square roots and products (Box-Muller's logarithm, sine and cosine) and
Philox's products, which two groups in flight hide better: measured (README "Engine"), the
normals 13 -> 11 ns per scenario-step at 1024 scenarios, where the RK4's steps got slower with
16 lanes (44-49 -> 54-56 ns without noise) and keep eight. Sixteen lanes change no number (the
same IEEE operations in every lane and in the scalar remainder); a batch of fewer than 16
scenarios draws its normals in the scalar remainder (10 scenarios: about 20 ns a scenario-step
more, 12 ms of a 600 s run)."""


class NormalsCompiler(NoAliasCompiler):
    """:class:`bluerov_cli._kernels.NoAliasCompiler` with :data:`NORMALS_LANES` lanes (the
    functions a kernel compiles on the way, its ``inlined`` callees, take them too)."""

    lanes = NORMALS_LANES


# numba's disk cache notices edits to this file only: the kernels are closures over a digest of
# the modules they compile (the numbers and the rows of the layout) and of the one that compiles
# them (its compiler, and the vectoriser's lanes, which depend on the processor), a part of their
# cache key (as in bluerov_cli._kernels).
SOURCES_DIGEST = hashlib.sha256(b"".join(
    Path(module.__file__).read_bytes() for module in (normals, layout, _kernels))
    + f"lanes {NORMALS_LANES}".encode()).hexdigest()


@intrinsic
def _bits_to_float(typingctx, bits):
    if bits != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.uint64), codegen


@intrinsic
def _float_to_bits(typingctx, x):
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.uint64(types.float64), codegen


@intrinsic
def _sqrt(typingctx, x):
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        function = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(function, args)

    return types.float64(types.float64), codegen


@overload(normals.square_root)
def _square_root(x):
    return lambda x: _sqrt(x)


@overload(normals.as_float)
def _as_float(bits):
    return lambda bits: _bits_to_float(bits)


@overload(normals.float_bits)
def _float_bits(x):
    return lambda x: _float_to_bits(x)


# normals.reduced_cos_sin is registered by bluerov_cli._kernels, whose cos_sin shares it.
for _function in (normals.philox_round, normals.philox4x32, normals.block_words,
                  normals.log_unit, normals.box_muller, normals._pick, normals._odd_mask,
                  normals.noise_position_normals, normals.noise_yaw_normals):
    register_jitable(_function)
current_normals = inlined(normals.current_normals)
current_normals_of_two_steps = inlined(normals.current_normals_of_two_steps)
noise_normals = inlined(normals.noise_normals)
noise_position_normals = inlined(normals.noise_position_normals)
noise_yaw_normals = inlined(normals.noise_yaw_normals)


@inlined
def _pairs_of_steps(first_step, n_steps):
    """``(lead, end)``: the window's rows from ``lead`` (1 when its first step is odd, the
    second of a pair) to ``end`` are whole pairs of steps (even, odd); a row at ``end`` is an
    even step whose pair is the next window's."""
    lead = first_step % 2 if n_steps > 0 else 0
    return lead, lead + (n_steps - lead) // 2 * 2


@inlined(error_model="numpy")
def _current_innovations_of_step(keys, step, scale, innovation, j):
    for k in range(keys.shape[1]):
        speed, direction = current_normals(keys[0, k], keys[1, k], np.uint64(step))
        innovation[j, 0, k] = speed * scale[0, k]
        innovation[j, 1, k] = direction * scale[1, k]


@inlined(error_model="numpy")
def _measurement_noise_of_step(keys, step, sigma, packed, j):
    for k in range(keys.shape[1]):
        x, y, yaw = noise_normals(keys[0, k], keys[1, k], np.uint64(step))
        packed[j, I_NOISE, k] = x * sigma[0, k] + 0.0
        packed[j, I_NOISE + 1, k] = y * sigma[1, k] + 0.0
        packed[j, I_NOISE + 2, k] = yaw * sigma[2, k] + 0.0


def _current_innovations(sources):
    @cached_kernel(NormalsCompiler, error_model="numpy")
    def current_innovations(keys, first_step, scale, innovation):
        """``innovation[j, i, k] = scale[i, k] z_i`` of the current normals ``z`` of step
        ``first_step + j`` of the stream ``keys[:, k]``, for every row of ``innovation``
        (m, 2, n); no two of the arrays may share memory."""
        sources  # noqa: B018  (the key of its cache)
        lead, end = _pairs_of_steps(first_step, innovation.shape[0])
        if lead:
            _current_innovations_of_step(keys, first_step, scale, innovation, 0)
        for j in range(lead, end, 2):
            block = np.uint64((first_step + j) // 2)
            for k in range(keys.shape[1]):
                speed_even, direction_even, speed_odd, direction_odd = \
                    current_normals_of_two_steps(keys[0, k], keys[1, k], block)
                innovation[j, 0, k] = speed_even * scale[0, k]
                innovation[j, 1, k] = direction_even * scale[1, k]
                innovation[j + 1, 0, k] = speed_odd * scale[0, k]
                innovation[j + 1, 1, k] = direction_odd * scale[1, k]
        if end < innovation.shape[0]:
            _current_innovations_of_step(keys, first_step + end, scale, innovation, end)

    return current_innovations


def _measurement_noise(sources):
    @cached_kernel(NormalsCompiler, error_model="numpy")
    def measurement_noise(keys, first_step, sigma, packed):
        """``packed[j, I_NOISE + i, k] = sigma[i, k] z_i + 0`` of the noise normals ``z`` of
        step ``first_step + j`` of the stream ``keys[:, k]``, for every step of ``packed``
        (m, N_INPUTS, n); no two of the arrays may share memory."""
        sources  # noqa: B018  (the key of its cache)
        lead, end = _pairs_of_steps(first_step, packed.shape[0])
        if lead:
            _measurement_noise_of_step(keys, first_step, sigma, packed, 0)
        for j in range(lead, end, 2):
            even = np.uint64(first_step + j)
            for k in range(keys.shape[1]):  # the even step's block: its x, y, both yaws
                x, y = noise_position_normals(keys[0, k], keys[1, k], even)
                yaw_even, yaw_odd = noise_yaw_normals(keys[0, k], keys[1, k], even)
                packed[j, I_NOISE, k] = x * sigma[0, k] + 0.0
                packed[j, I_NOISE + 1, k] = y * sigma[1, k] + 0.0
                packed[j, I_NOISE + 2, k] = yaw_even * sigma[2, k] + 0.0
                packed[j + 1, I_NOISE + 2, k] = yaw_odd * sigma[2, k] + 0.0
            for k in range(keys.shape[1]):  # the odd step's block: its x, y
                x, y = noise_position_normals(keys[0, k], keys[1, k], even + np.uint64(1))
                packed[j + 1, I_NOISE, k] = x * sigma[0, k] + 0.0
                packed[j + 1, I_NOISE + 1, k] = y * sigma[1, k] + 0.0
        if end < packed.shape[0]:
            _measurement_noise_of_step(keys, first_step + end, sigma, packed, end)

    return measurement_noise


current_innovations = _current_innovations(SOURCES_DIGEST)
measurement_noise = _measurement_noise(SOURCES_DIGEST)
