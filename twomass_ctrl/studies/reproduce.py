"""The paper's Figures 4-16 and a table of its Section V claims, measured.

:func:`reproduce` simulates the paper's scenarios with Table 3's gains (and
with the tuned preset, for the claims table), draws each figure from the
simulated signals, and measures each quantitative claim. Nothing is typed
in: every number comes from the runs made here.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..control.smc_loop import GAIN_PRESETS, smc_loop
from ..core.engine import SimulationError
from ..core.files import check_output_folder, output_folder, strict_json
from ..model.signals import staircase_reference
from ..paper import S_M_CLAIM_TIME, TRACKING_BAND, TRACKING_CLAIM_TIME
from ..run.metrics import (
    SETTLE_DWELL,
    first_entry_time,
    format_time,
    high_frequency_fraction,
    load_error,
    max_abs_after,
    settling_time,
    total_variation,
)
from ..run.scenarios import STAIRCASE, scenario
from ..run.simulate import simulate

__all__ = ["CAPTIONS", "CAPTION_NOTES", "FIGURES", "Reproduction", "claims",
           "draw_figure", "reproduce", "claims_markdown", "long_hold_scenario",
           "hold_end_errors", "eq19_ratio", "LONG_HOLD", "FLOOR_RUN",
           "S_M_BAND"]

#: The paper's captions, by figure number.
CAPTIONS = {
    4: "Switching function for lower subsystem vs. time (K_s = 22 N m/rad)",
    5: "Position of the load x3(t) and desired input u_l (K_s = 22 N m/rad)",
    6: "Switching function for upper subsystem vs. time (K_s = 22 N m/rad)",
    7: "The error phase plot (e_l and e_l'), (K_s = 22 N m/rad)",
    8: "Actual and estimated perturbation (delta and delta_hat), "
       "(K_s = 22 N m/rad)",
    9: "Estimated derivative of u_l (K_s = 22 N m/rad)",
    10: "Position of the system x1(t) and desired position "
        "(K_s = 22 N m/rad)",
    11: "Control action T_m(t) vs. time (K_s = 22 N m/rad)",
    12: "Position of the system x1(t) and desired position "
        "(K_s = 26 N m/rad)",
    13: "Actual and estimated perturbation (delta and delta_hat) "
        "(K_s = 26 N m/rad)",
    14: "Position of the system x1(t) and desired position "
        "(K_s = 36 N m/rad)",
    15: "Actual and estimated perturbation (delta and delta_hat) "
        "(K_s = 36 N m/rad)",
    16: "Position of the system x1(t) and piecewise constant desired "
        "position (K_s = 22 N m/rad)",
}

#: What the toolbox adds to a caption where the paper's is wrong or leaves
#: the verdict open (shown in the figure's title, the caption kept as is).
CAPTION_NOTES = {
    5: "[sic: x3 is the motor angle theta_m, not the load's; NOTES.md]",
}

# figure -> (scenario, curves [(signal or derived, label)], y label, zoom)
# A zoom (t0, t1) adds a panel on the start-up where the claim lives.
FIGURES = {
    4: ("ks22", [("s_m", "s_m")], "s_m (rad/s)", (0.0, 0.1)),
    5: ("ks22", [("theta_m", "theta_m = x3"), ("u_l", "u_l (virtual control)")],
        "angle (rad)", (0.0, 0.3)),
    6: ("ks22", [("s_l", "s_l")], "s_l (rad/s)", None),
    7: ("ks22", None, None, None),                      # phase plot
    8: ("ks22", [("delta_l", "delta_l (true, Eq. 7)"),
                 ("delta_l_hat", "delta_l_hat (SMPE)")],
        "perturbation (rad/s^2)", (0.0, 0.3)),
    9: ("ks22", [("du_l", "du_l/dt (numerical)"),
                 ("u_l_dot_hat", "u_l_dot_hat (SMD)")],
        "rate (rad/s)", (0.0, 0.3)),
    10: ("ks22", [("theta_ref", "theta_ref = x1d"),
                  ("theta_l", "theta_l = x1")], "angle (rad)", "error"),
    11: ("ks22", [("T_m", "T_m")], "torque (N m)", (0.0, 0.3)),
    12: ("ks26", [("theta_ref", "theta_ref = x1d"),
                  ("theta_l", "theta_l = x1")], "angle (rad)", "error"),
    13: ("ks26", [("delta_l", "delta_l (true, Eq. 7)"),
                  ("delta_l_hat", "delta_l_hat (SMPE)")],
         "perturbation (rad/s^2)", (0.0, 0.3)),
    14: ("ks36", [("theta_ref", "theta_ref = x1d"),
                  ("theta_l", "theta_l = x1")], "angle (rad)", "error"),
    15: ("ks36", [("delta_l", "delta_l (true, Eq. 7)"),
                  ("delta_l_hat", "delta_l_hat (SMPE)")],
         "perturbation (rad/s^2)", (0.0, 0.3)),
    16: ("piecewise", [("theta_ref", "theta_ref (staircase)"),
                       ("theta_l", "theta_l = x1")], "angle (rad)", "error"),
}


def _curve(resp, name):
    if name == "du_l":
        return np.gradient(resp.outputs["u_l"], resp.time)
    return resp.outputs[name]


def _phase_plot(r, title, data):
    """Fig. 7: the whole (e_l, e_l') trajectory, and a zoom on its second
    half, where it approaches the sliding line s_l = 0 (Eq. 12). On the
    whole trajectory the line (slope -lambda_l, -25 with Table 3) leaves the
    axes a few mrad from the origin, so it is drawn, clipped, on both panels
    and is visible where it matters: in the zoom."""
    import matplotlib.pyplot as plt
    t = r.time
    e, ed = r.outputs["e_l"], r.outputs["e_l_dot"]
    lam = r.params.get("lambda_l")
    fig, axes = plt.subplots(1, 2, figsize=(11, 5), layout="constrained")
    late = t >= t[-1] / 2
    for ax, sel, sub in ((axes[0], slice(None), "whole run"),
                         (axes[1], late, f"zoom: t >= {t[-1] / 2:g} s")):
        x, y = e[sel], ed[sel]
        ax.plot(x, y, lw=1.2, label="(e_l, e_l')")
        xlo, xhi = min(x.min(), 0.0), max(x.max(), 0.0)
        pad = 0.05 * (xhi - xlo)
        xlo, xhi = xlo - pad, xhi + pad
        ylo, yhi = min(y.min(), 0.0), max(y.max(), 0.0)
        if sub != "whole run" and lam:             # the line fits in the zoom
            ylo, yhi = min(ylo, -lam * xhi), max(yhi, -lam * xlo)
        pad = 0.05 * (yhi - ylo)
        ax.set_xlim(xlo, xhi)
        ax.set_ylim(ylo - pad, yhi + pad)
        if lam:
            xx = np.array([xlo, xhi])
            ax.plot(xx, -lam * xx, "--", color="0.4", lw=1.0,
                    label=f"s_l = 0: e_l' = -{lam:g} e_l (Eq. 12)")
        ax.axhline(0, color="0.7", lw=0.8)
        ax.axvline(0, color="0.7", lw=0.8)
        ax.set_xlabel("e_l (rad)")
        ax.set_ylabel("e_l' (rad/s)")
        ax.set_title(sub, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0].plot(e[0], ed[0], "o", color="C3", label="start (t = 0)")
    for ax in axes:
        ax.plot(e[-1], ed[-1], "s", color="C2", label=f"end (t = {t[-1]:g} s)")
    axes[0].legend(loc="lower left", fontsize=8)
    axes[1].legend(loc="best", fontsize=8)
    fig.suptitle(title, fontsize=11)
    data.update({"e_l": e, "e_l_dot": ed})
    return fig, data


def _error_panel(bx, r, label):
    """|e_l| on a log scale with the paper's 2e-4 band inside the axis."""
    t = r.time
    e = np.abs(load_error(r))
    bx.semilogy(t, np.maximum(e, 1e-12), color="C3", lw=1.0, label=label)
    bottom = min(TRACKING_BAND / 3, 0.3 * e[t >= 0.05].min())
    bx.set_ylim(max(1e-7, bottom), 2 * max(e.max(), TRACKING_BAND))
    bx.axhline(TRACKING_BAND, color="k", ls="--", lw=0.9,
               label=f"{TRACKING_BAND:.0e} rad (paper's bound)".replace(
                   "e-0", "e-"))
    bx.axvline(TRACKING_CLAIM_TIME, color="0.4", ls=":", lw=0.9,
               label=f"t = {TRACKING_CLAIM_TIME:g} s")
    bx.set_xlabel("time (s)")
    bx.set_ylabel("|e_l| (rad)")
    bx.grid(True, which="both", alpha=0.3)
    return e


def draw_figure(number, runs):
    """Draw one figure from simulated runs.

    Parameters
    ----------
    number : int
        Figure number, 4 to 16.
    runs : dict
        Scenario name -> ``TimeResponseData`` (Table 3 gains).

    Returns
    -------
    fig : matplotlib.figure.Figure
    data : dict
        The arrays plotted, by label (what the tests check).
    """
    import matplotlib.pyplot as plt
    if number not in FIGURES:
        raise ValueError(f"figure {number} is not one of the paper's "
                         f"{min(FIGURES)}-{max(FIGURES)}")
    name, curves, ylabel, zoom = FIGURES[number]
    r = runs[name]
    t = r.time
    title = f"Fig. {number}: {CAPTIONS[number]}"
    if number in CAPTION_NOTES:
        title += "\n" + CAPTION_NOTES[number]
    data = {"time": t}
    if curves is None:                              # Fig. 7, phase plot
        return _phase_plot(r, title, data)
    if number == 16 and LONG_HOLD_RUN in runs:
        return _staircase_figure(r, runs[LONG_HOLD_RUN], title, data)
    two = zoom is not None
    fig, axes = plt.subplots(2 if two else 1, 1, figsize=(9, 6.5 if two
                                                          else 4.5),
                             layout="constrained", squeeze=False)
    ax = axes[0, 0]
    for sig, label in curves:
        y = _curve(r, sig)
        data[label] = y
        ax.plot(t, y, label=label, lw=1.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_title(title, fontsize=11, wrap=True)
    if zoom == "error":
        bx = axes[1, 0]
        data["|e_l|"] = _error_panel(bx, r, "|e_l| = |x1 - x1d|")
        bx.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    elif two:
        bx = axes[1, 0]
        sel = (t >= zoom[0]) & (t <= zoom[1])
        for sig, label in curves:
            bx.plot(t[sel], data[label][sel], lw=1.2, label=label)
        bx.set_xlabel("time (s)")
        bx.set_ylabel(ylabel)
        bx.set_title(f"zoom: {zoom[0]:g} to {zoom[1]:g} s", fontsize=10)
        if number == 4:
            bx.axvline(S_M_CLAIM_TIME, color="k", ls="--", lw=0.9,
                       label=f"{S_M_CLAIM_TIME:g} s (paper's claim)")
            bx.legend(loc="lower right")
        bx.grid(True, alpha=0.3)
    return fig, data


#: Hold time (s) of Fig. 16's long-hold variant: eight time constants of
#: Table 3's ``s_l`` decay (``k_l = 1``, Eq. 19), against the shipped 1 s.
LONG_HOLD = 8.0
#: Name of that run in the runs given to :func:`draw_figure`.
LONG_HOLD_RUN = "piecewise-long"


def long_hold_scenario(hold=LONG_HOLD):
    """``piecewise`` with every hold ``hold`` seconds long (same levels, the
    first step still at 0.5 s): the paper gives no hold times, and Fig. 16's
    verdict depends on them."""
    from functools import partial

    times = tuple(STAIRCASE[0][0] + hold * np.arange(len(STAIRCASE[0])))
    base = scenario("piecewise")
    return replace(base, name=LONG_HOLD_RUN, t_final=times[-1] + hold,
                   description=f"{base.description}, holds of {hold:g} s",
                   reference=partial(staircase_reference, times,
                                     STAIRCASE[1]))


def hold_end_errors(r):
    """``|e_l|`` at the end of each hold of a staircase run (just before
    each step after the first, and at the end of the run), in rad."""
    ref = r.outputs["theta_ref"]
    steps = np.nonzero(np.diff(ref) != 0)[0]          # last index before
    ends = [k for k in steps[1:]] + [ref.size - 1]
    return np.abs(load_error(r)[ends])


def _span(v):
    return f"{v.min():.2g}-{v.max():.2g}"


def _staircase_figure(r, long, title, data):
    """Fig. 16 twice: the shipped 1 s holds and :data:`LONG_HOLD` holds."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(13, 6.5), layout="constrained",
                             width_ratios=(1, 1.6))
    for col, (run, sub) in enumerate(((r, "shipped holds: 1 s"),
                                      (long, f"long holds: {LONG_HOLD:g} s"))):
        ax, bx = axes[0, col], axes[1, col]
        ax.plot(run.time, run.outputs["theta_ref"], lw=1.2,
                label="theta_ref (staircase)")
        ax.plot(run.time, run.outputs["theta_l"], lw=1.2,
                label="theta_l = x1")
        ax.set_ylabel("angle (rad)")
        ax.set_xlabel("time (s)")
        ax.set_title(sub, fontsize=10)
        ax.grid(True, alpha=0.3)
        e = _error_panel(bx, run, "|e_l| = |x1 - x1d|")
        if col == 0:
            data["theta_ref (staircase)"] = run.outputs["theta_ref"]
            data["theta_l = x1"] = run.outputs["theta_l"]
            data["|e_l|"] = e
        else:
            data["long: time"] = run.time
            data["long: |e_l|"] = e
    axes[0, 1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      fontsize=8)
    axes[1, 1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      fontsize=8)
    short, lng = hold_end_errors(r), hold_end_errors(long)
    fig.suptitle(f"{title}\nThe paper gives no hold times. |e_l| at the end "
                 f"of each hold: {_span(short)} rad with 1 s holds, "
                 f"{_span(lng)} rad with {LONG_HOLD:g} s holds (band "
                 f"{TRACKING_BAND:g} rad)", fontsize=10)
    return fig, data


@dataclass
class Reproduction:
    """What :func:`reproduce` made."""

    runs: dict                     # preset -> scenario -> response
    figures: dict = field(default_factory=dict)   # number -> (paths, data)
    claims: list = field(default_factory=list)
    #: preset -> the long ks22 run of the floor row (FLOOR_RUN s)
    long_runs: dict = field(default_factory=dict)
    #: Table 3 on the long-hold staircase (Fig. 16's second column)
    long_hold: object = None


#: The absolute band of "s_m at zero" that the README and
#: ``docs/reproduction.md`` use (rad/s), beside the relative 1 % of
#: ``max |s_m|``.
S_M_BAND = 1e-2
#: Length (s) of the long ``ks22`` run that gives the steady-state floor of
#: ``|e_l|`` (the last second is measured; the floor is periodic by then).
FLOOR_RUN = 20.0


def _sm_times(r, band=None):
    """(reaching time, time after which it stays) of ``|s_m| <= band``.

    ``band`` None: 1 % of max |s_m|. Both are counted from when the
    reference first moves: t = 0 on the sines, the first step (0.5 s) on
    the staircase. Before that step the loop rests on the reference and
    ``s_m`` only answers the load torque (about 3e-2 rad/s), so a time from
    t = 0 would read 0, a degenerate entry. The reaching time is that of the
    first entry after ``s_m`` has left the band.
    """
    s_m, ref = r.outputs["s_m"], r.outputs["theta_ref"]
    band = 0.01 * np.max(np.abs(s_m)) if band is None else band
    moved = np.nonzero(ref != ref[0])[0]
    k0 = max(int(moved[0]) - 1, 0) if moved.size else 0
    t, x = r.time[k0:], s_m[k0:]
    out = np.nonzero(np.abs(x) > band)[0]
    if out.size == 0:
        return 0.0, 0.0
    sel = t >= t[out[0]]
    return first_entry_time(t[sel], x[sel], band) - t[0], \
        settling_time(t, x, band, SETTLE_DWELL) - t[0]


def eq19_ratio(r, t_end=0.5):
    """``max |s_l(t)| / (|s_l(0)| e^{-k_l t})`` over the first time constant.

    Eq. (19) bounds ``|s_l(t)| <= |s_l(0)| e^{-k_l t}`` (the paper writes
    ``e^{-t}``, i.e. ``k_l = 1``); a ratio above 1 means the bound is
    violated. Measured over ``t <= min(1/k_l, t_end)``, the start-up where
    the bound is at stake (later the bound falls below the floor that the
    SMD lags leave, which says nothing about the start). NaN if ``s_l(0) =
    0`` (the staircase at rest: no bound to test)."""
    t, s = r.time, r.outputs["s_l"]
    if s[0] == 0:
        return math.nan
    k_l = r.params.get("k_l", 1.0)
    sel = t <= min(1.0 / k_l, t_end)
    return float(np.max(np.abs(s[sel]) / (abs(s[0]) * np.exp(-k_l * t[sel]))))


def claims(runs, torque_runs=None, long_runs=None):
    """Each quantitative claim of Section V against the runs.

    Length: one ``row`` per claim of Section V, in the paper's order, each with
    its definition beside it.

    Parameters
    ----------
    runs : dict
        Preset name -> scenario name -> response.
    torque_runs : dict, optional
        Preset name -> ``{'atan': resp, 'sign': resp}`` on one horizon, for
        the smoothness claim (the arctan of Eq. 28 against the bare sign).
        Default: the ``ks22`` runs, without the sign comparison.
    long_runs : dict, optional
        Preset name -> a long ``ks22`` run (:data:`FLOOR_RUN` seconds) for
        the steady-state floor of ``|e_l|``; that row is left out if None.

    Returns
    -------
    list of dict
        Rows with ``claim``, ``paper`` (the paper's value), ``unit``,
        ``definition`` and ``measured``: preset -> scenario -> value.
    """
    rows = []

    def row(claim, paper, unit, definition, fn, source=None, names=None):
        source = runs if source is None else source
        measured = {p: {n: fn(r) for n, r in per.items()
                        if names is None or n in names}
                    for p, per in source.items()}
        rows.append({"claim": claim, "paper": paper, "unit": unit,
                     "definition": definition, "measured": measured})

    since = ("counted from when the reference first moves (t = 0 on the "
             "sines, the first step at 0.5 s on piecewise)")
    absolute = f"{S_M_BAND:.0e} rad/s".replace("e-0", "e-")
    for tag, band, what in (("1 % of max", None, "1% of max |s_m|"),
                            (absolute, S_M_BAND, absolute)):
        row(f"s_m reaches zero (Fig. 4), band {tag}", f"< {S_M_CLAIM_TIME:g}",
            "s", f"first time |s_m| <= {what}, {since}",
            lambda r, b=band: _sm_times(r, b)[0])
        row(f"s_m stays at zero, band {tag}", f"after {S_M_CLAIM_TIME:g}",
            "s", f"time after which |s_m| <= {what} for good (and for "
            f"{SETTLE_DWELL:g} s), {since}",
            lambda r, b=band: _sm_times(r, b)[1])
    row("Eq. (19): |s_l| <= |s_l(0)| e^(-k_l t)", "<= 1", "",
        "max |s_l(t)| / (|s_l(0)| e^(-k_l t)) over t <= min(1/k_l, 0.5 s) "
        "(> 1: the bound is violated; s_l first grows from rest)", eq19_ratio,
        names=("ks22", "ks26", "ks36"))
    band, t_c = TRACKING_BAND, TRACKING_CLAIM_TIME
    b = f"{band:.0e}".replace("e-0", "e-")             # 2e-4
    row("x1 follows x1d (Fig. 10)", f"< {t_c:g}", "s",
        f"settling time of |e_l| <= {b} rad (in the band for good and "
        f"for at least {SETTLE_DWELL:g} s)",
        lambda r: settling_time(r.time, load_error(r), band,
                                SETTLE_DWELL))
    row(f"|e_l| < {b} after that", f"< {b}", "rad",
        f"max |e_l| over t >= {t_c:g} s",
        lambda r: max_abs_after(r.time, load_error(r), t_c))
    row("estimate follows delta_l (Figs. 8, 13, 15)", "follows", "",
        "max |delta_l - delta_l_hat| / max |delta_l| over t >= 0.3 s",
        lambda r: max_abs_after(r.time, r.outputs["delta_l"]
                                - r.outputs["delta_l_hat"], 0.3)
        / max_abs_after(r.time, r.outputs["delta_l"], 0.3),
        names=("ks22", "ks26", "ks36"))
    if long_runs:
        row("steady-state floor of |e_l| (long run)", f"< {b}", "rad",
            f"max |e_l| over the last second of a {FLOOR_RUN:g} s ks22 run "
            "(periodic by then: where the error stops decaying)",
            lambda r: max_abs_after(r.time, load_error(r), r.time[-1] - 1),
            source={p: {"ks22": r} for p, r in long_runs.items()})
    for lo, hi, tag in ((0.0, 0.5, "start-up, t < 0.5 s"),
                        (0.5, math.inf, "after 0.5 s")):
        def window(r, f, lo=lo, hi=hi):
            sel = (r.time >= lo) & (r.time <= hi)
            return f(r.time[sel], r.outputs["T_m"][sel])
        row(f"  T_m total variation, {tag}", "smooth", "N m/s",
            f"total variation of T_m per second, ks22, {tag} (default "
            "solver)", lambda r, w=window: w(r, total_variation),
            names=("ks22",))
        row(f"  T_m high-frequency share, {tag}", "", "",
            f"share of T_m power above 50 Hz, ks22, {tag}",
            lambda r, w=window: w(r, high_frequency_fraction),
            names=("ks22",))
    if torque_runs is None:
        torque_runs = {p: {"atan": per["ks22"]} for p, per in runs.items()}
    horizon = next(iter(next(iter(torque_runs.values())).values())).time[-1]
    tv = lambda r: total_variation(r.time, r.outputs["T_m"])
    hf = lambda r: high_frequency_fraction(r.time, r.outputs["T_m"])
    for kind, claim in (("atan", "control torque is smooth (Fig. 11)"),
                        ("sign", "  the same with bare sgn(s_m)")):
        src = {p: {"ks22": d[kind]} for p, d in torque_runs.items()
               if kind in d}
        if not src:
            continue
        row(claim, "smooth" if kind == "atan" else "chatters", "N m/s",
            f"total variation of T_m per second, ks22 over {horizon:g} s, "
            f"{'Eq. (28) arctan' if kind == 'atan' else 'bare sign'}", tv,
            source=src)
        row("  (its high-frequency content)", "", "",
            f"share of T_m power above 50 Hz, ks22 over {horizon:g} s, "
            f"{'arctan' if kind == 'atan' else 'bare sign'}", hf, source=src)
    return rows


def _fmt(v):
    if isinstance(v, float):
        if math.isinf(v):
            return format_time(v)
        if math.isnan(v):
            return "n/a"
        return f"{v:.3g}"
    return str(v)


def claims_markdown(rows):
    """The claims table as Markdown (one column per preset and scenario)."""
    cols = []
    for r in rows:
        for p, per in r["measured"].items():
            for n in per:
                if (p, n) not in cols:
                    cols.append((p, n))
    head = ["claim", "paper", "unit"] + [f"{p}: {n}" for p, n in cols]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["claim"], r["paper"], r["unit"]]
        for p, n in cols:
            v = r["measured"].get(p, {}).get(n)
            cells.append("" if v is None else _fmt(v))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines += [f"- *{r['claim'].strip()}*: {r['definition']}" for r in rows]
    return "\n".join(lines) + "\n"


CLAIM_SCENARIOS = ("ks22", "ks26", "ks36", "piecewise")

#: The bare sign makes the right-hand side discontinuous: Radau's Newton
#: iteration stalls on it, while an explicit RK45 steps through the chattering
#: (0.6 s of wall time for 0.2 s simulated). Both smoothings of the torque
#: comparison use these same settings, so the comparison is like for like.
TORQUE_SOLVER = {"method": "RK45", "rtol": 1e-5, "atol": 1e-6,
                 "max_steps": 2_000_000}


def _torque_run(preset, smoothing, horizon, engine):
    try:
        return simulate(smc_loop(preset, smoothing=smoothing),
                        scenario("ks22", t_final=horizon), engine=engine,
                        **TORQUE_SOLVER)
    except SimulationError:
        return None


def _own_file(name):
    """Whether a file name is one :func:`reproduce` writes."""
    return re.fullmatch(r"fig\d\d\.\w+|claims\.(md|json)", name) is not None


def _draw_all(rep, folder, formats, plt):
    runs = dict(rep.runs["paper"])
    if rep.long_hold is not None:
        runs[LONG_HOLD_RUN] = rep.long_hold
    for number in FIGURES:
        fig, data = draw_figure(number, runs)
        paths = []
        if folder is not None:
            for ext in formats:
                path = folder / f"fig{number:02d}.{ext}"
                fig.savefig(path, dpi=110)
                paths.append(path)
        plt.close(fig)
        rep.figures[number] = (paths, data)


def reproduce(out=None, presets=("paper", "tuned"), engine="compiled",
              sign_horizon=0.5, formats=("png", "svg"), progress=None):
    """Run the paper's scenarios, draw Figs. 4-16, measure the claims.

    Parameters
    ----------
    out : str or Path, optional
        Folder for ``fig04.png`` ... ``fig16.svg``, ``claims.md`` and
        ``claims.json`` (created if missing). None: draw and measure only.
    presets : sequence of str, optional
        Gain presets for the claims table; the figures use ``'paper'``.
    engine : str, optional
        Simulation engine (compiled: the step limit of the torque
        comparison needs it).
    sign_horizon : float, optional
        Horizon (s) of the arctan-vs-bare-sign torque comparison (run with
        :data:`TORQUE_SOLVER`; 0 skips it).
    formats : sequence of str, optional
        Figure file formats.
    progress : callable, optional
        Called with a short text before each stage.

    Returns
    -------
    Reproduction
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    presets = list(dict.fromkeys(["paper", *presets]))
    for p in presets:
        if p not in GAIN_PRESETS:
            raise ValueError(f"unknown gain preset {p!r}; known presets: "
                             f"{', '.join(GAIN_PRESETS)}")
    out = Path(out) if out is not None else None
    if out is not None:
        # refused before a minute of simulating, not after
        check_output_folder(out, _own_file, "reproduction folder")
    runs, torque_runs = {}, None
    for p in presets:
        loop = smc_loop(p)
        runs[p] = {}
        for name in CLAIM_SCENARIOS:
            if progress:
                progress(f"{p}: {name}")
            runs[p][name] = simulate(loop, name, engine=engine)
    if sign_horizon > 0:
        if progress:
            progress(f"arctan vs bare sign on ks22, {sign_horizon:g} s")
        # a run the solver gives up on is left out rather than guessed
        torque_runs = {p: {k: r for k in ("atan", "sign")
                           if (r := _torque_run(p, k, sign_horizon, engine))
                           is not None} for p in presets}
    if progress:
        progress(f"long runs: ks22 over {FLOOR_RUN:g} s, staircase with "
                 f"{LONG_HOLD:g} s holds")
    long_runs = {p: simulate(smc_loop(p), scenario("ks22", t_final=FLOOR_RUN),
                             engine=engine) for p in presets}
    rep = Reproduction(runs, long_runs=long_runs,
                       long_hold=simulate(smc_loop("paper"),
                                          long_hold_scenario(), engine=engine))
    rep.claims = claims(runs, torque_runs, long_runs)
    if out is None:
        _draw_all(rep, None, formats, plt)
        return rep
    # the folder is built beside out and switched in whole: a full disk or
    # a kill leaves the old figures, never a truncated one
    with output_folder(out, _own_file, "reproduction folder") as stage:
        _draw_all(rep, stage, formats, plt)
        (stage / "claims.md").write_text(claims_markdown(rep.claims))
        (stage / "claims.json").write_text(strict_json(rep.claims))
    for number, (paths, data) in rep.figures.items():
        rep.figures[number] = ([out / p.name for p in paths], data)
    return rep
