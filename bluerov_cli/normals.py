"""Counter-based standard normal numbers: Philox4x64-10 words and a Box-Muller transform.

A stream is a Philox4x64-10 key (two 64-bit words); step ``s`` of a stream is the block of
four words that Philox gives for the counter ``(s + 1, 0, 0, 0)``. That is the ``s``-th block
of NumPy's ``numpy.random.Philox(key=key)`` (which counts from 1), so step ``s`` of the stream
seeded by a ``SeedSequence`` is ``Philox(seed_sequence).random_raw(4 (s + 1))[4 s:]``. Any step
of any stream is computed on its own, from its key and its number: nothing is carried from
step to step, so the numbers of a step do not depend on the batch, the window or the worker.

The functions work element by element on uint64 and float64 NumPy arrays (the NumPy engine
computes a window of steps of every scenario at once) and, compiled by
:mod:`bluerov_cli._normals_kernels`, on one scenario's numbers in a loop over scenarios that
vectorises. Both evaluate the same IEEE operations in the same order, so they give the same
bits: integer arithmetic modulo 2^64 (the 64-bit high product from 32-bit halves, as SIMD
units have no wider multiply), bit casts between uint64 and float64, and ``+ - * /`` and
``sqrt``, no calls into the C library (its ``log`` and ``cos`` differ between platforms and do
not vectorise).

Box-Muller: a pair of words ``(w_r, w_a)`` gives ``R cos theta, R sin theta`` with
``R = sqrt(-2 ln u)``, ``u = 1 - 2^-52 (w_r >> 12)`` in ``(0, 1]`` (so ``R <= 8.49``), and
``theta = q pi/2 + (f - 1/2) pi/2``: the quarter turn ``q`` is the top two bits of ``w_a`` and
``f`` in ``[0, 1)`` its next 52 bits, so no reduction of the angle is needed. ``ln`` is
fdlibm's ``e_log.c`` algorithm (argument reduction by the exponent, then its polynomial
``Lg1..Lg7`` in ``s = f/(2 + f)``), and ``sin`` and ``cos`` on ``[-pi/4, pi/4]`` are fdlibm's
``k_sin.c`` and ``k_cos.c`` polynomials (those of :func:`bluerov_cli._kernels.cos_sin`).
"""

import math

import numpy as np

# Philox4x64 multipliers and Weyl key increments (Random123, philox.h: PHILOX_M4x64_0/1,
# PHILOX_W64_0/1); round i adds i increments to the key, modulo 2^64.
PHILOX_M0, PHILOX_M1 = np.uint64(0xD2E7470EE14C6C93), np.uint64(0xCA5A826395121157)
PHILOX_W0, PHILOX_W1 = 0x9E3779B97F4A7C15, 0xBB67AE8584CAA73B
_BUMP0, _BUMP1 = (tuple(np.uint64(i * w % 2**64) for i in range(10))
                  for w in (PHILOX_W0, PHILOX_W1))

_LOW32, _32 = np.uint64(0xFFFFFFFF), np.uint64(32)
_ZERO, _ONE = np.uint64(0), np.uint64(1)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_ONE_BITS = np.uint64(0x3FF0000000000000)  # 1.0
_TWO52_BITS = np.uint64(0x4330000000000000)  # 2^52: its bits | v, for v < 2^52, are 2^52 + v
_ALL_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)
_EXPONENT_BIAS = 4503599627370496.0 + 1023.0  # 2^52 + 1023
_12, _10, _20, _52, _62, _63 = (np.uint64(v) for v in (12, 10, 20, 52, 62, 63))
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


def mulhilo(a, b):
    """``(high, low)`` 64-bit words of the 128-bit product ``a b`` of uint64 numbers: the high
    word from the four products of 32-bit halves, each exact in 64 bits."""
    a_low, a_high = a & _LOW32, a >> _32
    b_low, b_high = b & _LOW32, b >> _32
    low_low, low_high, high_low = a_low * b_low, a_low * b_high, a_high * b_low
    middle = (low_low >> _32) + (low_high & _LOW32) + (high_low & _LOW32)  # < 3 * 2^32
    high = a_high * b_high + (low_high >> _32) + (high_low >> _32) + (middle >> _32)
    return high, low_low + ((low_high + high_low) << _32)  # the low word, modulo 2^64


def philox_round(c0, c1, c2, c3, k0, k1):
    """One round of Philox4x64: two multiplications and a permutation of the words."""
    high0, low0 = mulhilo(c0, PHILOX_M0)
    high1, low1 = mulhilo(c2, PHILOX_M1)
    return high1 ^ c1 ^ k0, low1, high0 ^ c3 ^ k1, low0


def philox4x64(c0, c1, c2, c3, k0, k1):
    """The four words of Philox4x64-10 (Salmon et al., SC 2011; Random123's ``philox4x64``) of
    the counter ``(c0, c1, c2, c3)`` under the key ``(k0, k1)``, uint64 numbers: ten rounds,
    the key bumped by the Weyl increments between them (written out, no loop, so that the
    compiled loop over scenarios around it is the innermost one and vectorises)."""
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0, k1)
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[1], k1 + _BUMP1[1])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[2], k1 + _BUMP1[2])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[3], k1 + _BUMP1[3])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[4], k1 + _BUMP1[4])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[5], k1 + _BUMP1[5])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[6], k1 + _BUMP1[6])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[7], k1 + _BUMP1[7])
    c0, c1, c2, c3 = philox_round(c0, c1, c2, c3, k0 + _BUMP0[8], k1 + _BUMP1[8])
    return philox_round(c0, c1, c2, c3, k0 + _BUMP0[9], k1 + _BUMP1[9])


def square_root(x):
    """``sqrt x``, correctly rounded (IEEE 754); the compiled engine replaces it with the
    instruction (NumPy's and the processor's results are the same bits)."""
    return np.sqrt(x)


def step_words(k0, k1, step):
    """The four words of step ``step`` (uint64, counted from 0) of the stream keyed ``(k0, k1)``:
    Philox of the counter ``(step + 1, 0, 0, 0)``, as NumPy's ``Philox`` counts."""
    return philox4x64(step + _ONE, _ZERO, _ZERO, _ZERO, k0, k1)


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
    """Two independent standard normal numbers from two uint64 words (the module's docstring)."""
    u = 2.0 - as_float(_ONE_BITS | (radius_word >> _12))  # (0, 1], multiples of 2^-52
    radius = square_root(-2.0 * log_unit(u))
    f = as_float(_ONE_BITS | ((angle_word >> _10) & _MANTISSA)) - 1.0
    cos_r, sin_r = reduced_cos_sin((f - 0.5) * QUARTER_TURN)
    # turn (cos r, sin r) by q quarter turns: q odd swaps the two, q = 1, 2 negates the first
    # and q = 2, 3 the second; bit operations, exact
    quarter = angle_word >> _62
    swap = (quarter & _ONE) * _ALL_ONES
    cos_bits, sin_bits = float_bits(cos_r), float_bits(sin_r)
    exchanged = (cos_bits ^ sin_bits) & swap
    first = (cos_bits ^ exchanged) ^ ((((quarter + _ONE) >> _ONE) & _ONE) << _63)
    second = (sin_bits ^ exchanged) ^ ((quarter >> _ONE) << _63)
    return radius * as_float(first), radius * as_float(second)


def current_normals(k0, k1, step):
    """The two standard normal numbers (speed, direction) of step ``step`` of a current stream."""
    w0, w1, _, _ = step_words(k0, k1, step)
    return box_muller(w0, w1)


def noise_normals(k0, k1, step):
    """The three standard normal numbers (x, y, yaw) of step ``step`` of a noise stream."""
    w0, w1, w2, w3 = step_words(k0, k1, step)
    x, y = box_muller(w0, w1)
    yaw, _ = box_muller(w2, w3)
    return x, y, yaw
