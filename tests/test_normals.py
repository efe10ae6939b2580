"""The counter-based normal numbers (bluerov_cli.normals): Philox words against NumPy's, the
transform against the normal law, and the same bits on either engine and in any lane.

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


def test_step_words_are_numpys_philox_stream():
    """Step s of a stream is the s-th block of four words of numpy.random.Philox(key=key)
    (Philox4x64-10, as Random123 computes it), for keys with every bit pattern, and far steps
    (NumPy's counter advanced by ``advance``)."""
    rng = np.random.default_rng(11)
    keys = rng.integers(0, 2**64, size=(6, 2), dtype=np.uint64, endpoint=False)
    keys[0] = 0
    keys[1] = np.uint64(2**64 - 1)
    steps = np.arange(40, dtype=np.uint64)
    for key in keys:
        words = np.stack(normals.step_words(np.full(40, key[0]), np.full(40, key[1]), steps))
        np.testing.assert_array_equal(words.T.ravel(), np.random.Philox(key=key).random_raw(160))
        far = 2**40 + 12345
        expected = np.random.Philox(key=key).advance(far).random_raw(4)
        got = normals.step_words(key[:1], key[1:], np.array([far], dtype=np.uint64))
        np.testing.assert_array_equal(np.ravel(got), expected)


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
    """All-zero radius bits give u = 1, R = 0; all-one bits u = 2^-52, R = sqrt(104 ln 2); the
    angle's quarter turns give the four signs of (cos, sin)."""
    zero, ones = np.zeros(1, np.uint64), np.full(1, 2**64 - 1, np.uint64)
    assert normals.box_muller(zero, zero)[0][0] == 0.0
    radius = math.sqrt(104 * math.log(2))
    quarter = np.array([q << 62 | 1 << 61 for q in range(4)], dtype=np.uint64)  # f = 1/2: r = 0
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


def test_compiled_normals_are_numpys_bits(compiled):
    """Both kernels on 13 scenarios (SIMD lanes and a scalar remainder) and 30 steps from step
    995: the bits NumPy computes, for the current's innovations and the packed noise rows;
    the other packed rows untouched; a zero sigma gives +0.0."""
    keys, scale = _keys_and_scales(13)
    scale[2, 4] = 0.0
    numpy_innovation, compiled_innovation = np.zeros((30, 2, 13)), np.zeros((30, 2, 13))
    NUMPY_CURRENT_KERNELS.current_innovations(keys, 995, scale[:2], numpy_innovation)
    compiled.current_innovations(keys, 995, np.ascontiguousarray(scale[:2]), compiled_innovation)
    assert np.array_equal(numpy_innovation, compiled_innovation)
    numpy_packed, compiled_packed = (np.full((30, N_INPUTS, 13), 7.0) for _ in range(2))
    NUMPY_CURRENT_KERNELS.measurement_noise(keys, 995, scale, numpy_packed)
    compiled.measurement_noise(keys, 995, scale, compiled_packed)
    assert np.array_equal(numpy_packed, compiled_packed)
    noise_rows = slice(I_NOISE, I_NOISE + 3)
    assert np.all(np.delete(compiled_packed, np.arange(N_INPUTS)[noise_rows], axis=1) == 7.0)
    assert np.all(np.signbit(compiled_packed[:, I_NOISE + 2, 4]) == 0)
    assert np.all(compiled_packed[:, I_NOISE + 2, 4] == 0.0)


def test_compiled_words_are_numpys_philox(compiled):
    """The compiled Philox (32-bit halves, vectorised) gives NumPy's words."""
    from numba import njit

    @njit
    def words(keys, step, out):
        for k in range(keys.shape[1]):
            out[:, k] = normals.step_words(keys[0, k], keys[1, k], np.uint64(step))

    keys, _ = _keys_and_scales(9)
    out = np.zeros((4, 9), dtype=np.uint64)
    words(keys, 17, out)
    for k in range(9):
        expected = np.random.Philox(key=keys[:, k]).random_raw(72)[68:]
        np.testing.assert_array_equal(out[:, k], expected)


def test_a_scenarios_numbers_do_not_depend_on_its_lane_batch_or_window(compiled):
    """A column's numbers computed alone, at every position of batches of 1 to 17 scenarios
    (so in each vector lane and in the scalar remainder), and in windows starting anywhere."""
    keys, scale = _keys_and_scales(17)
    whole = np.zeros((24, N_INPUTS, 17))
    compiled.measurement_noise(keys, 0, scale, whole)
    for n in (1, 3, 4, 5, 8, 17):
        for first in range(0, 17 - n + 1, 3):
            part = np.zeros((24, N_INPUTS, n))
            columns = slice(first, first + n)
            compiled.measurement_noise(np.ascontiguousarray(keys[:, columns]), 0,
                                       np.ascontiguousarray(scale[:, columns]), part)
            assert np.array_equal(part, whole[:, :, columns])
    for split in (1, 7, 13):
        head, tail = np.zeros((split, N_INPUTS, 17)), np.zeros((24 - split, N_INPUTS, 17))
        compiled.measurement_noise(keys, 0, scale, head)
        compiled.measurement_noise(keys, split, scale, tail)
        assert np.array_equal(np.concatenate([head, tail]), whole)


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
