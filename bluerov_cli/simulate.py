"""Scenarios in, batch arrays through one vectorised RK4 run, :class:`SimulationResult` out."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bluerov_cli import AXES
from bluerov_cli.dynamics import BatchParameters, vehicle_parameters, wrap_angle
from bluerov_cli.engines import engine
from bluerov_cli.environment import BatchEnvironment, CurrentModel
from bluerov_cli.errors import SimulationError, StabilityError
from bluerov_cli.integrate import RK4_REAL_STABILITY_LIMIT, Recorder, largest_stable_step, rk4
from bluerov_cli.layout import ETA, N_STATES, NU, RECORDED_SIGNALS
from bluerov_cli.metric_registry import AxisRecord, MetricSettings
from bluerov_cli.metric_registry import axis_metrics as registry_axis_metrics
from bluerov_cli.pid import ANTI_WINDUP, GainSet
from bluerov_cli.vehicle import Vehicle

POSITION_SIGNALS = ("x", "y", "psi")
THRUST_SIGNALS = ("tau_f_surge", "tau_f_sway", "tau_f_yaw")
METRIC_SIGNALS = POSITION_SIGNALS + THRUST_SIGNALS
"""The least a run records: enough for every time-domain metric."""

@dataclass(frozen=True)
class Scenario:
    """One simulation: vehicle, gains, environment, set-point and run settings.

    Parameters
    ----------
    name : str
        Case name.
    vehicle : Vehicle
        Vehicle model.
    gains : GainSet
        One PID per axis.
    current : CurrentModel
        Current process.
    noise_sigma : tuple of float
        Measurement-noise standard deviations [m, m, rad].
    setpoint : tuple of float
        ``eta_d`` [m, m, rad].
    initial_state : tuple of float
        ``(x, y, psi, u, v, r)`` at t = 0 [m, m, rad, m/s, m/s, rad/s]; controller and filter
        states start at zero.
    duration_s, dt_s, record_interval_s : float
        Simulated time, RK4 step and recording interval [s].
    seed : int
        Seed of the run the scenario belongs to.
    index : int
        Global index of the scenario in its run (its random stream unless ``stream`` is given).
    sample : int
        Monte Carlo sample number within its case.
    anti_windup : str
        Anti-windup of the integrators (:data:`bluerov_cli.pid.ANTI_WINDUP`): ``none`` (the
        paper), ``clamp`` or ``back-calculation`` with each axis's gain ``kb``.
    stream : tuple of int
        Key of its random stream (:func:`bluerov_cli.environment.scenario_stream_keys`); empty for
        ``(index,)``.
    metrics : MetricSettings
        How the run's metrics are measured (settling band, station-keeping window).
    """

    name: str
    vehicle: Vehicle
    gains: GainSet
    current: CurrentModel
    noise_sigma: tuple = (0.0, 0.0, 0.0)
    setpoint: tuple = (1.0, 1.0, math.radians(10.0))
    initial_state: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration_s: float = 600.0
    dt_s: float = 0.01
    record_interval_s: float = 0.1
    seed: int = 0
    index: int = 0
    sample: int = 0
    anti_windup: str = "none"
    stream: tuple = ()
    metrics: MetricSettings = MetricSettings()
    labels: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        for name in ("duration_s", "dt_s", "record_interval_s"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value}")
            object.__setattr__(self, name, value)
        if len(self.noise_sigma) != 3 or len(self.setpoint) != 3 or len(self.initial_state) != 6:
            raise ValueError("noise_sigma and setpoint need 3 values, initial_state 6")
        if self.record_interval_s < self.dt_s:
            raise ValueError("record_interval_s must be at least dt_s")
        if not isinstance(self.anti_windup, str) or self.anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup must be one of {', '.join(ANTI_WINDUP)}, "
                             f"got {self.anti_windup!r}")

    @property
    def target(self) -> tuple:
        """The position the closed loop settles at [m, m, rad].

        The heading error is wrapped, so the heading goes the short way and settles at the
        set-point heading plus a whole number of turns: ``psi_0 + wrap(psi_d - psi_0)``.
        """
        psi0 = self.initial_state[2]
        return (self.setpoint[0], self.setpoint[1],
                psi0 + float(wrap_angle(self.setpoint[2] - psi0)))

    @property
    def stream_key(self) -> tuple:
        """The key of its random stream: ``stream``, or ``(index,)``."""
        return self.stream or (self.index,)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))

    @property
    def record_every(self) -> int:
        return max(1, int(round(self.record_interval_s / self.dt_s)))


def check_step_stability(scenarios) -> None:
    """Refuse a step outside RK4's stability region for the fastest linear mode (DESIGN §3).

    The fastest modes are the derivative filters (``-N``) and the propulsion low-pass
    (``-w_f``); RK4 needs ``rate * dt < 2.78``.

    Raises
    ------
    StabilityError
        Naming the scenario, the mode and the largest safe step.
    """
    for sc in scenarios:
        modes = {(f"{axis} derivative filter", "N"): g.n for axis, g in zip(AXES, sc.gains.axes)}
        modes[("propulsion low-pass", "w_f")] = sc.vehicle.lowpass_rad_s
        (name, symbol), rate = max(modes.items(), key=lambda item: item[1])
        if rate * sc.dt_s >= RK4_REAL_STABILITY_LIMIT:
            raise StabilityError(
                f"scenario {sc.name!r} (sample {sc.sample}): {name} {symbol} = {rate:g} rad/s "
                f"with dt = {sc.dt_s:g} s gives {symbol}*dt = {rate * sc.dt_s:.3g} >= "
                f"{RK4_REAL_STABILITY_LIMIT}, outside RK4's stability region; use dt below "
                f"{largest_stable_step(rate):.4g} s, or a smaller {symbol}")


def batch_parameters(scenarios) -> BatchParameters:
    """Stack the constants of ``scenarios`` into arrays of shape (3, n)."""

    def column(values):
        # C-contiguous: ufuncs mixing memory orders are several times slower.
        return np.ascontiguousarray(np.array(values, dtype=float).T)

    vehicles = [sc.vehicle for sc in scenarios]
    gains = np.stack([sc.gains.matrix() for sc in scenarios], axis=-1)  # (4, 3, n)
    weights = np.stack([sc.gains.weights() for sc in scenarios], axis=-1)  # (3, 3, n): b, c, kb
    method = np.array([[sc.anti_windup for sc in scenarios]])
    return BatchParameters(
        **vehicle_parameters(vehicles),
        kp=gains[0].copy(), ki=gains[1].copy(), kd=gains[2].copy(), n=gains[3].copy(),
        setpoint=column([sc.setpoint for sc in scenarios]),
        b=weights[0].copy(), c=weights[1].copy(),
        clamp=np.repeat(method == "clamp", 3, axis=0),
        back_calculation_gain=np.where(method == "back-calculation", weights[2], 0.0),
    )


def initial_states(scenarios) -> np.ndarray:
    """Batch initial state, shape (N_STATES, n): given ``eta``, ``nu``; controller and filters
    at rest."""
    x0 = np.zeros((N_STATES, len(scenarios)))
    given = np.array([sc.initial_state for sc in scenarios], dtype=float).T
    x0[ETA], x0[NU] = given[:3], given[3:]
    return x0


def _common(scenarios, name):
    values = {getattr(sc, name) for sc in scenarios}
    if len(values) != 1:
        raise SimulationError(f"the scenarios of one batch must share {name}; got {sorted(values)}")
    return values.pop()


def simulate(scenarios, *, signals=tuple(RECORDED_SIGNALS), progress=None) -> SimulationResult:
    """Run a batch of scenarios as one vectorised fixed-step RK4 integration.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Scenarios sharing duration, step and recording interval.
    signals : sequence of str
        Signals to record (keys of :data:`RECORDED_SIGNALS`); those the metrics need are always
        recorded.
    progress : callable, optional
        ``progress(steps_done, n_steps)``.

    Returns
    -------
    SimulationResult
    """
    scenarios = list(scenarios)
    if not scenarios:
        raise SimulationError("no scenarios to simulate")
    dt = _common(scenarios, "dt_s")
    _common(scenarios, "duration_s")
    _common(scenarios, "record_interval_s")
    seed = _common(scenarios, "seed")
    check_step_stability(scenarios)
    signals = tuple(dict.fromkeys(tuple(METRIC_SIGNALS) + tuple(signals)))
    unknown = [s for s in signals if s not in RECORDED_SIGNALS]
    if unknown:
        raise SimulationError(f"unknown signals {unknown}")

    first = scenarios[0]
    params = batch_parameters(scenarios)
    run_engine = engine()
    environment = BatchEnvironment(
        [sc.current for sc in scenarios],
        np.array([sc.noise_sigma for sc in scenarios], dtype=float).T,
        seed=seed, indices=[sc.stream_key for sc in scenarios], dt=dt,
        kernels=run_engine.current_kernels)
    recorder = Recorder(rows=[RECORDED_SIGNALS[s] for s in signals], every=first.record_every,
                        n_steps=first.n_steps, n_scenarios=len(scenarios))
    n_steps = first.n_steps
    report = None if progress is None else (lambda done: progress(done, n_steps))
    outcome = rk4(run_engine.closed_loop(params), initial_states(scenarios), t0=0.0, dt=dt,
                  n_steps=n_steps, inputs=environment, recorder=recorder, progress=report)
    times = np.arange(recorder.n_records) * (first.record_every * dt)
    return SimulationResult(scenarios=scenarios, time_s=times, signals=signals,
                            data=recorder.data, diverged_at_s=outcome.diverged_at)


@dataclass
class SimulationResult:
    """Recorded trajectories of a batch.

    Attributes
    ----------
    scenarios : list of Scenario
        In column order.
    time_s : numpy.ndarray, shape (n_records,)
        Record times [s].
    signals : tuple of str
        Names of the recorded signals, in the order of ``data``'s second axis.
    data : numpy.ndarray, shape (n_records, n_signals, n_scenarios)
        Recorded values [SI units: m, rad, m/s, rad/s, N, N m].
    diverged_at_s : numpy.ndarray, shape (n_scenarios,)
        Time the scenario was found non-finite [s], NaN if it never was.
    """

    scenarios: list
    time_s: np.ndarray
    signals: tuple
    data: np.ndarray
    diverged_at_s: np.ndarray

    def signal(self, name: str) -> np.ndarray:
        """One recorded signal, shape (n_records, n_scenarios)."""
        return self.data[:, self.signals.index(name), :]

    @property
    def status(self) -> list[str]:
        return ["diverged" if np.isfinite(t) else "ok" for t in self.diverged_at_s]

    def subset(self, columns) -> SimulationResult:
        columns = list(columns)
        return SimulationResult([self.scenarios[c] for c in columns], self.time_s, self.signals,
                                self.data[:, :, columns], self.diverged_at_s[columns])

    def axis_metrics(self) -> dict[str, dict[str, np.ndarray]]:
        """Time-domain metrics per axis (DESIGN §5), each an array over scenarios.

        The step runs from the initial state to :attr:`Scenario.target` (the set-point, the
        heading taken the short way), which is also the final value.
        Keys per axis: the ``key`` of each entry of
        :data:`bluerov_cli.metric_registry.METRICS` (``rise_time_s``, ``settling_time_s``,
        ``overshoot_pct``, ``iae``, ``rms_error_tail``, ``max_error_after_settling``,
        ``saturation_time_s``, ``settling_time_band_s``, ``rms_window_s``,
        ``station_keeping_from_s``, ``p95_error_after_transient``,
        ``p95_radius_after_transient_m``, ``mean_abs_thrust_after_transient``; positions in m
        and rad, IAE in m s and rad s, thrust in N and N m), measured as each scenario's
        :attr:`Scenario.metrics` says.
        """
        setpoints = np.array([sc.target for sc in self.scenarios], dtype=float).T
        initial = np.array([sc.initial_state[:3] for sc in self.scenarios], dtype=float).T
        limits = np.array([sc.vehicle.axis_thrust_limits for sc in self.scenarios], dtype=float).T
        transient = np.array([np.nan if sc.metrics.transient_s is None else sc.metrics.transient_s
                              for sc in self.scenarios], dtype=float)
        records = {}
        for i, axis in enumerate(AXES):
            band = np.array([sc.metrics.band(axis, setpoints[i, c] - initial[i, c])
                             for c, sc in enumerate(self.scenarios)], dtype=float)
            records[axis] = AxisRecord(t=self.time_s, y=self.signal(POSITION_SIGNALS[i]),
                                       target=setpoints[i], initial=initial[i],
                                       command=self.signal(THRUST_SIGNALS[i]), limit=limits[i],
                                       band=band, transient_s=transient, angle=axis == "yaw")
        return registry_axis_metrics(records)
