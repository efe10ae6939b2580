"""Performance metrics (Section 3.3 of the paper).

Step metrics work on sampled responses of shape ``(n_samples, n_responses)`` so that one code path
serves the linear closed-loop step response and the nonlinear trajectories of a batch.
"""

from __future__ import annotations

import numpy as np

from bluerov_cli.errors import NotAnalysable

RISE_LIMITS = (0.1, 0.9)
"""Rise time runs from 10 % to 90 % of the step (Section 3.3)."""

SETTLING_FRACTION = 0.02
"""The error must stay below 2 % of its peak value (Section 3.3)."""


def _first_crossing(t, level, values):
    """First time each column of ``values`` reaches ``level`` (rising), interpolated.

    ``values`` has shape (n_t, n); returns shape (n,), ``inf`` where the level is never reached.
    """
    reached = values >= level
    first = np.argmax(reached, axis=0)
    ever = reached[first, np.arange(values.shape[1])]
    columns = np.arange(values.shape[1])
    previous = np.maximum(first - 1, 0)
    v0 = values[previous, columns]
    v1 = values[first, columns]
    t0 = t[previous]
    t1 = t[first]
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(v1 > v0, (level - v0) / (v1 - v0), 0.0)
    crossing = np.where(first > 0, t0 + np.clip(fraction, 0.0, 1.0) * (t1 - t0), t[0])
    return np.where(ever, crossing, np.inf)


def _settling_time(t, error, threshold):
    """Last time each column of ``error`` (n_t, n) is at or above ``threshold`` (n,), after
    ``t[0]`` [s], interpolated between samples; ``inf`` if it is still above at the end."""
    above = error >= threshold
    last_above = error.shape[0] - 1 - np.argmax(above[::-1], axis=0)
    columns = np.arange(error.shape[1])
    still_above = last_above == error.shape[0] - 1
    following = np.minimum(last_above + 1, error.shape[0] - 1)
    e0 = error[last_above, columns]
    e1 = error[following, columns]
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(e0 > e1, (e0 - threshold) / (e0 - e1), 0.0)
    settle = t[last_above] + np.clip(fraction, 0.0, 1.0) * (t[following] - t[last_above]) - t[0]
    return np.where(still_above, np.inf, settle)


def step_metrics(t, y, final, *, initial=None):
    """Rise time, settling time and overshoot of sampled step responses.

    Definitions of Section 3.3 of the paper: rise time from 10 % to 90 % of the step, linearly
    interpolated between samples; settling time the last time the error ``|y - y_final|`` is at or
    above 2 % of its peak value, interpolated, ``inf`` if it is still above at the end of the
    record; overshoot ``max(0, (y_max - y_final)/s) * 100`` (eq. 7) for a step of size ``s``.

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Sample times [s], increasing; the step is applied at ``t[0]``.
    y : numpy.ndarray, shape (n_t,) or (n_t, n)
        Responses, one per column [unit of the output].
    final : float or numpy.ndarray, shape (n,)
        Final (set-point) value of each response.
    initial : float or numpy.ndarray, shape (n,), optional
        Value before the step; ``y[0]`` by default.

    Returns
    -------
    dict of numpy.ndarray
        ``rise_time_s``, ``settling_time_s``, ``overshoot_pct``, each of shape (n,) (or scalars
        for a 1-D ``y``). NaN for a zero step or a response that is not finite.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    one_d = y.ndim == 1
    if one_d:
        y = y[:, None]
    n = y.shape[1]
    final = np.broadcast_to(np.asarray(final, dtype=float), (n,))
    initial = y[0] if initial is None else np.broadcast_to(np.asarray(initial, dtype=float), (n,))
    step = final - initial
    valid = (step != 0) & np.all(np.isfinite(y), axis=0)
    safe_step = np.where(step != 0, step, 1.0)
    progress = (y - initial) / safe_step  # 0 at the start, 1 at the set-point

    t_high = _first_crossing(t, RISE_LIMITS[1], progress)
    t_low = _first_crossing(t, RISE_LIMITS[0], progress)
    # Never reaching 90 % is an infinite rise time, also when 10 % is never reached either.
    rise = np.where(np.isfinite(t_high), t_high - np.where(np.isfinite(t_low), t_low, 0.0),
                    np.inf)

    error = np.abs(y - final)
    settle = _settling_time(t, error, SETTLING_FRACTION * np.max(error, axis=0))

    overshoot = np.maximum(0.0, np.max(progress, axis=0) - 1.0) * 100.0

    out = {
        "rise_time_s": np.where(valid, rise, np.nan),
        "settling_time_s": np.where(valid, settle, np.nan),
        "overshoot_pct": np.where(valid, overshoot, np.nan),
    }
    if one_d:
        out = {k: float(v[0]) for k, v in out.items()}
    return out


def tracking_metrics(t, error, *, settling_time=None, tail_s=100.0):
    """Time-domain error metrics of trajectories holding a set-point.

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Sample times [s].
    error : numpy.ndarray, shape (n_t, n)
        Each trajectory's error from its set-point [m or rad] (a heading's taken the short way:
        :meth:`bluerov_cli.metric_registry.AxisRecord.error`).
    settling_time : numpy.ndarray, shape (n,), optional
        Settling times [s] after which ``max_error_after_settling`` is taken (NaN if ``inf``).
    tail_s : float
        Length of the final window of the RMS error [s].

    Returns
    -------
    dict of numpy.ndarray
        ``iae`` (integral of ``|e|``, trapezoidal [unit s]), ``rms_error_tail`` (RMS error over the
        last ``tail_s`` seconds [unit]) and, with ``settling_time``, ``max_error_after_settling``.
    """
    t = np.asarray(t, dtype=float)
    error = np.abs(np.asarray(error, dtype=float))
    # Sums along a contiguous last axis, one trajectory per row: numpy then adds each row the
    # same way (pairwise) whatever the number of trajectories, so a scenario's IAE and RMS do
    # not depend on its batch.
    rows = np.ascontiguousarray(error.T)
    out = {"iae": np.trapezoid(rows, t, axis=1)}
    tail = t >= t[-1] - tail_s - 1e-9 * max(1.0, abs(t[-1]))
    out["rms_error_tail"] = np.sqrt(np.mean(np.ascontiguousarray(rows[:, tail]) ** 2, axis=1))
    if settling_time is not None:
        settling_time = np.asarray(settling_time, dtype=float)
        after = (t - t[0])[:, None] >= settling_time[None, :]
        masked = np.where(after, error, -np.inf)
        worst = np.max(masked, axis=0)
        out["max_error_after_settling"] = np.where(np.isfinite(worst), worst, np.nan)
    return out


def band_settling_time(t, y, final, band):
    """Settling time into a band of given half-width around the final value [s].

    The last time ``|y - y_final|`` is at or above ``band``, interpolated between samples as in
    :func:`step_metrics`, ``inf`` if the error is still outside at the end of the record. With
    ``band = ST |y_final - y_init|`` this is the ``SettlingTime`` of MATLAB's ``stepinfo`` with
    ``'SettlingTimeThreshold', ST`` (R2021b and later: "the time it takes for the error to stay
    below 2 % of |y_init - y_final|" by default; MathWorks, Control System Toolbox, stepinfo
    reference page).

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Sample times [s], increasing; the step is applied at ``t[0]``.
    y : numpy.ndarray, shape (n_t, n)
        Responses [unit of the output].
    final : numpy.ndarray, shape (n,)
        Final (set-point) value of each response.
    band : numpy.ndarray, shape (n,)
        Half-width of the band [unit of the output].

    Returns
    -------
    numpy.ndarray, shape (n,)
        Settling times [s]; NaN where ``band`` is not positive or the response not finite.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    band = np.broadcast_to(np.asarray(band, dtype=float), (y.shape[1],))
    valid = (band > 0) & np.all(np.isfinite(y), axis=0)
    error = np.abs(y - np.asarray(final, dtype=float))
    return np.where(valid, _settling_time(t, error, band), np.nan)


FINAL_WINDOW_S = 100.0
"""The RMS error is taken over the last 100 s of a run (DESIGN §5) ..."""

FINAL_WINDOW_SHARE = 1.0 / 3.0
"""... or over its last third when the run is shorter than 300 s."""


def final_window_s(t) -> float:
    """Length of the final window of a record [s]: ``min(100 s, (t[-1] - t[0])/3)``."""
    return min(FINAL_WINDOW_S, FINAL_WINDOW_SHARE * float(t[-1] - t[0]))


def percentile_after(t, values, start_s, q=95.0):
    """The ``q``-th percentile of each column of ``values`` over its samples from ``start_s``.

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Sample times [s].
    values : numpy.ndarray, shape (n_t, n)
        Samples [any unit].
    start_s : numpy.ndarray, shape (n,)
        Start of each column's window, after ``t[0]`` [s]; NaN gives NaN.
    q : float
        Percentile [%], NumPy's default (linear) interpolation between order statistics.

    Returns
    -------
    numpy.ndarray, shape (n,)
        [unit of ``values``]; NaN where the window holds no sample.
    """
    return _statistic_after(t, values, start_s, lambda rows: np.percentile(rows, q, axis=1))


def mean_after(t, values, start_s):
    """Mean of each column of ``values`` (n_t, n) over its samples from ``start_s`` (n,) [s];
    NaN where the window holds no sample."""
    return _statistic_after(t, values, start_s, lambda rows: np.mean(rows, axis=1))


def _statistic_after(t, values, start_s, statistic):
    """``statistic`` of each column's window, one window at a time.

    Each group of columns with the same window goes to ``statistic`` as contiguous rows, one
    per column, so that a scenario's value does not depend on the others in its batch (as in
    :func:`tracking_metrics`).
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    start_s = np.broadcast_to(np.asarray(start_s, dtype=float), (values.shape[1],))
    out = np.full(values.shape[1], np.nan)
    tolerance = 1e-9 * max(1.0, abs(float(t[-1])))
    for start in np.unique(start_s[~np.isnan(start_s)]):
        columns = np.flatnonzero(start_s == start)
        inside = (t - t[0]) >= start - tolerance
        if inside.any():
            out[columns] = statistic(np.ascontiguousarray(values[inside][:, columns].T))
    return out


def saturation_time(t, command, limit):
    """Time each command spends at or beyond its saturation limit [s].

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Uniform sample times [s]; each sample stands for one sampling interval.
    command : numpy.ndarray, shape (n_t, n)
        Filtered thrust command before saturation [N or N m].
    limit : float or numpy.ndarray, shape (n,)
        Symmetric limit [N or N m].
    """
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    saturated = np.abs(command) >= np.asarray(limit)
    return np.count_nonzero(saturated[:-1], axis=0) * dt


# --- Linear (frequency-domain and closed-loop step) metrics -----------------------------------

_PER_DECADE = 100
"""Density of the logarithmic frequency sweeps [points per decade]."""

_SWEEP_PAD = 100.0
"""The sweeps reach this factor below the slowest and above the fastest characteristic frequency."""


def _as_siso_tf(system, name="loop"):
    """A continuous-time SISO LTI system as a :class:`control.TransferFunction`.

    Leading zero coefficients are dropped, and so are factors ``s`` common to numerator and
    denominator (exact zeros only), e.g. the integrator of a PID with ``Ki = 0``, so that they do
    not appear as closed-loop poles at the origin.
    """
    import control

    if not isinstance(system, control.LTI):
        raise ValueError(f"{name} must be a python-control LTI system, got {type(system).__name__}")
    if not system.issiso():
        raise ValueError(f"{name} must be SISO, got {system.ninputs} inputs and "
                         f"{system.noutputs} outputs")
    if system.isdtime(strict=True):
        raise ValueError(f"{name} must be continuous-time")
    tf = control.tf(system)
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    if den.size == 0 or not np.all(np.isfinite(den)) or not np.all(np.isfinite(num)):
        raise NotAnalysable(f"{name} has an invalid denominator or non-finite coefficients")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ValueError(f"{name} must be proper (numerator degree <= denominator degree)")
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    return control.tf(num, den)


def _tf_response(tf):
    """``omega -> tf(j omega)`` on arrays, by polynomial evaluation (fast and exact enough)."""
    num = np.asarray(tf.num[0][0], dtype=float)
    den = np.asarray(tf.den[0][0], dtype=float)

    def response(omega):
        s = 1j * np.asarray(omega, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.polyval(num, s) / np.polyval(den, s)

    return response


def _characteristic_frequencies(*root_sets):
    """Moduli [rad/s] of the non-zero roots, the scales a sweep must cover.

    A lightly damped pole pair has ``|p|`` close to its resonance; imaginary parts are not used
    because repeated real roots come out of root finding with spurious small ones.
    """
    values = [np.abs(np.asarray(roots, dtype=complex).ravel()) for roots in root_sets]
    values = np.concatenate(values) if values else np.zeros(0)
    values = values[np.isfinite(values)]
    return values[values > 1e-8 * float(np.max(values, initial=0.0))]


def _sweep(characteristic, *, pad=_SWEEP_PAD, per_decade=_PER_DECADE):
    """Logarithmic frequency grid [rad/s] spanning the characteristic frequencies, padded."""
    characteristic = np.asarray(characteristic, dtype=float)
    if characteristic.size == 0:
        characteristic = np.array([1.0])
    lo = float(np.min(characteristic)) / pad
    hi = float(np.max(characteristic)) * pad
    n = int(np.ceil(np.log10(hi / lo) * per_decade)) + 1
    return np.geomspace(lo, hi, n)


def _peak_sensitivity(response, omega, *, n_peaks=3, n_refine=33, levels=3):
    """Peak ``max |1/(1 + L(j w))|`` and its frequency, from a sweep refined at its local maxima.

    Parameters
    ----------
    response : callable
        ``omega -> L(j omega)`` on arrays.
    omega : numpy.ndarray
        Increasing frequency grid [rad/s].
    n_peaks : int
        Number of the largest local maxima of the sweep that are refined (a narrow peak can rank
        below a broad one on a coarse grid).
    n_refine, levels : int
        Each refinement level samples ``n_refine`` points between the neighbours of the current
        best point; ``levels`` such zooms shrink the spacing by about ``(n_refine/2)^levels``.

    Returns
    -------
    tuple of float
        ``(ms, omega_ms)``: peak sensitivity [-] and its frequency [rad/s].
    """

    def magnitude(w):
        with np.errstate(divide="ignore", invalid="ignore"):
            value = np.abs(1.0 / (1.0 + response(w)))
        return np.where(np.isnan(value), np.inf, value)

    omega = np.asarray(omega, dtype=float)
    mag = magnitude(omega)
    padded = np.concatenate(([-np.inf], mag, [-np.inf]))
    is_peak = (padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:])
    peaks = np.flatnonzero(is_peak)
    peaks = peaks[np.argsort(mag[peaks])[::-1][:n_peaks]]
    best_value, best_w = float(mag[peaks[0]]), float(omega[peaks[0]])
    for i in peaks:
        lo, hi = omega[max(i - 1, 0)], omega[min(i + 1, omega.size - 1)]
        w_star, value = omega[i], mag[i]
        for _ in range(levels):
            if hi <= lo:
                break
            local = np.geomspace(lo, hi, n_refine)
            local_mag = magnitude(local)
            k = int(np.argmax(local_mag))
            if local_mag[k] >= value:
                w_star, value = local[k], local_mag[k]
            lo, hi = local[max(k - 1, 0)], local[min(k + 1, n_refine - 1)]
        if value > best_value:
            best_value, best_w = float(value), float(w_star)
    return best_value, best_w


def _gain_margins(gm, wpc) -> dict:
    """The gain margins of a loop in MATLAB's convention, from every phase crossing.

    Parameters
    ----------
    gm : numpy.ndarray
        ``k = 1/|L(j w_pc)|`` at each phase crossing ``arg L(j w_pc) = -180°`` [-].
    wpc : numpy.ndarray
        The phase-crossover frequencies ``w_pc`` [rad/s], same shape.

    Returns
    -------
    dict
        ``gain_margin_db`` (the margin closest to 0 dB, as MATLAB's ``margin``),
        ``gain_increase_margin_db`` (smallest ``k > 1``; ``inf`` if none),
        ``gain_reduction_margin_db`` (largest ``k < 1``, negative; ``-inf`` if none), each with
        its phase-crossover frequency ``phase_crossover_rad_s``,
        ``gain_increase_crossover_rad_s``, ``gain_reduction_crossover_rad_s`` [rad/s] (NaN if
        none), and ``n_phase_crossovers`` [-].
    """
    keep = ~np.isnan(gm) & (gm >= 0.0)
    gm, wpc = gm[keep], wpc[keep]
    with np.errstate(divide="ignore"):
        db = 20.0 * np.log10(gm)  # k = 0 (|L| infinite) is -inf dB, k = inf (|L| = 0) is inf
    out = {}
    for name, side, pick, empty in (("gain_increase", db >= 0.0, np.argmin, np.inf),
                                    ("gain_reduction", db < 0.0, np.argmax, -np.inf)):
        where = np.flatnonzero(side)
        i = where[pick(db[where])] if where.size else None
        out[f"{name}_margin_db"] = float(db[i]) if i is not None else empty
        out[f"{name}_crossover_rad_s"] = float(wpc[i]) if i is not None else np.nan
    # margin: "When sys has more than one crossover, margin indicates the frequencies with gain
    # margin closest to 0 dB" (MathWorks, Control System Toolbox, margin reference page).
    if np.isfinite(out["gain_reduction_margin_db"]) and \
            -out["gain_reduction_margin_db"] < out["gain_increase_margin_db"]:
        chosen = "gain_reduction"
    else:
        chosen = "gain_increase"
    return {"gain_margin_db": out[f"{chosen}_margin_db"],
            "phase_crossover_rad_s": out[f"{chosen}_crossover_rad_s"],
            **out, "n_phase_crossovers": int(gm.size)}


def loop_margins(loop) -> dict:
    """Stability margins of an open loop ``L(s)`` in MATLAB's convention (DESIGN §4-5).

    Crossings are found by :func:`control.stability_margins` with ``returnall=True``. At each
    phase crossing ``arg L(j w_pc) = -180°`` the factor ``k = 1/|L(j w_pc)|`` takes the
    Nyquist curve through -1: for a stable closed loop, ``k > 1`` is how far the loop gain may
    grow and ``k < 1`` how far it may drop (a conditionally stable loop, e.g. any PID with a
    large integral gain on an integrating plant; thrust saturation lowers the effective gain).
    The values are reported whether or not the closed loop is stable, as MATLAB's
    ``allmargin`` does; they are margins only when ``closed_loop_stable``.

    Parameters
    ----------
    loop : control.LTI
        Continuous-time SISO open-loop transfer function ``L = C P`` (transfer function or state
        space).

    Returns
    -------
    dict
        ``gain_margin_db``
            The gain margin of MATLAB's ``margin``: of all phase crossings, the one whose
            ``20 log10 k`` [dB] is closest to 0 dB, negative for a gain-reduction margin
            (``k < 1``); ``inf`` if there is no phase crossing.
        ``phase_crossover_rad_s``
            The phase-crossover frequency of that gain margin [rad/s] (NaN if none).
        ``gain_increase_margin_db``
            The smallest ``k >= 1`` in dB [dB], ``inf`` if no phase crossing has one (the gain
            may grow without bound).
        ``gain_increase_crossover_rad_s``
            Its phase-crossover frequency [rad/s] (NaN if none).
        ``gain_reduction_margin_db``
            The largest ``k < 1`` in dB, negative [dB]; ``-inf`` if no phase crossing has one
            (the gain may fall towards zero, the value MATLAB reports, ``Gm = 0``, for a type-2
            loop whose phase tends to -180° from above at ``w = 0``).
        ``gain_reduction_crossover_rad_s``
            Its phase-crossover frequency [rad/s] (NaN if none).
        ``n_phase_crossovers``
            Number of phase crossings found [-].
        ``phase_margin_deg``
            The smallest phase margin over all gain crossovers [deg], ``inf`` if ``|L|`` never
            crosses 1. Each margin is python-control's ``arg L + 180`` wrapped to [-180, 180).
        ``crossover_rad_s``
            The gain-crossover frequency of that phase margin [rad/s] (NaN if none), the
            "bandwidth" of the paper and of MATLAB's PID tuner (the open-loop gain crossover,
            not the closed-loop -3 dB bandwidth).
        ``ms``
            Peak sensitivity ``max_w |1/(1 + L(j w))|`` [-], from a logarithmic sweep over the
            loop's and the closed loop's characteristic frequencies (padded by 100 on both
            sides, 100 points per decade) refined at its largest local maxima.
        ``ms_rad_s``
            Frequency of the peak sensitivity [rad/s].
        ``n_gain_crossovers``
            Number of frequencies where ``|L(j w)|`` crosses 1 [-].
        ``closed_loop_stable``
            Whether every pole of ``L/(1 + L)`` lies in the open left half-plane.
    """
    import control

    tf = _as_siso_tf(loop)
    gm, pm, _sm, wpc, wgc, wms = (np.atleast_1d(np.asarray(v, dtype=float)) for v in
                                  control.stability_margins(tf, returnall=True))
    gain_margins = _gain_margins(gm, wpc)

    if pm.size:
        j = int(np.argmin(pm))
        phase_margin, crossover = pm[j], wgc[j]
    else:
        phase_margin, crossover = np.inf, np.nan

    closed_poles = control.feedback(tf, 1).poles()
    stable = bool(np.all(closed_poles.real < 0.0))

    characteristic = _characteristic_frequencies(tf.poles(), tf.zeros(), closed_poles,
                                                 wgc, wpc, wms)
    omega = np.union1d(_sweep(characteristic), characteristic)
    ms, ms_rad_s = _peak_sensitivity(_tf_response(tf), omega)

    return {
        **gain_margins,
        "phase_margin_deg": float(phase_margin),
        "crossover_rad_s": float(crossover),
        "ms": float(ms),
        "ms_rad_s": float(ms_rad_s),
        "n_gain_crossovers": int(wgc.size),
        "closed_loop_stable": stable,
    }


SETTLED_FRACTION_OF_BAND = 0.1
"""The automatic record ends once every mode together is below this fraction of the 2 % band."""

T_FINAL_MARGIN = 1.5
"""The automatic record is this factor longer than the modal settling bound."""

T_FINAL_CAP_RAD = 2000.0
"""Cap of the automatic record, in radians of the crossover frequency: ``t_final <= 2000/w_c``."""

SAMPLES_PER_RADIAN = 10.0
"""Sampling ``dt = 1/(10 w)`` over the first ``20/w_c`` (rise and first overshoot), ``w`` the
faster of the crossover frequency and the modulus of any pole whose mode shows then."""

TAIL_SAMPLES_PER_RADIAN = 4.0
"""Sampling ``dt = 1/(4 |p|)`` (25 samples per period) afterwards, ``p`` the fastest pole whose
mode still shows; the settling time is interpolated on it."""

SEGMENT_POINTS_MAX = 20001
"""Cap of the samples of one uniform piece of the record."""


def _step_modes(closed_loop):
    """Closed-loop poles ``p_i`` and the residues ``c_i`` of ``T(s)/s`` at them: the unit step
    response is ``y(t) = T(0) + sum_i c_i exp(p_i t)`` (residues are not finite where poles
    repeat)."""
    num = np.asarray(closed_loop.num[0][0], dtype=float)
    den = np.asarray(closed_loop.den[0][0], dtype=float)
    poles = np.roots(den)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        residues = np.polyval(num, poles) / (poles * np.polyval(np.polyder(den), poles))
    return poles, residues


def _step_time_grids(modes, final, crossover):
    """Automatic sample times [s] of a stable closed loop's unit step response.

    The step response is ``y(t) = y_final + sum_i c_i exp(p_i t)``, ``c_i`` the residue of
    ``T(s)/s`` at the closed-loop pole ``p_i`` (``modes = (p, c)`` from :func:`_step_modes`).
    Mode ``i`` shows until ``|c_i| exp(Re p_i t)`` falls below its share of a tenth of the 2 %
    settling band; the record ends ``T_FINAL_MARGIN`` times after the last mode stops showing
    (capped at ``T_FINAL_CAP_RAD/w_c``), so the settling time lies inside it. Slow poles whose
    residue is negligible (near-cancellations by the PID zero) do not lengthen it. Repeated
    poles, whose residues are undefined, count with unit residue and twice the time.

    The record is cut into pieces, each sampled uniformly: finely over the first ``20/w_c``,
    then with the ``dt`` of the fastest mode still showing, so that a slow tail does not cost
    the samples that the rise needs.

    Returns
    -------
    list of (float, numpy.ndarray)
        ``(t_start, grid)``: a uniform grid from 0 of which the samples after ``t_start`` are
        kept.
    """
    poles, residues = modes
    decay = -poles.real
    share = SETTLED_FRACTION_OF_BAND * SETTLING_FRACTION * abs(final) / max(len(poles), 1)
    factor = 1.0
    if not (np.all(np.isfinite(residues)) and share > 0):
        residues, factor = np.ones(poles.shape), 2.0
        share = share if share > 0 else SETTLED_FRACTION_OF_BAND * SETTLING_FRACTION
    amplitude = np.abs(residues)
    visible = amplitude > share
    with np.errstate(divide="ignore"):
        shows_until = np.where(visible, factor * np.log(amplitude / share) / decay, 0.0)
    reference = crossover if np.isfinite(crossover) and crossover > 0 else float(np.min(decay))
    t_final = min(T_FINAL_MARGIN * float(np.max(shows_until, initial=0.0)),
                  T_FINAL_CAP_RAD / reference)
    # (until when, how fine): the rise window, then each visible mode for as long as it shows.
    rise_window = 20.0 / reference
    showing = [(T_FINAL_MARGIN * t, abs(p))
               for t, p in zip(shows_until[visible], poles[visible], strict=True)]
    needs = [(rise_window, 1.0 / (SAMPLES_PER_RADIAN * reference))]
    needs += [(min(t, rise_window), 1.0 / (SAMPLES_PER_RADIAN * w)) for t, w in showing]
    needs += [(t, 1.0 / (TAIL_SAMPLES_PER_RADIAN * w)) for t, w in showing]
    ends = sorted({min(t, t_final) for t, _ in needs} | {t_final})
    segments = []  # [start, end, dt]; a piece less than twice as coarse joins the one before
    start = 0.0
    for end in ends:
        if end <= start:
            continue
        dt = min((d for t, d in needs if t >= end), default=t_final / 500.0)
        if segments and dt < 2.0 * segments[-1][2]:
            segments[-1][1] = end  # not worth another response
        else:
            segments.append([start, end, dt])
        start = end
    return [(begin, np.linspace(0.0, end, int(min(np.ceil(end / dt), SEGMENT_POINTS_MAX - 1)) + 1))
            for begin, end, dt in segments]


MODAL_RESIDUE_MAX = 1e3
"""The step response is summed from its modes only while ``sum |c_i| <= 1e3 |y_final|``:
large residues of opposite sign come from nearly repeated poles, whose roots (and so the sum)
lose accuracy much faster than the residues grow."""

MODAL_CHECK_TOL = 1e-9
"""... and while the sum reproduces ``y(0) = T(inf)`` to ``1e-9 (|y_final| + sum |c_i|)``."""


def _modal_step(closed_loop, final, modes=None):
    """Poles ``p_i`` and residues ``c_i`` of a stable closed loop's unit step response
    ``y(t) = y_final + sum_i c_i exp(p_i t)`` (the partial fractions of ``T(s)/s``, also for a
    biproper ``T``), or None when the poles are (nearly) repeated and the sum would be
    inaccurate.

    Summing the modes is exact at any sample time, as is :func:`control.step_response` (which
    discretises a held input exactly), and much cheaper than discretising the state space on
    every grid; the latter remains the fallback.
    """
    poles, residues = _step_modes(closed_loop) if modes is None else modes
    if poles.size == 0 or not np.isfinite(final) or final == 0.0:
        return None
    size = np.sum(np.abs(residues))
    if not (np.isfinite(size) and size <= MODAL_RESIDUE_MAX * abs(final)):
        return None
    num, den = closed_loop.num[0][0], closed_loop.den[0][0]
    initial = num[0] / den[0] if len(num) == len(den) else 0.0  # y(0+) = T(inf)
    if abs(final + np.sum(residues).real - initial) > MODAL_CHECK_TOL * (abs(final) + size):
        return None
    return poles, residues


def _closed_loop_step_metrics(loop, margins, *, setpoint_loop=None, t_final=None,
                              n_points=None):
    """Step metrics of ``T = L/(1 + L)`` given the already computed ``loop_margins(L)``; with
    ``setpoint_loop = C_r P`` (a 2-DOF controller), of ``T_r = C_r P/(1 + L)`` instead."""
    import control

    out = dict(margins)
    if not margins["closed_loop_stable"]:
        out.update(rise_time_s=np.nan, settling_time_s=np.nan, overshoot_pct=np.nan,
                   t_final_s=np.nan)
        return out
    closed_loop = _setpoint_response(loop, setpoint_loop)
    final = float(np.real(closed_loop.dcgain()))
    modes = _step_modes(closed_loop)
    grids = _step_time_grids(modes, final, margins["crossover_rad_s"])
    if t_final is not None or n_points is not None:
        t_final = grids[-1][1][-1] if t_final is None else float(t_final)
        if n_points is None:
            n_points = sum(int(np.count_nonzero(g > begin)) for begin, g in grids) + 1
        n_points = int(n_points)
        if not (np.isfinite(t_final) and t_final > 0):
            raise ValueError(f"t_final must be positive, got {t_final}")
        if n_points < 3:
            raise ValueError(f"n_points must be at least 3, got {n_points}")
        grids = [(0.0, np.linspace(0.0, t_final, n_points))]

    # python-control needs equal steps: one response per piece, each exact at its samples
    # (the discretisation of a constant input is exact), joined where the pieces meet.
    t_parts, y_parts = [], []
    modal = _modal_step(closed_loop, final, modes)
    for begin, grid in grids:
        if modal is not None:
            poles, residues = modal
            y = final + np.real(np.exp(np.outer(grid, poles)) @ residues)
        else:
            y = np.asarray(control.step_response(closed_loop, grid).outputs,
                           dtype=float).reshape(-1)
        keep = grid > begin if t_parts else np.ones(grid.size, dtype=bool)
        t_parts.append(grid[keep])
        y_parts.append(y[keep])
    t, y = np.concatenate(t_parts), np.concatenate(y_parts)
    out.update(step_metrics(t, y, final, initial=0.0))
    out["t_final_s"] = float(t[-1])
    return out


def linear_step_metrics(plant, gains, *, t_final=None, n_points=None) -> dict:
    """Linear closed-loop step metrics and loop margins of a PID on a plant (DESIGN §5).

    The loop is ``L = C P`` with ``C`` the PID of ``gains``; the unit step response of
    ``T = L/(1 + L)`` (``C_r P/(1 + L)`` for set-point weights ``b``, ``c`` not 1, ``C_r`` the
    set-point path of :meth:`~bluerov_cli.pid.PIDGains.setpoint_transfer_function`; the margins
    are those of ``L`` alone) from :func:`control.step_response` is measured by :func:`step_metrics`
    (rise 10-90 %, settling at 2 % of the peak error, overshoot of eq. (7)) against the closed
    loop's steady state ``T(0)`` (1 whenever the loop has integral action).

    Parameters
    ----------
    plant : control.LTI
        Continuous-time SISO plant ``P(s)``, e.g. force [N] to position [m].
    gains : bluerov_cli.pid.PIDGains
        The controller.
    t_final : float, optional
        Length of the record [s]. By default it is chosen from the closed-loop poles ``p_i`` and
        their residues ``c_i`` in the step response ``y = y_final + sum c_i exp(p_i t)``: 1.5
        times the time after which every mode is below its share of a tenth of the 2 % settling
        band, so that the response has settled inside the record; the slowest pole that shows
        in the response sets it, while slow poles with negligible residue (near-cancellations by
        the PID zero) do not. Capped at ``2000/w_c``, ``w_c`` the gain crossover [rad/s]. A
        response still outside the band at the end of the record has an infinite settling time.
    n_points : int, optional
        Number of uniform samples over ``[0, t_final]``. By default the record is made of
        uniform pieces: ``dt = 1/(10 w)`` [s] over the first ``20/w_c`` (``w`` the faster of
        ``w_c`` and the modulus of any pole whose mode shows then [rad/s]), afterwards
        ``dt = 1/(4 |p|)`` for the fastest pole ``p`` whose mode still shows. Giving ``t_final``
        or ``n_points`` selects a single uniform grid.

    Returns
    -------
    dict
        ``rise_time_s`` [s], ``settling_time_s`` [s], ``overshoot_pct`` [%], ``t_final_s``
        (record length used [s]) and every entry of :func:`loop_margins`. The step metrics are
        NaN when the closed loop is unstable (``closed_loop_stable`` False).
    """
    plant_tf = _as_siso_tf(plant, "plant")
    loop = gains.transfer_function() * plant_tf
    return _closed_loop_step_metrics(loop, loop_margins(loop),
                                     setpoint_loop=setpoint_loop(gains, plant_tf),
                                     t_final=t_final, n_points=n_points)


def _setpoint_response(loop, setpoint_loop=None):
    """``T = L/(1 + L)``, or with ``setpoint_loop = C_r P`` ``T_r = C_r P/(1 + L)``."""
    import control

    closed_loop = control.feedback(_as_siso_tf(loop), 1)
    if setpoint_loop is not None:  # C_r and C share the denominator s (s + N): so do T_r and T
        closed_loop = control.tf(_as_siso_tf(setpoint_loop).num[0][0], closed_loop.den[0][0])
    return closed_loop


def setpoint_response(gains, plant_tf):
    """The closed loop from the set-point to the output [-]: ``T = L/(1 + L)`` with
    ``L = C P``, or for 2-DOF gains ``T_r = C_r P/(1 + L)`` (the response
    :func:`linear_step_metrics` measures)."""
    return _setpoint_response(gains.transfer_function() * plant_tf,
                              setpoint_loop(gains, plant_tf))


def setpoint_loop(gains, plant_tf):
    """``C_r P`` of a 2-DOF controller (set-point path ``C_r``), None for ``b = c = 1``: the
    step from the set-point is then that of ``T = L/(1 + L)``."""
    return None if gains.one_degree_of_freedom else gains.setpoint_transfer_function() * plant_tf
