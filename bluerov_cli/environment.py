"""Ocean current and measurement noise, with one random stream per scenario.

Current (DESIGN §2): speed ``U_c`` and direction ``beta_c`` (toward which the water flows,
measured from +x) are independent stationary first-order Gauss-Markov processes with mean
``mu``, standard deviation ``cv |mu|`` and correlation time ``T_c``, advanced once per step by the
exact discretisation ``x_{k+1} = mu + a (x_k - mu) + sigma sqrt(1 - a^2) w_k``,
``a = exp(-dt/T_c)``; the first value is drawn from the stationary law.

Measurement noise (Section 5 of the paper): ``eta_meas = eta + n``, ``n ~ N(0, diag(sigma^2))``,
drawn once per step and held over it.

Randomness (DESIGN §3): one ``numpy.random.SeedSequence(seed)`` per run; scenario ``k`` uses the
stream with ``spawn_key=(k,)``, split into a current stream ``(k, 0)`` and a noise stream
``(k, 1)``. Values are drawn in blocks of a fixed number of steps, scenario by scenario, so a
scenario's inputs do not depend on the batch it runs in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bluerov_cli.dynamics import (
    I_CURRENT_X,
    I_CURRENT_Y,
    I_NOISE,
    N_INPUTS,
    StepInputs,
    compiled_kernels,
)

NOISE_LEVELS = {
    "off": (0.0, 0.0, 0.0),
    "lv1": (0.001, 0.001, 1e-5),  # Section 5, "Level 1" [m, m, rad]
    "lv2": (0.002, 0.002, 2e-5),  # Section 5, "Level 2"
}
"""Measurement-noise standard deviations per level [m, m, rad]."""

BLOCK_STEPS = 1000
"""Steps of random inputs drawn at a time; fixed so that streams never depend on batch size."""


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


def current_velocity(deviation, a, innovation, mean, velocity_x, velocity_y):
    """Earth-frame current velocity over a block of steps from the Gauss-Markov recursion.

    ``deviation[j] = a deviation[j - 1] + innovation[j]`` for ``j >= 1`` (the AR(1) recursion,
    in place; row 0 holds the first deviation), then ``U_c = mu_U + deviation[j, 0]``,
    ``beta_c = mu_beta + deviation[j, 1]`` and the velocity ``U_c (cos beta_c, sin beta_c)``.
    Plain indexing and arithmetic, so that numba can compile it.

    Parameters
    ----------
    deviation : numpy.ndarray, shape (b, 2, n)
        Deviations of speed [m/s] and direction [rad] from their means.
    a : numpy.ndarray, shape (n,)
        ``exp(-dt/T_c)`` [-].
    innovation : numpy.ndarray, shape (b, 2, n)
        ``sigma sqrt(1 - a^2) w_j`` [m/s, rad].
    mean : numpy.ndarray, shape (2, n)
        Mean speed [m/s] and direction [rad].
    velocity_x, velocity_y : numpy.ndarray, shape (b, n)
        Output velocity components [m/s].
    """
    for j in range(1, deviation.shape[0]):
        deviation[j] = deviation[j - 1] * a + innovation[j]
    for j in range(deviation.shape[0]):
        speed = deviation[j, 0] + mean[0]
        heading = deviation[j, 1] + mean[1]
        velocity_x[j] = np.cos(heading) * speed
        velocity_y[j] = np.sin(heading) * speed


def scale_draws(draws, scale, out):
    """``out[j, w, k] = draws[k, j, w] scale[w, k]``: draws of shape (n, b, width), made
    step-major and scaled (NumPy)."""
    np.multiply(draws.transpose(1, 2, 0), scale, out=out)


def scenario_streams(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Current and noise generators of scenario ``index`` of a run seeded with ``seed``.

    They are the children ``(index, 0)`` and ``(index, 1)`` of the scenario's stream
    ``SeedSequence(seed, spawn_key=(index,))``, built directly (``spawn`` would give the same
    sequences, at the cost of building the parent too).
    """
    return tuple(np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(seed, spawn_key=(index, child)))) for child in (0, 1))


class BatchEnvironment:
    """Inputs of a batch of scenarios, produced block by block and held per step.

    Parameters
    ----------
    currents : sequence of CurrentModel
        One per scenario.
    noise_sigma : numpy.ndarray, shape (3, n)
        Standard deviations of the measurement noise [m, m, rad].
    seed : int
        Seed of the run.
    indices : sequence of int
        Global scenario index of each column (its random stream).
    dt : float
        Step [s].
    block_steps : int
        Steps per block of random draws.
    engine : str, optional
        ``numba`` or ``numpy`` (:data:`bluerov_cli.dynamics.ENGINE` by default): which engine
        evaluates the current and rearranges the draws; both give the same numbers.
    """

    def __init__(self, currents, noise_sigma, *, seed, indices, dt, block_steps=BLOCK_STEPS,
                 engine=None):
        self.currents = list(currents)
        n = len(self.currents)
        self.noise_sigma = np.asarray(noise_sigma, dtype=float).reshape(3, n)
        self.indices = [int(i) for i in indices]
        if len(self.indices) != n:
            raise ValueError("one scenario index per current is needed")
        self.dt = float(dt)
        self.block_steps = int(block_steps)
        self.seed = int(seed)
        self._kernels = compiled_kernels(engine)
        streams = [scenario_streams(self.seed, i) for i in self.indices]
        self._current_rngs = [s[0] for s in streams]
        self._noise_rngs = [s[1] for s in streams]
        self._noisy = np.any(self.noise_sigma > 0, axis=0)
        self._varying = np.array([not c.is_constant for c in self.currents], dtype=bool)

        mean_speed = np.array([c.speed_mps for c in self.currents])
        mean_heading = np.array([c.heading_rad for c in self.currents])
        self._mean = np.stack([mean_speed, mean_heading])  # (2, n)
        cv = np.array([c.cv for c in self.currents])
        self._sigma = cv * np.abs(self._mean)  # (2, n)
        tc = np.array([c.correlation_time_s for c in self.currents])
        self._a = np.exp(-self.dt / tc)  # (n,)
        self._innovation_scale = self._sigma * np.sqrt(1.0 - self._a**2)  # (2, n)
        self._deviation = None  # (2, n): last deviation from the mean of speed and direction

        b = self.block_steps
        self._block_start = None
        self._buffers = {}
        self._packed = np.zeros((b, N_INPUTS, n))  # per step: current x, y and noise rows
        self._current_x = self._packed[:, I_CURRENT_X]
        self._current_y = self._packed[:, I_CURRENT_Y]
        self._noise = self._packed[:, I_NOISE:I_NOISE + 3]
        self._inputs = [StepInputs.from_packed(self._packed[j]) for j in range(b)]
        if not self._varying.any():  # the velocity of every step, as a varying current's
            still = np.zeros((1, 2, n))
            self._current_velocity(still, self._a, still, self._mean, self._current_x[:1],
                                   self._current_y[:1])
            self._current_x[1:] = self._current_x[0]
            self._current_y[1:] = self._current_y[0]

    @property
    def _current_velocity(self):
        return current_velocity if self._kernels is None else self._kernels.current_velocity

    @property
    def _scale_draws(self):
        return scale_draws if self._kernels is None else self._kernels.scale_draws

    def __call__(self, step: int) -> StepInputs:
        """Inputs held over step ``step`` (from ``t = step dt``); steps are taken in order."""
        return self._inputs[self._position(step)]

    def block(self, step: int) -> np.ndarray:
        """Packed inputs (m, 5, n) of steps ``step`` to the end of its block of draws."""
        return self._packed[self._position(step):]

    def _position(self, step: int) -> int:
        """Row of step ``step`` in the block of draws, filling that block first if needed."""
        start = step - step % self.block_steps
        if start != self._block_start:
            self._fill_block(start)
        return step - start

    def _fill_block(self, start: int) -> None:
        b, n = self.block_steps, len(self.currents)
        if self._varying.any():
            self._fill_current(start, b, n)
        if self._noisy.any():
            draws = self._draws(self._noise_rngs, self._noisy, b, 3, n)
            self._scale_draws(draws, self.noise_sigma, self._noise)
        self._block_start = start

    def _buffer(self, name, shape):
        """A work array kept from block to block (zeros at first): fresh large arrays would
        cost their page faults again at every block."""
        if name not in self._buffers:
            self._buffers[name] = np.zeros(shape)
        return self._buffers[name]

    def _draws(self, rngs, columns, b, width, n):
        """Standard normals of shape (n, b, width), scenario by scenario from its own stream;
        the other columns stay zero."""
        draws = self._buffer(f"draws{width}", (n, b, width))
        for column in np.flatnonzero(columns):
            rngs[column].standard_normal(out=draws[column])
        return draws

    def _fill_current(self, start: int, b: int, n: int) -> None:
        draws = self._draws(self._current_rngs, self._varying, b, 2, n)
        scaled = self._buffer("scaled", (b, 2, n))  # step-major: each step's row contiguous
        self._scale_draws(draws, self._innovation_scale, scaled)
        deviation = self._buffer("deviation", (b, 2, n))
        if start == 0:
            # stationary first value: sigma w_0 (scaled holds sigma sqrt(1 - a^2) w_0)
            np.multiply(self._sigma, draws[:, 0, :].T, out=deviation[0])
        else:
            np.multiply(self._a, self._deviation, out=deviation[0])
            deviation[0] += scaled[0]
        self._current_velocity(deviation, self._a, scaled, self._mean, self._current_x,
                            self._current_y)
        self._deviation = deviation[-1].copy()
