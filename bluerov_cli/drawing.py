"""Figures drawn on demand: the one lazy import of matplotlib.

Results name their figures by function and draw them only when saved, possibly in another
process (:func:`bluerov_cli.console.plot_worker`): loading or printing a result never imports
matplotlib. Free of pandas and the numerics too, so that the process that draws loads only
what drawing needs.
"""

from __future__ import annotations

import warnings
from concurrent.futures import Future
from contextlib import contextmanager
from pathlib import Path


def draw_figures(folder: Path, function: str, arguments: dict):
    """Call ``bluerov_cli.plots.FUNCTION(folder, **arguments)``.

    matplotlib is imported here, when the first figure is drawn (about 0.3 s).
    """
    from bluerov_cli import plots

    with quiet_drawing():
        return getattr(plots, function)(folder, **arguments)


@contextmanager
def quiet_drawing():
    """Drawing without the libraries' notes that are no news to the user: a diverged
    scenario's record is NaN from its divergence on, and its figures draw the rest (NumPy: a
    median over NaN alone is NaN); a panel whose curves are all unlabelled has no legend
    (matplotlib)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "All-NaN (slice|axis) encountered", RuntimeWarning)
        warnings.filterwarnings("ignore", "No artists with labels found", UserWarning)
        yield


def call_now(function, *args) -> Future:
    """Call ``function`` here; its outcome as a finished future (a ``submit`` that runs in this
    process, where no drawing process can be forked)."""
    done = Future()
    done.set_result(function(*args))
    return done
