"""The vehicle: rigid-body and added mass, Coriolis terms, damping and propulsion limits.

Fossen's horizontal-plane (surge, sway, yaw) model (Fossen 2021, Handbook of Marine Craft
Hydrodynamics and Motion Control, 2nd ed., ch. 6-7) in the velocity relative to the water
``nu_r = nu - nu_c``::

    M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D(nu_r) nu_r = tau

with the rigid-body mass matrix of a centre of gravity at ``(x_g, y_g)``, a symmetric added
mass, the skew-symmetric Coriolis and centripetal matrices that follow from them, and damping
``D(nu_r) nu_r = D_L nu_r + diag(d_quad |nu_r|) nu_r`` (diagonal linear damping, optional
linear cross terms). The paper's model (eq. 2-5: diagonal masses, no Coriolis, per-axis damping)
is the special case without Coriolis terms, cross terms or a centre-of-gravity offset; such a
vehicle keeps the paper's arithmetic (:attr:`Vehicle.fossen_form` is false). Values are checked
where vehicle files are read (:mod:`bluerov_cli.config`).

The matrices here are the model's declaration, for the linearisation and for checks; the
simulation evaluates the same terms, written out per component, in
:func:`bluerov_cli.dynamics.closed_loop_rates`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bluerov_cli.allocation import ThrusterLayout

WATER_DENSITY_KG_M3 = 1025.0
"""Sea-water density [kg/m^3]; the paper does not state rho."""

NO_CROSS_DAMPING = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def skew_rate(r) -> np.ndarray:
    """``S(r)``: the planar cross product ``r x`` on ``(u, v, r)`` vectors, shape (3, 3)."""
    return np.array([[0.0, -r, 0.0], [r, 0.0, 0.0], [0.0, 0.0, 0.0]])


def _lowest_eigenvalue(symmetric) -> float:
    return float(np.linalg.eigvalsh(symmetric).min())


@dataclass(frozen=True)
class Vehicle:
    """Planar (surge, sway, yaw) vehicle model.

    Parameters
    ----------
    name : str
        Human-readable name.
    mass_kg : float
        Rigid-body mass ``m`` [kg].
    yaw_inertia_kg_m2 : float
        Rigid-body yaw moment of inertia ``I_z`` about the body origin's z axis [kg m^2].
    added_mass : tuple of float
        Diagonal of the added mass ``M_A``: surge and sway [kg], yaw [kg m^2]
        (``-X_u', -Y_v', -N_r'``).
    linear_damping : tuple of float
        Diagonal of ``D_L`` [N s/m, N s/m, N m s/rad] (``-X_u, -Y_v, -N_r``); zero in the paper.
    quadratic_damping : tuple of float
        ``d_quad`` per axis [N s^2/m^2, N s^2/m^2, N m s^2/rad^2]; ``1/2 rho C_D A_i`` in the paper.
    lowpass_cutoff_hz : float
        Cut-off of the first-order propulsion low-pass filter [Hz] (Section 4.1).
    thrust_limits : tuple of float
        Symmetric saturation of the applied surge force [N], sway force [N] and yaw moment [N m].
    center_of_gravity_m : tuple of float
        ``(x_g, y_g)``, the centre of gravity from the body origin [m].
    added_mass_coupling : tuple of float
        Off-diagonal entries of the symmetric added mass: surge-sway [kg], surge-yaw and
        sway-yaw [kg m] (``-X_v', -X_r', -Y_r'``).
    cross_damping : tuple of tuple of float
        Off-diagonal entries of ``D_L`` (row: force, column: velocity; the diagonal is zero)
        [N s/m, N s/rad; N s/m, N s/rad; N s, N s] (e.g. ``-Y_r`` at row 1, column 2).
    rigid_body_coriolis : bool
        Whether ``C_RB(nu) nu`` acts.
    added_mass_coriolis : bool
        Whether the added mass acts on the relative acceleration ``nu_r'`` with its Coriolis and
        centripetal term ``C_A(nu_r) nu_r``; if not, it acts on ``nu'`` alone, as in the paper.
    thrusters : ThrusterLayout or None
        The horizontal thrusters (:mod:`bluerov_cli.allocation`): the simulation applies their
        mixed thrust instead of the clip of ``thrust_limits``, and allocation and capability
        analyses use them. None: no thrusters given, the per-axis clip.
    """

    name: str
    mass_kg: float
    yaw_inertia_kg_m2: float
    added_mass: tuple[float, float, float]
    linear_damping: tuple[float, float, float]
    quadratic_damping: tuple[float, float, float]
    lowpass_cutoff_hz: float
    thrust_limits: tuple[float, float, float]
    center_of_gravity_m: tuple[float, float] = (0.0, 0.0)
    added_mass_coupling: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cross_damping: tuple[tuple[float, float, float], ...] = NO_CROSS_DAMPING
    rigid_body_coriolis: bool = False
    added_mass_coriolis: bool = False
    thrusters: ThrusterLayout | None = None

    @property
    def fossen_form(self) -> bool:
        """Whether the vehicle needs the general model: it has Coriolis terms, a centre of
        gravity off the origin, off-diagonal added mass or cross damping. A vehicle without
        them is simulated with the paper's per-axis arithmetic, whose results are those of the
        general model without these terms."""
        return bool(self.rigid_body_coriolis or self.added_mass_coriolis
                    or any(self.center_of_gravity_m) or any(self.added_mass_coupling)
                    or np.any(np.asarray(self.cross_damping)))

    @cached_property
    def axis_thrust_limits(self) -> tuple[float, float, float]:
        """Per-axis thrust limits [N, N, N m] of what the simulation applies: ``thrust_limits``
        for the per-axis clip; with thrusters, the largest pure surge and sway force and yaw
        moment their mixing reaches, the smaller of the two ways
        (:meth:`~bluerov_cli.allocation.ThrusterLayout.axis_limits`, method ``scale``). The
        controllers' clamp and the thrust metrics take these."""
        if self.thrusters is None:
            return tuple(self.thrust_limits)
        reach = self.thrusters.axis_limits("scale")
        return tuple(min(reach[f"{axis}+"], reach[f"{axis}-"])
                     for axis in ("surge", "sway", "yaw"))

    @property
    def inertia(self) -> np.ndarray:
        """Diagonal of the mass matrix ``M_RB + M_A`` [kg, kg, kg m^2], shape (3,)."""
        rigid = np.array([self.mass_kg, self.mass_kg, self.yaw_inertia_kg_m2])
        return rigid + np.asarray(self.added_mass)

    @property
    def rigid_body_mass_matrix(self) -> np.ndarray:
        """``M_RB`` [kg, kg m, kg m^2], shape (3, 3) (Fossen 2021, ch. 6, 3 DOF)."""
        m, (x_g, y_g) = self.mass_kg, self.center_of_gravity_m
        return np.array([[m, 0.0, -m * y_g], [0.0, m, m * x_g],
                         [-m * y_g, m * x_g, self.yaw_inertia_kg_m2]])

    @property
    def added_mass_matrix(self) -> np.ndarray:
        """``M_A``, symmetric [kg, kg m, kg m^2], shape (3, 3)."""
        (a_uu, a_vv, a_rr), (a_uv, a_ur, a_vr) = self.added_mass, self.added_mass_coupling
        return np.array([[a_uu, a_uv, a_ur], [a_uv, a_vv, a_vr], [a_ur, a_vr, a_rr]])

    @property
    def mass_matrix(self) -> np.ndarray:
        """``M = M_RB + M_A``, shape (3, 3)."""
        return self.rigid_body_mass_matrix + self.added_mass_matrix

    def unphysical(self) -> tuple[str, str] | None:
        """Why the matrices are not those of a physical vehicle, as ``(key, reason)`` with the
        key of a vehicle file to blame, or None: ``M_A`` must be positive semi-definite,
        ``M_RB + M_A`` positive definite and the symmetric part of ``D_L`` positive
        semi-definite (damping never feeds energy in)."""
        added, damping = self.added_mass_matrix, self.linear_damping_matrix
        checks = (
            ("added_mass", _lowest_eigenvalue(added) < -1e-12 * np.abs(added).max(),
             "the added-mass matrix must be positive semi-definite (its off-diagonal entries "
             "are too large for its diagonal)"),
            ("yaw_inertia_kg_m2", _lowest_eigenvalue(self.mass_matrix) <= 0,
             "the mass matrix M_RB + M_A must be positive definite (I_z too small for the "
             "centre of gravity or the added mass's cross terms)"),
            ("damping.cross", _lowest_eigenvalue(0.5 * (damping + damping.T))
             < -1e-12 * np.abs(damping).max(),
             "the symmetric part of the linear damping matrix must be positive semi-definite "
             "(damping may not feed energy in)"),
        )
        return next(((key, reason) for key, failed, reason in checks if failed), None)

    @property
    def linear_damping_matrix(self) -> np.ndarray:
        """``D_L`` [N s/m ... N m s/rad], shape (3, 3)."""
        return np.asarray(self.cross_damping, dtype=float) + np.diag(self.linear_damping)

    def rigid_body_coriolis_matrix(self, velocity) -> np.ndarray:
        """``C_RB(nu)``, skew-symmetric, in the parametrisation independent of the linear
        velocity (Fossen 2021, ch. 6; the one of Property 8.1), zero when not
        :attr:`rigid_body_coriolis`.

        Parameters
        ----------
        velocity : array_like, shape (3,)
            ``nu = (u, v, r)`` [m/s, m/s, rad/s].
        """
        if not self.rigid_body_coriolis:
            return np.zeros((3, 3))
        r = float(np.asarray(velocity)[2])
        m, (x_g, y_g) = self.mass_kg, self.center_of_gravity_m
        return np.array([[0.0, -m * r, -m * x_g * r], [m * r, 0.0, -m * y_g * r],
                         [m * x_g * r, m * y_g * r, 0.0]])

    def added_mass_coriolis_matrix(self, relative_velocity) -> np.ndarray:
        """``C_A(nu_r)``, skew-symmetric: Fossen's 6-DOF formula (2021, ch. 6)
        ``C(w) = [[0, -S(M11 w1 + M12 w2)], [-S(M11 w1 + M12 w2), -S(M21 w1 + M22 w2)]]``
        of ``M_A``, in the plane; zero when not :attr:`added_mass_coriolis`.

        Parameters
        ----------
        relative_velocity : array_like, shape (3,)
            ``nu_r`` [m/s, m/s, rad/s].
        """
        if not self.added_mass_coriolis:
            return np.zeros((3, 3))
        alpha, beta, _ = self.added_mass_matrix @ np.asarray(relative_velocity, dtype=float)
        return np.array([[0.0, 0.0, -beta], [0.0, 0.0, alpha], [beta, -alpha, 0.0]])

    def damping_force(self, relative_velocity) -> np.ndarray:
        """``D(nu_r) nu_r = D_L nu_r + d_quad |nu_r| nu_r`` [N, N, N m], shape (3,)."""
        nu_r = np.asarray(relative_velocity, dtype=float)
        if not np.any(np.asarray(self.cross_damping)):  # the paper's arithmetic, eq. (3)-(5)
            return (np.asarray(self.linear_damping)
                    + np.asarray(self.quadratic_damping) * np.abs(nu_r)) * nu_r
        return (self.linear_damping_matrix @ nu_r
                + np.asarray(self.quadratic_damping) * np.abs(nu_r) * nu_r)

    def holding_force(self, relative_velocity) -> np.ndarray:
        """Thrust [N, N, N m] that holds the vehicle at rest (``nu = 0``) with the water passing
        at ``nu_r``: ``D(nu_r) nu_r + C_A(nu_r) nu_r`` (the Munk moment in yaw)."""
        nu_r = np.asarray(relative_velocity, dtype=float)
        force = self.damping_force(nu_r)
        if self.added_mass_coriolis:
            force = force + self.added_mass_coriolis_matrix(nu_r) @ nu_r
        return force

    def velocity_jacobian(self, velocity, current_body) -> np.ndarray:
        """``dn/dnu`` of the forces ``n = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r +
        M_A S(r) nu_c`` that oppose the thrust, shape (3, 3), at ``nu`` with the body-frame
        current ``nu_c`` (``nu_r = nu - nu_c``); the linearised velocity dynamics are
        ``M dnu' = dtau - (dn/dnu) dnu``.

        Parameters
        ----------
        velocity : array_like, shape (3,)
            ``nu`` [m/s, m/s, rad/s].
        current_body : array_like, shape (3,)
            ``nu_c = (u_c, v_c, 0)`` [m/s].
        """
        nu = np.asarray(velocity, dtype=float)
        nu_c = np.asarray(current_body, dtype=float)
        nu_r = nu - nu_c
        jacobian = self.linear_damping_matrix + np.diag(
            2.0 * np.asarray(self.quadratic_damping) * np.abs(nu_r))
        if self.rigid_body_coriolis:
            # d(C_RB(nu) nu)/dnu = C_RB(nu) + (dC_RB/dr nu) e_r^T.
            unit = self.rigid_body_coriolis_matrix(np.array([0.0, 0.0, 1.0]))
            jacobian += self.rigid_body_coriolis_matrix(nu)
            jacobian[:, 2] += unit @ nu
        if self.added_mass_coriolis:
            # C_A(w) w = (-b r, a r, b u - a v) with (a, b) the first two rows of M_A w, so its
            # rows' gradients are -r M_A[1] - b e_r, r M_A[0] + a e_r and
            # u M_A[1] + b e_u - v M_A[0] - a e_v.
            u, v, r = nu_r
            alpha, beta, _ = self.added_mass_matrix @ nu_r
            added = self.added_mass_matrix
            jacobian += np.array([[0.0, 0.0, -beta], [0.0, 0.0, alpha], [0.0, 0.0, 0.0]])
            jacobian += np.outer([-r, r, u], added[1]) * [[1.0], [0.0], [1.0]]
            jacobian += np.outer([0.0, r, -v], added[0]) * [[0.0], [1.0], [1.0]]
            jacobian[2] += [beta, -alpha, 0.0]
            # M_A S(r) nu_c, with S(r) nu_c = r (-v_c, u_c, 0).
            jacobian[:, 2] += added @ np.array([-nu_c[1], nu_c[0], 0.0])
        return jacobian

    @property
    def lowpass_rad_s(self) -> float:
        """Propulsion filter corner ``w_f = 2 pi f_c`` [rad/s]."""
        return 2.0 * math.pi * self.lowpass_cutoff_hz

    def damping_slope(self, relative_velocity) -> np.ndarray:
        """Local damping ``d_i = d_lin_i + 2 d_quad_i |nu_r_i|`` of the linearised drag.

        Parameters
        ----------
        relative_velocity : array_like, shape (3,)
            Body-frame velocity relative to the water ``nu_r`` [m/s, m/s, rad/s].

        Returns
        -------
        numpy.ndarray, shape (3,)
            ``-dD_i/dnu_r_i`` [N s/m, N s/m, N m s/rad].
        """
        nu_r = np.asarray(relative_velocity, dtype=float)
        quadratic = np.asarray(self.quadratic_damping)
        return np.asarray(self.linear_damping) + 2.0 * quadratic * np.abs(nu_r)
