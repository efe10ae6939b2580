"""Generic fixed-step classical Runge-Kutta (RK4) integration over a batch.

The vector field is a :class:`Backend`: it writes ``dx/dt`` into ``out`` (``f(t, x, inputs,
out)``) and may take steps, or runs of steps, itself (compiled); inputs are held over a step. Work
arrays are allocated once, so the cost of a step does not grow with time and a step allocates
nothing.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

RK4_REAL_STABILITY_LIMIT = 2.78
"""RK4 is stable for a real mode ``lambda`` while ``|lambda| dt`` stays below 2.785 (2.78 here)."""


def largest_stable_step(rate) -> float:
    """Largest step [s] keeping a real mode of decay ``rate`` [1/s] in RK4's stability region."""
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
        self.row_index = np.array(self.rows, dtype=np.int64)

    def record(self, index: int, state: np.ndarray) -> None:
        np.take(state, self.row_index, axis=0, out=self.data[index])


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


@dataclass
class Bookkeeping:
    """What :func:`rk4` does after the steps of a run, for a backend that does it in its runs
    of steps (:meth:`Backend.runs`): after step ``k`` (counted from 1),

    * when ``k`` is a multiple of ``check_every``, or is ``n_steps``, each column found
      non-finite is set to NaN and, the first time, ``diverged_at`` to ``t0 + k dt``;
    * when ``k`` is a multiple of ``recorder.every``, ``recorder.record(k // recorder.every)``.

    Attributes
    ----------
    t0 : float
        Initial time [s].
    n_steps : int
        Steps of the whole run.
    check_every : int
        Steps between checks for non-finite states.
    diverged_at : numpy.ndarray, shape (n,)
        Time [s] each column was first found non-finite, NaN if never; updated in place.
    recorder : Recorder or None
        Receives the recorded states.
    """

    t0: float
    n_steps: int
    check_every: int
    diverged_at: np.ndarray
    recorder: Recorder | None

    def arguments(self, first_step: int) -> tuple:
        """``(first_step, t0, n_steps, check_every, records, rows, record_every,
        diverged_at)``: the arrays and numbers of a compiled kernel's bookkeeping, from step
        ``first_step`` (no records: an empty array of records and ``record_every`` 0)."""
        recorder = self.recorder
        if recorder is None:
            n = self.diverged_at.shape[0]
            records, rows, every = np.empty((0, 0, n)), np.empty(0, dtype=np.int64), 0
        else:
            records, rows, every = recorder.data, recorder.row_index, recorder.every
        return (int(first_step), float(self.t0), int(self.n_steps), int(self.check_every),
                records, rows, int(every), self.diverged_at)


@dataclass
class Kinks:
    """Switching functions whose zero crossings are kinks of the vector field.

    A step across a kink (e.g. a force reaching its saturation limit) loses RK4's order; such
    steps are split at the crossing, found by the secant method, so that each sub-step sees a
    smooth vector field.

    Attributes
    ----------
    values : callable
        ``values(x, columns)`` gives the switching functions of the state columns ``x``
        (``columns`` are their indices in the batch, ``None`` for all), shape ``(m, n)``.
    restrict_inputs : callable
        ``restrict_inputs(u, columns)`` gives the inputs of those columns only.
    """

    values: Callable
    restrict_inputs: Callable


SECANT_ITERATIONS = 3
"""Secant refinements of a kink's crossing time within a step."""

MAX_SPLITS = 6
"""Sub-steps of one step; a crossing landed a hair short of the kink costs one more."""


class Stages:
    """The preallocated stages of NumPy RK4 steps of arrays of one shape."""

    def __init__(self, shape):
        self.k1, self.k2, self.k3, self.k4, self.stage = (np.empty(shape) for _ in range(5))


class Inputs(Protocol):
    """Inputs of the steps of a run, taken in order."""

    def __call__(self, step: int):
        """The inputs held over step ``step``."""

    def block(self, step: int) -> np.ndarray:
        """Packed inputs ``(m, n_inputs, n)`` of steps ``step`` to ``step + m - 1``; needed only
        by a backend that takes runs of steps (:attr:`Backend.takes_runs`)."""


class Backend(ABC):
    """The integrator's interface to a vector field: evaluation, steps and runs of steps.

    A NumPy backend only evaluates the field (:meth:`__call__`) and takes the NumPy RK4 step
    of :meth:`step`; a compiled one takes whole steps itself and, declaring
    :attr:`takes_runs`, runs of steps (:meth:`runs`). Either way the operations are those of
    :meth:`step`, and so are the results, bit for bit.
    """

    takes_runs: bool = False
    """Whether :meth:`runs` takes runs of steps, stopping before a step that crosses one of
    :attr:`kinks`."""

    @abstractmethod
    def __call__(self, t, x, u, out):
        """Write ``dx/dt`` at time ``t`` [s] of the state ``x`` (n_states, n) with the inputs
        ``u`` into ``out`` and return it."""

    @property
    def kinks(self) -> Kinks | None:
        """The kinks of the field, None for a smooth one."""
        return None

    @abstractmethod
    def restrict(self, columns) -> Backend:
        """The field of the state columns ``columns`` only."""

    def step(self, t, x, u, h, out, stages: Stages | None = None):
        """Write the RK4 step ``x(t + h)`` into ``out`` (which must not be ``x``) and return it.

        Parameters
        ----------
        t : float or numpy.ndarray
            Time [s], per column or for all.
        x : numpy.ndarray, shape (n_states, n)
            State.
        u : object
            Inputs held over the step.
        h : float or numpy.ndarray of shape (n,)
            Step [s], per column or for all.
        out : numpy.ndarray, shape (n_states, n)
            The state after the step.
        stages : Stages, optional
            Work arrays shaped like ``x`` (allocated if not given).
        """
        stages = stages or Stages(x.shape)
        k1, k2, k3, k4, stage = stages.k1, stages.k2, stages.k3, stages.k4, stages.stage
        half = 0.5 * h
        self(t, x, u, k1)
        np.multiply(k1, half, out=stage)
        stage += x
        self(t + half, stage, u, k2)
        np.multiply(k2, half, out=stage)
        stage += x
        self(t + half, stage, u, k3)
        np.multiply(k3, h, out=stage)
        stage += x
        self(t + h, stage, u, k4)
        # x + h/6 (k1 + 2 k2 + 2 k3 + k4)
        k2 += k3
        k2 *= 2.0
        k1 += k4
        k1 += k2
        k1 *= h / 6.0
        np.add(x, k1, out=out)
        return out

    def runs(self, x, input_steps, h, side, work, first_step: int = 0,
             book: Bookkeeping | None = None) -> int:
        """Up to ``len(input_steps)`` steps in place on ``x``, for a backend that
        :attr:`takes_runs`.

        Parameters
        ----------
        x : numpy.ndarray, shape (n_states, n)
            State, advanced in place.
        input_steps : numpy.ndarray, shape (m, n_inputs, n)
            Packed inputs held over each of the next ``m`` steps.
        h : float
            Step [s].
        side : numpy.ndarray of bool, shape (m_kinks, n), or None
            ``kinks.values(x) > 0``: when given, a step in which a switching function changes
            sign is split at the crossing as :func:`_split_kinked_steps` splits it (or the run
            stops before it, leaving it to :func:`rk4`), and ``side`` is updated in place.
        work : numpy.ndarray, shape (n_states, n)
            Scratch array.
        first_step : int
            Steps of the whole run taken before this one.
        book : Bookkeeping, optional
            When given, the records and divergence checks of the steps taken (steps
            ``first_step + 1`` onwards) are done too, as :func:`rk4` does them.

        Returns
        -------
        int
            Steps taken (``m`` unless a kink stopped the run).
        """
        raise NotImplementedError(f"{type(self).__name__} takes no runs of steps")


class Field(Backend):
    """A NumPy backend for a vector field written on batch rows, whose columns are
    independent and alike (so that it serves any subset of them).

    Parameters
    ----------
    f : callable
        ``f(t, x, u, out)`` writes the derivative of ``x`` (shape ``(n_states, n)``) into
        ``out``.
    kinks : Kinks, optional
        Its kinks.
    """

    def __init__(self, f: Callable, kinks: Kinks | None = None):
        self._f, self._kinks = f, kinks

    def __call__(self, t, x, u, out):
        return self._f(t, x, u, out)

    @property
    def kinks(self) -> Kinks | None:
        return self._kinks

    def restrict(self, columns) -> Field:
        return self


def rk4(f: Backend, x0: np.ndarray, *, t0: float, dt: float, n_steps: int,
        inputs: Inputs | None = None, recorder: Recorder | None = None, check_every: int = 10,
        progress: Callable[[int], None] | None = None) -> RK4Result:
    """Integrate ``x' = f(t, x, inputs(k))`` with classical RK4 and a fixed step.

    A backend that takes runs of steps (:attr:`Backend.takes_runs`) takes them up to the next
    progress report itself, from the ``block`` of packed inputs of the coming steps, with their
    records and divergence checks (:class:`Bookkeeping`): at one scenario these would cost more
    than the steps, if done here between runs. A backend's run that stops early leaves the next
    step to be taken here: any step in which one of its kinks is crossed is split at the
    crossing (:func:`_split_kinked_steps`; the compiled engine splits them in its runs with the
    same operations). Either way the results are the same, bit for bit.

    Parameters
    ----------
    f : Backend
        The vector field, ``f(t, x, u, out)`` on states of shape ``(n_states, n)``; steps that
        cross one of its :attr:`~Backend.kinks` are split at the crossing.
    x0 : numpy.ndarray, shape (n_states, n)
        Initial state; not modified.
    t0 : float
        Initial time [s].
    dt : float
        Step [s].
    n_steps : int
        Number of steps.
    inputs : Inputs, optional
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
    x_next = np.empty_like(x)
    n = x.shape[1]
    stages = Stages(x.shape)
    diverged_at = np.full(n, np.nan)
    if recorder is not None:
        recorder.record(0, x)
        check_every = recorder.every
    report_every = max(1, n_steps // 100)
    kinks = f.kinks
    side = None if kinks is None else kinks.values(x, None) > 0
    runs = f.takes_runs and inputs is not None
    book = Bookkeeping(t0, n_steps, check_every, diverged_at, recorder)

    with np.errstate(invalid="ignore", over="ignore"):
        done = 0
        while done < n_steps:
            booked = False
            if runs:
                # Steps up to the next report (or the end of the block of inputs), booked by
                # the backend; a step it leaves (a backend may stop before a kink) is taken
                # below.
                upto = n_steps if progress is None else min(
                    n_steps, (done // report_every + 1) * report_every)
                block = inputs.block(done)[:upto - done]
                taken = f.runs(x, block, dt, side, x_next, done, book)
                done += taken
                booked = taken == len(block)
            if not booked:
                t = t0 + done * dt
                u = None if inputs is None else inputs(done)
                f.step(t, x, u, dt, x_next, stages)
                if kinks is not None:
                    side = _split_kinked_steps(f, kinks, t, x, x_next, u, dt, side)
                x, x_next = x_next, x
                done += 1
                if done % check_every == 0 or done == n_steps:
                    _mark_diverged(x, t0 + done * dt, diverged_at)
                if recorder is not None and done % recorder.every == 0:
                    recorder.record(done // recorder.every, x)
            if progress is not None and (done % report_every == 0 or done == n_steps):
                progress(done)
    return RK4Result(state=x, diverged_at=diverged_at)


def _split_kinked_steps(f, kinks, t, x, x_next, u, dt, side_before):
    """Redo, split at the crossing, the steps of the columns that crossed a kink.

    Returns which side of each switching function the columns end on.
    """
    side_after = kinks.values(x_next, None) > 0
    changed = side_after != side_before
    if not changed.any():  # the common case, checked with one cheap reduction
        return side_after
    crossed = np.flatnonzero(changed.any(axis=0))
    if crossed.size:
        f_sub = f.restrict(crossed)
        u_sub = None if u is None else kinks.restrict_inputs(u, crossed)
        x_next[:, crossed] = _split_step(kinks, f_sub, t, x[:, crossed], u_sub, dt, crossed)
        side_after[:, crossed] = kinks.values(x_next[:, crossed], crossed) > 0
    return side_after


def _split_step(kinks, f, t, x, u, dt, columns):
    """Step ``x`` (columns that cross a kink) by ``dt``, split at each crossing found.

    Each column is done as soon as it crosses no kink in what is left of its step, whatever the
    other columns do: its result is that of the column alone (as the compiled engine's
    ``_kernels._split_column``).
    """
    stages = Stages(x.shape)
    current = x.copy()
    trial = np.empty_like(x)
    end = np.empty_like(x)
    result = np.empty_like(x)
    splitting = np.ones(x.shape[1], dtype=bool)  # the columns not done yet
    remaining = np.full(x.shape[1], dt)
    elapsed = np.zeros(x.shape[1])
    for _ in range(MAX_SPLITS):
        f.step(t + elapsed, current, u, remaining, end, stages)
        g0 = kinks.values(current, columns)
        g1 = kinks.values(end, columns)
        cross = (g0 > 0) != (g1 > 0)
        active = cross.any(axis=0) & splitting
        finished = splitting & ~active
        result[:, finished] = end[:, finished]
        splitting = active
        if not active.any():
            return result
        with np.errstate(divide="ignore", invalid="ignore"):
            linear = np.where(cross, g0 / (g0 - g1), np.inf)
        which = np.argmin(linear, axis=0)
        pick = (which, np.arange(x.shape[1]))
        # Secant iterations on the fraction of the remaining step where the first kink lies.
        f_prev, g_prev = np.zeros(x.shape[1]), g0[pick]
        fraction = np.where(active, np.clip(linear[pick], 0.0, 1.0), 1.0)
        for _ in range(SECANT_ITERATIONS):
            f.step(t + elapsed, current, u, fraction * remaining, trial, stages)
            g = kinks.values(trial, columns)[pick]
            with np.errstate(divide="ignore", invalid="ignore"):
                guess = fraction - g * (fraction - f_prev) / (g - g_prev)
            f_prev, g_prev = fraction, g
            fraction = np.where(active & np.isfinite(guess), np.clip(guess, 0.0, 1.0), fraction)
        f.step(t + elapsed, current, u, fraction * remaining, trial, stages)
        current = np.where(active, trial, end)
        elapsed = elapsed + fraction * remaining
        remaining = np.where(active, remaining * (1.0 - fraction), 0.0)
    f.step(t + elapsed, current, u, remaining, end, stages)
    result[:, splitting] = end[:, splitting]
    return result


def _mark_diverged(x, t, diverged_at):
    """Note the first time each column turns non-finite and set that column to NaN."""
    finite = np.isfinite(x).all(axis=0)
    if finite.all():
        return
    new = ~finite & np.isnan(diverged_at)
    diverged_at[new] = t
    x[:, ~finite] = np.nan
