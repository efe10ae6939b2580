"""Thrusters and thrust allocation in the horizontal plane (surge, sway, yaw).

A :class:`ThrusterLayout` is a set of fixed :class:`Thruster` s; its configuration matrix ``B``
(3 x n) maps the thrusts ``u`` [N] to the body-frame force and moment ``tau = B u``
``[X, Y, N]`` (Fossen 2021, Handbook, Section 11.2): thruster ``i`` at ``(x_i, y_i)`` pushing along
the angle ``alpha_i`` gives the column ``[cos alpha_i, sin alpha_i, x_i sin alpha_i - y_i cos
alpha_i]``. Each thrust lies in ``[-reverse_i, forward_i]``.

Two allocations of a demanded ``tau``:

* **mixing** (:meth:`ThrusterLayout.mix`), ArduSub's (ArduPilot ``libraries/AP_Motors/
  AP_Motors6DOF.cpp``): each thruster's output is the sum of its forward, lateral and yaw factors
  times the demand, ``u = K tau``. ``rule="scale"`` then divides all outputs by the largest
  over-limit ratio when one saturates, as ``output_armed_stabilizing_vectored_6dof`` does
  (``yfl_out[i] / yfl_max``), so that the force keeps the direction of the demand;
  ``rule="clip"`` clips each output on its own, as ``output_armed_stabilizing_vectored`` (the
  BlueROV2's 4-horizontal-thruster frame) does (``constrain_float(..., -1, 1)``), which does not.
  ArduSub scales commands in [-1, 1]; here the ratio of each thrust is to its own forward or
  reverse limit, which is what keeps the direction with unequal limits.
* **optimal** (:meth:`ThrusterLayout.optimal`): the least-norm thrusts ``B^+ tau`` when they are
  within the limits, else bounded least squares, ``min |B u - tau|`` over the limits
  (:func:`scipy.optimize.lsq_linear`); the part of the demand no thrusts reach is reported.

:meth:`ThrusterLayout.attainable_scale` is the largest multiple of a force the thrusters reach (a
linear programme), from which the effective per-axis limits follow. :class:`AxisClip` gives the
same for the paper's per-axis clip, so that capability analyses take either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from bluerov_cli.layout import MAX_THRUSTERS

MIXING_RULES = ("scale", "clip")
"""How :meth:`ThrusterLayout.mix` handles a saturated thruster (module docstring)."""

AXIS_DIRECTIONS = {"surge+": (1.0, 0.0, 0.0), "surge-": (-1.0, 0.0, 0.0),
                   "sway+": (0.0, 1.0, 0.0), "sway-": (0.0, -1.0, 0.0),
                   "yaw+": (0.0, 0.0, 1.0), "yaw-": (0.0, 0.0, -1.0)}
"""The pure forces and moments of :meth:`ThrusterLayout.axis_limits`."""

@dataclass(frozen=True)
class Thruster:
    """One fixed thruster in the horizontal plane.

    Parameters
    ----------
    name : str
    x_m, y_m : float
        Position in the body frame, x forward, y to starboard [m].
    angle_rad : float
        Direction of its forward thrust on the vehicle, from +x toward +y [rad].
    forward_limit_n, reverse_limit_n : float
        Largest forward and reverse thrust [N], both positive, at ``supply_voltage_v``.
    supply_voltage_v : float
        Supply voltage the limits hold at [V].
    time_constant_s : float or None
        First-order lag of the thrust [s]; None: none given.
    """

    name: str
    x_m: float
    y_m: float
    angle_rad: float
    forward_limit_n: float
    reverse_limit_n: float
    supply_voltage_v: float
    time_constant_s: float | None = None

    def __post_init__(self):
        if not (self.forward_limit_n > 0 and self.reverse_limit_n > 0):
            raise ValueError(f"thruster {self.name!r}: thrust limits must be positive")

    @property
    def column(self) -> np.ndarray:
        """Its column of ``B``: force and moment per newton of thrust [-, -, m]."""
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        return np.array([c, s, self.x_m * s - self.y_m * c])


@dataclass(frozen=True)
class Allocation:
    """Thrusts allocated to a demand.

    Attributes
    ----------
    demand : numpy.ndarray, shape (3,) or (3, m)
        Demanded ``tau`` [N, N, N m].
    thrust : numpy.ndarray, shape (n,) or (n, m)
        Allocated thrusts [N], within the limits.
    achieved : numpy.ndarray, shape like ``demand``
        ``B thrust`` [N, N, N m].
    """

    demand: np.ndarray
    thrust: np.ndarray
    achieved: np.ndarray

    @property
    def unreachable(self) -> np.ndarray:
        """``demand - achieved`` [N, N, N m]: zero where the demand is attainable."""
        return self.demand - self.achieved


@dataclass(frozen=True)
class ThrusterLayout:
    """Fixed thrusters and ArduSub-style mixing factors.

    Parameters
    ----------
    thrusters : tuple of Thruster
    factors : tuple of tuple of float, optional
        Per thruster, ArduSub's ``(forward, lateral, yaw)`` factors (``add_motor_raw_6dof``); the
        mixing matrix is ``K = F (B F)^-1`` so that ``B K = I``. Default ``F = B^T`` (then
        ``K = B^+``, the pseudo-inverse).
    name : str
    """

    thrusters: tuple
    factors: tuple | None = None
    name: str = ""

    def __post_init__(self):
        if len(self.thrusters) < 3:
            raise ValueError("a layout needs at least three thrusters for surge, sway and yaw")
        if len(self.thrusters) > MAX_THRUSTERS:
            raise ValueError(f"the simulation allocates to at most {MAX_THRUSTERS} horizontal "
                             f"thrusters, got {len(self.thrusters)}")
        if np.linalg.matrix_rank(self.configuration_matrix) < 3:
            raise ValueError("the thrusters cannot produce every surge, sway and yaw demand "
                             "(configuration matrix of rank below 3)")
        if self.factors is not None:
            if np.shape(self.factors) != (len(self.thrusters), 3):
                raise ValueError("factors: one (forward, lateral, yaw) triple per thruster")
            if abs(np.linalg.det(self.configuration_matrix @ np.asarray(self.factors))) < 1e-12:
                raise ValueError("factors: B F is singular, the factors cannot mix every demand")

    @cached_property
    def configuration_matrix(self) -> np.ndarray:
        """``B`` (3 x n): ``tau = B u`` [-, -, m]."""
        return np.column_stack([t.column for t in self.thrusters])

    @cached_property
    def lower(self) -> np.ndarray:
        """``-reverse_i`` [N], shape (n,)."""
        return -np.array([t.reverse_limit_n for t in self.thrusters])

    @cached_property
    def upper(self) -> np.ndarray:
        """``forward_i`` [N], shape (n,)."""
        return np.array([t.forward_limit_n for t in self.thrusters])

    @cached_property
    def mixing_matrix(self) -> np.ndarray:
        """``K`` (n x 3) with ``B K = I``: ``F (B F)^-1``, the pseudo-inverse for ``F = B^T``."""
        b = self.configuration_matrix
        f = b.T if self.factors is None else np.asarray(self.factors, dtype=float)
        return f @ np.linalg.inv(b @ f)

    def _ratios(self, thrust: np.ndarray) -> np.ndarray:
        """Each thrust over the limit on its side [-] (1: at the limit)."""
        upper, lower = self.upper, self.lower
        if thrust.ndim == 2:
            upper, lower = upper[:, None], lower[:, None]
        return np.where(thrust >= 0, thrust / upper, thrust / lower)

    def mix(self, demand, rule: str = "scale") -> Allocation:
        """ArduSub's mixing of ``demand`` (module docstring).

        Parameters
        ----------
        demand : array_like, shape (3,) or (3, m)
            ``tau`` [N, N, N m], one column per demand.
        rule : str
            ``scale`` (all outputs divided by the largest over-limit ratio; the direction is
            kept) or ``clip`` (each output clipped on its own).
        """
        if rule not in MIXING_RULES:
            raise ValueError(f"rule must be one of {', '.join(MIXING_RULES)}, got {rule!r}")
        tau = np.asarray(demand, dtype=float)
        thrust = self.mixing_matrix @ tau
        if rule == "scale":
            thrust = thrust / np.maximum(1.0, self._ratios(thrust).max(axis=0))
        else:
            bounds = (self.lower, self.upper) if tau.ndim == 1 else (self.lower[:, None],
                                                                      self.upper[:, None])
            thrust = np.clip(thrust, *bounds)
        return Allocation(tau, thrust, self.configuration_matrix @ thrust)

    def optimal(self, demand) -> Allocation:
        """Least-norm thrusts ``B^+ tau`` if within the limits, else bounded least squares.

        Parameters
        ----------
        demand : array_like, shape (3,)
            ``tau`` [N, N, N m].

        Returns
        -------
        Allocation
            Its ``unreachable`` part is ``tau - B u`` (zero within the attainable set); the
            achieved force is the point of the attainable set nearest to ``tau``.
        """
        tau = np.asarray(demand, dtype=float)
        b = self.configuration_matrix
        thrust = np.linalg.pinv(b) @ tau
        if np.any(thrust > self.upper) or np.any(thrust < self.lower):
            from scipy.optimize import lsq_linear  # lazy: start-up of runs that do not allocate

            thrust = lsq_linear(b, tau, bounds=(self.lower, self.upper), method="bvls",
                                tol=1e-12).x
        return Allocation(tau, thrust, b @ thrust)

    def allocate(self, demand, method: str = "scale") -> Allocation:
        """:meth:`mix` with ``rule=method`` (``scale``, ``clip``) or :meth:`optimal`
        (``optimal``)."""
        return self.optimal(demand) if method == "optimal" else self.mix(demand, method)

    def attainable_scale(self, direction) -> float:
        """The largest ``s >= 0`` with ``s * direction`` attainable [-] (``inf`` for zero).

        A linear programme, ``max s`` subject to ``B u = s d`` and the thrust limits
        (:func:`scipy.optimize.linprog`, HiGHS): the attainable set's gauge of ``d``. A force
        ``tau`` is attainable if and only if ``attainable_scale(tau) >= 1``.
        """
        d = np.asarray(direction, dtype=float)
        if not np.any(d):
            return math.inf
        n = len(self.thrusters)
        cost = np.zeros(n + 1)
        cost[-1] = -1.0
        from scipy.optimize import linprog  # lazy: start-up of runs that do not allocate

        result = linprog(cost, A_eq=np.column_stack([self.configuration_matrix, -d]),
                         b_eq=np.zeros(3),
                         bounds=[*zip(self.lower, self.upper), (0, None)], method="highs")
        if result.status != 0:
            raise ArithmeticError(f"attainable_scale: linprog failed ({result.message})")
        return float(result.x[-1])

    def mixing_scale(self, direction) -> float:
        """The largest ``s >= 0`` with ``s * direction`` reached by :meth:`mix` (rule
        ``scale``) unscaled [-]: ``1 / max_i ratio_i(K d)``, ``inf`` for zero. Never above
        :meth:`attainable_scale`; below it where the optimal allocation uses the thrusters'
        null space (e.g. unequal forward and reverse limits)."""
        ratio = float(self._ratios(self.mixing_matrix @ np.asarray(direction, dtype=float)).max())
        return math.inf if ratio == 0 else 1.0 / ratio

    def axis_limits(self, method: str = "optimal") -> dict[str, float]:
        """Largest pure surge and sway force [N] and yaw moment [N m] each way (the others
        zero), keys of :data:`AXIS_DIRECTIONS`: under optimal allocation
        (:meth:`attainable_scale`, ``method="optimal"``) or ArduSub's mixing
        (:meth:`mixing_scale`, ``method="scale"``, what the simulation applies)."""
        if method not in ("optimal", "scale"):
            raise ValueError(f"method must be optimal or scale, got {method!r}")
        reach = self.attainable_scale if method == "optimal" else self.mixing_scale
        return {key: reach(d) for key, d in AXIS_DIRECTIONS.items()}


@dataclass(frozen=True)
class MixingReach:
    """What ArduSub's mixing (rule ``scale``) of a :class:`ThrusterLayout` reaches, as
    :class:`AxisClip` gives the clip's: the propulsion the simulation applies to a vehicle with
    thrusters, for capability analyses.

    Parameters
    ----------
    layout : ThrusterLayout
    """

    layout: ThrusterLayout

    def attainable_scale(self, direction) -> float:
        """:meth:`ThrusterLayout.mixing_scale` [-]."""
        return self.layout.mixing_scale(direction)

    def axis_limits(self, method: str = "scale") -> dict[str, float]:
        """As :meth:`ThrusterLayout.axis_limits` with ``method="scale"`` (for either method)."""
        return self.layout.axis_limits("scale")


@dataclass(frozen=True)
class AxisClip:
    """The paper's propulsion limit: each of surge, sway and yaw clipped on its own.

    Parameters
    ----------
    limits : tuple of float
        Symmetric limits [N, N, N m].
    """

    limits: tuple

    def attainable_scale(self, direction) -> float:
        """The largest ``s >= 0`` with ``|s d_i| <= limit_i`` on every axis [-]."""
        d = np.abs(np.asarray(direction, dtype=float))
        limits = np.asarray(self.limits, dtype=float)
        nonzero = d > 0
        return float(np.min(limits[nonzero] / d[nonzero])) if nonzero.any() else math.inf

    def axis_limits(self, method: str = "optimal") -> dict[str, float]:
        """As :meth:`ThrusterLayout.axis_limits`: the clip's limits (for either method)."""
        return {key: self.attainable_scale(d) for key, d in AXIS_DIRECTIONS.items()}
