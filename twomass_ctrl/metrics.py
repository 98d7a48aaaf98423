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

from .paper import TRACKING_BAND

__all__ = ["iae", "ise", "itae", "rms", "max_abs_after", "settling_time",
           "first_entry_time", "peak", "energy", "total_variation",
           "high_frequency_fraction", "METRICS", "summary", "NOT_REACHED",
           "format_time"]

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


def _check(t, x):
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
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
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-6):
        raise ValueError("high_frequency_fraction needs a uniform time grid")
    spec = np.abs(np.fft.rfft((u - np.mean(u)) * np.hanning(u.size)))**2
    freq = np.fft.rfftfreq(u.size, dt[0])
    total = spec.sum()
    return float(spec[freq > f_cut].sum() / total) if total > 0 else 0.0


#: Least time in the band at the end of a run for it to count as settled.
SETTLE_DWELL = 0.5

#: The summary metrics of a tracking run: name -> (function of a response,
#: unit, description). Used by the report and the CLI.
METRICS = {
    "IAE": (lambda r: iae(r.time, r.outputs["e_l"]), "rad s",
            "integral of |e_l|"),
    "ISE": (lambda r: ise(r.time, r.outputs["e_l"]), "rad^2 s",
            "integral of e_l^2"),
    "ITAE": (lambda r: itae(r.time, r.outputs["e_l"]), "rad s^2",
             "integral of t |e_l|"),
    "RMS e_l": (lambda r: rms(r.time, r.outputs["e_l"]), "rad",
                "RMS tracking error"),
    "max|e_l| t>=2s": (lambda r: max_abs_after(r.time, r.outputs["e_l"],
                                               2.0), "rad",
                       "largest error after 2 s"),
    "t_settle 2e-4": (lambda r: settling_time(r.time, r.outputs["e_l"],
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
               "", "share of T_m power above 50 Hz (chattering)"),
    "RMS T_sp": (lambda r: rms(r.time, r.outputs["T_sp"]), "N m",
                 "RMS shaft torque (vibration)"),
    "peak|T_sp|": (lambda r: peak(r.time, r.outputs["T_sp"]), "N m",
                   "peak shaft torque"),
}


def summary(resp, names=None) -> dict:
    """Dict of :data:`METRICS` (or the named subset) for one response."""
    names = list(METRICS) if names is None else names
    return {n: METRICS[n][0](resp) for n in names}
