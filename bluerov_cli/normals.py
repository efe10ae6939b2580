"""Counter-based standard normal numbers: Philox4x32-10 words and a Box-Muller transform.

A stream is identified by two 64-bit words ``(s0, s1)`` (:func:`bluerov_cli.environment.
scenario_stream_keys`): the Philox4x32-10 key is the two 32-bit halves of ``s0`` (low first)
and the counter of block ``b`` is ``(b mod 2^32, b // 2^32, s1 mod 2^32, s1 // 2^32)``, so
the stream's 128 bits of identity are its key and the counter's upper half. Block ``b`` is
Random123's ``philox4x32(counter, key)`` (Salmon et al., SC 2011), checked against its known
answers. Any block of any stream is computed on its own, from the stream and the block's
number: nothing is carried from step to step, so the numbers of a step do not depend on the
batch, the window or the worker.

- Measurement noise, step ``s``: words 0 and 1 of block ``s`` give ``(x, y)``; words 2 and
  3 of block ``2t`` give the yaw of steps ``2t`` and ``2t + 1`` (those of block ``2t + 1`` are
  not used).
- Current, step ``s``: block ``s // 2``, words 0 and 1 for an even step and 2 and 3 for an odd
  one give ``(speed, direction)``; one block serves two steps.

The functions work element by element on NumPy arrays: stream words and steps uint64, Philox's
words uint32, normals float64 (the NumPy engine computes a window of steps of every scenario at
once; NumPy scalars would warn where the key's additions wrap) and, compiled by
:mod:`bluerov_cli._normals_kernels`, on one scenario's numbers in a loop over scenarios that
vectorises (numba widens some of the words to uint64: the same values). Both evaluate the
same IEEE operations in the same order, so they give the same bits: integer arithmetic modulo
2^32 and 2^64 (a 32 x 32-bit product is exact in 64 bits, which SIMD units multiply), bit
casts between uint64 and float64, and ``+ - * /`` and ``sqrt``, no calls into the C library
(its ``log`` and ``cos`` differ between platforms and do not vectorise).

Box-Muller: a pair of 32-bit words ``(w_r, w_a)`` gives ``R cos theta, R sin theta`` with
``R = sqrt(-2 ln u)``, ``u = 1 - 2^-32 w_r`` in ``(0, 1]`` (so ``R <= sqrt(64 ln 2) = 6.66``: the
law is cut beyond 6.66 standard deviations, where the normal law has 2.7e-11 of its
probability), and ``theta = q pi/2 + (f - 1/2) pi/2``: the quarter turn ``q`` is the top two
bits of ``w_a`` and ``f`` in ``[0, 1)`` its other 30 bits, so no reduction of the angle is
needed. ``ln`` is fdlibm's ``e_log.c`` algorithm (argument reduction by the exponent, then its
polynomial ``Lg1..Lg7`` in ``s = f/(2 + f)``), and ``sin`` and ``cos`` on ``[-pi/4, pi/4]``
are fdlibm's ``k_sin.c`` and ``k_cos.c`` polynomials (those of
:func:`bluerov_cli._kernels.cos_sin`).
"""

import math

import numpy as np

# Philox4x32 multipliers and Weyl key increments (Random123, philox.h: PHILOX_M4x32_0/1,
# PHILOX_W32_0/1); round i (from 0) adds i increments to the key, modulo 2^32.
PHILOX_M0, PHILOX_M1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
PHILOX_W0, PHILOX_W1 = 0x9E3779B9, 0xBB67AE85
_BUMP0, _BUMP1 = (tuple(np.uint32(i * w % 2**32) for i in range(10))
                  for w in (PHILOX_W0, PHILOX_W1))

_32 = np.uint64(32)
_ONE = np.uint64(1)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_ONE_BITS = np.uint64(0x3FF0000000000000)  # 1.0
_TWO52_BITS = np.uint64(0x4330000000000000)  # 2^52: its bits | v, for v < 2^52, are 2^52 + v
_ALL_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)
_EXPONENT_BIAS = 4503599627370496.0 + 1023.0  # 2^52 + 1023
_20, _22, _30, _52, _63 = (np.uint64(v) for v in (20, 22, 30, 52, 63))
_HIGH20, _SQRT2_OFFSET, _BIT20 = np.uint64(0xFFFFF), np.uint64(0x95F64), np.uint64(0x100000)
_ONE_HIGH = np.uint64(0x3FF00000)

# fdlibm e_log.c: ln 2 in two parts, and the polynomial of (ln(1 + f) - 2 s)/s, s = f/(2 + f).
LN2_HI, LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10
LG1, LG2, LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
LG4, LG5 = 2.222219843214978396e-01, 1.818357216161805012e-01
LG6, LG7 = 1.531383769920937332e-01, 1.479819860511658591e-01
# fdlibm k_sin.c and k_cos.c: sin and cos on [-pi/4, pi/4].
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
QUARTER_TURN = math.pi / 2


def as_float(bits):
    """The float64 numbers whose IEEE bits are ``bits`` (uint64 array); the compiled engine
    replaces it with a bit cast of a number."""
    return np.asarray(bits, dtype=np.uint64).view(np.float64)


def float_bits(x):
    """The IEEE bits (uint64) of the float64 array ``x``; the compiled engine replaces it with a
    bit cast of a number."""
    return np.asarray(x, dtype=np.float64).view(np.uint64)


def philox_round(c0, c1, c2, c3, k0, k1):
    """One round of Philox4x32 on uint32 words: two 32 x 32-bit products (exact in 64 bits),
    their high and low halves, and a permutation of the words."""
    product0, product2 = np.uint64(c0) * PHILOX_M0, np.uint64(c2) * PHILOX_M1
    return (np.uint32(product2 >> _32) ^ c1 ^ k0, np.uint32(product2),
            np.uint32(product0 >> _32) ^ c3 ^ k1, np.uint32(product0))


def philox4x32(c0, c1, c2, c3, k0, k1):
    """The four words of Philox4x32-10 (Random123's ``philox4x32``) of the counter
    ``(c0, c1, c2, c3)`` under the key ``(k0, k1)``, uint32 words: ten rounds, the key bumped
    by the Weyl increments between them, modulo 2^32 (a loop of constant length, which the
    compiler unrolls, so that the loop over scenarios around it is the innermost one and
    vectorises)."""
    for bump0, bump1 in zip(_BUMP0, _BUMP1):  # round i: the key plus i increments
        c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, np.uint32(k0 + bump0),
                                      np.uint32(k1 + bump1))
    return c0, c1, c2, c3


def square_root(x):
    """``sqrt x``, correctly rounded (IEEE 754); the compiled engine replaces it with the
    instruction (NumPy's and the processor's results are the same bits)."""
    return np.sqrt(x)


def block_words(s0, s1, block):
    """The four uint32 words of block ``block`` (uint64) of the stream ``(s0, s1)`` (uint64;
    the module's docstring)."""
    return philox4x32(np.uint32(block), np.uint32(block >> _32), np.uint32(s1),
                      np.uint32(s1 >> _32), np.uint32(s0), np.uint32(s0 >> _32))


def log_unit(x):
    """``ln x`` of positive normal float64 numbers, fdlibm's ``e_log.c`` (one formula, for every
    ``x``: within 2 ulp of the correctly rounded value)."""
    bits = float_bits(x)
    # the mantissa m in [sqrt(2)/2, sqrt(2)), the exponent k raised by one when m is halved
    high = (bits >> _32) & _HIGH20
    halve = (high + _SQRT2_OFFSET) & _BIT20
    m = as_float((bits & _MANTISSA) | ((halve ^ _ONE_HIGH) << _32))
    k = as_float(_TWO52_BITS | ((bits >> _52) + (halve >> _20))) - _EXPONENT_BIAS
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    r = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7))) + w * (LG2 + w * (LG4 + w * LG6))
    half_f2 = 0.5 * f * f
    return k * LN2_HI - ((half_f2 - (s * (half_f2 + r) + k * LN2_LO)) - f)


def reduced_cos_sin(r):
    """``(cos r, sin r)`` for ``|r| <= pi/4`` (fdlibm's ``k_cos.c`` and ``k_sin.c``)."""
    z = r * r
    sin_r = r + (z * r) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    half_z = 0.5 * z
    w = 1.0 - half_z
    cos_r = w + (((1.0 - w) - half_z)
                 + z * (z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))))
    return cos_r, sin_r


def box_muller(radius_word, angle_word):
    """Two independent standard normal numbers from two 32-bit words (the module's docstring)."""
    radius_word, angle_word = np.uint64(radius_word), np.uint64(angle_word)
    u = 2.0 - as_float(_ONE_BITS | (radius_word << _20))  # (0, 1], multiples of 2^-32
    radius = square_root(-2.0 * log_unit(u))
    f = as_float(_ONE_BITS | ((angle_word << _22) & _MANTISSA)) - 1.0
    cos_r, sin_r = reduced_cos_sin((f - 0.5) * QUARTER_TURN)
    # turn (cos r, sin r) by q quarter turns: q odd swaps the two, q = 1, 2 negates the first
    # and q = 2, 3 the second; bit operations, exact
    quarter = angle_word >> _30
    swap = (quarter & _ONE) * _ALL_ONES
    cos_bits, sin_bits = float_bits(cos_r), float_bits(sin_r)
    exchanged = (cos_bits ^ sin_bits) & swap
    first = (cos_bits ^ exchanged) ^ ((((quarter + _ONE) >> _ONE) & _ONE) << _63)
    second = (sin_bits ^ exchanged) ^ ((quarter >> _ONE) << _63)
    return radius * as_float(first), radius * as_float(second)


def _pick(odd, even_value, odd_value):
    """``odd_value`` where the mask ``odd`` is all ones, ``even_value`` where it is zero: bit
    operations on words (exact)."""
    return even_value ^ ((even_value ^ odd_value) & odd)


def _odd_mask(step):
    return (step & _ONE) * _ALL_ONES


def current_normals(s0, s1, step):
    """The two standard normal numbers (speed, direction) of step ``step`` of a current stream:
    the first two words of block ``step // 2`` for an even step, the last two for an odd one."""
    w0, w1, w2, w3 = block_words(s0, s1, step >> _ONE)
    odd = _odd_mask(step)
    return box_muller(_pick(odd, np.uint64(w0), np.uint64(w2)),
                      _pick(odd, np.uint64(w1), np.uint64(w3)))


def current_normals_of_two_steps(s0, s1, block):
    """The current normals (speed, direction) of steps ``2 block`` and ``2 block + 1``: those
    of :func:`current_normals`, from one block."""
    w0, w1, w2, w3 = block_words(s0, s1, block)
    speed_even, direction_even = box_muller(w0, w1)
    speed_odd, direction_odd = box_muller(w2, w3)
    return speed_even, direction_even, speed_odd, direction_odd


def noise_position_normals(s0, s1, step):
    """The noise normals (x, y) of step ``step``: the pair of the first two words of its block."""
    w0, w1, _, _ = block_words(s0, s1, step)
    return box_muller(w0, w1)


def noise_yaw_normals(s0, s1, even_step):
    """The noise normals of the yaw at the even step ``even_step`` and the step after it: the
    pair of the last two words of the even step's block."""
    _, _, w2, w3 = block_words(s0, s1, even_step)
    return box_muller(w2, w3)


def noise_normals(s0, s1, step):
    """The three standard normal numbers (x, y, yaw) of step ``step`` of a noise stream."""
    x, y = noise_position_normals(s0, s1, step)
    yaw_even, yaw_odd = noise_yaw_normals(s0, s1, step & ~_ONE)
    return x, y, as_float(_pick(_odd_mask(step), float_bits(yaw_even), float_bits(yaw_odd)))
