"""Numbers and settings in words: significant digits, units, percentages, ranges, lists, and the
bounds of an objective that a set of metrics misses."""

from __future__ import annotations

import math
import re

import numpy as np

from bluerov_cli.linearize import parse_linearisation
from bluerov_cli.report.findings import relative_interval
from bluerov_cli.report.prose import say
from bluerov_cli.statistics import SAME, IndependentComparison

RMS_WINDOW_S = 100.0
"""The window of the ``rms_error_last_100s`` metric [s] (``metrics.tracking_metrics``)."""
RMS_WORDS = f"RMS error over the last {RMS_WINDOW_S:g} s"
"""How the report names that metric."""


def _f(value, digits: int = 3) -> str:
    """A number for the report: ``digits`` significant digits, ``inf``, or ``n/a``."""
    if value is None:
        return "n/a"
    try:
        value = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = f"{value:.{digits}g}"
    return "0" if text == "-0" else text


def _q(value, unit: str, digits: int = 3) -> str:
    """A quantity with its unit; ``n/a`` without one."""
    text = _f(value, digits)
    return text if text == "n/a" else f"{text} {unit}"


def _r2(value) -> str:
    """A coefficient of determination with two decimals."""
    value = float(value)
    return f"{value:.2f}" if math.isfinite(value) else "n/a"


def _share(value) -> str:
    """A non-negative ratio as a percentage (two significant digits below 1 %)."""
    if value is None or not math.isfinite(value):
        return _f(value)
    value *= 100
    return f"{value:.2g} %" if value < 1 else f"{value:.0f} %"


def _pct(value) -> str:
    """A relative change as a signed percentage."""
    if value is None or not math.isfinite(value):
        return _f(value)
    return f"{value * 100:+.0f} %"


def _range(values, digits=3) -> str:
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    if values.size == 0:
        return "n/a"
    lo, hi = float(np.min(values)), float(np.max(values))
    return _f(lo, digits) if _f(lo, digits) == _f(hi, digits) else \
        f"{_f(lo, digits)}–{_f(hi, digits)}"


def _join(items, last="and") -> str:
    items = [str(i) for i in items]
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + f" {last} " + items[-1]


def _misses(objective, metrics: dict) -> list[str]:
    """The bounds ``metrics`` miss (:meth:`Objective.violations`), a missing value (NaN, which
    misses its bound) worded as such rather than printed as ``NaN``."""
    return [_no_nan(text) for text in objective.violations(metrics)]


def _no_nan(text: str) -> str:
    return re.sub(r"\bundefined \(NaN\)", "has no value", str(text)).replace("NaN", "n/a")


def _linearised(kind) -> str:
    """Words for a ``linearisation`` setting (``bluerov_cli.linearize``)."""
    if not kind:
        return say("findings", "linearised", kind="", time="")
    try:
        kind, time_s = parse_linearisation(str(kind))
    except ValueError:
        return say("findings", "linearised", kind=str(kind), time="")
    return say("findings", "linearised", kind=kind, time=_q(time_s, "s") if time_s else "")


def _interval(comparison, unit: str = "") -> str:
    """A comparison (:class:`~bluerov_cli.statistics.PairedComparison` or
    :class:`~bluerov_cli.statistics.IndependentComparison`): its mean difference and
    confidence interval in words."""
    def value(v):
        return _q(v, unit) if unit else _f(v)

    if isinstance(comparison, IndependentComparison):
        return say("findings", "independent_interval", mean=value(comparison.mean_difference),
                   low=value(comparison.low), high=value(comparison.high),
                   level=_share(comparison.confidence), candidate=comparison.n_candidate,
                   reference=comparison.n_reference, excluded=comparison.n_excluded,
                   same=comparison.verdict == SAME)
    return say("findings", "interval", mean=value(comparison.mean_difference),
               low=value(comparison.low), high=value(comparison.high),
               level=_share(comparison.confidence), samples=comparison.n_pairs,
               excluded=comparison.n_excluded)


LARGEST_SHARE = 10.0
"""Beyond +-1000 % of the reference's mean, a share says less than the difference itself."""


def _paired_cell(comparison, reference, unit: str = "", largest_share: float = math.inf) -> str:
    """A paired comparison for a table cell: the mean difference and its interval as shares of
    the reference's mean ``reference`` (in ``unit`` where that mean is 0 or not finite, or a
    share would exceed ``largest_share``, e.g. :data:`LARGEST_SHARE`), and the verdict."""
    shares = relative_interval(comparison, reference)
    if comparison.verdict == SAME:
        return say("findings", "identical")
    if all(math.isfinite(v) and abs(v) <= largest_share for v in shares):
        mean, low, high = (_pct(v) for v in shares)
    else:
        mean, low, high = (_q(v, unit) if unit else _f(v)
                           for v in (comparison.mean_difference, comparison.low,
                                     comparison.high))
    return say("findings", "paired_cell", mean=mean, low=low, high=high,
               verdict=comparison.verdict, excluded=comparison.n_excluded)


def _one_way_margin(values, key: str, reference: str) -> str:
    """A one-way gain margin ``values[key]`` [dB] where it differs from MATLAB's margin
    ``values[reference]``, ``=`` where it does not, ``–`` where ``values`` has no ``key``."""
    if key not in values:
        return "–"
    value = float(values[key])
    return "=" if value == float(values[reference]) else _f(value)
