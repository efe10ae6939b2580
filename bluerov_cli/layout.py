"""The model's layout, declared once: its states, the inputs held over a step, its parameters.

Each is a :class:`Layout` of named :class:`Block` s of rows, with a name and a unit per row.
Everything that depends on the order of the rows is derived from the declarations below: the
row offsets used by the physics (``ETA``, ``P_KP``, ...), the packing of
:meth:`bluerov_cli.dynamics.BatchParameters.packed` (one block per field, in this order), the
signals a run can record and their CSV columns (:data:`RECORDED_SIGNALS`,
:data:`TIMESERIES_COLUMNS`), and the unrolled tuples of the compiled kernels
(:mod:`bluerov_cli._kernels`). Adding a state, an input or a parameter is one block here plus
its physics in :func:`bluerov_cli.dynamics.closed_loop_rates` (and, for a parameter, the
:class:`~bluerov_cli.dynamics.BatchParameters` field of the same name that holds its values).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Row:
    """One row of a layout.

    Parameters
    ----------
    name : str
        Name of the row, e.g. ``psi``.
    unit : str
        SI unit of its values, e.g. ``rad``.
    column : str, optional
        For a state a run can record: its column in ``timeseries.csv`` (angles there in
        degrees, see :data:`CSV_DEGREES`).
    """

    name: str
    unit: str
    column: str | None = None


@dataclass(frozen=True)
class Block:
    """Consecutive rows that the physics takes together (one per axis, or one).

    Parameters
    ----------
    name : str
        Name of the block; for parameters, the :class:`~bluerov_cli.dynamics.BatchParameters`
        field (or property) packed into its rows.
    rows : tuple of Row
        Its rows, in order.
    description : str
        What the rows hold.
    """

    name: str
    rows: tuple[Row, ...]
    description: str


class Layout:
    """Blocks of rows laid end to end: row ``i`` of an array ``(len(layout), n)``."""

    def __init__(self, *blocks: Block):
        self.blocks = blocks
        self.rows = tuple(row for block in blocks for row in block.rows)
        self._slices, start = {}, 0
        for block in blocks:
            self._slices[block.name] = slice(start, start + len(block.rows))
            start += len(block.rows)
        self._index = {row.name: i for i, row in enumerate(self.rows)}
        if len(self._slices) != len(blocks) or len(self._index) != len(self.rows):
            raise ValueError("block and row names of a layout must be unique")

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, block: str) -> slice:
        """The rows of ``block``."""
        return self._slices[block]

    def index(self, row: str) -> int:
        """The position of row ``row``."""
        return self._index[row]

    def pack(self, values: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """The blocks' ``values`` in one C-contiguous float array of shape ``(len(self), n)``.

        Parameters
        ----------
        values : mapping of str to array_like
            The values of each block by its name, broadcastable to ``(rows of the block, n)``
            (a block of one row may be given as one row for every scenario).
        n : int
            Scenarios.
        """
        rows = [np.broadcast_to(np.asarray(values[block.name], dtype=float), (len(block.rows), n))
                for block in self.blocks]
        return np.ascontiguousarray(np.concatenate(rows, axis=0))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(row.name for row in self.rows)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(row.unit for row in self.rows)


def _per_axis(block, names, units, description, columns=(None, None, None)) -> Block:
    return Block(block, tuple(Row(*row) for row in zip(names, units, columns)), description)


def _gains(block, units, description) -> Block:
    """A PID quantity per controlled axis (earth-frame x, y, heading)."""
    return _per_axis(block, [f"{block}_{axis}" for axis in ("x", "y", "psi")], units, description)


def _body(block, units, description) -> Block:
    """A quantity per body axis (surge, sway, yaw)."""
    return _per_axis(block, [f"{block}_{axis}" for axis in ("surge", "sway", "yaw")], units,
                     description)


STATES = Layout(
    _per_axis("eta", ("x", "y", "psi"), ("m", "m", "rad"),
              "earth-frame position and heading", ("x_m", "y_m", "psi_deg")),
    _per_axis("nu", ("u", "v", "r"), ("m/s", "m/s", "rad/s"),
              "body-frame velocity", ("u_mps", "v_mps", "r_deg_s")),
    _per_axis("z_i", ("z_i_x", "z_i_y", "z_i_psi"), ("m s", "m s", "rad s"),
              "PID integrators of the earth-frame errors"),
    _per_axis("z_d", ("z_d_x", "z_d_y", "z_d_psi"), ("N", "N", "N m"),
              "PID derivative-filter states"),
    _per_axis("tau_f", ("tau_f_surge", "tau_f_sway", "tau_f_yaw"), ("N", "N", "N m"),
              "low-passed body-frame thrust, before saturation",
              ("tau_surge_n", "tau_sway_n", "tau_yaw_nm")),
)
"""State of one scenario: a column of the batch state ``(N_STATES, n)``."""

INPUTS = Layout(
    Block("current", (Row("current_x", "m/s"), Row("current_y", "m/s")),
          "earth-frame current velocity U_c (cos beta_c, sin beta_c)"),
    _per_axis("noise", ("noise_x", "noise_y", "noise_psi"), ("m", "m", "rad"),
              "measurement noise added to eta"),
)
"""Inputs held over one step: a column of :attr:`bluerov_cli.dynamics.StepInputs.packed`."""

MAX_THRUSTERS = 6
"""Horizontal thrusters the simulation allocates to, at most (the parameter rows per thruster
below); ArduSub's frames have four."""

THRUSTER_SLOTS = (4, MAX_THRUSTERS)
"""The thruster slots a batch's physics may evaluate, the smallest that holds its vehicles'
thrusters (:func:`bluerov_cli.dynamics.thruster_slots`): four for ArduSub's horizontal frames,
else all; the compiled engine has kernels for each."""

PARAMETERS = Layout(
    _body("inverse_inertia", ("1/kg", "1/kg", "1/(kg m^2)"), "1 / (m + m_A) per axis"),
    _body("linear_damping", ("N s/m", "N s/m", "N m s/rad"), "d_lin per axis"),
    _body("quadratic_damping", ("N s^2/m^2", "N s^2/m^2", "N m s^2/rad^2"), "d_quad per axis"),
    _body("thrust_limits", ("N", "N", "N m"), "symmetric thrust saturation per axis"),
    _gains("kp", ("N/m", "N/m", "N m/rad"), "proportional gains"),
    _gains("ki", ("N/(m s)", "N/(m s)", "N m/(rad s)"), "integral gains"),
    _gains("kd", ("N s/m", "N s/m", "N m s/rad"), "derivative gains"),
    _gains("n", ("rad/s", "rad/s", "rad/s"), "derivative filter coefficients"),
    _gains("setpoint", ("m", "m", "rad"), "eta_d"),
    _gains("b", ("-", "-", "-"), "set-point weights of the proportional terms"),
    _gains("c", ("-", "-", "-"), "set-point weights of the derivative terms"),
    _gains("clamp", ("-", "-", "-"), "1 to clamp the integrator, 0 for none"),
    _gains("tracking", ("m/N", "m/N", "rad/(N m)"),
           "back-calculation rates Kb/Ki of the integrators, 0 for none"),
    Block("lowpass_rad_s", (Row("lowpass_rad_s", "rad/s"),), "propulsion low-pass corner w_f"),
    # Fossen's general model (bluerov_cli.vehicle); unused by a vehicle of the paper's form.
    Block("fossen_form", (Row("fossen_form", "-"),),
          "1 for Fossen's general model, 0 for the paper's per-axis arithmetic"),
    Block("inverse_mass_matrix",
          tuple(Row(f"inverse_mass_{row}{column}", unit) for row, units in
                (("u", ("1/kg", "1/kg", "1/(kg m)")), ("v", ("1/kg", "1/kg", "1/(kg m)")),
                 ("r", ("1/(kg m)", "1/(kg m)", "1/(kg m^2)")))
                for column, unit in zip("uvr", units)),
          "(M_RB + M_A)^-1, row by row"),
    Block("rigid_body_coriolis", (Row("coriolis_m", "kg"), Row("coriolis_m_x_g", "kg m"),
                                  Row("coriolis_m_y_g", "kg m")),
          "m, m x_g, m y_g of C_RB(nu); 0 without rigid-body Coriolis terms"),
    Block("added_mass_coriolis",
          tuple(Row(f"coriolis_a_{name}", unit) for name, unit in
                (("uu", "kg"), ("uv", "kg"), ("ur", "kg m"), ("vv", "kg"), ("vr", "kg m"))),
          "entries of M_A in C_A(nu_r) and M_A S(r) nu_c; 0 without added-mass Coriolis terms"),
    Block("cross_damping",
          tuple(Row(f"cross_damping_{name}", unit) for name, unit in
                (("uv", "N s/m"), ("ur", "N s/rad"), ("vu", "N s/m"), ("vr", "N s/rad"),
                 ("ru", "N s"), ("rv", "N s"))),
          "off-diagonal linear damping D_L (row: force, column: velocity)"),
    # Thrusters in the loop (bluerov_cli.allocation): ArduSub's mixing of the low-passed thrust
    # tau_f; unused by a vehicle without [thrusters], and unused slots are zero.
    Block("thrusters", (Row("thrusters", "-"),),
          "1 to apply the allocated thrust B u, 0 for the per-axis clip"),
    Block("mixing_matrix",
          tuple(Row(f"mixing_{i + 1}_{axis}", unit) for i in range(MAX_THRUSTERS)
                for axis, unit in (("surge", "-"), ("sway", "-"), ("yaw", "1/m"))),
          "K = F (B F)^-1, thruster by thruster: thrust per unit of demanded X, Y, N"),
    Block("inverse_forward_limits",
          tuple(Row(f"inverse_forward_limit_{i + 1}", "1/N") for i in range(MAX_THRUSTERS)),
          "1 / forward thrust limit per thruster"),
    Block("inverse_reverse_limits",
          tuple(Row(f"inverse_reverse_limit_{i + 1}", "1/N") for i in range(MAX_THRUSTERS)),
          "1 / reverse thrust limit per thruster"),
)
"""Constants of one scenario: a column of :meth:`bluerov_cli.dynamics.BatchParameters.packed`."""

ETA, NU, Z_I, Z_D, TAU_F = (STATES[block] for block in ("eta", "nu", "z_i", "z_d", "tau_f"))
N_STATES = len(STATES)

I_CURRENT_X, I_CURRENT_Y = INPUTS.index("current_x"), INPUTS.index("current_y")
I_NOISE = INPUTS["noise"].start  # three rows
N_INPUTS = len(INPUTS)

# First rows of the parameter blocks, three per axis unless noted.
(P_INV_INERTIA, P_D_LIN, P_D_QUAD, P_LIMIT, P_KP, P_KI, P_KD, P_N, P_SETPOINT, P_B, P_C,
 P_CLAMP, P_TRACKING) = (
    PARAMETERS[block].start
    for block in ("inverse_inertia", "linear_damping", "quadratic_damping", "thrust_limits",
                  "kp", "ki", "kd", "n", "setpoint", "b", "c", "clamp", "tracking"))
P_LOWPASS = PARAMETERS["lowpass_rad_s"].start  # one row
# Fossen's general model: a flag, M^-1 (nine rows), C_RB (three), M_A (five), D_L (six).
P_FOSSEN, P_INV_MASS, P_RIGID, P_ADDED, P_CROSS = (
    PARAMETERS[block].start
    for block in ("fossen_form", "inverse_mass_matrix", "rigid_body_coriolis",
                  "added_mass_coriolis", "cross_damping"))
# Thrusters: a flag, K (three rows per thruster), 1/limits (one each).
P_THRUSTERS, P_MIXING, P_INV_FORWARD, P_INV_REVERSE = (
    PARAMETERS[block].start
    for block in ("thrusters", "mixing_matrix", "inverse_forward_limits",
                  "inverse_reverse_limits"))
N_PARAMETERS = len(PARAMETERS)

RECORDED_SIGNALS = {row.name: i for i, row in enumerate(STATES.rows) if row.column is not None}
"""Signals a run can record, with their state row."""

TAU_F_SIGNALS = STATES.names[STATES["tau_f"]]
"""The recorded low-passed thrust from which the thrusters' thrusts follow."""

THRUST_COLUMNS = tuple(f"thrust_{i + 1}_n" for i in range(MAX_THRUSTERS))
"""The columns of ``timeseries.csv`` with each thruster's thrust [N], for a vehicle with
thrusters (derived from the recorded ``tau_f``: :func:`bluerov_cli.dynamics.thruster_thrusts`)."""

CSV_DEGREES = ("rad", "rad/s")
"""Units written in degrees (``deg``, ``deg/s``) in ``timeseries.csv``."""

TIMESERIES_COLUMNS = {row.name: row.column for row in STATES.rows if row.column is not None}
"""The column of each recorded signal in ``timeseries.csv``."""

TIMESERIES_UNITS = {row.column: "deg" + row.unit[3:] if row.unit in CSV_DEGREES else row.unit
                    for row in STATES.rows if row.column is not None}
"""The unit of each signal column of ``timeseries.csv``."""
