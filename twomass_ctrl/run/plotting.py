"""A readable plot of one run: the signals that matter, grouped, with units.

``resp.plot()`` is python-control's plot of *every* output, one panel each:
18 panels for the SMC loop, too small to read. :func:`plot_response` draws
what a drive engineer looks at first, on shared time axes:

1. angles: ``theta_ref`` and ``theta_l`` (and ``theta_m``), rad;
2. the tracking error ``|e_l|`` on a log scale with the paper's 2e-4 rad
   band, where "settled" and "floor" can be read; the axis starts a decade
   below the band (lower only for an error that lives below it, and never
   below the solver's accuracy, :func:`error_axis_floor`), said in a note
   on the panel;
3. torques: ``T_m`` and the shaft torque ``T_sp``, N m (with the torque
   limit, when the loop has one);
4. the sliding variables ``s_l`` and ``s_m`` (rad/s), on SMC loops only.

A panel whose signals the response lacks is left out, so the same call
serves the SMC, the PID, the RRC and the state feedback. ``signals=`` takes
any other grouping of output names.
"""

from __future__ import annotations

import math

import numpy as np

from ..paper import TRACKING_BAND
from .metrics import load_error

__all__ = ["DEFAULT_PANELS", "SOLVER_FLOOR", "plot_response", "clip_start_up",
           "error_axis_floor", "controller_styles", "envelope",
           "PLOT_POINTS"]

#: The default panels: (title and unit, output names); a panel is drawn if
#: the response has at least one of its outputs. ``'|e_l|'`` is the error's
#: magnitude on a log scale.
DEFAULT_PANELS = (
    ("angle (rad)", ("theta_ref", "theta_l", "theta_m")),
    ("|e_l| (rad)", ("|e_l|",)),
    ("torque (N m)", ("T_m", "T_sp")),
    ("sliding variable (rad/s)", ("s_l", "s_m")),
)


#: Line styles and markers of the members of one controller family, in
#: order (solid for the first, the family's reference design).
_MEMBER_STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"),
                  ((0, (5, 1, 1, 1, 1, 1)), "v"), ((0, (1, 3)), "x"))


def controller_styles(names) -> dict:
    """A matplotlib style per controller name: one colour per family (the
    name before its first ``-``: ``pid``, ``pid-fast`` and ``pid-searched``
    are one family), one line style and marker per member within it, so
    that nine controllers stay apart where nine colours would not.

    Parameters
    ----------
    names : iterable of str
        Controller names, in the order their lines are drawn.

    Returns
    -------
    dict
        ``{name: {"color", "linestyle", "marker"}}``, in the order given;
        families take the colours ``C0``, ``C1``, ... in order of first
        appearance.
    """
    families, members, out = {}, {}, {}
    for name in names:
        family = str(name).split("-")[0]
        col = families.setdefault(family, f"C{len(families) % 10}")
        k = members.get(family, 0)
        members[family] = k + 1
        ls, marker = _MEMBER_STYLES[k % len(_MEMBER_STYLES)]
        out[name] = {"color": col, "linestyle": ls, "marker": marker}
    return out


#: Points a drawn line keeps (:func:`envelope`): a 4 kHz drive's 5 s run
#: has 20,000, more than a figure's pixels.
PLOT_POINTS = 2000


def envelope(t, y, points=PLOT_POINTS):
    """``(t, y)`` cut to about ``points`` points for drawing, keeping each
    bin's smallest and largest value in their order, so that no peak, no
    chattering band and no step is lost from the figure (the numbers of a
    report come from the whole run, never from this).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 100_001)
    >>> y = np.sin(40 * t); y[31_234] = 5.0
    >>> tt, yy = envelope(t, y, 1000)
    >>> len(tt) <= 1002, bool(yy.max() == 5.0), bool(yy.min() == y.min())
    (True, True, True)
    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(t)
    if n <= points:
        return t, y
    bins = max(points // 2, 1)
    edges = np.linspace(0, n, bins + 1).astype(int)
    i_lo = np.array([a + np.argmin(y[a:b]) for a, b in zip(edges, edges[1:])])
    i_hi = np.array([a + np.argmax(y[a:b]) for a, b in zip(edges, edges[1:])])
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    idx = np.unique(np.concatenate([[0], first, second, [n - 1]]))
    return t[idx], y[idx]


def clip_start_up(ax, series):
    """Clip ``ax`` to 1.5 times the largest value after the first tenth of
    the run if a start-up spike is over three times that (a spike of one
    signal must not flatten the others); says so in a small title.

    Returns True if it clipped."""
    tails = [np.abs(s[len(s) // 10:]).max() for s in series]
    lim = 1.5 * max(tails)
    if lim > 0 and max(np.abs(s).max() for s in series) > 3 * lim:
        ax.set_ylim(-lim, lim)
        ax.set_title("clipped: start-up spikes exceed the axis", fontsize=8,
                     loc="right")
        return True
    return False


#: The lowest floor of the ``|e_l|`` axis (rad): the default solver's
#: accuracy on the load angle (Radau at rtol 1e-6 is within 1e-7 rad of
#: DOP853 at rtol 1e-12 on ks22,
#: :data:`twomass_ctrl.core.engine.integrate.DEFAULT_METHOD`); an error below it
#: is integration noise, not tracking.
SOLVER_FLOOR = 1e-7


def error_axis_floor(err):
    """The bottom of a log axis of ``|e_l|`` (rad) and why: a decade below
    the paper's 2e-4 rad band, or a decade below the error's typical level
    (its 10th percentile: an oscillating error dips to zero at every
    crossing, so its minimum means nothing) where that is lower, never
    below :data:`SOLVER_FLOOR`.

    Returns
    -------
    (float, str)
    """
    err = np.abs(np.asarray(err, dtype=float))
    err = err[np.isfinite(err)]
    typical = float(np.percentile(err, 10)) if err.size else TRACKING_BAND
    if TRACKING_BAND / 10 <= 0.1 * typical:
        return TRACKING_BAND / 10, "a decade below the paper's band"
    if 0.1 * typical > SOLVER_FLOOR:
        return 0.1 * typical, "a decade below the error's 10th percentile"
    return SOLVER_FLOOR, "the solver's accuracy"


def _signal(resp, name):
    if name == "|e_l|":
        # the true load error (with sensors the loop's e_l is measured)
        if {"theta_l", "theta_ref"} <= set(resp.output_labels):
            return np.abs(load_error(resp))
        if "e_l" in resp.output_labels:
            return np.abs(resp.outputs["e_l"])
        return None
    return resp.outputs[name] if name in resp.output_labels else None


def plot_response(resp, signals=None, *, T_max=None, fig=None, label=None):
    """Draw a run's main signals on shared time axes.

    Parameters
    ----------
    resp : control.TimeResponseData
        A run of :func:`~twomass_ctrl.run.simulate.simulate` (or any response
        with named outputs).
    signals : sequence of (str, sequence of str), optional
        Panels as ``(y label, output names)``; ``'|e_l|'`` is the error's
        magnitude on a log scale. Default :data:`DEFAULT_PANELS`.
    T_max : float, optional
        Torque limit (N m) drawn on the torque panel; default the run's own
        ``T_max`` parameter if it is finite.
    fig : matplotlib.figure.Figure, optional
        Draw on this figure (its axes are replaced); default a new one.
    label : str, optional
        Title of the figure (e.g. the controller's name).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If none of the panels' signals is in the response, or a named
        signal is not one of its outputs.
    """
    import matplotlib.pyplot as plt
    panels = DEFAULT_PANELS if signals is None else tuple(signals)
    default = signals is None
    drawn = []
    for ylabel, names in panels:
        if isinstance(names, str):
            names = (names,)
        got = [(n, _signal(resp, n)) for n in names]
        missing = [n for n, y in got if y is None]
        if missing and not default:
            raise ValueError(f"plot_response: signal(s) {', '.join(missing)} "
                             "not in the response; its outputs: "
                             f"{', '.join(resp.output_labels)}")
        got = [(n, y) for n, y in got if y is not None]
        if got:
            drawn.append((ylabel, got))
    if not drawn:
        raise ValueError("plot_response: none of the panels' signals is in "
                         f"the response (outputs: "
                         f"{', '.join(resp.output_labels)})")
    if fig is None:
        fig = plt.figure(figsize=(9, 2.1 * len(drawn) + 0.6),
                         layout="constrained")
    else:
        fig.clear()
    axes = fig.subplots(len(drawn), 1, sharex=True, squeeze=False)[:, 0]
    t = resp.time
    if T_max is None:
        T_max = (getattr(resp, "params", None) or {}).get("T_max", math.inf)
    for ax, (ylabel, got) in zip(axes, drawn):
        log = any(n == "|e_l|" for n, _ in got)
        for n, y in got:
            if log:
                ax.semilogy(t, np.maximum(y, 1e-12), lw=1.0, color="C3",
                            label=n)
            else:
                ax.plot(t, y, lw=1.1, label=n)
        if log:
            e = got[0][1]
            late = e[t >= 0.05 * t[-1]] if t.size > 1 else e
            bottom, why = error_axis_floor(late)
            ax.set_ylim(bottom, 2 * max(e.max(), TRACKING_BAND))
            ax.axhline(TRACKING_BAND, color="k", ls="--", lw=0.8,
                       label="2e-4 rad (paper's bound)")
            ax.set_title(f"axis floor {bottom:.1g} rad: {why}", fontsize=8,
                         loc="right")
        clipped = not log and clip_start_up(ax, [y for _, y in got])
        if (ylabel.startswith("torque") and math.isfinite(T_max)
                and not (clipped and T_max > ax.get_ylim()[1])):
            for sgn in (1, -1):
                ax.axhline(sgn * T_max, color="0.4", ls=":", lw=0.8,
                           label=f"T_max = {T_max:g} N m" if sgn > 0
                           else None)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1].set_xlabel("time (s)")
    if label:
        fig.suptitle(label, fontsize=11)
    return fig
