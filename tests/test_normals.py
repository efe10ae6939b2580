"""The counter-based normal numbers (bluerov_cli.normals): Philox words against Random123's
known answers and a plain transcription, the transform against the normal law, and the same
bits on either engine and in any lane.

The statistical tests use fixed keys, so they are deterministic; each bound is a two-sided
test at the significance ALPHA = 1e-6 (|z| < 4.89 for the normal approximations), chosen
before the draws were looked at: a correct generator fails one with probability 1e-6."""

import math

import numpy as np
import pytest
from scipy import stats

from bluerov_cli import normals
from bluerov_cli.environment import (
    NUMPY_CURRENT_KERNELS,
    BatchEnvironment,
    CurrentModel,
    scenario_stream_keys,
    steps_column,
)
from bluerov_cli.layout import I_CURRENT_X, I_CURRENT_Y, I_NOISE, N_INPUTS

ALPHA = 1e-6
Z = stats.norm.isf(ALPHA / 2)  # 4.89
N_STEPS, N_STREAMS = 2000, 500  # 10^6 steps of noise, three normals each


@pytest.fixture(scope="module")
def noise_draws():
    """(3, N_STEPS, N_STREAMS) noise normals of neighbouring streams 0..499 of seed 7."""
    keys = scenario_stream_keys(7, range(N_STREAMS))[1]
    return np.stack(normals.noise_normals(keys[0], keys[1], steps_column(0, N_STEPS)))


# Random123 1.14, tests/kat_vectors: "philox4x32 10 COUNTER(4) KEY(2) EXPECTED(4)", hex words.
PHILOX4X32_10_KNOWN_ANSWERS = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


def _philox4x32_10_plain(counter, key):
    """Philox4x32-10 on Python integers, transcribed from Salmon et al. (SC 2011), Section 3:
    a loop of rounds, the key bumped after each."""
    c, k = list(counter), list(key)
    for _ in range(10):
        p0, p1 = 0xD2511F53 * c[0], 0xCD9E8D57 * c[2]
        c = [(p1 >> 32) ^ c[1] ^ k[0], p1 & 0xFFFFFFFF, (p0 >> 32) ^ c[3] ^ k[1], p0 & 0xFFFFFFFF]
        k = [(k[0] + 0x9E3779B9) & 0xFFFFFFFF, (k[1] + 0xBB67AE85) & 0xFFFFFFFF]
    return tuple(c)


def _words(*values):
    return [np.array([v], dtype=np.uint64) for v in values]


@pytest.mark.parametrize(("counter", "key", "expected"), PHILOX4X32_10_KNOWN_ANSWERS)
def test_philox_gives_random123s_known_answers(counter, key, expected):
    got = normals.philox4x32(*_words(*counter), *_words(*key))
    assert tuple(int(w[0]) for w in got) == expected
    assert _philox4x32_10_plain(counter, key) == expected


def test_a_streams_blocks_are_philox_of_its_words_and_the_block_number():
    """Block b of the stream (s0, s1): the key is the halves of s0, the counter b's halves and
    then s1's (low first), for streams with every bit pattern and far blocks; the words agree
    with the plain transcription, 40 blocks of 6 streams at once (arrays, as the NumPy engine
    computes them)."""
    rng = np.random.default_rng(11)
    streams = rng.integers(0, 2**64, size=(6, 2), dtype=np.uint64, endpoint=False)
    streams[0], streams[1] = 0, np.uint64(2**64 - 1)
    blocks = np.array([*range(20), 2**32 - 1, 2**32, 2**40 + 12345, 2**64 - 1]
                      + list(range(100, 116)), dtype=np.uint64)[:, None]
    got = np.stack(normals.block_words(streams[:, 0], streams[:, 1], blocks))  # (4, 40, 6)
    for j, block in enumerate(int(b) for b in blocks[:, 0]):
        for k in range(6):
            s0, s1 = (int(w) for w in streams[k])
            counter = (block & 0xFFFFFFFF, block >> 32, s1 & 0xFFFFFFFF, s1 >> 32)
            expected = _philox4x32_10_plain(counter, (s0 & 0xFFFFFFFF, s0 >> 32))
            assert tuple(int(w) for w in got[:, j, k]) == expected


def test_the_current_reads_half_a_block_a_step():
    """Step s of a current stream is the Box-Muller pair of words 0, 1 (s even) or 2, 3 (s odd)
    of block s // 2, as current_normals_of_two_steps gives both from one block."""
    streams = scenario_stream_keys(9, range(5))[0]
    steps = np.arange(0, 40, dtype=np.uint64)[:, None]
    speed, direction = normals.current_normals(streams[0], streams[1], steps)
    pairs = normals.current_normals_of_two_steps(streams[0], streams[1], steps[::2] // 2)
    np.testing.assert_array_equal(speed[0::2], pairs[0])
    np.testing.assert_array_equal(direction[0::2], pairs[1])
    np.testing.assert_array_equal(speed[1::2], pairs[2])
    np.testing.assert_array_equal(direction[1::2], pairs[3])
    w0, w1, w2, w3 = normals.block_words(streams[0], streams[1], np.uint64(3))
    np.testing.assert_array_equal(normals.box_muller(w2, w3)[1], direction[7])


def test_log_is_within_two_ulp_of_the_c_library():
    """fdlibm's log on (0, 1]: the transform's only use, including every power of two and the
    numbers next to 1 (the reduction's edges)."""
    x = np.concatenate([np.random.default_rng(3).uniform(0.0, 1.0, 10**5) + 2.0**-60,
                        2.0 ** -np.arange(0, 60), 1.0 - 2.0 ** -np.arange(1, 53),
                        [math.sqrt(0.5), np.nextafter(math.sqrt(0.5), 1.0), 2.0**-52]])
    reference = np.log(x)
    ulps = np.abs(normals.log_unit(x) - reference) / np.spacing(np.abs(reference) + 1e-300)
    assert np.max(ulps[reference != 0.0]) <= 2.0
    assert normals.log_unit(np.array([1.0]))[0] == 0.0


def test_the_uniform_words_give_the_transforms_extremes():
    """A zero radius word gives u = 1, R = 0; the all-one word u = 2^-32, R = sqrt(64 ln 2);
    the angle's quarter turns give the four signs of (cos, sin)."""
    zero, ones = np.zeros(1, np.uint64), np.full(1, 2**32 - 1, np.uint64)
    assert normals.box_muller(zero, zero)[0][0] == 0.0
    radius = math.sqrt(64 * math.log(2))
    quarter = np.array([q << 30 | 1 << 29 for q in range(4)], dtype=np.uint64)  # f = 1/2: r = 0
    first, second = normals.box_muller(np.repeat(ones, 4), quarter)
    np.testing.assert_allclose(first, [radius, 0.0, -radius, 0.0], rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(second, [0.0, radius, 0.0, -radius], rtol=1e-15, atol=0.0)


def test_moments_of_the_normals(noise_draws):
    """Mean 0, variance 1, skewness 0 and excess kurtosis 0, each within Z of its standard
    error (sqrt(1/N), sqrt(2/N), sqrt(6/N), sqrt(24/N)) over the 3 x 10^6 numbers."""
    z = noise_draws.ravel()
    n = z.size
    assert abs(z.mean()) < Z * math.sqrt(1 / n)
    assert abs(z.var() - 1.0) < Z * math.sqrt(2 / n)
    assert abs(stats.skew(z)) < Z * math.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < Z * math.sqrt(24 / n)


@pytest.mark.parametrize("threshold", [2.0, 3.0, 4.0])
def test_tails_of_the_normals(noise_draws, threshold):
    """P(|z| > t) = 2 Phi(-t) (scipy): the count of exceedances passes a two-sided exact
    binomial test at ALPHA (at t = 4, 190 expected of 3 x 10^6)."""
    z = noise_draws.ravel()
    exceed = int(np.count_nonzero(np.abs(z) > threshold))
    assert stats.binomtest(exceed, z.size, 2 * stats.norm.sf(threshold)).pvalue > ALPHA


def test_chi_square_of_binned_normals(noise_draws):
    """100 bins of equal normal probability (scipy's quantiles), each component separately:
    Pearson's chi-square p-value above ALPHA."""
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 101))
    for component in noise_draws:
        counts = np.histogram(component, bins=edges)[0]
        assert stats.chisquare(counts).pvalue > ALPHA


def _correlation(a, b):
    a, b = a - a.mean(), b - b.mean()
    return float(np.sum(a * b) / math.sqrt(np.sum(a * a) * np.sum(b * b)))


def test_no_correlation_across_steps_components_or_neighbouring_streams(noise_draws):
    """Sample correlations within Z / sqrt(N) of 0: along a stream at lags 1 to 5, between the
    three components of a step, between streams k and k + 1 (keys of neighbouring integers),
    and between the current and the noise stream of one scenario."""
    x, y, yaw = noise_draws
    for lag in range(1, 6):
        r = _correlation(x[lag:].ravel(), x[:-lag].ravel())
        assert abs(r) < Z / math.sqrt(x[lag:].size)
    for a, b in ((x, y), (x, yaw), (y, yaw), (x[:, 1:], x[:, :-1]), (yaw[:, 1:], yaw[:, :-1])):
        assert abs(_correlation(a.ravel(), b.ravel())) < Z / math.sqrt(a.size)
    current = scenario_stream_keys(7, range(N_STREAMS))[0]
    speed, direction = normals.current_normals(current[0], current[1], steps_column(0, N_STEPS))
    for a, b in ((speed, direction), (speed, x), (direction, y)):
        assert abs(_correlation(a.ravel(), b.ravel())) < Z / math.sqrt(a.size)


@pytest.fixture(scope="module")
def compiled():
    pytest.importorskip("numba")
    from bluerov_cli import _normals_kernels

    return _normals_kernels


def _keys_and_scales(n, seed=5):
    rng = np.random.default_rng(seed)
    keys = rng.integers(0, 2**64, size=(2, n), dtype=np.uint64, endpoint=False)
    return keys, rng.uniform(0.1, 2.0, size=(3, n))


@pytest.mark.parametrize(("first", "steps"), [(995, 30), (994, 30), (0, 1), (7, 1), (8, 2),
                                              (2**33 + 1, 5), (12, 0)])
def test_compiled_normals_are_numpys_bits(compiled, first, steps):
    """Both kernels on 13 scenarios (SIMD lanes and a scalar remainder), windows from odd and
    even steps, of odd and even lengths (one, none, past 2^32 blocks): the bits NumPy computes,
    for the current's innovations and the packed noise rows; the other packed rows untouched;
    a zero sigma gives +0.0."""
    keys, scale = _keys_and_scales(13)
    scale[2, 4] = 0.0
    numpy_innovation, compiled_innovation = np.zeros((steps, 2, 13)), np.zeros((steps, 2, 13))
    NUMPY_CURRENT_KERNELS.current_innovations(keys, first, scale[:2], numpy_innovation)
    compiled.current_innovations(keys, first, np.ascontiguousarray(scale[:2]),
                                 compiled_innovation)
    assert np.array_equal(numpy_innovation, compiled_innovation)
    numpy_packed, compiled_packed = (np.full((steps, N_INPUTS, 13), 7.0) for _ in range(2))
    NUMPY_CURRENT_KERNELS.measurement_noise(keys, first, scale, numpy_packed)
    compiled.measurement_noise(keys, first, scale, compiled_packed)
    assert np.array_equal(numpy_packed, compiled_packed)
    noise_rows = slice(I_NOISE, I_NOISE + 3)
    assert np.all(np.delete(compiled_packed, np.arange(N_INPUTS)[noise_rows], axis=1) == 7.0)
    assert np.all(np.signbit(compiled_packed[:, I_NOISE + 2, 4]) == 0)
    assert np.all(compiled_packed[:, I_NOISE + 2, 4] == 0.0)


def test_compiled_words_are_numpys(compiled):
    """The compiled Philox (vectorised over scenarios) gives the words NumPy computes, for
    streams with every bit pattern and a block past 2^32."""
    from numba import njit

    @njit
    def words(keys, block, out):
        for k in range(keys.shape[1]):
            w0, w1, w2, w3 = normals.block_words(keys[0, k], keys[1, k], np.uint64(block))
            out[0, k], out[1, k], out[2, k], out[3, k] = w0, w1, w2, w3

    keys, _ = _keys_and_scales(9)
    keys[:, 0], keys[:, 1] = 0, np.uint64(2**64 - 1)
    for block in (17, 2**32 + 5):
        out = np.zeros((4, 9), dtype=np.uint64)
        words(keys, block, out)
        np.testing.assert_array_equal(out, np.stack(normals.block_words(keys[0], keys[1],
                                                                        np.uint64(block))))


@pytest.mark.parametrize("kernel", ["measurement_noise", "current_innovations"])
def test_a_scenarios_numbers_do_not_depend_on_its_lane_batch_or_window(compiled, kernel):
    """A column's numbers computed alone, at every position of batches of 1 to 17 scenarios
    (so in each vector lane and in the scalar remainder), and in windows starting anywhere
    (odd and even steps: the current reads one block for two steps)."""
    keys, scale = _keys_and_scales(17)
    fill, rows = getattr(compiled, kernel), N_INPUTS if kernel == "measurement_noise" else 2
    scale = np.ascontiguousarray(scale[:rows])
    whole = np.zeros((24, rows, 17))
    fill(keys, 0, scale, whole)
    for n in (1, 3, 4, 5, 8, 17):
        for first in range(0, 17 - n + 1, 3):
            part = np.zeros((24, rows, n))
            columns = slice(first, first + n)
            fill(np.ascontiguousarray(keys[:, columns]), 0,
                 np.ascontiguousarray(scale[:, columns]), part)
            assert np.array_equal(part, whole[:, :, columns])
    for cuts in ((1,), (2,), (7,), (8, 9), (13, 14, 20)):
        edges = [0, *cuts, 24]
        pieces = [np.zeros((b - a, rows, 17)) for a, b in zip(edges, edges[1:])]
        for a, piece in zip(edges, pieces):
            fill(keys, a, scale, piece)
        assert np.array_equal(np.concatenate(pieces), whole)


def test_the_environment_gives_the_same_inputs_on_either_engine(compiled):
    """BatchEnvironment with NumPy's and the compiled kernels over 2.5 windows: the noise rows
    bit for bit, the current's within the compiled cos and sin's 2 ulp."""
    from bluerov_cli.engines import engine

    currents = [CurrentModel(1.0, 30.0, 0.1), CurrentModel(0.5, 100.0, 0.0),
                CurrentModel(1.5, -20.0, 0.2, 10.0)]
    sigma = np.array([[1e-3, 0.0, 2e-3], [1e-3, 0.0, 2e-3], [1e-5, 0.0, 2e-5]])
    environments = [BatchEnvironment(currents, sigma, seed=3, indices=[(1, 2, 0), 4, 5],
                                     dt=0.01, block_steps=40, kernels=kernels)
                    for kernels in (NUMPY_CURRENT_KERNELS, engine("numba").current_kernels)]
    for step in range(0, 100, 40):
        numpy_block, compiled_block = (e.block(step) for e in environments)
        noise = slice(I_NOISE, I_NOISE + 3)
        assert np.array_equal(numpy_block[:, noise], compiled_block[:, noise])
        assert np.all(compiled_block[:, noise, 1] == 0.0)
        for row in (I_CURRENT_X, I_CURRENT_Y):
            np.testing.assert_allclose(compiled_block[:, row], numpy_block[:, row], rtol=1e-14,
                                       atol=1e-15)


@pytest.mark.parametrize("engine_name", ["numpy", "numba"])
def test_columns_sharing_streams_get_the_inputs_each_gets_alone(engine_name):
    """24 columns on 4 streams (the tuner's candidates share their samples' streams), noise
    levels of their own (zero included) and currents of their own: drawn once per stream and
    scaled per column, every input of 2.5 windows (odd window starts, the vector lanes and the
    remainder) is the bits of the column's own environment, the sign of zeros included."""
    from bluerov_cli.engines import engine

    if engine_name == "numba":
        pytest.importorskip("numba")
    kernels = engine(engine_name).current_kernels
    n = 24
    currents = [CurrentModel(0.5 + 0.1 * (k % 5), 30.0 * k, 0.1 * (k % 3), 5.0 + k)
                for k in range(n)]
    sigma = np.array([[1e-3 * (k % 4), 1e-3 * (k % 4), 2e-5 * (k % 4)] for k in range(n)]).T
    indices = [(3, k % 4) for k in range(n)]
    shared = BatchEnvironment(currents, sigma, seed=5, indices=indices, dt=0.01, block_steps=37,
                              kernels=kernels)
    assert shared._shared_noise is not None and shared._shared_current is not None
    alone = [BatchEnvironment([currents[k]], sigma[:, k:k + 1], seed=5, indices=[indices[k]],
                              dt=0.01, block_steps=37, kernels=kernels) for k in range(n)]
    assert all(e._shared_noise is None for e in alone)
    assert shared.window_steps == alone[0].window_steps == 37  # windows from 0, 37, 74
    for step in range(0, 92, 37):
        block = shared.block(step).copy()
        for k, environment in enumerate(alone):
            own = environment.block(step)
            assert np.array_equal(block[:, :, k].view(np.uint64),
                                  own[:, :, 0].view(np.uint64)), (step, k)
