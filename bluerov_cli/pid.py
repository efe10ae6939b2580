"""PID controllers in Simulink's parallel form with a filtered derivative.

``C(s) = Kp + Ki/s + Kd N s/(s + N)`` (eq. 6 of the paper, with the derivative filter of
Simulink's PID block). State form per axis, on the error ``e``::

    z_i' = e
    z_d' = N (Kd e - z_d)
    u    = Kp e + Ki z_i + N (Kd e - z_d)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bluerov_cli import AXES


@dataclass(frozen=True)
class PIDGains:
    """Gains of one axis.

    Parameters
    ----------
    kp : float
        Proportional gain [N/m or N m/rad].
    ki : float
        Integral gain [N/(m s) or N m/(rad s)].
    kd : float
        Derivative gain [N s/m or N m s/rad].
    n : float
        Derivative filter coefficient ``N`` [rad/s].
    """

    kp: float
    ki: float
    kd: float
    n: float

    def __post_init__(self):
        for name in ("kp", "ki", "kd", "n"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            if name == "n" and value <= 0:
                raise ValueError(f"the filter coefficient n must be positive, got {value}")
            object.__setattr__(self, name, value)

    def transfer_function(self):
        """``C(s) = Kp + Ki/s + Kd N s/(s + N)`` as a :class:`control.TransferFunction`."""
        import control

        kp, ki, kd, n = self.kp, self.ki, self.kd, self.n
        # C(s) = ((Kp + Kd N) s^2 + (Kp N + Ki) s + Ki N) / (s (s + N))
        return control.tf([kp + kd * n, kp * n + ki, ki * n], [1.0, n, 0.0])

    def frequency_response(self, omega) -> np.ndarray:
        """``C(j omega)`` evaluated directly [complex], for ``omega`` [rad/s]."""
        jw = 1j * np.asarray(omega, dtype=float)
        return self.kp + self.ki / jw + self.kd * self.n * jw / (jw + self.n)

    def as_tuple(self) -> tuple[float, float, float, float]:
        """``(kp, ki, kd, n)``."""
        return (self.kp, self.ki, self.kd, self.n)


@dataclass(frozen=True)
class GainSet:
    """One PID per axis, with where the gains came from.

    Parameters
    ----------
    surge, sway, yaw : PIDGains
        The controllers on the earth-frame x error, y error and heading error.
    name : str
        Short name, e.g. ``paper-balanced``.
    provenance : dict
        Free-form description of the origin (objective, targets, case, version).
    """

    surge: PIDGains
    sway: PIDGains
    yaw: PIDGains
    name: str = "gains"
    provenance: dict = field(default_factory=dict, compare=False, hash=False)

    def __getitem__(self, axis: str) -> PIDGains:
        if axis not in AXES:
            raise KeyError(axis)
        return getattr(self, axis)

    @property
    def axes(self) -> tuple[PIDGains, PIDGains, PIDGains]:
        return (self.surge, self.sway, self.yaw)

    def matrix(self) -> np.ndarray:
        """Gains as an array of shape (4, 3): rows kp, ki, kd, n; columns surge, sway, yaw."""
        return np.array([g.as_tuple() for g in self.axes]).T


def pid_derivatives(error, z_i, z_d, kp, ki, kd, n, *, dz_i, dz_d, command, scratch):
    """Evaluate the PID state derivatives and output on batch arrays, in place.

    All arrays have shape (3, n_scenarios); the outputs are written into ``dz_i``, ``dz_d`` and
    ``command``; ``scratch`` is a work array of the same shape.

    Parameters
    ----------
    error : numpy.ndarray
        Control error ``e`` [m, m, rad].
    z_i, z_d : numpy.ndarray
        Integrator and derivative-filter states.
    kp, ki, kd, n : numpy.ndarray
        Gains per axis and scenario.
    dz_i, dz_d, command : numpy.ndarray
        Outputs: ``z_i'``, ``z_d'`` and ``u`` [N, N, N m]; ``dz_i`` may be ``error`` itself.
    scratch : numpy.ndarray
        Work space.
    """
    if dz_i is not error:
        np.copyto(dz_i, error)
    np.multiply(kd, error, out=dz_d)
    dz_d -= z_d
    dz_d *= n
    np.multiply(kp, error, out=command)
    np.multiply(ki, z_i, out=scratch)
    command += scratch
    command += dz_d
