"""Exceptions raised by bluerov; the command line maps them to exit codes."""


class BluerovError(Exception):
    """Base class of every error bluerov raises on purpose."""


class ConfigError(BluerovError, ValueError):
    """A configuration file is missing, malformed or out of range (exit code 2).

    Parameters
    ----------
    path : str or os.PathLike or None
        The file at fault; None for a command-line option (then ``key`` is the option).
    key : str or None
        The dotted key at fault, e.g. ``current.speed_mps``.
    message : str
        What is wrong, in a few words.
    """

    def __init__(self, path, key, message):
        self.path = None if path is None else str(path)
        self.key = key
        self.message = message
        # Without a file the key is a command-line option (``--dt``): it alone says where.
        where = ": ".join(part for part in (self.path, key) if part)
        super().__init__(f"{where}: {message}" if where else message)

    def __reduce__(self):  # pickled with its three arguments (from a worker process)
        return type(self), (self.path, self.key, self.message)


class SimulationError(BluerovError, RuntimeError):
    """A simulation cannot be run or failed (exit code 1)."""


class StabilityError(SimulationError):
    """The fixed step is outside the RK4 stability region of the fastest linear mode."""


class NotAnalysable(BluerovError, ValueError):
    """A loop cannot be analysed: its coefficients are not finite (absurd finite gains such
    as ``kd = 1e308`` overflow) or it is improper (exit code 1)."""


class InfeasibleDesign(BluerovError, ValueError):
    """No PID controller meets the requested bandwidth and phase margin (exit code 1)."""


class Terminated(BaseException):
    """The process was sent SIGTERM: raised where it runs, so that what it was writing is
    cleaned up on the way out (like KeyboardInterrupt for SIGINT; not an ``Exception``).

    Parameters
    ----------
    signum : int
    """

    def __init__(self, signum):
        self.signum = signum
        super().__init__(f"terminated by signal {signum}")


_termination_signals: list[int] = []
"""The signals :func:`terminate` was called for in this process."""


def terminate(signum: int) -> Terminated:
    """The :class:`Terminated` to raise for ``signum``, remembered for
    :func:`raise_if_terminated`.

    Code that runs while the signal is handled (a finaliser, a library's catch-all) may swallow
    the exception; what was noted here still stops results from being committed.
    """
    _termination_signals.append(signum)
    return Terminated(signum)


def raise_if_terminated() -> None:
    """Raise :class:`Terminated` if :func:`terminate` was called, though nothing raised it on."""
    if _termination_signals:
        raise Terminated(_termination_signals[0])


class ResultsExistError(BluerovError):
    """The results folder exists and ``--force`` was not given, or it holds files bluerov did
    not write (exit code 2)."""
