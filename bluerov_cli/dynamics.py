"""The closed-loop vector field of the planar BlueROV2 model on batch arrays.

State layout ``(N_STATES, n_scenarios)``; one column per scenario, so that
``x, y, psi = state[ETA]`` works on a whole batch.

The physics is written once, in :func:`closed_loop_rates`, with arithmetic and NumPy ufuncs only.
The same function runs in two ways: NumPy evaluates it on whole rows of the batch (``state[3]``
is the surge velocity of every scenario), and, where numba is installed, it is compiled for the
numbers of one scenario and called in a loop over the scenarios that the compiler vectorises.
Both give the same trajectories to round-off (tests/test_engines.py); there is no second copy of
the physics.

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

import importlib.util
import math
import os
from dataclasses import dataclass

import numpy as np

from bluerov_cli.pid import pid_step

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

# Rows of the packed parameter array (BatchParameters.packed), three per axis unless noted.
P_INV_INERTIA, P_D_LIN, P_D_QUAD, P_LIMIT = 0, 3, 6, 9
P_KP, P_KI, P_KD, P_N, P_SETPOINT, P_ANTI_WINDUP = 12, 15, 18, 21, 24, 27
P_LOWPASS = 30  # one row

# Rows of the packed inputs held over a step (StepInputs.packed).
I_CURRENT_X, I_CURRENT_Y, I_NOISE = 0, 1, 2  # noise: three rows
N_INPUTS = 5


def closed_loop_rates(x, u, p):
    """``dx/dt`` of the closed loop, as a tuple of its 15 rows.

    The physics, written once: arithmetic and ufuncs only, no memory of its own, so that it
    works on batch rows (NumPy; ``x[3]`` is then the surge velocity of every scenario) and on
    the scalars of one scenario (compiled by numba, where the loop over scenarios around it is
    vectorised) alike.

    Parameters
    ----------
    x : numpy.ndarray of shape (15, n), or a sequence of 15 numbers
        State (layout: :data:`STATE_NAMES`).
    u : numpy.ndarray of shape (5, n), or a sequence of 5 numbers
        Inputs held over the step: earth-frame current velocity [m/s, m/s] and measurement
        noise [m, m, rad].
    p : numpy.ndarray of shape (31, n), or a sequence of 31 numbers
        Packed parameters (:meth:`BatchParameters.packed`).

    Returns
    -------
    tuple
        The 15 derivatives, in the order of the state.
    """
    c, s = cos_sin(x[2])
    # Velocity relative to the water, body frame: nu_r = nu - R(psi)^T v_current.
    ur = x[3] - (u[I_CURRENT_X] * c + u[I_CURRENT_Y] * s)
    vr = x[4] - (u[I_CURRENT_Y] * c - u[I_CURRENT_X] * s)
    rr = x[5]

    # Rigid body, eq. (2), with the drag of eq. (3)-(5) and the saturated thrust.
    lim_u, lim_v, lim_r = p[P_LIMIT], p[P_LIMIT + 1], p[P_LIMIT + 2]
    tau_u, tau_v, tau_r = saturate(x[12], lim_u), saturate(x[13], lim_v), saturate(x[14], lim_r)
    du = (tau_u - (p[P_D_LIN] + p[P_D_QUAD] * np.abs(ur)) * ur) * p[P_INV_INERTIA]
    dv = (tau_v - (p[P_D_LIN + 1] + p[P_D_QUAD + 1] * np.abs(vr)) * vr) * p[P_INV_INERTIA + 1]
    dr = (tau_r - (p[P_D_LIN + 2] + p[P_D_QUAD + 2] * np.abs(rr)) * rr) * p[P_INV_INERTIA + 2]

    # PID on the measured earth-frame error, the heading error wrapped to (-pi, pi].
    ex = p[P_SETPOINT] - (x[0] + u[I_NOISE])
    ey = p[P_SETPOINT + 1] - (x[1] + u[I_NOISE + 1])
    ep = wrap_angle(p[P_SETPOINT + 2] - (x[2] + u[I_NOISE + 2]))
    dzi_x, dzd_x, cmd_x = pid_step(ex, x[6], x[9], p[P_KP], p[P_KI], p[P_KD], p[P_N],
                                   lim_u, p[P_ANTI_WINDUP])
    dzi_y, dzd_y, cmd_y = pid_step(ey, x[7], x[10], p[P_KP + 1], p[P_KI + 1], p[P_KD + 1],
                                   p[P_N + 1], lim_v, p[P_ANTI_WINDUP + 1])
    dzi_p, dzd_p, cmd_p = pid_step(ep, x[8], x[11], p[P_KP + 2], p[P_KI + 2], p[P_KD + 2],
                                   p[P_N + 2], lim_r, p[P_ANTI_WINDUP + 2])

    # Propulsion low-pass (Section 4.1) on tau_cmd = R(psi)^T u; the yaw moment passes.
    w_f = p[P_LOWPASS]
    return (
        # Kinematics: [x', y'] = R(psi) [u, v]; psi' = r.
        x[3] * c - x[4] * s, x[3] * s + x[4] * c, x[5],
        du, dv, dr,
        dzi_x, dzi_y, dzi_p, dzd_x, dzd_y, dzd_p,
        w_f * ((cmd_x * c + cmd_y * s) - x[12]),
        w_f * ((cmd_y * c - cmd_x * s) - x[13]),
        w_f * (cmd_p - x[14]),
    )


def vector_field(x, u, p, out):
    """Write :func:`closed_loop_rates` of the batch rows ``x`` (15, n) into ``out`` (NumPy).

    Parameters are those of :func:`closed_loop_rates`, as arrays; ``out`` is shaped like ``x``.
    """
    for row, rate in enumerate(closed_loop_rates(x, u, p)):
        out[row] = rate


def saturate(value, limit):
    """``value`` clipped to ``[-limit, limit]`` (``limit`` positive); NaN stays NaN.

    The compiled engine replaces it with the same clip written as two comparisons, which
    vectorises into fewer instructions than NumPy's NaN-aware ``minimum`` and ``maximum``.
    """
    return np.minimum(np.maximum(value, -limit), limit)


def cos_sin(angle):
    """``(cos angle, sin angle)``, NumPy's [rad].

    The compiled engine replaces it with its own polynomial (:func:`bluerov_cli._kernels.cos_sin`,
    within 2 ulp of these), which, unlike a call to the C library, vectorises.
    """
    return np.cos(angle), np.sin(angle)


def wrap_angle(angle):
    """Wrap angles to (-pi, pi] [rad]: ``angle + 2 pi floor(1/2 - angle/(2 pi))``.

    The correction is applied only to angles outside (-pi, pi], so angles inside come back bit
    for bit unchanged (also those a rounding of the floor would push across -pi), and each
    element is wrapped on its own.
    """
    outside = (angle > math.pi) + (angle <= -math.pi)
    return angle + outside * (TWO_PI * np.floor(0.5 - angle * (1.0 / TWO_PI)))


def _default_engine() -> str:
    if os.environ.get("BLUEROV_ENGINE", "").lower() == "numpy":
        return "numpy"
    return "numba" if importlib.util.find_spec("numba") is not None else "numpy"


ENGINE = _default_engine()
"""Which engine evaluates the vector field by default: ``numba`` when installed (and not
disabled with ``BLUEROV_ENGINE=numpy``), else ``numpy``."""


def compiled_kernels(engine: str | None):
    """:mod:`bluerov_cli._kernels` for the ``numba`` engine, None for ``numpy``.

    Parameters
    ----------
    engine : str or None
        ``numba`` or ``numpy``; :data:`ENGINE` if None.

    Raises
    ------
    ValueError
        For another engine, or ``numba`` without numba installed.
    """
    engine = engine or ENGINE
    if engine not in ("numba", "numpy"):
        raise ValueError(f"engine must be numba or numpy, got {engine!r}")
    if engine == "numpy":
        return None
    if importlib.util.find_spec("numba") is None:
        raise ValueError("the numba engine needs numba installed")
    from bluerov_cli import _kernels

    return _kernels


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

    def packed(self) -> np.ndarray:
        """All parameters as one C-contiguous array of shape (31, n) (rows ``P_...``)."""
        n = self.n_scenarios
        rows = [self.inverse_inertia, self.linear_damping, self.quadratic_damping,
                self.thrust_limits, self.kp, self.ki, self.kd, self.n, self.setpoint,
                self.anti_windup.astype(float), np.broadcast_to(self.lowpass_rad_s, (1, n))]
        return np.ascontiguousarray(np.concatenate(rows, axis=0), dtype=float)


_ARRAY_FIELDS = ("inertia", "linear_damping", "quadratic_damping", "lowpass_rad_s",
                 "thrust_limits", "kp", "ki", "kd", "n", "setpoint", "anti_windup")


class StepInputs:
    """Exogenous inputs held over one integration step, packed in one (5, n) array.

    Parameters
    ----------
    current_x, current_y : numpy.ndarray, shape (n,)
        Earth-frame current velocity ``U_c cos beta_c``, ``U_c sin beta_c`` [m/s].
    noise : numpy.ndarray, shape (3, n)
        Measurement noise added to ``eta`` [m, m, rad].
    """

    def __init__(self, current_x, current_y, noise):
        self.packed = np.ascontiguousarray(np.vstack([np.atleast_2d(current_x),
                                                      np.atleast_2d(current_y),
                                                      np.atleast_2d(noise)]), dtype=float)

    @classmethod
    def from_packed(cls, packed: np.ndarray) -> StepInputs:
        """Wrap an existing (5, n) array without copying it."""
        inputs = cls.__new__(cls)
        inputs.packed = packed
        return inputs

    @property
    def current_x(self) -> np.ndarray:
        return self.packed[I_CURRENT_X]

    @property
    def current_y(self) -> np.ndarray:
        return self.packed[I_CURRENT_Y]

    @property
    def noise(self) -> np.ndarray:
        return self.packed[I_NOISE:I_NOISE + 3]

    def subset(self, columns) -> StepInputs:
        """The inputs of the scenarios ``columns`` only."""
        return StepInputs.from_packed(np.ascontiguousarray(self.packed[:, columns]))


class ClosedLoop:
    """The closed-loop vector field of a batch, ``f(t, x, inputs, params)``.

    ``ClosedLoop(params)(t, state, inputs, out)`` evaluates :func:`closed_loop_rates` for every
    scenario into ``out``: on batch rows with NumPy, or in a compiled loop over the scenarios
    where numba is available.

    Parameters
    ----------
    params : BatchParameters
        Constants of the batch.
    engine : str, optional
        ``numba`` or ``numpy``; :data:`ENGINE` by default.
    """

    def __init__(self, params: BatchParameters, engine: str | None = None):
        self.params = params
        self.engine = engine or ENGINE
        kernels = compiled_kernels(self.engine)
        self._packed = params.packed()
        self._apart = None  # the (state, work) pair of rk4_steps last checked apart
        if kernels is not None:
            self._limits = np.ascontiguousarray(params.thrust_limits, dtype=float)
            self._field, self._step = kernels.batch_field, kernels.rk4_step
            self._steps = kernels.rk4_steps
        else:
            self._field = self._step = self._steps = None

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
        if out is None:
            out = np.empty_like(state)
        if self._field is not None:
            _check_apart(state, out)
            self._field(state, inputs.packed, self._packed, out)
        else:
            vector_field(state, inputs.packed, self._packed, out)
        return out

    def rk4_step(self, t, state, inputs: StepInputs, h, out):
        """One compiled RK4 step of every column into ``out``; None where not compiled.

        Used by :func:`bluerov_cli.integrate.rk4` in place of its NumPy step when available.
        """
        if self._step is None or not np.isscalar(h):
            return None
        _check_apart(state, out)
        self._step(state, inputs.packed, self._packed, float(h), out)
        return out

    @property
    def compiled(self) -> bool:
        """True when the steps are taken by the compiled engine."""
        return self._steps is not None

    def rk4_steps(self, state, input_steps, h, side=None, work=None) -> int:
        """Several compiled RK4 steps of every column, in place on ``state``.

        Parameters
        ----------
        state : numpy.ndarray, shape (15, n)
            Batch state, advanced in place.
        input_steps : numpy.ndarray, shape (m, 5, n)
            Packed inputs held over each of the next ``m`` steps.
        h : float
            Step [s].
        side : numpy.ndarray of bool, shape (3, n), optional
            ``saturation_margin(state) > 0``: when given, the run stops before the first step
            in which a thrust crosses its saturation limit (a kink, see :meth:`kinks`).
        work : numpy.ndarray, shape (15, n), optional
            Scratch array.

        Returns
        -------
        int
            Steps taken (``m`` unless a kink stopped the run).
        """
        if self._steps is None:
            raise ValueError("rk4_steps needs the compiled engine")
        if work is None:
            work = np.empty_like(state)
        if self._apart is None or self._apart[0] is not state or self._apart[1] is not work:
            _check_apart(state, work, input_steps)  # once per pair: runs are short
            self._apart = (state, work)
        check = side is not None
        if not check:
            side = np.zeros((3, state.shape[1]), dtype=bool)
        return int(self._steps(state, input_steps, self._packed, float(h), side, check,
                               self._limits, work))

    def subset(self, columns) -> ClosedLoop:
        """The vector field of the scenarios ``columns`` only."""
        return ClosedLoop(self.params.subset(columns), engine=self.engine)

    def saturation_margin(self, state, columns=None):
        """``|tau_f| - limit`` [N, N, N m], shape (3, n): its zero crossings are the kinks of the
        vector field where a thrust enters or leaves saturation."""
        limits = self.params.thrust_limits
        if columns is not None:
            limits = limits[:, columns]
        return np.abs(state[TAU_F]) - limits

    def kinks(self):
        """The :class:`~bluerov_cli.integrate.Kinks` of this vector field (thrust saturation)."""
        from bluerov_cli.integrate import Kinks

        return Kinks(values=self.saturation_margin, restrict=self.subset,
                     restrict_inputs=lambda u, columns: u.subset(columns), detected_by=self)


def _check_apart(*arrays):
    """Refuse arrays that share memory: the compiled kernels are told that theirs do not."""
    for i, first in enumerate(arrays):
        for second in arrays[i + 1:]:
            if np.may_share_memory(first, second):
                raise ValueError("the compiled kernels need state, inputs and output arrays "
                                 "that do not share memory")
