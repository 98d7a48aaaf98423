"""Performance measures of a response, one function each.

Every function takes plain arrays (time and a signal) so it applies to any
``control.TimeResponseData`` (``resp.time``, ``resp.outputs['e_l']``) or to
any other source. Integrals use the trapezoidal rule on the response's own
grid. A signal with a NaN or an infinite value is refused (``ValueError``
naming the first such time): a metric of a diverged run is not a number to
compare. Overshoot and rise time of a step are python-control's
``control.step_info``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import trapezoid

from ..paper import TRACKING_BAND, TRACKING_CLAIM_TIME

__all__ = ["iae", "ise", "itae", "rms", "max_abs_after", "settling_time",
           "first_entry_time", "peak", "energy", "total_variation",
           "high_frequency_fraction", "METRICS", "summary", "NOT_REACHED",
           "format_time", "load_error", "time_at_limit", "load_lost",
           "run_warnings", "LIMIT_SHARE", "LOAD_LOST_FRACTION",
           "LOAD_LOST_MIN_SWING", "LOAD_LOST_AFTER", "AT_LIMIT_WARNING"]

#: How every printed table, report and CLI line writes an infinite time
#: (:func:`settling_time`, :func:`first_entry_time`: never reached); the
#: JSON files write ``null``.
NOT_REACHED = "not reached"


def _scalar(name, v, positive=True):
    """A finite real number (``> 0`` if ``positive``), else ``ValueError``."""
    ok = np.ndim(v) == 0 and not isinstance(v, (bool, str, np.bool_))
    try:
        f = float(v) if ok else math.nan
    except (TypeError, ValueError):
        f = math.nan
    if not math.isfinite(f) or (positive and f <= 0):
        raise ValueError(f"{name} = {v!r} must be a finite number"
                         f"{' > 0' if positive else ''}")
    return f


def _array(name, v):
    try:
        if isinstance(v, (str, bytes)):
            raise TypeError
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of real numbers (got "
                         f"{type(v).__name__} {str(v)[:40]!r})") from None


def _check(t, x):
    t, x = _array("time", t), _array("signal", x)
    if t.ndim != 1 or t.shape != x.shape or t.size < 2:
        raise ValueError("time and signal must be 1-D arrays of the same "
                         f"length >= 2 (got {t.shape} and {x.shape})")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("time must be finite and strictly increasing")
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        raise ValueError(f"the signal is not finite (nan or inf) from t = "
                         f"{t[bad[0]]:g} s: a metric of it would mean "
                         "nothing")
    return t, x


def iae(t, e) -> float:
    """Integral of the absolute error, ``int |e| dt``."""
    t, e = _check(t, e)
    return float(trapezoid(np.abs(e), t))


def ise(t, e) -> float:
    """Integral of the squared error, ``int e^2 dt``."""
    t, e = _check(t, e)
    return float(trapezoid(e**2, t))


def itae(t, e) -> float:
    """Integral of time times absolute error, ``int t |e| dt``."""
    t, e = _check(t, e)
    return float(trapezoid(t * np.abs(e), t))


def rms(t, x) -> float:
    """Root mean square over the run, ``sqrt(int x^2 dt / T)``."""
    t, x = _check(t, x)
    return math.sqrt(trapezoid(x**2, t) / (t[-1] - t[0]))


def max_abs_after(t, x, t0) -> float:
    """``max |x(t)|`` over ``t >= t0``."""
    t, x = _check(t, x)
    t0 = _scalar("t0", t0, positive=False)
    sel = t >= t0
    if not np.any(sel):
        raise ValueError(f"no sample at or after t0 = {t0:g} s")
    return float(np.max(np.abs(x[sel])))


def settling_time(t, x, band, min_dwell=0.0) -> float:
    """Earliest time after which ``|x| <= band`` for the rest of the run.

    Returns ``inf`` if the signal is outside the band at the end, or inside
    it for less than ``min_dwell`` seconds at the end (an oscillation that
    happens to cross zero as the run stops has not settled).
    """
    t, x = _check(t, x)
    band = _scalar("band", band)
    outside = np.nonzero(np.abs(x) > band)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return math.inf
    t_s = float(t[outside[-1] + 1])
    return t_s if t[-1] - t_s >= min_dwell else math.inf


def format_time(v, fmt=".4g", unit=" s") -> str:
    """A time for people: ``fmt`` and ``unit``, :data:`NOT_REACHED` if inf.

    One spelling everywhere (the CLI's searches, the report, the claims
    table), so "inf s" and "not reached" never mean the same in two places.
    """
    v = float(v)
    if math.isinf(v) and v > 0:
        return NOT_REACHED
    return f"{v:{fmt}}{unit}"


def first_entry_time(t, x, band) -> float:
    """First time ``|x| <= band`` (``inf`` if never)."""
    t, x = _check(t, x)
    inside = np.nonzero(np.abs(x) <= band)[0]
    return float(t[inside[0]]) if inside.size else math.inf


def peak(t, x) -> float:
    """``max |x|``."""
    _check(t, x)
    return float(np.max(np.abs(x)))


def energy(t, u) -> float:
    """Control energy ``int u^2 dt`` (N^2 m^2 s for a torque)."""
    return ise(t, u)


def total_variation(t, u) -> float:
    """Total variation per second, ``sum |u[k+1] - u[k]| / T``.

    A chattering measure: a smooth torque of amplitude A and frequency f
    gives about ``4 A f``; switching adds every jump.
    """
    t, u = _check(t, u)
    return float(np.sum(np.abs(np.diff(u))) / (t[-1] - t[0]))


def high_frequency_fraction(t, u, f_cut=50.0) -> float:
    """Share of the power of ``u - mean(u)`` above ``f_cut`` Hz.

    A Hann window keeps the leakage of a run that is not a whole number of
    periods out of the high band. Needs a uniform grid (the scenarios'
    output grid is).
    """
    t, u = _check(t, u)
    f_cut = _scalar("f_cut", f_cut, positive=False)
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-6):
        raise ValueError("high_frequency_fraction needs a uniform time grid")
    nyquist = 0.5 / dt[0]
    if not 0 <= f_cut < nyquist:
        raise ValueError(f"f_cut = {f_cut:g} Hz must be in [0, {nyquist:g})"
                         " Hz (the grid's Nyquist frequency)")
    spec = np.abs(np.fft.rfft((u - np.mean(u)) * np.hanning(u.size)))**2
    freq = np.fft.rfftfreq(u.size, dt[0])
    total = spec.sum()
    return float(spec[freq > f_cut].sum() / total) if total > 0 else 0.0


def load_error(resp) -> np.ndarray:
    """The true load error ``theta_l - theta_ref`` of a response (Eq. 15's
    ``e_l``, from the plant's angle and the reference, not the controller's
    measurement).

    With encoders or a sample-and-hold, a controller's own ``e_l`` output
    is what it measures (quantised, held); every tracking metric,
    requirement and conclusion of the toolbox reads this one instead. The
    measured one stays ``resp.outputs['e_l']``.

    Raises
    ------
    ValueError
        If the response has no ``theta_l`` or ``theta_ref`` output.
    """
    labels = getattr(resp, "output_labels", None)
    if labels is None and isinstance(getattr(resp, "outputs", None), dict):
        labels = list(resp.outputs)          # a plain record of signals
    missing = [s for s in ("theta_l", "theta_ref")
               if labels is None or s not in labels]
    if missing:
        raise ValueError(f"the true load error theta_l - theta_ref needs "
                         f"the output(s) {', '.join(missing)}; make them "
                         "outputs of the loop")
    return np.asarray(resp.outputs["theta_l"]) - np.asarray(
        resp.outputs["theta_ref"])


#: The torque counts as at its limit where ``|T_m| >= LIMIT_SHARE * T_max``
#: (a held torque that a clip keeps a hair below the limit counts too).
LIMIT_SHARE = 0.98


def time_at_limit(t, T_m, T_max) -> float:
    """Share of the samples at which ``|T_m|`` is at the limit ``T_max``
    (:data:`LIMIT_SHARE`); 0 for an unlimited drive."""
    t, T_m = _check(t, T_m)
    if isinstance(T_max, (int, float)) and T_max == math.inf:
        return 0.0
    T_max = _scalar("T_max", T_max, positive=True)
    return float(np.mean(np.abs(T_m) >= LIMIT_SHARE * T_max))


#: A run has lost the load when, after :data:`LOAD_LOST_AFTER` seconds, the
#: true load error exceeds LOAD_LOST_FRACTION times the reference's whole
#: swing (max - min of theta_ref; at least LOAD_LOST_MIN_SWING rad): the
#: load is further from the reference than twice the reference ever moves.
#: A transient after a step starts at the step's size plus the error
#: before it (a PID without feedforward on the 0.5 rad staircase: 0.54
#: rad), so one swing would be a false alarm; a poor but working loop
#: stays far inside (the PID's ~0.05-0.2 rad on the sine, swing 2 rad); a
#: load left behind is outside (the tuned SMC's 4.5 rad on the README's
#: sampled 30 N m drive).
LOAD_LOST_FRACTION = 2.0
#: The least swing the rule of :data:`LOAD_LOST_FRACTION` assumes (rad): a
#: reference at rest is no licence for the load to wander.
LOAD_LOST_MIN_SWING = 0.1
#: Start-up not judged by the rule of :data:`LOAD_LOST_FRACTION` (s): the
#: paper's 0.3 s of convergence (:data:`twomass_ctrl.paper.TRACKING_CLAIM_TIME`).
LOAD_LOST_AFTER = TRACKING_CLAIM_TIME

#: A run is reported as living at its torque limit when more than this
#: share of its samples are there (:func:`time_at_limit`).
AT_LIMIT_WARNING = 0.5


def _load_loss(t, e, theta_ref):
    """``(max |e| after LOAD_LOST_AFTER s, the limit of the rule)``; a run
    that ends before gives ``(0, limit)``: too short to judge (its error is
    the start-up's)."""
    t, e = _check(t, e)
    _, ref = _check(t, theta_ref)
    sel = t >= t[0] + LOAD_LOST_AFTER
    return (float(np.max(np.abs(e[sel]))) if np.any(sel) else 0.0,
            LOAD_LOST_FRACTION * max(float(np.ptp(ref)),
                                     LOAD_LOST_MIN_SWING))


def load_lost(t, e, theta_ref) -> bool:
    """Whether the true load error ``e`` says the load is lost (the rule of
    :data:`LOAD_LOST_FRACTION`; False for a run that ends before
    :data:`LOAD_LOST_AFTER`: too short to judge)."""
    worst, limit = _load_loss(t, e, theta_ref)
    return worst > limit


def run_warnings(resp, T_max=math.inf) -> list:
    """What makes a finished run a failure in all but name: the load lost
    (:func:`load_lost`) or the torque at its limit most of the time
    (:data:`AT_LIMIT_WARNING`). One sentence each, with the numbers; empty
    for a healthy run or one without the signals to judge it."""
    out = []
    t = resp.time
    labels = resp.output_labels
    if {"theta_l", "theta_ref"} <= set(labels):
        worst, limit = _load_loss(t, load_error(resp),
                                  resp.outputs["theta_ref"])
        if worst > limit:
            out.append(
                f"the load is lost: max |theta_l - theta_ref| = "
                f"{worst:.3g} rad after {LOAD_LOST_AFTER:g} s, more than "
                f"{LOAD_LOST_FRACTION:g} x the reference's whole swing "
                f"({limit:.3g} rad)")
    if "T_m" in labels and math.isfinite(T_max):
        share = time_at_limit(t, resp.outputs["T_m"], T_max)
        if share > AT_LIMIT_WARNING:
            out.append(f"the torque is at its {T_max:g} N m limit "
                       f"{100 * share:.0f} % of the time")
    return out


#: Least time in the band at the end of a run for it to count as settled.
SETTLE_DWELL = 0.5

#: The summary metrics of a tracking run: name -> (function of a response,
#: unit, description). Used by the report and the CLI.
METRICS = {
    "IAE": (lambda r: iae(r.time, load_error(r)), "rad s",
            "integral of |e_l| (true: theta_l - theta_ref)"),
    "ISE": (lambda r: ise(r.time, load_error(r)), "rad^2 s",
            "integral of e_l^2"),
    "ITAE": (lambda r: itae(r.time, load_error(r)), "rad s^2",
             "integral of t |e_l|"),
    "RMS e_l": (lambda r: rms(r.time, load_error(r)), "rad",
                "RMS tracking error"),
    "max|e_l| t>=2s": (lambda r: max_abs_after(r.time, load_error(r),
                                               2.0), "rad",
                       "largest error after 2 s"),
    "t_settle 2e-4": (lambda r: settling_time(r.time, load_error(r),
                                              TRACKING_BAND, SETTLE_DWELL),
                      "s",
                      "time after which |e_l| <= 2e-4 rad (for good, and "
                      "for at least 0.5 s)"),
    "peak|T_m|": (lambda r: peak(r.time, r.outputs["T_m"]), "N m",
                  "peak motor torque"),
    "RMS T_m": (lambda r: rms(r.time, r.outputs["T_m"]), "N m",
                "RMS motor torque"),
    "energy T_m": (lambda r: energy(r.time, r.outputs["T_m"]), "N^2 m^2 s",
                   "integral of T_m^2"),
    "TV T_m": (lambda r: total_variation(r.time, r.outputs["T_m"]),
               "N m/s", "total variation of T_m per second (chattering)"),
    "HF T_m": (lambda r: high_frequency_fraction(r.time, r.outputs["T_m"]),
               "fraction", "share of T_m power above 50 Hz (chattering)"),
    "RMS T_sp": (lambda r: rms(r.time, r.outputs["T_sp"]), "N m",
                 "RMS shaft torque (vibration)"),
    "peak|T_sp|": (lambda r: peak(r.time, r.outputs["T_sp"]), "N m",
                   "peak shaft torque"),
}


def summary(resp, names=None) -> dict:
    """Dict of :data:`METRICS` (or the named subset) for one response."""
    if isinstance(names, str):
        names = [names]
    names = list(METRICS) if names is None else list(names)
    unknown = [n for n in names if n not in METRICS]
    if unknown:
        raise ValueError(f"unknown metric(s) {', '.join(map(repr, unknown))}"
                         f"; known: {', '.join(METRICS)}")
    return {n: METRICS[n][0](resp) for n in names}
