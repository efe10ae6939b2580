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
    restrict : callable
        ``restrict(columns)`` gives the vector field of those columns only.
    restrict_inputs : callable
        ``restrict_inputs(u, columns)`` gives the inputs of those columns only.
    detected_by : object, optional
        The vector field whose compiled ``rk4_steps`` stops before a step that crosses one of
        these kinks (it evaluates the same switching functions), if any.
    """

    values: Callable
    restrict: Callable
    restrict_inputs: Callable
    detected_by: object = None


SECANT_ITERATIONS = 3
"""Secant refinements of a kink's crossing time within a step."""

MAX_SPLITS = 6
"""Sub-steps of one step; a crossing landed a hair short of the kink costs one more."""


class _Stepper:
    """One classical RK4 step with preallocated stages; the step may be an array per column."""

    def __init__(self, shape):
        self.k1, self.k2, self.k3, self.k4, self.stage = (np.empty(shape) for _ in range(5))

    def step(self, f, t, x, u, h, out):
        """Write ``x(t + h)`` into ``out`` (which must not be ``x``).

        A vector field with a compiled ``rk4_step`` (same operations, stages kept per column)
        takes the step itself.
        """
        compiled = getattr(f, "rk4_step", None)
        if compiled is not None and compiled(t, x, u, h, out) is not None:
            return out
        k1, k2, k3, k4, stage = self.k1, self.k2, self.k3, self.k4, self.stage
        half = 0.5 * h
        f(t, x, u, k1)
        np.multiply(k1, half, out=stage)
        stage += x
        f(t + half, stage, u, k2)
        np.multiply(k2, half, out=stage)
        stage += x
        f(t + half, stage, u, k3)
        np.multiply(k3, h, out=stage)
        stage += x
        f(t + h, stage, u, k4)
        # x + h/6 (k1 + 2 k2 + 2 k3 + k4)
        k2 += k3
        k2 *= 2.0
        k1 += k4
        k1 += k2
        k1 *= h / 6.0
        np.add(x, k1, out=out)
        return out


def rk4(f: Callable, x0: np.ndarray, *, t0: float, dt: float, n_steps: int,
        inputs: Callable[[int], object] | None = None, recorder: Recorder | None = None,
        kinks: Kinks | None = None, check_every: int = 10,
        progress: Callable[[int], None] | None = None) -> RK4Result:
    """Integrate ``x' = f(t, x, inputs(k))`` with classical RK4 and a fixed step.

    A vector field with a compiled ``rk4_steps`` (and inputs with a ``block`` of the packed
    inputs of the coming steps) takes runs of steps up to the next record, divergence check or
    progress report itself; any step in which a kink is crossed is taken here, split at the
    crossing. Either way the operations are the same, and so are the results, bit for bit.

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
    kinks : Kinks, optional
        Steps of the columns that cross a kink are split at the crossing.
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
    stepper = _Stepper(x.shape)
    diverged_at = np.full(n, np.nan)
    if recorder is not None:
        recorder.record(0, x)
        check_every = recorder.every
    report_every = max(1, n_steps // 100)
    side = None if kinks is None else kinks.values(x, None) > 0
    compiled_runs = _takes_compiled_runs(f, inputs, kinks)
    boundaries = [every for every in (check_every, report_every) if every]
    if recorder is not None:
        boundaries.append(recorder.every)

    with np.errstate(invalid="ignore", over="ignore"):
        done = 0
        while done < n_steps:
            one_step = not compiled_runs
            if compiled_runs:
                # Compiled steps up to the next record, check or report (or the end of the
                # block of inputs); a step that crosses a kink is left to the split below.
                upto = min([n_steps] + [(done // every + 1) * every for every in boundaries])
                block = inputs.block(done)[:upto - done]
                taken = f.rk4_steps(x, block, dt, side, x_next)
                done += taken
                one_step = taken < len(block)
            if one_step:
                t = t0 + done * dt
                u = None if inputs is None else inputs(done)
                stepper.step(f, t, x, u, dt, x_next)
                if kinks is not None:
                    side = _split_kinked_steps(kinks, t, x, x_next, u, dt, side)
                x, x_next = x_next, x
                done += 1

            if done % check_every == 0 or done == n_steps:
                _mark_diverged(x, t0 + done * dt, diverged_at)
            if recorder is not None and done % recorder.every == 0:
                recorder.record(done // recorder.every, x)
            if progress is not None and (done % report_every == 0 or done == n_steps):
                progress(done)
    return RK4Result(state=x, diverged_at=diverged_at)


def _takes_compiled_runs(f, inputs, kinks) -> bool:
    """Whether ``f`` takes runs of steps itself: a compiled ``rk4_steps``, inputs that come in
    blocks, and kinks (if any) that its runs detect."""
    return (getattr(f, "compiled", False) and hasattr(inputs, "block")
            and (kinks is None or kinks.detected_by is f))


def _split_kinked_steps(kinks, t, x, x_next, u, dt, side_before):
    """Redo, split at the crossing, the steps of the columns that crossed a kink.

    Returns which side of each switching function the columns end on.
    """
    side_after = kinks.values(x_next, None) > 0
    changed = side_after != side_before
    if not changed.any():  # the common case, checked with one cheap reduction
        return side_after
    crossed = np.flatnonzero(changed.any(axis=0))
    if crossed.size:
        f_sub = kinks.restrict(crossed)
        u_sub = None if u is None else kinks.restrict_inputs(u, crossed)
        x_next[:, crossed] = _split_step(kinks, f_sub, t, x[:, crossed], u_sub, dt, crossed)
        side_after[:, crossed] = kinks.values(x_next[:, crossed], crossed) > 0
    return side_after


def _split_step(kinks, f, t, x, u, dt, columns):
    """Step ``x`` (columns that cross a kink) by ``dt``, split at each crossing found."""
    stepper = _Stepper(x.shape)
    current = x.copy()
    trial = np.empty_like(x)
    end = np.empty_like(x)
    remaining = np.full(x.shape[1], dt)
    elapsed = np.zeros(x.shape[1])
    for _ in range(MAX_SPLITS):
        stepper.step(f, t + elapsed, current, u, remaining, end)
        g0 = kinks.values(current, columns)
        g1 = kinks.values(end, columns)
        cross = (g0 > 0) != (g1 > 0)
        active = cross.any(axis=0)
        if not active.any():
            return end
        with np.errstate(divide="ignore", invalid="ignore"):
            linear = np.where(cross, g0 / (g0 - g1), np.inf)
        which = np.argmin(linear, axis=0)
        pick = (which, np.arange(x.shape[1]))
        # Secant iterations on the fraction of the remaining step where the first kink lies.
        f_prev, g_prev = np.zeros(x.shape[1]), g0[pick]
        fraction = np.where(active, np.clip(linear[pick], 0.0, 1.0), 1.0)
        for _ in range(SECANT_ITERATIONS):
            stepper.step(f, t + elapsed, current, u, fraction * remaining, trial)
            g = kinks.values(trial, columns)[pick]
            with np.errstate(divide="ignore", invalid="ignore"):
                guess = fraction - g * (fraction - f_prev) / (g - g_prev)
            f_prev, g_prev = fraction, g
            fraction = np.where(active & np.isfinite(guess), np.clip(guess, 0.0, 1.0), fraction)
        stepper.step(f, t + elapsed, current, u, fraction * remaining, trial)
        done = ~active
        current = np.where(done, end, trial)
        elapsed = elapsed + fraction * remaining
        remaining = np.where(done, 0.0, remaining * (1.0 - fraction))
    stepper.step(f, t + elapsed, current, u, remaining, end)
    return end


def _mark_diverged(x, t, diverged_at):
    """Note the first time each column turns non-finite and set that column to NaN."""
    finite = np.isfinite(x).all(axis=0)
    if finite.all():
        return
    new = ~finite & np.isnan(diverged_at)
    diverged_at[new] = t
    x[:, ~finite] = np.nan
