"""The closed-loop vector field of the planar BlueROV2 model on batch arrays.

State layout ``(N_STATES, n_scenarios)``; one column per scenario, so that
``x, y, psi = state[ETA]`` works on a whole batch. The same function serves one scenario and
thousands: there is no second copy of the physics.

Equations (DESIGN §2; paper Section 3 and 4.1):

* kinematics ``x' = u cos psi - v sin psi``, ``y' = u sin psi + v cos psi``, ``psi' = r``;
* relative velocity ``nu_r = nu - nu_c`` with the body-frame current
  ``u_c = U_c cos(beta_c - psi)``, ``v_c = U_c sin(beta_c - psi)``;
* drag ``D_i = -(d_lin_i + d_quad_i |nu_r_i|) nu_r_i`` (eq. 3-5);
* rigid body ``(m + m_A_i) nu_i' = tau_i + D_i`` (eq. 2; no Coriolis or restoring terms);
* propulsion ``tau_f' = w_f (tau_cmd - tau_f)``, applied ``tau = clip(tau_f, +-limit)``;
* PID on the earth-frame error ``e = eta_d - eta_meas`` (heading error wrapped to (-pi, pi]),
  outputs rotated into the body frame: ``tau_cmd = R(psi)^T u``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bluerov_cli.pid import pid_derivatives

ETA = slice(0, 3)
NU = slice(3, 6)
Z_I = slice(6, 9)
Z_D = slice(9, 12)
TAU_F = slice(12, 15)
N_STATES = 15
STATE_NAMES = (
    "x", "y", "psi", "u", "v", "r",
    "z_i_x", "z_i_y", "z_i_psi", "z_d_x", "z_d_y", "z_d_psi",
    "tau_f_surge", "tau_f_sway", "tau_f_yaw",
)

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class BatchParameters:
    """Per-scenario constants of the closed loop, as arrays of shape (3, n) or (1, n).

    Parameters
    ----------
    inertia : numpy.ndarray, shape (3, n)
        ``m + m_A`` per axis [kg, kg, kg m^2].
    linear_damping, quadratic_damping : numpy.ndarray, shape (3, n)
        ``d_lin`` [N s/m ...] and ``d_quad`` [N s^2/m^2 ...].
    lowpass_rad_s : numpy.ndarray, shape (1, n)
        Propulsion filter corner ``w_f`` [rad/s].
    thrust_limits : numpy.ndarray, shape (3, n)
        Symmetric saturation [N, N, N m].
    kp, ki, kd, n : numpy.ndarray, shape (3, n)
        PID gains per axis (rows x, y, heading).
    setpoint : numpy.ndarray, shape (3, n)
        ``eta_d`` [m, m, rad].
    anti_windup : numpy.ndarray of bool, shape (3, n)
        Where true, clamp the integrator (conditional integration): hold it while the integral
        term alone is at the thrust limit and the error would push it further.
    """

    inertia: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    lowpass_rad_s: np.ndarray
    thrust_limits: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    n: np.ndarray
    setpoint: np.ndarray
    anti_windup: np.ndarray

    @property
    def n_scenarios(self) -> int:
        return self.kp.shape[1]

    @property
    def inverse_inertia(self) -> np.ndarray:
        return 1.0 / self.inertia

    def subset(self, columns) -> BatchParameters:
        """The parameters of the scenarios ``columns`` only."""
        values = {name: getattr(self, name)[:, columns] for name in _ARRAY_FIELDS}
        return BatchParameters(**values)


_ARRAY_FIELDS = ("inertia", "linear_damping", "quadratic_damping", "lowpass_rad_s",
                 "thrust_limits", "kp", "ki", "kd", "n", "setpoint", "anti_windup")


@dataclass
class StepInputs:
    """Exogenous inputs held over one integration step.

    Parameters
    ----------
    current_x, current_y : numpy.ndarray, shape (n,)
        Earth-frame current velocity ``U_c cos beta_c``, ``U_c sin beta_c`` [m/s].
    noise : numpy.ndarray, shape (3, n)
        Measurement noise added to ``eta`` [m, m, rad].
    """

    current_x: np.ndarray
    current_y: np.ndarray
    noise: np.ndarray

    def subset(self, columns) -> StepInputs:
        """The inputs of the scenarios ``columns`` only."""
        return StepInputs(self.current_x[columns], self.current_y[columns],
                          self.noise[:, columns])

    @classmethod
    def still(cls, n: int) -> StepInputs:
        """No current and no noise."""
        return cls(np.zeros(n), np.zeros(n), np.zeros((3, n)))


def wrap_angle(angle, out=None, work=None):
    """Wrap angles to (-pi, pi] [rad]: ``angle + 2 pi floor(1/2 - angle/(2 pi))``.

    Angles already inside (-pi, pi) come back bit for bit unchanged (the correction is an exact
    zero), so wrapping never perturbs a trajectory that does not need it.
    """
    angle = np.asarray(angle, dtype=float)
    if out is None:
        out = np.empty_like(angle)
    work = np.empty_like(angle) if work is None else work
    np.multiply(angle, -1.0 / TWO_PI, out=work)
    work += 0.5
    np.floor(work, out=work)
    work *= TWO_PI
    return np.add(angle, work, out=out)


class ClosedLoop:
    """The closed-loop vector field with preallocated work arrays.

    ``ClosedLoop(params)(t, state, inputs, out)`` evaluates ``f(t, x, inputs, params)`` into
    ``out`` with in-place ufuncs, so a step allocates nothing.

    Parameters
    ----------
    params : BatchParameters
        Constants of the batch.
    """

    def __init__(self, params: BatchParameters):
        self.params = params
        n = params.n_scenarios
        # Rows [-sin, cos, sin]: R(psi) = [[c, -s], [s, c]] has columns trig[1:3] and trig[0:2];
        # R(psi)^T has columns trig[1::-1] = [c, -s] and trig[2:0:-1] = [s, c]. So a rotation
        # is two products and a sum, whatever the batch size.
        self._trig = np.empty((3, n))
        self._pair = np.empty((2, n))
        self._current_body = np.zeros((3, n))  # yaw row stays zero
        self._nu_r = np.empty((3, n))
        self._drag = np.empty((3, n))
        self._tau = np.empty((3, n))
        self._angle = np.empty(n)
        self._command = np.empty((3, n))
        self._scratch = np.empty((3, n))
        self._neg_limits = -params.thrust_limits
        self._inverse_inertia = params.inverse_inertia
        self._has_linear_damping = bool(np.any(params.linear_damping))
        self._windup = np.empty((3, n), dtype=bool) if params.anti_windup.any() else None

    def __call__(self, t, state, inputs: StepInputs, out=None):
        """Write ``dx/dt`` for every scenario into ``out`` and return it.

        Parameters
        ----------
        t : float
            Time [s] (the model is autonomous given the held inputs).
        state : numpy.ndarray, shape (15, n)
            Batch state.
        inputs : StepInputs
            Current and noise held over the step.
        out : numpy.ndarray, shape (15, n), optional
            Output array.
        """
        p = self.params
        if out is None:
            out = np.empty_like(state)
        trig, pair = self._trig, self._pair
        np.cos(state[2], out=trig[1])
        np.sin(state[2], out=trig[2])
        np.negative(trig[2], out=trig[0])
        r_col1, r_col2 = trig[1:3], trig[0:2]  # columns of R(psi)
        rt_col1, rt_col2 = trig[1::-1], trig[2:0:-1]  # columns of R(psi)^T

        # Kinematics: [x', y'] = R(psi) [u, v]; psi' = r.
        np.multiply(r_col1, state[3], out=out[0:2])
        np.multiply(r_col2, state[4], out=pair)
        out[0:2] += pair
        out[2] = state[5]

        # Velocity relative to the water, body frame: nu_r = nu - R(psi)^T v_current.
        current = self._current_body
        np.multiply(rt_col1, inputs.current_x, out=current[0:2])
        np.multiply(rt_col2, inputs.current_y, out=pair)
        current[0:2] += pair
        nu_r = self._nu_r
        np.subtract(state[NU], current, out=nu_r)

        # Drag magnitude (d_lin + d_quad |nu_r|) nu_r = -D, eq. (3)-(5).
        drag = self._drag
        np.abs(nu_r, out=drag)
        drag *= p.quadratic_damping
        if self._has_linear_damping:
            drag += p.linear_damping
        drag *= nu_r

        # Rigid body, eq. (2): nu' = (clip(tau_f) + D) / (m + m_A).
        tau = self._tau
        tau_f = state[TAU_F]
        np.minimum(tau_f, p.thrust_limits, out=tau)
        np.maximum(tau, self._neg_limits, out=tau)
        dnu = out[NU]
        np.subtract(tau, drag, out=dnu)
        dnu *= self._inverse_inertia

        # PID on the measured earth-frame error; z_i' = e, so the error is built in out[Z_I].
        error = out[Z_I]
        np.add(state[ETA], inputs.noise, out=error)
        np.subtract(p.setpoint, error, out=error)
        # wrap_angle returns in-range angles bit for bit, so skipping it when no heading error
        # needs it changes nothing, and keeps each column independent of the rest of the batch.
        np.abs(error[2], out=self._angle)
        if self._angle.max() >= math.pi:
            wrap_angle(error[2], out=error[2], work=self._angle)
        command = self._command
        pid_derivatives(error, state[Z_I], state[Z_D], p.kp, p.ki, p.kd, p.n,
                        dz_i=error, dz_d=out[Z_D], command=command, scratch=self._scratch)
        if self._windup is not None:
            self._clamp_integrators(state[Z_I], error)

        # Propulsion low-pass (Section 4.1) on tau_cmd = R(psi)^T u; the yaw moment passes.
        dtau = out[TAU_F]
        np.multiply(rt_col1, command[0], out=dtau[0:2])
        np.multiply(rt_col2, command[1], out=pair)
        dtau[0:2] += pair
        dtau[2] = command[2]
        dtau -= tau_f
        dtau *= p.lowpass_rad_s
        return out

    def subset(self, columns) -> ClosedLoop:
        """The vector field of the scenarios ``columns`` only."""
        return ClosedLoop(self.params.subset(columns))

    def saturation_margin(self, state, columns=None):
        """``|tau_f| - limit`` [N, N, N m], shape (3, n): its zero crossings are the kinks of the
        vector field where a thrust enters or leaves saturation."""
        limits = self.params.thrust_limits if columns is None else self.params.thrust_limits[:, columns]
        return np.abs(state[TAU_F]) - limits

    def kinks(self):
        """The :class:`~bluerov_cli.integrate.Kinks` of this vector field (thrust saturation)."""
        from bluerov_cli.integrate import Kinks

        return Kinks(values=self.saturation_margin, restrict=self.subset,
                     restrict_inputs=lambda u, columns: u.subset(columns))

    def _clamp_integrators(self, z_i, dz_i):
        """Conditional integration: hold ``z_i`` while ``|Ki z_i|`` is at the limit and growing.

        ``dz_i`` holds the error on entry (``z_i' = e``).
        """
        p = self.params
        integral = self._scratch
        np.multiply(p.ki, z_i, out=integral)
        windup = self._windup
        np.greater_equal(np.abs(integral), p.thrust_limits, out=windup)
        windup &= (integral * p.ki * dz_i) > 0
        windup &= p.anti_windup
        dz_i[windup] = 0.0


def equilibrium_thrust(vehicle_params: BatchParameters, relative_velocity) -> np.ndarray:
    """Thrust that balances the drag at a body-frame relative velocity [N, N, N m].

    Parameters
    ----------
    vehicle_params : BatchParameters
        Uses the damping coefficients.
    relative_velocity : numpy.ndarray, shape (3, n)
        ``nu_r`` [m/s, m/s, rad/s].
    """
    nu_r = np.asarray(relative_velocity, dtype=float)
    return (vehicle_params.linear_damping + vehicle_params.quadratic_damping * np.abs(nu_r)) * nu_r
