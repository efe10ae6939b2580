"""DP capability: the largest current a vehicle holds station in, per direction (DNV-ST-0111).

Directions are those toward which the current flows, relative to the vehicle's heading, from +x
(bow) toward +y (starboard) [deg], as the case files give the current's heading in the earth
frame.

* **Static** (DNV-ST-0111 Level 1 style): at rest, ``nu = 0``, in a steady current the thrust that
  holds the vehicle is the operating point's, ``tau = D(nu_r) nu_r`` with ``nu_r = -nu_c``
  (:func:`bluerov_cli.linearize.operating_point`: the model's own function, so one copy of the
  physics). The static capability in a direction is the largest speed whose ``tau`` the
  propulsion can produce: ``attainable_scale(tau(U)) >= 1`` (:mod:`bluerov_cli.allocation`:
  the thrusters' attainable set under optimal allocation, or the paper's per-axis clip). It is
  found by doubling from :data:`FIRST_SPEED_MPS` to the first speed that cannot be held, then
  Brent's method on ``log attainable_scale(tau(U))`` to :data:`SPEED_TOLERANCE_MPS`; this takes
  the speeds that can be held to be an interval ``[0, U*]``, which holds whenever the direction
  of the drag does not turn with speed (no linear damping, or linear and quadratic damping in
  proportion), and always for the per-axis clip.
* **Dynamic**: the case's controller, noise and current variation in the time domain, every
  direction × speed × sample in one batch (:func:`dynamic_scenarios`, :func:`station_errors`);
  a direction's dynamic capability is the largest grid speed at which, as at every lower grid
  speed, the 95th percentile over the samples of the p95 horizontal error after the transient
  stays within the bound (:func:`dynamic_curve`). The simulated vehicle applies its thrusters'
  mixed force (ArduSub's mixing, :func:`bluerov_cli.dynamics.allocated_force`), or the per-axis
  clip without thrusters.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from bluerov_cli.allocation import AxisClip, MixingReach, ThrusterLayout
from bluerov_cli.environment import CurrentModel
from bluerov_cli.linearize import operating_point
from bluerov_cli.simulate import METRIC_SIGNALS, Scenario, simulate
from bluerov_cli.vehicle import Vehicle

FIRST_SPEED_MPS = 0.05
"""First speed of the doubling search of the static capability [m/s]."""
MAX_SEARCH_SPEED_MPS = 20.0
"""The static search stops here [m/s] (the case files' largest current)."""
SPEED_TOLERANCE_MPS = 1e-9
"""Tolerance of the static capability [m/s]."""
SAMPLE_PERCENTILE = 95.0
"""The dynamic figure is this percentile over the samples [%]."""
UNHELD_ERROR_M = 1e300
"""The error of a diverged run in :func:`dynamic_curve` [m]."""
FORCE_MODELS = ("clip", "thrusters", "applied")
"""Propulsion of a static analysis: the per-axis clip, the thrusters' attainable set under
optimal allocation, or what the simulation applies (the thrusters' mixing where the vehicle has
thrusters, else the clip)."""


def holding_force(vehicle: Vehicle, speed_mps: float, direction_deg: float) -> np.ndarray:
    """The body-frame thrust that holds ``vehicle`` at rest in a steady current [N, N, N m].

    Parameters
    ----------
    vehicle : Vehicle
    speed_mps : float
        Current speed ``U_c`` [m/s].
    direction_deg : float
        Direction the current flows toward, relative to the heading [deg].
    """
    return operating_point(vehicle, CurrentModel(speed_mps, direction_deg), 0.0).thrust


def force_limits(vehicle: Vehicle, model: str = "clip"
                 ) -> AxisClip | ThrusterLayout | MixingReach:
    """The propulsion's reachable set: ``clip`` (the vehicle's per-axis limits), ``thrusters``
    (its :class:`~bluerov_cli.allocation.ThrusterLayout`, optimal allocation) or ``applied``
    (what the simulation applies: :class:`~bluerov_cli.allocation.MixingReach` of the
    thrusters, the clip without them)."""
    if model == "applied":
        return (AxisClip(tuple(vehicle.thrust_limits)) if vehicle.thrusters is None
                else MixingReach(vehicle.thrusters))
    if model == "clip":
        return AxisClip(tuple(vehicle.thrust_limits))
    if model == "thrusters":
        if vehicle.thrusters is None:
            raise ValueError(f"{vehicle.name}: the vehicle file has no [thrusters] table")
        return vehicle.thrusters
    raise ValueError(f"model must be one of {', '.join(FORCE_MODELS)}, got {model!r}")


def static_speed(vehicle: Vehicle, direction_deg: float, limits) -> float:
    """The static capability in one direction [m/s] (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
    direction_deg : float
        [deg], relative to the heading.
    limits : AxisClip or ThrusterLayout
        :func:`force_limits`.

    Returns
    -------
    float
        ``U*`` [m/s]; :data:`MAX_SEARCH_SPEED_MPS` if it holds even that.
    """
    def margin(speed):  # > 0 where the current can be held, < 0 where not
        return math.log(limits.attainable_scale(holding_force(vehicle, speed, direction_deg)))

    low, high = 0.0, FIRST_SPEED_MPS
    while margin(high) >= 0:
        if high >= MAX_SEARCH_SPEED_MPS:
            return MAX_SEARCH_SPEED_MPS
        low, high = high, min(2 * high, MAX_SEARCH_SPEED_MPS)
    if low == 0.0:  # margin is +inf at rest: start the bracket just above it
        low = high * 1e-6
        if margin(low) < 0:
            return 0.0
    from scipy.optimize import brentq  # lazy: scipy.optimize costs a quiet run 0.45 s

    return brentq(margin, low, high, xtol=SPEED_TOLERANCE_MPS, rtol=4 * np.finfo(float).eps)


def static_curve(vehicle: Vehicle, directions_deg, model: str = "clip") -> np.ndarray:
    """:func:`static_speed` in each of ``directions_deg`` [m/s], shape (n_directions,)."""
    limits = force_limits(vehicle, model)
    return np.array([static_speed(vehicle, d, limits) for d in directions_deg])


def dynamic_scenarios(scenario: Scenario, directions_deg, speeds_mps, samples: int
                      ) -> list[Scenario]:
    """The scenarios of the dynamic analysis: direction-major, then speed, then sample.

    Each is ``scenario`` (its gains, noise, set-point, run settings, the cv and correlation time
    of its current) with a mean current of that speed flowing toward the set-point heading plus
    that direction. The samples' random streams are keyed by the sample alone, so that every
    direction and speed sees the same noise and the same standardised current variation (common
    random numbers).
    """
    heading_deg = math.degrees(scenario.setpoint[2])
    current = scenario.current
    points = [(direction, speed, k) for direction in directions_deg for speed in speeds_mps
              for k in range(samples)]
    return [replace(scenario, current=CurrentModel(float(speed), heading_deg + float(direction),
                                                   current.cv, current.correlation_time_s),
                    sample=k, index=i, stream=(k,))
            for i, (direction, speed, k) in enumerate(points)]


def station_errors(scenarios, *, batch_size: int = 1024, progress=None) -> np.ndarray:
    """Each scenario's p95 horizontal error after the transient [m] (inf where it diverged).

    The scenarios run in equal chunks of at most ``batch_size`` through
    :func:`~bluerov_cli.simulate.simulate` (the numbers do not depend on the chunks: the streams
    are keyed by scenario); ``progress(done, total)`` counts scenarios, within a chunk too
    (fractional, by its steps).
    """
    scenarios = list(scenarios)
    n_chunks = max(1, math.ceil(len(scenarios) / batch_size))
    edges = np.linspace(0, len(scenarios), n_chunks + 1).round().astype(int)
    errors = np.empty(len(scenarios))
    for start, stop in zip(edges[:-1], edges[1:]):
        within = None if progress is None else (  # the chunk's steps, as scenarios done
            lambda steps, n_steps, start=start, stop=stop:
            progress(start + (stop - start) * steps / n_steps, len(scenarios)))
        run = simulate(scenarios[start:stop], signals=METRIC_SIGNALS, progress=within)
        radius = run.axis_metrics()["surge"]["p95_radius_after_transient_m"]
        errors[start:stop] = np.where(np.isfinite(run.diverged_at_s), np.inf, radius)
        if progress is not None:
            progress(int(stop), len(scenarios))
    return errors


def dynamic_curve(errors, speeds_mps, max_error_m: float) -> np.ndarray:
    """The dynamic capability per direction [m/s] (module docstring).

    Parameters
    ----------
    errors : array_like, shape (n_directions, n_speeds, n_samples)
        p95 horizontal errors [m] (:func:`station_errors`, reshaped).
    speeds_mps : array_like, shape (n_speeds,)
        Increasing speeds [m/s].
    max_error_m : float
        Bound on the error [m].

    Returns
    -------
    numpy.ndarray, shape (n_directions,)
        The largest speed held, 0 where not even the lowest is.
    """
    errors = np.asarray(errors, dtype=float)
    # A run that diverged or drifted off counts as an error far beyond any bound.
    errors = np.where(np.isfinite(errors), errors, UNHELD_ERROR_M)
    figure = np.percentile(errors, SAMPLE_PERCENTILE, axis=2)
    held = np.cumprod(figure <= max_error_m, axis=1).astype(bool)  # and every lower speed
    speeds = np.asarray(speeds_mps, dtype=float)
    return np.where(held.any(axis=1), np.where(held, speeds, 0.0).max(axis=1), 0.0)


def speed_grid(top_mps: float, n_speeds: int) -> np.ndarray:
    """``n_speeds`` equally spaced speeds from ``top/n`` to ``top`` [m/s]."""
    return np.linspace(top_mps / n_speeds, top_mps, n_speeds)
