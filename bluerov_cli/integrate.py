"""Generic fixed-step classical Runge-Kutta (RK4) integration over a batch.

The vector field is any callable ``f(t, x, inputs, out)`` writing ``dx/dt`` into ``out``; inputs
are held over a step. Work arrays are allocated once, so the cost of a step does not grow with
time and a step allocates nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

RK4_REAL_STABILITY_LIMIT = 2.78
"""RK4 is stable for a real mode ``lambda`` while ``|lambda| dt`` stays below 2.785 (we use 2.78)."""


def largest_stable_step(rate) -> float:
    """Largest step [s] that keeps a real mode of decay ``rate`` [1/s] inside RK4's stability region."""
    return RK4_REAL_STABILITY_LIMIT / float(rate)


@dataclass
class Recorder:
    """Preallocated record of selected state rows every ``every`` steps.

    Parameters
    ----------
    rows : sequence of int
        State rows to keep.
    every : int
        Decimation: record after every ``every`` steps (and the initial state).
    n_steps : int
        Steps the run will take.
    n_scenarios : int
        Columns of the state.
    """

    rows: tuple
    every: int
    n_steps: int
    n_scenarios: int

    def __post_init__(self):
        self.rows = tuple(int(r) for r in self.rows)
        self.n_records = self.n_steps // self.every + 1
        self.data = np.empty((self.n_records, len(self.rows), self.n_scenarios))
        self._row_index = np.array(self.rows)

    def record(self, index: int, state: np.ndarray) -> None:
        np.take(state, self._row_index, axis=0, out=self.data[index])


@dataclass
class RK4Result:
    """Final state and per-scenario divergence of an RK4 run.

    Attributes
    ----------
    state : numpy.ndarray, shape (n_states, n)
        State after the last step (NaN in diverged columns).
    diverged_at : numpy.ndarray, shape (n,)
        Time [s] of the first record at which the state was found non-finite; NaN if it never was.
    """

    state: np.ndarray
    diverged_at: np.ndarray


def rk4(f: Callable, x0: np.ndarray, *, t0: float, dt: float, n_steps: int,
        inputs: Callable[[int], object] | None = None, recorder: Recorder | None = None,
        check_every: int = 10, progress: Callable[[int], None] | None = None) -> RK4Result:
    """Integrate ``x' = f(t, x, inputs(k))`` with classical RK4 and a fixed step.

    Parameters
    ----------
    f : callable
        ``f(t, x, u, out)`` writes the derivative of ``x`` (shape ``(n_states, n)``) into ``out``.
    x0 : numpy.ndarray, shape (n_states, n)
        Initial state; not modified.
    t0 : float
        Initial time [s].
    dt : float
        Step [s].
    n_steps : int
        Number of steps.
    inputs : callable, optional
        ``inputs(k)`` gives the inputs held over step ``k`` (from ``t0 + k dt``).
    recorder : Recorder, optional
        Receives the initial state and every ``recorder.every``-th state.
    check_every : int
        Steps between checks for non-finite states (at every record when recording).
    progress : callable, optional
        Called with the number of steps done, about every 1 % of the run.

    Returns
    -------
    RK4Result
    """
    x = np.array(x0, dtype=float, copy=True)
    n = x.shape[1]
    k1, k2, k3, k4, stage = (np.empty_like(x) for _ in range(5))
    half, sixth = 0.5 * dt, dt / 6.0
    diverged_at = np.full(n, np.nan)
    if recorder is not None:
        recorder.record(0, x)
        check_every = recorder.every
    report_every = max(1, n_steps // 100)

    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(n_steps):
            t = t0 + k * dt
            u = None if inputs is None else inputs(k)
            f(t, x, u, k1)
            np.multiply(k1, half, out=stage)
            stage += x
            f(t + half, stage, u, k2)
            np.multiply(k2, half, out=stage)
            stage += x
            f(t + half, stage, u, k3)
            np.multiply(k3, dt, out=stage)
            stage += x
            f(t + dt, stage, u, k4)
            # x += dt/6 (k1 + 2 k2 + 2 k3 + k4)
            k2 += k3
            k2 *= 2.0
            k1 += k4
            k1 += k2
            k1 *= sixth
            x += k1

            done = k + 1
            if done % check_every == 0 or done == n_steps:
                _mark_diverged(x, t0 + done * dt, diverged_at)
            if recorder is not None and done % recorder.every == 0:
                recorder.record(done // recorder.every, x)
            if progress is not None and (done % report_every == 0 or done == n_steps):
                progress(done)
    return RK4Result(state=x, diverged_at=diverged_at)


def _mark_diverged(x, t, diverged_at):
    """Note the first time each column turns non-finite and set that column to NaN."""
    finite = np.isfinite(x).all(axis=0)
    if finite.all():
        return
    new = ~finite & np.isnan(diverged_at)
    diverged_at[new] = t
    x[:, ~finite] = np.nan
