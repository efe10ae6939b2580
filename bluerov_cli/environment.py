"""Ocean current and measurement noise, with one random stream per scenario.

Current (DESIGN §2): speed ``U_c`` and direction ``beta_c`` (toward which the water flows,
measured from +x) are independent stationary first-order Gauss-Markov processes with mean
``mu``, standard deviation ``cv |mu|`` and correlation time ``T_c``, advanced once per step by the
exact discretisation ``x_{k+1} = mu + a (x_k - mu) + sigma sqrt(1 - a^2) w_k``,
``a = exp(-dt/T_c)``; the first value is drawn from the stationary law.

Measurement noise (Section 5 of the paper): ``eta_meas = eta + n``, ``n ~ N(0, diag(sigma^2))``,
drawn once per step and held over it.

Randomness (DESIGN §3): one ``numpy.random.SeedSequence(seed)`` per run; a scenario with the
stream key ``key`` (a tuple of integers) uses the stream ``spawn_key=key``, split into a current
stream ``(*key, 0)`` and a noise stream ``(*key, 1)``. ``bluerov run`` keys sample ``k`` by
``(k,)``; a sweep keys each scenario by its environment (:func:`environment_stream_key`), so that
scenarios that differ only in their controller draw the same current and noise (common random
numbers). Each stream is a counter-based Philox4x32-10 generator (:mod:`bluerov_cli.normals`,
the stream version :data:`STREAM_VERSION`): the normal numbers of step ``s`` are a function of
the stream's key and ``s`` alone, computed for every scenario of a window of steps at once, so a
scenario's inputs do not depend on the batch, the window or the lane it is computed in.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bluerov_cli.dynamics import StepInputs, cos_sin
from bluerov_cli.layout import I_CURRENT_X, I_CURRENT_Y, I_NOISE, N_INPUTS
from bluerov_cli.normals import current_normals, noise_normals

NOISE_LEVELS = {
    "off": (0.0, 0.0, 0.0),
    "lv1": (0.001, 0.001, 1e-5),  # Section 5, "Level 1" [m, m, rad]
    "lv2": (0.002, 0.002, 2e-5),  # Section 5, "Level 2"
}
"""Measurement-noise standard deviations per level [m, m, rad]."""

BLOCK_STEPS = 1000
"""Steps that a window of prepared inputs divides (:func:`window_steps`): windows of one batch
size line up with those of another every ``BLOCK_STEPS`` steps."""

WINDOW_BYTES = 1 << 20
"""Most memory [bytes] the packed inputs of a window of steps take: small enough to stay in the
processor's cache while the steps read them (at 1024 scenarios a block of 1000 steps would take
41 MB)."""


def window_steps(block_steps: int, n_scenarios: int) -> int:
    """Steps of inputs prepared at a time: the largest divisor of ``block_steps`` whose packed
    inputs fit in :data:`WINDOW_BYTES`, and at least 1."""
    step_bytes = N_INPUTS * n_scenarios * np.dtype(float).itemsize
    fitting = [d for d in range(1, block_steps + 1)
               if block_steps % d == 0 and d * step_bytes <= WINDOW_BYTES]
    return max(fitting, default=1)


@dataclass(frozen=True)
class CurrentModel:
    """Gauss-Markov current of one scenario.

    Parameters
    ----------
    speed_mps : float
        Mean speed ``U_c`` [m/s], not negative.
    heading_deg : float
        Mean direction ``beta_c`` toward which the current flows, from +x [deg].
    cv : float
        Coefficient of variation [-]: standard deviation over ``|mean|`` of speed and direction.
    correlation_time_s : float
        ``T_c`` [s], positive.
    """

    speed_mps: float
    heading_deg: float
    cv: float = 0.0
    correlation_time_s: float = 30.0

    def __post_init__(self):
        for name in ("speed_mps", "heading_deg", "cv", "correlation_time_s"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if self.speed_mps < 0:
            raise ValueError(f"speed_mps must not be negative, got {self.speed_mps}")
        if self.cv < 0:
            raise ValueError(f"cv must not be negative, got {self.cv}")
        if self.correlation_time_s <= 0:
            raise ValueError(f"correlation_time_s must be positive, got {self.correlation_time_s}")

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)

    @property
    def is_constant(self) -> bool:
        return self.cv == 0.0

    @property
    def mean_velocity(self) -> np.ndarray:
        """Mean earth-frame current velocity ``U_c (cos beta_c, sin beta_c)`` [m/s]."""
        return self.speed_mps * np.array([math.cos(self.heading_rad), math.sin(self.heading_rad)])


def current_step(speed_deviation, heading_deviation, a, speed_innovation, heading_innovation,
                 mean_speed, mean_heading):
    """One step of the Gauss-Markov recursion of the current, and the velocity it gives.

    ``d_j = a d_{j-1} + innovation_j`` for the deviations of speed and direction from their
    means, then ``U_c = mu_U + d_U``, ``beta_c = mu_beta + d_beta`` and the velocity
    ``U_c (cos beta_c, sin beta_c)``. Element by element: NumPy applies it to rows of
    scenarios, the compiled engine to one scenario's numbers.

    Parameters
    ----------
    speed_deviation, heading_deviation : float or numpy.ndarray
        Deviations at the step before [m/s, rad].
    a : float or numpy.ndarray
        ``exp(-dt/T_c)`` [-].
    speed_innovation, heading_innovation : float or numpy.ndarray
        ``sigma sqrt(1 - a^2) w_j`` [m/s, rad].
    mean_speed, mean_heading : float or numpy.ndarray
        ``mu_U`` [m/s] and ``mu_beta`` [rad].

    Returns
    -------
    tuple
        Deviations of speed [m/s] and direction [rad] at this step, and the earth-frame
        velocity ``(v_x, v_y)`` [m/s].
    """
    speed_deviation = speed_deviation * a + speed_innovation
    heading_deviation = heading_deviation * a + heading_innovation
    cos_heading, sin_heading = cos_sin(heading_deviation + mean_heading)
    speed = speed_deviation + mean_speed
    return speed_deviation, heading_deviation, cos_heading * speed, sin_heading * speed


def current_velocity(speed_deviation, heading_deviation, a, innovation, mean, packed):
    """Current velocity over a run of steps, from :func:`current_step` on rows (NumPy).

    Parameters
    ----------
    speed_deviation, heading_deviation : numpy.ndarray, shape (n,)
        Deviations of speed [m/s] and direction [rad] before the steps; updated in place to
        those of the last. Two arrays, not rows of one: the compiled engine's loop
        vectorises only if what it updates in place cannot overlap.
    a : numpy.ndarray, shape (n,)
        ``exp(-dt/T_c)`` [-].
    innovation : numpy.ndarray, shape (b, 2, n)
        ``sigma sqrt(1 - a^2) w_j`` of speed [m/s] and direction [rad], step by step.
    mean : numpy.ndarray, shape (2, n)
        Mean speed [m/s] and direction [rad].
    packed : numpy.ndarray, shape (b, N_INPUTS, n)
        Packed inputs of the steps: the current's rows (``I_CURRENT_X``, ``I_CURRENT_Y``)
        are written [m/s].
    """
    for j in range(innovation.shape[0]):
        (speed_deviation[:], heading_deviation[:], packed[j, I_CURRENT_X],
         packed[j, I_CURRENT_Y]) = current_step(speed_deviation, heading_deviation, a,
                                                innovation[j, 0], innovation[j, 1], mean[0],
                                                mean[1])


def steps_column(first_step: int, n_steps: int) -> np.ndarray:
    """Steps ``first_step`` to ``first_step + n_steps - 1`` as a (n_steps, 1) uint64 column, the
    counters of the rows of a window."""
    return np.arange(first_step, first_step + n_steps, dtype=np.uint64)[:, None]


def current_innovations(keys, first_step, scale, innovation):
    """``innovation[j, i, k] = scale[i, k] z_i`` of the normals ``z`` (speed, direction) of step
    ``first_step + j`` of the current stream ``keys[:, k]`` (NumPy).

    Parameters
    ----------
    keys : numpy.ndarray, shape (2, n), uint64
        Words of the scenarios' current streams (:func:`scenario_stream_keys`).
    first_step : int
        Step of the first row.
    scale : numpy.ndarray, shape (2, n)
        ``sigma sqrt(1 - a^2)`` of speed [m/s] and direction [rad].
    innovation : numpy.ndarray, shape (m, 2, n)
        Written [m/s, rad].
    """
    speed, direction = current_normals(keys[0], keys[1],
                                       steps_column(first_step, innovation.shape[0]))
    np.multiply(speed, scale[0], out=innovation[:, 0])
    np.multiply(direction, scale[1], out=innovation[:, 1])


def measurement_noise(keys, first_step, sigma, packed):
    """``packed[j, I_NOISE + i, k] = sigma[i, k] z_i + 0`` of the normals ``z`` (x, y, yaw) of
    step ``first_step + j`` of the noise stream ``keys[:, k]`` (NumPy); ``+ 0`` makes the noise
    of a scenario without any ``+0.0``, never ``-0.0``.

    Parameters
    ----------
    keys : numpy.ndarray, shape (2, n), uint64
        Words of the scenarios' noise streams (:func:`scenario_stream_keys`).
    first_step : int
        Step of the first row.
    sigma : numpy.ndarray, shape (3, n)
        Standard deviations [m, m, rad].
    packed : numpy.ndarray, shape (m, N_INPUTS, n)
        Packed inputs of the steps: the noise rows are written [m, m, rad].
    """
    normals = noise_normals(keys[0], keys[1], steps_column(first_step, packed.shape[0]))
    for row, z in enumerate(normals):
        packed[:, I_NOISE + row] = z * sigma[row] + 0.0


def scale_shared_normals(source, stream_of, scale, out, first_row, add_zero):
    """``out[j, first_row + i, k] = source[j, first_row + i, stream_of[k]] scale[i, k]`` (``+ 0``
    with ``add_zero``) for every step ``j``, row ``i < len(scale)`` and column ``k`` (NumPy): the
    normal numbers of streams shared by several columns, drawn once per stream into ``source``
    with unit scales and scaled for each column as :func:`current_innovations` and
    :func:`measurement_noise` scale their own. The same bits: the unit scale's product is exact
    and its ``+ 0`` only turns ``-0.0`` into ``+0.0``, as the column's own ``+ 0`` does anyway.

    Parameters
    ----------
    source : numpy.ndarray, shape (m, rows, u)
        Normal numbers of the ``u`` distinct streams with unit scales (``z``, or ``z + 0``).
    stream_of : numpy.ndarray, shape (n,), int64
        Each column's stream in ``source``.
    scale : numpy.ndarray, shape (r, n)
        Each column's scale of rows ``first_row`` to ``first_row + r - 1``.
    out : numpy.ndarray, shape (m, rows, n)
        Written in those rows.
    first_row : int
        First row written.
    add_zero : bool
        Add ``+ 0`` (as the measurement noise does, so that no noise is ``-0.0``).
    """
    rows = slice(first_row, first_row + scale.shape[0])
    scaled = source[:, rows][:, :, stream_of] * scale
    out[:, rows] = scaled + 0.0 if add_zero else scaled


def shared_streams(keys):
    """``(distinct, stream_of)``: the distinct streams (2, u) among the columns of ``keys``
    (2, n) uint64 and each column's position among them (n,), or None when fewer than half of
    the columns would be spared their own draws (``2 u > n``; then each column draws its own:
    the extra pass that scales the shared numbers costs about a tenth of a column's draws, and
    its buffers add to the window's memory). The tuner's candidates share their samples'
    streams: 1,008 columns, 16 streams."""
    distinct, stream_of = np.unique(keys, axis=1, return_inverse=True)
    if 2 * distinct.shape[1] > keys.shape[1]:
        return None
    return np.ascontiguousarray(distinct), np.ascontiguousarray(stream_of.ravel(), dtype=np.int64)


@dataclass(frozen=True)
class CurrentKernels:
    """An engine's functions that compute the inputs of a window of steps (the same numbers on
    either engine, but for the last bits of cos and sin, :func:`bluerov_cli.dynamics.cos_sin`).

    Attributes
    ----------
    current_velocity : callable
        :func:`current_velocity`, or a compiled copy.
    current_innovations : callable
        :func:`current_innovations`, or a compiled copy (the same bits).
    measurement_noise : callable
        :func:`measurement_noise`, or a compiled copy (the same bits).
    scale_shared_normals : callable
        :func:`scale_shared_normals`, or a compiled copy (the same bits).
    """

    current_velocity: Callable
    current_innovations: Callable
    measurement_noise: Callable
    scale_shared_normals: Callable


NUMPY_CURRENT_KERNELS = CurrentKernels(current_velocity, current_innovations, measurement_noise,
                                       scale_shared_normals)

STREAM_VERSION = 3
"""Version of the random streams' generator, recorded in every manifest: 1 was NumPy's PCG64
with its ziggurat normals, drawn scenario by scenario; 2 was Philox4x64-10, a block of four
64-bit words per step of each stream, with a Box-Muller transform of 52-bit uniforms; 3 is
Philox4x32-10 with the Box-Muller transform of 32-bit words of :mod:`bluerov_cli.normals`
(one block for two steps of the current, one and a half Box-Muller pairs a step of noise)."""


STREAM_KEY_VERSION = 1
"""Version of the recipe of :func:`environment_stream_key` (sweep manifests record it: a sweep's
random draws change with it)."""


def environment_stream_key(*, current: CurrentModel, noise_sigma, setpoint, initial_state,
                           duration_s: float, dt_s: float, sample: int) -> tuple[int, int, int]:
    """The stream key of Monte Carlo sample ``sample`` of an environment: ``(low, high, sample)``.

    ``low`` and ``high`` are the two 32-bit words of a 63-bit digest (the first eight bytes of
    the SHA-256, little-endian, of the conditions as canonical JSON text, floats written
    exactly) of the conditions a scenario's draws are made in: the current process (mean speed
    [m/s] and direction [deg], cv [-], correlation time [s]), the noise standard deviations
    [m, m, rad], the set-point [m, m, rad], the initial state [m, m, rad, m/s, m/s, rad/s],
    the duration and the step [s]. Not the controller (gains, mode, objective), the vehicle,
    the case's name or its position in a sweep: scenarios that differ only in those draw the
    same current and noise. Three words below 2**32 each, so the streams' seeds are computed
    in one batch (:func:`scenario_stream_keys`).
    """
    conditions = {
        "current": [current.speed_mps, current.heading_deg, current.cv,
                    current.correlation_time_s],
        "noise_sigma": [float(v) for v in noise_sigma],
        "setpoint": [float(v) for v in setpoint],
        "initial_state": [float(v) for v in initial_state],
        "duration_s": float(duration_s), "dt_s": float(dt_s)}
    text = json.dumps(conditions, sort_keys=True, separators=(",", ":"))
    digest = int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") >> 1
    return (digest & 0xFFFFFFFF, digest >> 32, int(sample))


def scenario_stream_keys(seed: int, keys) -> np.ndarray:
    """Stream words (2, 2, n) uint64 of the current (``[0]``) and noise (``[1]``) streams of
    each scenario stream key in ``keys`` of a run seeded with ``seed``: column ``k`` of
    ``[child]`` is ``SeedSequence(seed, spawn_key=(*key, child)).generate_state(2, uint64)``
    (also the key ``numpy.random.Philox`` takes from that sequence); the Philox4x32 key and
    counter they give are in :mod:`bluerov_cli.normals`.

    A key is a tuple of non-negative integers (an integer ``k`` stands for ``(k,)``). The words
    are computed for all keys of one length at once (:func:`_seed_sequence_words`, NumPy's
    algorithm, tested against it): building each ``SeedSequence`` costs some 35 µs, which at
    60 s scenarios is 6 % of the run.
    """
    keys = [(int(k),) if isinstance(k, int | np.integer) else tuple(int(w) for w in k)
            for k in keys]
    philox_keys = np.zeros((2, 2, len(keys)), dtype=np.uint64)
    by_length: dict = {}
    for position, key in enumerate(keys):
        if seed < 0 or any(not 0 <= w < 2**32 for w in key):  # not one word each: NumPy's own
            for child in (0, 1):
                philox_keys[child, :, position] = np.random.SeedSequence(
                    seed, spawn_key=(*key, child)).generate_state(2, np.uint64)
        else:
            by_length.setdefault(len(key), []).append(position)
    for positions in by_length.values():
        words = np.array([(*keys[p], child) for p in positions for child in (0, 1)],
                         dtype=np.uint32)
        state = _seed_sequence_words(seed, words)[:, :2]  # the first words do not depend on
        for child in (0, 1):                               # how many are generated
            philox_keys[child][:, positions] = state[child::2].T
    return philox_keys


# numpy.random.SeedSequence's constants (numpy/random/bit_generator.pyx) and pool of 4 words.
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R, _XSHIFT, _POOL_SIZE = 0xCA01F9DD, 0x4973F715, 16, 4


def _hasher(initial: int, multiplier: int):
    """NumPy's ``hashmix`` on uint32 arrays, with its hash constant: it starts at ``initial``
    and is multiplied by ``multiplier`` at each call, whatever the values, so one Python int
    serves every key at once. ``SeedSequence`` hashes entropy into its pool with one such
    sequence of constants and the pool out into the state words with another."""
    hash_const = initial

    def hash_words(value):
        nonlocal hash_const
        value = value ^ np.uint32(hash_const)
        hash_const = hash_const * multiplier & 0xFFFFFFFF
        value = value * np.uint32(hash_const)  # uint32 arrays: products modulo 2^32
        return value ^ (value >> np.uint32(_XSHIFT))

    return hash_words


def _seed_sequence_words(seed: int, spawn_keys: np.ndarray) -> np.ndarray:
    """``SeedSequence(seed, spawn_key=key).generate_state(4, np.uint64)`` of each row of
    ``spawn_keys`` (m, w), uint32: NumPy's mixing, on all the keys at once.

    The seed's entropy is its 32-bit words from the lowest, padded with zeros to the pool size
    (because there is a spawn key), followed by the key's words; each is hashed into the pool
    and mixed with every other pool word, and the pool is hashed out into eight 32-bit words,
    paired little-endian into four 64-bit words. Returns an (m, 4) uint64 array.
    """
    run = [(seed >> (32 * i)) & 0xFFFFFFFF for i in range(max(1, -(-seed.bit_length() // 32)))]
    run += [0] * (_POOL_SIZE - len(run))
    m = len(spawn_keys)
    entropy = [np.full(m, word, dtype=np.uint32) for word in run]
    entropy += [spawn_keys[:, j].astype(np.uint32) for j in range(spawn_keys.shape[1])]
    hashmix = _hasher(_INIT_A, _MULT_A)

    def mix(x, y):
        result = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
        return result ^ (result >> np.uint32(_XSHIFT))

    pool = [hashmix(entropy[i]) for i in range(_POOL_SIZE)]
    for source in range(_POOL_SIZE):
        for target in range(_POOL_SIZE):
            if source != target:
                pool[target] = mix(pool[target], hashmix(pool[source]))
    for source in range(_POOL_SIZE, len(entropy)):
        for target in range(_POOL_SIZE):
            pool[target] = mix(pool[target], hashmix(entropy[source]))

    hash_out = _hasher(_INIT_B, _MULT_B)
    state = [hash_out(pool[i % _POOL_SIZE]).astype(np.uint64) for i in range(8)]
    return np.stack([state[2 * i] | state[2 * i + 1] << np.uint64(32) for i in range(4)], axis=1)


class BatchEnvironment:
    """Inputs of a batch of scenarios, held per step.

    The inputs are prepared window by window (:func:`window_steps`), steps in order, the normal
    numbers of every scenario of a window at once; the window changes no number, only when it
    is computed.

    Parameters
    ----------
    currents : sequence of CurrentModel
        One per scenario.
    noise_sigma : numpy.ndarray, shape (3, n)
        Standard deviations of the measurement noise [m, m, rad].
    seed : int
        Seed of the run.
    indices : sequence of int or tuple of int
        Stream key of each column (:func:`scenario_stream_keys`).
    dt : float
        Step [s].
    block_steps : int
        Steps that a window divides (:func:`window_steps`).
    kernels : CurrentKernels
        The engine's functions that evaluate the current and draw the normal numbers
        (:attr:`bluerov_cli.engines.Engine.current_kernels`; NumPy's by default).
    """

    def __init__(self, currents, noise_sigma, *, seed, indices, dt, block_steps=BLOCK_STEPS,
                 kernels: CurrentKernels = NUMPY_CURRENT_KERNELS):
        self.currents = list(currents)
        n = len(self.currents)
        self.noise_sigma = np.ascontiguousarray(np.reshape(noise_sigma, (3, n)), dtype=float)
        self.indices = list(indices)
        if len(self.indices) != n:
            raise ValueError("one scenario index per current is needed")
        self.dt = float(dt)
        self.block_steps = int(block_steps)
        self.window_steps = window_steps(self.block_steps, n)
        self.seed = int(seed)
        self._kernels = kernels
        current_keys, noise_keys = scenario_stream_keys(self.seed, self.indices)
        self._current_keys = np.ascontiguousarray(current_keys)
        self._noise_keys = np.ascontiguousarray(noise_keys)
        self._noisy = np.any(self.noise_sigma > 0, axis=0)
        self._varying = np.array([not c.is_constant for c in self.currents], dtype=bool)
        # streams shared by columns (the tuner's candidates): their numbers drawn once each
        self._shared_current = shared_streams(self._current_keys)
        self._shared_noise = shared_streams(self._noise_keys)

        mean_speed = np.array([c.speed_mps for c in self.currents])
        mean_heading = np.array([c.heading_rad for c in self.currents])
        self._mean = np.stack([mean_speed, mean_heading])  # (2, n)
        cv = np.array([c.cv for c in self.currents])
        self._sigma = cv * np.abs(self._mean)  # (2, n)
        tc = np.array([c.correlation_time_s for c in self.currents])
        self._a = np.exp(-self.dt / tc)  # (n,)
        self._innovation_scale = self._sigma * np.sqrt(1.0 - self._a**2)  # (2, n)
        self._deviation = None  # (n,) twice: speed and direction deviations at the last step

        w = self.window_steps
        self._window_start = None  # first step of the window of inputs held
        # kept from window to window: fresh large arrays would cost their page faults again
        self._innovation = np.zeros((w, 2, n)) if self._varying.any() else None
        self._packed = np.zeros((w, N_INPUTS, n))  # per step: current x, y and noise rows
        self._current_x = self._packed[:, I_CURRENT_X]
        self._current_y = self._packed[:, I_CURRENT_Y]
        self._inputs = [StepInputs.from_packed(self._packed[j]) for j in range(w)]
        if self._innovation is not None and self._shared_current is not None:
            u = self._shared_current[0].shape[1]
            self._shared_innovation, self._unit_scale = np.zeros((w, 2, u)), np.ones((2, u))
        if self._shared_noise is not None:
            u = self._shared_noise[0].shape[1]
            self._shared_packed, self._unit_sigma = np.zeros((w, N_INPUTS, u)), np.ones((3, u))
        if not self._varying.any():  # the velocity of every step, as a varying current's
            kernels.current_velocity(np.zeros(n), np.zeros(n), self._a, np.zeros((1, 2, n)),
                                     self._mean, self._packed[:1])
            self._current_x[1:] = self._current_x[0]
            self._current_y[1:] = self._current_y[0]

    def __call__(self, step: int) -> StepInputs:
        """Inputs held over step ``step`` (from ``t = step dt``); steps are taken in order."""
        return self._inputs[self._position(step)]

    def block(self, step: int) -> np.ndarray:
        """Packed inputs (m, N_INPUTS, n) of steps ``step`` to the end of its window."""
        return self._packed[self._position(step):]

    def _position(self, step: int) -> int:
        """Row of step ``step`` in the window of inputs, filling that window first if needed."""
        start = step - step % self.window_steps
        if start != self._window_start:
            following = 0 if self._window_start is None else self._window_start + self.window_steps
            if start != following:  # the current's recursion only goes forward, step by step
                raise ValueError(f"the inputs of step {step} were asked for out of order")
            self._fill_window(start)
        return step - start

    def _fill_window(self, start: int) -> None:
        if self._varying.any():
            self._fill_current(start)
        if self._noisy.any():
            if self._shared_noise is None:
                self._kernels.measurement_noise(self._noise_keys, start, self.noise_sigma,
                                                self._packed)
            else:
                distinct, stream_of = self._shared_noise
                self._kernels.measurement_noise(distinct, start, self._unit_sigma,
                                                self._shared_packed)
                self._kernels.scale_shared_normals(self._shared_packed, stream_of,
                                                   self.noise_sigma, self._packed, I_NOISE, True)
        self._window_start = start

    def _fill_current(self, start: int) -> None:
        """The current velocity of the window from ``start``."""
        n = len(self.currents)
        innovation = self._innovation
        if self._shared_current is None:
            self._kernels.current_innovations(self._current_keys, start, self._innovation_scale,
                                              innovation)
        else:
            distinct, stream_of = self._shared_current
            self._kernels.current_innovations(distinct, start, self._unit_scale,
                                              self._shared_innovation)
            self._kernels.scale_shared_normals(self._shared_innovation, stream_of,
                                               self._innovation_scale, innovation, 0, False)
        if start == 0:
            # stationary first value sigma w_0, as the innovation of a zero deviation
            self._deviation = (np.zeros(n), np.zeros(n))
            first = current_normals(self._current_keys[0], self._current_keys[1],
                                    steps_column(0, 1))
            np.multiply(self._sigma, np.concatenate(first), out=innovation[0])
        self._kernels.current_velocity(*self._deviation, self._a, innovation, self._mean,
                                       self._packed)
