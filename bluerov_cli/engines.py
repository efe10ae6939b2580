"""The engines that compute a run: NumPy on batch rows, or numba's compiled loops.

An :class:`Engine` is chosen once per run (:func:`engine`) and gives both the closed loop, as an
integrator :class:`~bluerov_cli.integrate.Backend` (:class:`ClosedLoop` or
:class:`CompiledClosedLoop`), and the current's kernels of the
:class:`~bluerov_cli.environment.BatchEnvironment`. Both engines evaluate the one copy of the
physics, :func:`bluerov_cli.dynamics.closed_loop_rates`, and give the same trajectories to
round-off (tests/test_engines.py).

numba is imported only when the compiled engine is first asked for (the import of
:mod:`bluerov_cli._kernels` in :func:`engine`): importing it costs start-up time that commands
which do not simulate, and runs on the NumPy engine, need not pay. It is the package's one
import of numba.
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from bluerov_cli.dynamics import (
    BatchParameters,
    StepInputs,
    has_fossen_form,
    saturation_margins,
    thruster_slots,
    vector_field,
)
from bluerov_cli.environment import NUMPY_CURRENT_KERNELS, CurrentKernels
from bluerov_cli.integrate import Backend, Kinks, Stages
from bluerov_cli.layout import TAU_F


def _default_engine() -> str:
    if os.environ.get("BLUEROV_ENGINE", "").lower() == "numpy":
        return "numpy"
    return "numba" if importlib.util.find_spec("numba") is not None else "numpy"


ENGINE = _default_engine()
"""Which engine computes a run by default: ``numba`` when installed (and not disabled with
``BLUEROV_ENGINE=numpy``), else ``numpy``."""


class ClosedLoop(Backend):
    """The closed-loop vector field of a batch on the NumPy engine, ``f(t, x, inputs, out)``.

    ``ClosedLoop(params)(t, state, inputs, out)`` evaluates
    :func:`~bluerov_cli.dynamics.closed_loop_rates` on the rows of the batch into ``out``.

    Parameters
    ----------
    params : BatchParameters
        Constants of the batch.
    packed : numpy.ndarray, optional
        ``params.packed()``, if at hand.
    """

    def __init__(self, params: BatchParameters, packed: np.ndarray | None = None):
        self.params = params
        self._packed = params.packed() if packed is None else packed
        # The kind of batch, (Fossen's form, thruster slots), once: the compiled kernels' key.
        self._kind = (has_fossen_form(self._packed), thruster_slots(self._packed))
        self._thrusters = self._kind[1]
        self._last_columns = None  # (columns, their packed parameters), see _packed_columns

    def __call__(self, t, state, inputs: StepInputs, out=None):
        """Write ``dx/dt`` for every scenario into ``out`` and return it.

        Parameters
        ----------
        t : float
            Time [s] (the model is autonomous given the held inputs).
        state : numpy.ndarray, shape (N_STATES, n)
            Batch state.
        inputs : StepInputs
            Current and noise held over the step.
        out : numpy.ndarray, shape (N_STATES, n), optional
            Output array.
        """
        if out is None:
            out = np.empty_like(state)
        vector_field(state, inputs.packed, self._packed, out)
        return out

    def restrict(self, columns) -> ClosedLoop:
        """The vector field of the scenarios ``columns`` only."""
        return ClosedLoop(self.params.subset(columns), self._packed_columns(columns))

    def _packed_columns(self, columns) -> np.ndarray:
        """The packed parameters of the scenarios ``columns`` (all for None), C-contiguous; the
        last subset is kept, since the kink search asks for the same columns several times."""
        if columns is None:
            return self._packed
        columns = np.asarray(columns)
        last = self._last_columns
        if last is None or not np.array_equal(last[0], columns):
            last = self._last_columns = (columns.copy(),
                                         np.ascontiguousarray(self._packed[:, columns]))
        return last[1]

    def saturation_margin(self, state, columns=None):
        """``|tau_f| - limit`` [N, N, N m], shape (3, n): its zero crossings are the kinks of the
        vector field where a thrust enters or leaves saturation; for a vehicle with thrusters,
        where the mixing starts or stops scaling (:func:`~bluerov_cli.dynamics.saturation_margins`
        of the state's columns ``columns`` of the batch, None for all)."""
        if self._thrusters:
            return np.array(saturation_margins(*state[TAU_F], self._packed_columns(columns),
                                               self._thrusters))
        limits = self.params.thrust_limits
        if columns is not None:
            limits = limits[:, columns]
        return np.abs(state[TAU_F]) - limits

    @property
    def kinks(self) -> Kinks:
        """Thrust saturation: the zero crossings of :meth:`saturation_margin`."""
        return Kinks(values=self.saturation_margin,
                     restrict_inputs=lambda u, columns: u.subset(columns))


class CompiledClosedLoop(ClosedLoop):
    """The closed loop on the compiled engine: field, steps and runs of steps in numba's loops
    over the scenarios.

    Parameters
    ----------
    params : BatchParameters
        Constants of the batch.
    kernels : module
        :mod:`bluerov_cli._kernels`.
    """

    takes_runs = True

    def __init__(self, params: BatchParameters, kernels: ModuleType,
                 packed: np.ndarray | None = None):
        super().__init__(params, packed)
        self._kernels = kernels
        self._limits = np.ascontiguousarray(params.thrust_limits, dtype=float)
        self._apart = None  # the (state, work) pair of runs last checked apart

    def __call__(self, t, state, inputs: StepInputs, out=None):
        if out is None:
            out = np.empty_like(state)
        _check_apart(state, out)
        self._kernels.batch_field(state, inputs.packed, self._packed, out, self._kind)
        return out

    def step(self, t, x, u, h, out, stages: Stages | None = None):
        """One compiled RK4 step of every column into ``out``, of ``h`` or of a step per column
        (the operations of the NumPy step, :meth:`Backend.step`; no ``stages`` needed)."""
        _check_apart(x, out)
        h = float(h) if np.isscalar(h) else np.ascontiguousarray(h, dtype=float)
        self._kernels.rk4_step(x, u.packed, self._packed, h, out, self._kind)
        return out

    def saturation_margin(self, state, columns=None):
        """As :meth:`ClosedLoop.saturation_margin`, by a compiled loop for a batch with
        thrusters (the same source, the same numbers)."""
        if not self._thrusters:
            return super().saturation_margin(state, columns)
        out = np.empty((TAU_F.stop - TAU_F.start, state.shape[1]))
        self._kernels.batch_margins(np.ascontiguousarray(state),
                                    self._packed_columns(columns), self._thrusters, out)
        return out

    def runs(self, x, input_steps, h, side, work, first_step=0, book=None) -> int:
        """Several compiled RK4 steps of every column, in place on ``x``; with ``side``
        (``saturation_margin(x) > 0``, updated in place), a column's step in which a thrust
        crosses its saturation limit is split at the crossing in the compiled loop; with
        ``book``, the steps' records and divergence checks are done there too (see
        :meth:`bluerov_cli.integrate.Backend.runs`)."""
        if self._apart is None or self._apart[0] is not x or self._apart[1] is not work:
            _check_apart(x, work, input_steps)  # once per pair: runs are short
            self._apart = (x, work)
        check = side is not None
        if not check:
            side = np.zeros((TAU_F.stop - TAU_F.start, x.shape[1]), dtype=bool)
        arguments = (x, input_steps, self._packed, float(h), side, check, self._limits, work)
        if book is None:
            return int(self._kernels.rk4_steps(*arguments, self._kind))
        return int(self._kernels.rk4_booked_steps(*arguments, *book.arguments(first_step),
                                                  self._kind))

    def restrict(self, columns) -> CompiledClosedLoop:
        return CompiledClosedLoop(self.params.subset(columns), self._kernels,
                                  self._packed_columns(columns))


def _check_apart(*arrays):
    """Refuse arrays that share memory: the compiled kernels are told that theirs do not."""
    for i, first in enumerate(arrays):
        for second in arrays[i + 1:]:
            if np.may_share_memory(first, second):
                raise ValueError("the compiled kernels need state, inputs and output arrays "
                                 "that do not share memory")


@dataclass(frozen=True)
class Engine:
    """One engine: the closed loop it integrates and the current's kernels it computes with.

    Attributes
    ----------
    name : str
        ``numpy`` or ``numba``.
    current_kernels : CurrentKernels
        For :class:`~bluerov_cli.environment.BatchEnvironment`.
    kernels : module or None
        :mod:`bluerov_cli._kernels` for ``numba``.
    """

    name: str
    current_kernels: CurrentKernels
    kernels: ModuleType | None = None

    def closed_loop(self, params: BatchParameters) -> ClosedLoop:
        """The closed loop of ``params`` on this engine."""
        if self.kernels is None:
            return ClosedLoop(params)
        return CompiledClosedLoop(params, self.kernels)


NUMPY_ENGINE = Engine("numpy", NUMPY_CURRENT_KERNELS)


def engine(name: str | None = None) -> Engine:
    """The engine ``name``: ``numba`` or ``numpy``; :data:`ENGINE` if None.

    Raises
    ------
    ValueError
        For another engine, or ``numba`` without numba installed.
    """
    name = name or ENGINE
    if name not in ("numba", "numpy"):
        raise ValueError(f"engine must be numba or numpy, got {name!r}")
    if name == "numpy":
        return NUMPY_ENGINE
    if importlib.util.find_spec("numba") is None:
        raise ValueError("the numba engine needs numba installed")
    from bluerov_cli import _kernels, _normals_kernels  # lazy: import numba (module docstring)

    return Engine("numba", CurrentKernels(_kernels.current_velocity,
                                          _normals_kernels.current_innovations,
                                          _normals_kernels.measurement_noise,
                                          _kernels.scale_shared_normals), _kernels)


def closed_loop(params: BatchParameters, engine_name: str | None = None) -> ClosedLoop:
    """The closed loop of ``params`` on the engine ``engine_name`` (:data:`ENGINE` if None)."""
    return engine(engine_name).closed_loop(params)
