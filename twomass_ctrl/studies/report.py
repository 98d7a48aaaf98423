"""Baseline-vs-SMC comparison: one call, one HTML report.

:func:`compare` runs every controller on every scenario and over a K_s grid
(robustness), measures :data:`~twomass_ctrl.run.metrics.METRICS`, and returns a
:class:`Comparison` that shows as a table in Jupyter, converts to a pandas
DataFrame, plots, and writes ``report.html`` (self-contained: figures are
embedded PNGs, no external URL), ``metrics.csv`` and ``metrics.json``.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import math
import platform
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from .._version import __version__
from ..control.registry import CONTROLLERS, DEFAULT_CONTROLLERS, build_loop
from ..control.smc_loop import GAIN_PRESETS, smc_loop
from ..core.blocks import is_number
from ..core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, SimulationError
from ..core.files import output_folder, strict_json
from ..design.analysis import plant_bode
from ..model.drive import REPORT_DRIVE, DriveSpec
from ..model.frequency import loop_frequency
from ..model.plant import NOMINAL_PARAMS, PLANT_PARAMS
from ..paper import K_S_CHECKS, K_S_NOMINAL, TRACKING_BAND, k_s_grid
from ..run.metrics import METRICS, format_time, load_error
from ..run.plotting import clip_start_up, controller_styles, envelope
from ..run.requirements import (
    PAPER_REQUIREMENTS,
    Requirements,
    assess,
    conclusion,
    ranking,
    recommendation,
    requirement_list,
    room_text,
)
from ..run.scenarios import Scenario, as_scenario, scenario, scenario_names
from ..run.simulate import precompile, simulate, simulate_batch
from .sweeps import default_space
from .sweeps import sweep as run_sweep

__all__ = ["DEFAULT_SCENARIOS", "DEFAULT_STRESS", "DEFAULT_ROBUST_K_S",
           "Comparison",
           "compare", "REPORT_FILES"]

#: The paper's runs and the staircase twice: through the trajectory
#: generator (judged, a settling window after each step) and as ideal
#: steps (:data:`DEFAULT_STRESS`).
DEFAULT_SCENARIOS = ("ks22", "ks26", "ks36", "piecewise-limited",
                     "piecewise")
#: Shown but not judged by the recommendation: ideal steps ask for an
#: infinite acceleration, which no drive's profile generator makes.
DEFAULT_STRESS = ("piecewise",)
DEFAULT_ROBUST_K_S = k_s_grid(10)
#: How much better than the next a value must be for a star (a share).
STAR_MARGIN = 0.10
#: The files a report folder holds (anything else there is refused).
REPORT_FILES = ("report.html", "metrics.csv", "metrics.json")

#: Metrics of the per-scenario summary tables (smaller is better for all).
SUMMARY_METRICS = ["RMS e_l", "max|e_l| t>=2s", "t_settle 2e-4",
                   "peak|T_m|", "RMS T_m", "TV T_m", "HF T_m", "peak|T_sp|"]
#: Stiffnesses of the frequency-domain band (N m/rad).
FREQUENCY_K_S = K_S_CHECKS
#: Robustness measure per K_s.
ROBUST_METRIC = "max|e_l| t>=2s"
#: Parameter sets of the default robustness sweep (``--sweep-n``), and
#: what it reports.
DEFAULT_SWEEP_N = 24
SWEEP_METRICS = ("RMS e_l", "max|e_l| t>=2s", "peak|T_m|")
SWEEP_QUANTILES = (50, 90, 99)


@dataclass
class Comparison:
    """Result of :func:`compare`.

    Attributes
    ----------
    runs : dict
        ``(controller, scenario) -> TimeResponseData``.
    metrics : dict
        ``(controller, scenario) -> {metric: value}``.
    robustness : dict
        ``controller -> [(K_s, value or None, diverged_at or None)]``.
    sweep : SweepResult or None
        The robustness sweep (:func:`twomass_ctrl.studies.sweeps.sweep` over
        :func:`~twomass_ctrl.studies.sweep_space.default_space`), if one was run.
    settings : dict
        Everything needed to reproduce the runs.
    wall_time : float
        Seconds the comparison took.
    drive : DriveSpec or None
        The drive every controller ran on (None: each as built).
    drives : dict
        ``controller -> DriveSpec`` read back from each loop.
    frequency : dict
        ``controller -> LoopFrequency`` (:mod:`twomass_ctrl.model.frequency`).
    requirement_values : Requirements
        The numbers the runs are judged by (default the paper's; a drive
        file's ``[requirements]``).
    stress : tuple of str
        Scenarios shown but left out of the recommendation (ideal steps:
        a stress row no drive's profile generator makes).
    plant_params : dict or None
        The true plant of the Bode plot (None: Table 2).
    title : str
        The drive's name, shown in the heading (a drive file's ``name``).
    ideal : Comparison or None
        "What the ideal world would say": the same plant, duty and
        requirements on the ideal drive (continuous time, exact states,
        the same torque limit), each family designed for *that* drive
        (:func:`twomass_ctrl.studies.drive_report.report_for_drive`); the
        recommendation and the ranking show it as a second column.
    """

    controllers: list
    scenarios: list
    runs: dict
    metrics: dict
    robustness: dict
    settings: dict
    wall_time: float = 0.0
    sweep: object = None
    _figures: dict = field(default_factory=dict, repr=False)
    scenario_objects: dict = field(default_factory=dict, repr=False)
    drives: dict = field(default_factory=dict, repr=False)
    drive: DriveSpec | None = None
    frequency: dict = field(default_factory=dict, repr=False)
    frequency_notes: dict = field(default_factory=dict, repr=False)
    _assessment: dict | None = field(default=None, repr=False)
    requirement_values: Requirements = PAPER_REQUIREMENTS
    stress: tuple = ()
    plant_params: dict | None = None
    title: str = ""
    ideal: Comparison | None = None

    # ---------------------------------------------------------------- tables
    def summary(self):
        """Per scenario, per controller, the :data:`SUMMARY_METRICS`:
        ``{scenario: {controller: {metric: value}}}`` (no worst case over
        unlike scenarios)."""
        return {s: {c: {m: self.metrics[(c, s)][m] for m in SUMMARY_METRICS}
                    for c in self.controllers} for s in self.scenarios}

    def best(self):
        """``{(scenario, metric): controller}`` where one controller is
        clearly best: only among the controllers that meet every
        requirement on that scenario, and only where its value is more
        than :data:`STAR_MARGIN` better than the next one's (a near tie
        marks nobody, nor does a scenario nobody passes)."""
        a = self.requirements()
        res = {}
        for s, table in self.summary().items():
            ok = [c for c in self.controllers
                  if all(p for _, _, p in a[(c, s)].values())]
            for m in SUMMARY_METRICS:
                vals = sorted((table[c][m], c) for c in ok)
                if len(vals) == 1 or (vals and vals[0][0] < (
                        1 - STAR_MARGIN) * vals[1][0]):
                    res[(s, m)] = vals[0][1]
        return res

    def T_max(self, controller):
        """The torque limit (N m) the controller's runs had (its loop's
        drive; inf without one)."""
        d = self.drives.get(controller)
        return math.inf if d is None else d.T_max

    def requirements(self):
        """:func:`twomass_ctrl.run.requirements.assess` of every run."""
        if self._assessment is None:
            self._assessment = assess(self)
        return self._assessment

    def conclusion(self):
        """The conclusion, computed from the requirements and metrics
        (:func:`twomass_ctrl.run.requirements.conclusion`)."""
        return conclusion(self, self.requirements())

    @property
    def judged(self) -> list:
        """The scenarios the recommendation is made on (all but the
        stress rows)."""
        return [s for s in self.scenarios if s not in self.stress]

    def ranking(self):
        """Every controller from the best to the worst over the judged
        scenarios, with its failures
        (:func:`twomass_ctrl.run.requirements.ranking`)."""
        return ranking(self.requirements(), self.controllers, self.judged)

    def recommendation(self) -> str:
        """The one recommendation the report opens with
        (:func:`twomass_ctrl.run.requirements.recommendation`)."""
        return recommendation(self.requirements(), self.controllers,
                              self.judged)

    def _ideal_cells(self, controller):
        # the ideal world's verdict on the same controller name, as cells
        if self.ideal is None:
            return ""
        r = {x["controller"]: x for x in self.ideal.ranking()}.get(
            controller)
        if r is None:
            return "<td>-</td><td>-</td>"
        room = room_text(r["margin"])
        s, k = r["binding"]
        return (f"<td>{'yes' if r['passes'] else 'no'}</td><td>{room} "
                f"({html.escape(k)} on {html.escape(s)})</td>")

    def _ranking_html(self):
        rows = []
        for i, r in enumerate(self.ranking(), 1):
            s, k = r["binding"]
            room = room_text(r["margin"])
            # the worst four, one a line (a long list would widen the page)
            worst = r["failures"]
            fails = "<br>".join(
                f"{html.escape(q)} on {html.escape(sc)}: {_fmt(v)} "
                f"(limit {_fmt(lim)})" for sc, q, v, lim in worst[:4])
            if len(worst) > 4:
                fails += f"<br>and {len(worst) - 4} more"
            fails = f"<small>{fails}</small>" if fails else ""
            rows.append(f"<tr><td>{i}</td><td>{html.escape(r['controller'])}"
                        f"</td><td>{'yes' if r['passes'] else 'no'}</td>"
                        f"<td>{room} ({html.escape(k)} on {html.escape(s)})"
                        f"</td><td>{fails or '-'}</td>"
                        f"{self._ideal_cells(r['controller'])}</tr>")
        stress = (f"<p>Not judged (stress rows): "
                  f"{html.escape(', '.join(self.stress))}.</p>"
                  if self.stress else "")
        ideal, ideal_head = "", ""
        if self.ideal is not None:
            ideal = ("<p>What the ideal world would say (the same plant, "
                     "duty and requirements on the ideal drive: "
                     f"{html.escape(self.ideal.drive.describe())}; each "
                     "family designed for that drive): <b>"
                     + html.escape(self.ideal.recommendation())
                     + "</b></p>")
            ideal_head = ("<th>ideal drive:<br>meets all</th><th>ideal "
                          "drive:<br>room (tightest)</th>")
        return ("<p><b>" + html.escape(self.recommendation()) + "</b></p>"
                + ideal +
                "<p>Ranking over the judged scenarios: a controller's room "
                "is its smallest limit/value over every requirement of "
                "every scenario: above 1 it passes with that room, below 1 "
                "it fails by the inverse, on the requirement and scenario "
                "named.</p>"
                "<div class='wide'><table><tr><th>#</th><th>controller</th>"
                "<th>meets all</th><th>room (tightest)</th><th>failures "
                "(value, limit; units as in Requirements)</th>"
                + ideal_head + "</tr>" + "".join(rows) + "</table></div>"
                + stress)

    # C901: one record per run kind; to split with the report (issue 23, item
    # 5)
    def records(self):  # noqa: C901
        """Every number of the report as flat records (CSV/JSON rows)."""
        rows = []

        # PLR0913: one metrics row's fields
        def row(table, c, scen, metric, value, K_s=None, diverged_at=None,  # noqa: PLR0913
                limit=None, passed=None, unit=None):
            rows.append({"table": table, "controller": c, "scenario": scen,
                         "K_s": K_s, "metric": metric, "value": value,
                         "unit": unit, "diverged_at": diverged_at,
                         "limit": limit, "passed": passed})
        for (c, s), ms in self.metrics.items():
            for m, v in ms.items():
                row("scenario", c, s, m, v, unit=METRICS[m][1] or None)
        units = {q.key: q.unit for q in self._requirement_list()}
        for (c, s), res in self.requirements().items():
            for key, (v, lim, ok) in res.items():
                row("requirement", c, s, key, None if v != v else v,
                    limit=lim, passed=ok, unit=units[key])
        for c, pts in self.robustness.items():
            for k, v, d in pts:
                row("robustness", c, self._robust_label(), ROBUST_METRIC, v,
                    K_s=k, diverged_at=d, unit=METRICS[ROBUST_METRIC][1])
        for c, fr in self.frequency.items():
            for i, k in enumerate(fr.K_s):
                for m, v in _frequency_values(fr, i).items():
                    row("frequency", c, "linearised at rest", m, v,
                        K_s=float(k))
        if self.ideal is not None:
            for r in self.ideal.records():
                if r["table"] in ("scenario", "requirement", "robustness"):
                    rows.append({**r, "table": "ideal " + r["table"]})
        if self.sweep is not None:
            for m in self.sweep.metrics:
                for c, qs in self.sweep.percentiles(m, SWEEP_QUANTILES
                                                    ).items():
                    for q, v in qs.items():
                        row("sweep", c, f"ks22, p{q} over "
                            f"{self.sweep_runs(c)} runs", m,
                            None if v != v else v)
        return rows

    def sweep_runs(self, controller):
        """Successful sweep runs of a controller."""
        return self.sweep.counts()[controller].get("ok", 0)

    def _sweep_html(self):
        sw = self.sweep
        head = "".join(f"<th>{html.escape(m)}<br><small>p50 / p90 / p99"
                       "</small></th>" for m in sw.metrics)
        rows = []
        for c in sw.controllers:
            cells = []
            for m in sw.metrics:
                q = sw.percentiles(m, SWEEP_QUANTILES)[c]
                cells.append("<td>" + " / ".join(
                    f'<span data-value="{_num(v)}">{_fmt(v)}</span>'
                    for v in q.values()) + "</td>")
            counts = sw.counts()[c]
            bad = sum(v for k, v in counts.items() if k != "ok")
            rows.append(f"<tr><th>{html.escape(c)}</th>{''.join(cells)}"
                        f"<td>{bad} of {sum(counts.values())}</td></tr>")
        space = html.escape(", ".join(
            f"{k} {v[0]} {', '.join(f'{x:g}' for x in v[1:])}"
            for k, v in self.settings["sweep"]["space"].items()))
        return (f"<p>{len({r['run'] for r in sw.rows})} parameter sets "
                f"(Latin hypercube, seed {self.settings['sweep']['seed']})"
                f" over {space}, on the ks22 reference and load shape, "
                "every controller on every set. Percentiles over the "
                "successful runs; failed runs counted apart.</p>"
                f"<div class='wide'><table class='sweep'><tr><th>controller"
                f"</th>{head}<th>failed runs</th></tr>{''.join(rows)}"
                "</table></div>")

    def to_pandas(self):
        """The per-scenario metrics as a DataFrame (needs pandas)."""
        import pandas as pd
        df = pd.DataFrame([{"controller": c, "scenario": s, **ms}
                           for (c, s), ms in self.metrics.items()])
        return df.set_index(["controller", "scenario"])

    def _summary_html(self, scenarios=None):
        best = self.best()
        head = "".join(f"<th>{html.escape(m)}{_unit(METRICS[m][1])}</th>"
                       for m in SUMMARY_METRICS)
        out = []
        for s in scenarios or self.scenarios:
            body = []
            for c in self.controllers:
                cells = []
                for m in SUMMARY_METRICS:
                    v = self.metrics[(c, s)][m]
                    if best.get((s, m)) == c:
                        cells.append(f'<td class="best" data-value='
                                     f'"{_num(v)}"><b>{_fmt(v)}</b> '
                                     "&#9733;</td>")
                    else:
                        cells.append(f'<td data-value="{_num(v)}">'
                                     f"{_fmt(v)}</td>")
                body.append(f"<tr><th>{html.escape(c)}</th>"
                            f"{''.join(cells)}</tr>")
            out.append(f"<h3 id='summary-{_anchor(s)}'>{html.escape(s)}"
                       "</h3><div class='wide'><table class='summary'>"
                       f"<tr><th>controller</th>{head}</tr>{''.join(body)}"
                       "</table></div>")
        return "".join(out)

    def _requirement_list(self):
        return requirement_list(self.requirement_values)

    def _robust_label(self):
        return f"{self.settings.get('robust scenario', 'ks22')} reference, " \
            "K_s swept"

    def _requirements_html(self):
        a = self.requirements()
        reqs = self._requirement_list()
        units = {q.key: q.unit for q in reqs}
        defs = "".join(f"<li><b>{html.escape(q.key)}</b>: {html.escape(q.text)}"
                       f" ({html.escape(q.source)})</li>"
                       for q in reqs)
        head = "".join(f"<th>{html.escape(s)}</th>" for s in self.scenarios)
        rows = []
        for c in self.controllers:
            cells = []
            for s in self.scenarios:
                res = a[(c, s)]
                ok = all(p for _, _, p in res.values())
                lines = "<br>".join(
                    f"{html.escape(k)} <span data-value='{_num(v)}'>"
                    f"{_fmt(v)}</span>"
                    f"{'' if units[k] == 'fraction' else ' ' + units[k]} "
                    f"{'&#10003;' if p else '&#10007;'}"
                    for k, (v, _, p) in res.items() if v == v)
                cls = "pass" if ok else "fail"
                cells.append(f"<td class='{cls}'><b>{'pass' if ok else 'fail'}"
                             f"</b><br><small>{lines}</small></td>")
            rows.append(f"<tr><th>{html.escape(c)}</th>{''.join(cells)}"
                        "</tr>")
        return (f"<ul>{defs}</ul><div class='wide'><table class='req'><tr>"
                f"<th>controller</th>{head}</tr>{''.join(rows)}</table>"
                "</div>")

    def _frequency_html(self):
        rows = []
        for c, fr in self.frequency.items():
            vals = [_frequency_values(fr, i) for i in range(len(fr.K_s))]

            def rng(m):
                xs = [v[m] for v in vals]
                fin = [x for x in xs if x is not None]
                if not fin:
                    return "<td>none</td>"
                lo, hi = min(fin), max(fin)
                return (f"<td><span data-value='{_num(lo)}'>{_fmt(lo)}</span>"
                        f" to <span data-value='{_num(hi)}'>{_fmt(hi)}"
                        "</span></td>")
            bad = [f"{k:g}" for k, ok in zip(fr.K_s, fr.stable) if not ok]
            stable = "yes" if not bad else \
                f"no (unstable at K_s = {', '.join(bad)})"
            rows.append(f"<tr><th>{html.escape(c)}</th><td>{stable}</td>"
                        + "".join(rng(m) for m in FREQUENCY_COLUMNS)
                        + "</tr>")
        head = "".join(f"<th>{html.escape(m)}</th>"
                       for m in FREQUENCY_COLUMNS)
        notes = "".join(f"<li>{html.escape(c)}: {html.escape(n)}</li>"
                        for c, n in self.frequency_notes.items())
        ks = ", ".join(f"{k:g}" for k in FREQUENCY_K_S)
        return (f"<p>Every loop linearised at rest (control.linearize, the "
                f"loop cut at the motor torque), the plant exact at true K_s"
                f" = {ks} N m/rad; ranges over those stiffnesses. A sampled "
                "loop is analysed in discrete time: its controller's "
                "discrete linearisation (samples, delay, speed estimators), "
                "the plant side discretised exactly for the held torque "
                "(zero-order hold), margins on the unit circle up to the "
                "Nyquist frequency. A gain "
                "margin below 0 dB is a gain-reduction margin (the loop "
                "is stable and loses stability if its gain falls by that "
                "much); with unstable controller poles the classical "
                "margins do not decide stability, the closed-loop poles "
                "do. For the SMC this is its small-signal behaviour at "
                "rest only.</p>"
                f"<div class='wide'><table class='freq'><tr><th>controller"
                f"</th><th>stable over the band</th>{head}</tr>"
                f"{''.join(rows)}</table></div>"
                + (f"<ul>{notes}</ul>" if notes else ""))

    def _repr_html_(self):
        return self._summary_html()

    def __repr__(self):
        width = max(len(c) for c in self.controllers) + 2
        lines = []
        for s in self.scenarios:
            lines.append(f"{s}:")
            lines.append(" " * width + "  ".join(f"{m:>15s}" for m in
                                                 SUMMARY_METRICS))
            for c in self.controllers:
                lines.append(f"{c:<{width}}" + "  ".join(
                    f"{_fmt(self.metrics[(c, s)][m]):>15s}"
                    for m in SUMMARY_METRICS))
        lines += ["", self.recommendation(), *self.conclusion()]
        if self.ideal is not None:
            lines += ["", "What the ideal world would say: "
                      + self.ideal.recommendation(), *self.ideal.conclusion()]
        return "\n".join(lines)

    # ---------------------------------------------------------------- plots
    def plot(self, scenario_name):
        """Overlay of every controller on one scenario (4 panels), one
        legend beside the axes."""
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True,
                                 layout="constrained")
        styles = controller_styles(self.controllers)
        for i, c in enumerate(self.controllers):
            r = self.runs[(c, scenario_name)]
            t = r.time
            st = {k: v for k, v in styles[c].items() if k != "marker"}
            # each line cut to its envelope (plotting.envelope): the same
            # picture, a tenth of the drawing on a 4 kHz drive's runs
            if i == 0:
                axes[0].plot(*envelope(t, r.outputs["theta_ref"]), color="k",
                             lw=1.6, alpha=0.35, label="theta_ref")
            axes[0].plot(*envelope(t, r.outputs["theta_l"]), lw=1.1,
                         label=c, **st)
            axes[1].semilogy(*envelope(t, np.maximum(np.abs(load_error(r)),
                                                     1e-9)), lw=1.0, **st)
            axes[2].plot(*envelope(t, r.outputs["T_m"]), lw=1.0, **st)
            axes[3].plot(*envelope(t, r.outputs["T_sp"]), lw=1.0, **st)
        for ax, lab in zip(axes, ("theta_l (rad)", "|e_l| (rad)",
                                  "T_m (N m)", "T_sp (N m)")):
            ax.set_ylabel(lab)
            ax.grid(True, alpha=0.3)
        axes[1].axhline(TRACKING_BAND, color="k", ls=":", lw=0.8,
                        label=f"{TRACKING_BAND:g} rad band")
        lo = min(TRACKING_BAND / 10, axes[1].get_ylim()[0])
        axes[1].set_ylim(max(lo, 1e-9), None)
        axes[-1].set_xlabel("time (s)")
        h0, l0 = axes[0].get_legend_handles_labels()
        h1, l1 = axes[1].get_legend_handles_labels()
        fig.legend(h0 + h1, l0 + l1, loc="outside right upper", fontsize=8)
        sc = self.scenario_objects.get(scenario_name) or \
            scenario(scenario_name)
        # on the axes, not the figure: a suptitle runs under the legend
        axes[0].set_title(f"{scenario_name}: {sc.description}", fontsize=9)
        clip_start_up(axes[2], [self.runs[(c, scenario_name)].outputs[
                                           "T_m"]
                                    for c in self.controllers])
        return fig

    def plot_frequency(self):
        """``|e_l/T_L|`` and ``|S|`` in dB over the K_s band (shaded), the
        nominal line, and the closed-loop poles."""
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.5),
                                 layout="constrained")
        styles = controller_styles(self.frequency)
        for c, fr in self.frequency.items():
            col, ls = styles[c]["color"], styles[c]["linestyle"]
            mid = int(np.argmin(np.abs(fr.K_s - K_S_NOMINAL)))
            for ax, data in ((axes[0], fr.dist), (axes[1], fr.sens)):
                db = 20 * np.log10(np.maximum(data, 1e-300))
                ax.fill_between(fr.omega, db.min(0), db.max(0), color=col,
                                alpha=0.12, lw=0)
                ax.semilogx(fr.omega, db[mid], color=col, ls=ls, lw=1.0,
                            label=c)
            for k, p in zip(fr.K_s, fr.poles):
                axes[2].plot(p.real, p.imag, styles[c]["marker"],
                             color=col, ms=4, mfc="none",
                             label=c if k == fr.K_s[0] else None)
        axes[0].set_ylabel("|e_l / T_L| (dB re 1 rad/(N m))")
        axes[1].set_ylabel("|S| at the plant input (dB)")
        for ax in axes[:2]:
            ax.set_xlabel("frequency (rad/s)")
            ax.grid(True, which="both", alpha=0.3)
        axes[1].axhline(6.0, color="k", ls=":", lw=0.8,
                        label="6 dB (|S| peak rule)")
        axes[2].set_xscale("symlog", linthresh=1.0)
        axes[2].set_xlabel("Re (1/s, symlog)")
        axes[2].set_ylabel("Im (rad/s)")
        axes[2].grid(True, alpha=0.3)
        axes[2].set_title("closed-loop poles, K_s = "
                          + ", ".join(f"{k:g}" for k in FREQUENCY_K_S),
                          fontsize=9)
        axes[0].set_title("load-torque rejection (band: K_s range, line: "
                          "30)", fontsize=9)
        axes[1].set_title("input sensitivity", fontsize=9)
        h, lab = axes[1].get_legend_handles_labels()
        fig.legend(h, lab, loc="outside right upper", fontsize=8)
        return fig

    def plot_robustness(self):
        """``max |e_l|`` over t >= 2 s against the true K_s."""
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
        styles = controller_styles(self.robustness)
        for c, pts in self.robustness.items():
            ks = [k for k, v, _ in pts if v is not None]
            ax.semilogy(ks, [v for _, v, _ in pts if v is not None],
                        label=c, mfc="none", **styles[c])
            for k, v, d in pts:
                if d is not None:
                    ax.annotate(f"diverged at {d:.2f} s", (k, 1.0),
                                rotation=90, fontsize=7)
        ax.axvline(K_S_NOMINAL, color="0.5", ls=":", lw=0.8)
        ax.set_xlabel(f"true K_s (N m/rad); nominal {K_S_NOMINAL:g}")
        ax.set_ylabel("max |e_l| over t >= 2 s (rad)")
        ax.set_title("Robustness over the stiffness range (sine reference, "
                     "T_L = 0.35 sin 2 pi t)", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        fig.legend(loc="outside right upper", fontsize=8)
        return fig

    # ---------------------------------------------------------------- files
    def write(self, out):
        """Write ``report.html``, ``metrics.csv``, ``metrics.json`` in ``out``.

        The folder is built beside ``out`` and switched in as a whole
        (:func:`twomass_ctrl.core.files.output_folder`), so an existing report
        is replaced whole or left as it was; a folder that holds files other
        than a report's is refused (``ValueError``).
        """
        out = Path(out)
        records = self.records()
        with output_folder(out, lambda n: n in REPORT_FILES,
                           "report folder") as tmp:
            (tmp / "metrics.json").write_text(strict_json(
                {"schema": _JSON_SCHEMA, "settings": self.settings,
                 "records": records}))
            import csv
            with open(tmp / "metrics.csv", "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(records[0]))
                w.writeheader()
                for row in records:
                    w.writerow({k: ("" if v is None else v)
                                for k, v in row.items()})
            (tmp / "report.html").write_text(self.to_html())
        return out / "report.html"

    def to_html(self):
        """The whole report as one self-contained HTML page."""
        import matplotlib.pyplot as plt

        sections = []

        def section(key, title, body):
            sections.append((key, title, body))
        drive = (self.drive.describe() if self.drive is not None else
                 "each loop as built (not checked equal)")
        section("recommendation", "Recommendation", self._ranking_html())
        section("conclusion", "Conclusion", "<ul>" + "".join(
            f"<li>{html.escape(line)}</li>" for line in self.conclusion())
            + "</ul>")
        if self.ideal is not None:
            section("ideal", "The ideal world", "<p>The same controller "
                    "families, plant, duty and requirements on "
                    f"{html.escape(self.ideal.drive.describe())}, each "
                    "family designed for that drive "
                    f"({html.escape(self.settings.get('ideal designs', ''))}"
                    "):</p>" + self.ideal._requirements_html() + "<ul>"
                    + "".join(f"<li>{html.escape(line)}</li>"
                              for line in self.ideal.conclusion()) + "</ul>")
        section("requirements", "Requirements",
                "<p>Pass/fail per controller and scenario (values measured "
                "from the runs; units: tracking rad, smooth and off limit "
                "fractions, shaft N m).</p>" + self._requirements_html())
        section("summary", "Summary per scenario",
                "<p>Smaller is better; &#9733; marks the best value in its "
                "column among the controllers that meet every requirement "
                "on the scenario, where it is more than "
                f"{STAR_MARGIN:.0%} better than the next (a near tie, or a "
                "scenario nobody passes, marks nothing).</p>"
                + self._summary_html())
        parts = []
        for s in self.scenarios:
            fig = self.plot(s)
            parts.append(f"<h3 id='run-{_anchor(s)}'>{html.escape(s)}</h3>"
                         + self._scenario_table(s)
                         + _img(fig, f"{s}: theta_l, |e_l|, T_m, T_sp"))
            plt.close(fig)
        section("scenarios", "Per scenario", "".join(parts))
        if self.frequency:
            fig = self.plot_frequency()
            section("frequency", "Frequency domain", self._frequency_html()
                    + _img(fig, "disturbance rejection, sensitivity, poles"))
            plt.close(fig)
        if self.robustness:
            fig = self.plot_robustness()
            section("robustness", "Robustness", self._robust_table()
                    + _img(fig, "robustness"))
            plt.close(fig)
        if self.sweep is not None:
            fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
            self.sweep.plot_cdf(self.sweep.metrics[0], ax=ax)
            ax.set_title(f"{self.sweep.metrics[0]} over the sweep "
                         "(empirical CDF)", fontsize=10)
            section("sweep", "Robustness sweep", self._sweep_html()
                    + _img(fig, "sweep CDF"))
            plt.close(fig)
        cplt = plant_bode(self.plant_params)
        cplt.figure.set_size_inches(8, 6)
        section("plant", "Plant", _img(cplt.figure, "Bode plot of the plant"))
        plt.close(cplt.figure)
        section("metrics", "Metrics", "<ul>" + "".join(
            f"<li><b>{html.escape(m)}</b>{_unit(u)}: {html.escape(d)}</li>"
            for m, (_, u, d) in METRICS.items()) + "</ul>")
        section("settings", "Settings", self._settings_html())
        toc = "".join(f"<li><a href='#{k}'>{html.escape(t)}</a></li>"
                      for k, t, _ in sections)
        head = (f"<h1>twomass_ctrl: which controller for "
                f"{html.escape(self.title) if self.title else 'this drive'}"
                f"?</h1>"
                f"<p><b>Drive</b> (every controller alike): "
                f"{html.escape(drive)}.</p>"
                f"<p>{len(self.runs)} runs and "
                f"{sum(len(v) for v in self.robustness.values())} "
                f"robustness runs in {self.wall_time:.1f} s"
                + (f"; the ideal drive's column {len(self.ideal.runs)} and "
                   f"{sum(len(v) for v in self.ideal.robustness.values())}"
                   f" in {self.ideal.wall_time:.1f} s"
                   if self.ideal is not None else "") + ".</p>"
                f"<nav><b>Contents</b><ol>{toc}</ol></nav>")
        body = "\n".join(f"<h2 id='{k}'>{html.escape(t)}</h2>{b}"
                         for k, t, b in sections)
        style = ("body{font-family:sans-serif;max-width:1200px;margin:auto;"
                 "padding:1em}table{border-collapse:collapse;margin:0.5em 0}"
                 "td,th{border:1px solid #bbb;padding:3px 6px;"
                 "text-align:right;white-space:nowrap;font-size:13px}"
                 "td.best{background:#e3f4e3}td.pass{background:#e3f4e3}"
                 "td.fail{background:#fbe4e4}td.pass,td.fail{text-align:left}"
                 "div.wide{max-width:100%;overflow-x:auto}"
                 "img{max-width:100%}pre{background:#f6f6f6;padding:1em;"
                 "overflow-x:auto}")
        return ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
                "<meta name='viewport' content='width=device-width'>"
                "<title>twomass_ctrl comparison report</title>"
                f"<style>{style}</style></head><body>"
                + head + body + "</body></html>\n")

    def _settings_html(self):
        st = self.settings
        rows = []
        for c in self.controllers:
            gains = st["gains"].get(c, {})
            text = ", ".join(f"{k} = {_gain(v)}" for k, v in gains.items())
            rows.append(f"<tr><th>{html.escape(c)}</th><td style='text-align:"
                        f"left;white-space:normal'>"
                        f"{html.escape(st['controllers'][c])}<br><small>"
                        f"{html.escape(text)}</small></td></tr>")
        scen = "".join(f"<li><b>{html.escape(k)}</b>: {html.escape(v)}</li>"
                       for k, v in st["scenarios"].items())
        nominal = ", ".join(f"{k} = {v:g}" for k, v in st["nominal"].items())
        solver = st["solver"]
        versions = ", ".join(f"{k} {v}" for k, v in st["versions"].items())
        undefined = st.get("undefined metrics") or {}
        undefined = "" if not undefined else (
            "<p>Undefined (nan in the tables, null in the JSON):</p><ul>"
            + "".join(f"<li>{html.escape(k)}: {html.escape(v)}</li>"
                      for k, v in undefined.items()) + "</ul>")
        return (f"{undefined}"
                f"<p>Controllers and their own parameters (the plant's "
                f"true parameters are each scenario's):</p><div class='wide'>"
                f"<table>{''.join(rows)}</table></div>"
                f"<p>Nominal model of every controller: {nominal}.</p>"
                f"<p>Scenarios:</p><ul>{scen}</ul>"
                f"<p>Solver: {solver['method']}, rtol {solver['rtol']:g}, "
                f"atol {solver['atol']:g}; engine {st['engine']}.</p>"
                f"<p>Versions: {html.escape(versions)}.</p><p>Everything, "
                "with the gain presets, is in metrics.json under "
                "'settings'.</p>")

    def _scenario_table(self, s):
        # two tables, the load error's and the torques', each narrower
        # than the page (one table of 13 columns hid the shaft's)
        names = list(METRICS)
        parts = []
        for group in ([m for m in names if "T_" not in m],
                      [m for m in names if "T_" in m]):
            head = "".join(f"<th>{html.escape(m)}{_unit(METRICS[m][1])}"
                           "</th>" for m in group)
            rows = "".join(
                f"<tr><th>{html.escape(c)}</th>" + "".join(
                    f'<td data-value="{_num(self.metrics[(c, s)][m])}">'
                    f"{_fmt(self.metrics[(c, s)][m])}</td>" for m in group)
                + "</tr>" for c in self.controllers)
            parts.append(f"<div class='wide'><table class='scenario'><tr>"
                         f"<th>controller</th>{head}</tr>{rows}</table>"
                         "</div>")
        return "".join(parts)

    def _robust_table(self):
        ks = [k for k, _, _ in next(iter(self.robustness.values()))]
        head = "".join(f"<th>{k:.1f}</th>" for k in ks)
        rows = []
        for c, pts in self.robustness.items():
            cells = "".join(
                f'<td data-value="{_num(v)}">{_fmt(v)}</td>' if d is None
                else f'<td class="diverged">diverged at {d:.3f} s</td>'
                for _, v, d in pts)
            rows.append(f"<tr><th>{html.escape(c)}</th>{cells}</tr>")
        return (f"<p>{ROBUST_METRIC} (rad) against the true K_s "
                "(N m/rad):</p><div class='wide'><table class='robustness'>"
                f"<tr><th>controller</th>{head}</tr>{''.join(rows)}</table>"
                "</div>")


def _fmt(v):
    if v is None:
        return ""
    v = float(v)                 # np.float64 prints as its value, not repr
    if math.isinf(v):
        return format_time(v, unit="") if v > 0 else "-inf"
    return f"{v:.4g}"


#: What metrics.json's parts mean (its first key): a note for a reader of
#: the file, not data.
_JSON_SCHEMA = {
    "settings": "what was run: controllers (with their gains), scenarios, "
                "the robustness pass, the drive, the solver",
    "records": "one per number: its table (scenario, requirement, "
               "robustness, frequency, sweep; 'ideal <table>' for the ideal "
               "drive's column of a drive's report), controller, scenario, "
               "metric, value and unit (the limit and pass/fail for a "
               "requirement)",
    "null": "a value that is infinite or undefined: no torque limit, a "
            "time never reached, a metric a short run cannot define",
}


def _gain(v):
    """A gain or setting as text: ``inf`` is a bound that is not there
    (``twist_max = inf``), not a time that was "not reached"."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return "inf" if v == math.inf else "-inf" if v == -math.inf else \
            f"{float(v):.4g}"
    return str(v)


def _num(v):
    return "inf" if isinstance(v, float) and math.isinf(v) else \
        f"{float(v):.17g}"


def _unit(u):
    return f" ({html.escape(u)})" if u else ""


def _anchor(s):
    return "".join(ch if ch.isalnum() else "-" for ch in s)


def _analysed_loop(loop, spec):
    """The loop the frequency section linearises, and a note (or None).

    A continuous loop is analysed as run. A sampled one is analysed as the
    sampled-data loop it is (:mod:`twomass_ctrl.model.frequency`): a named
    controller is rebuilt on the same drive with its encoders at the
    finest resolution (2**53 counts) and no noise, so that the samples,
    the delay, the speed estimators and the torque loop are all in the
    linear model and the quantisation, which has no small-signal slope
    (zero between counts, infinite at one), is not; a user's loop is
    linearised as built."""
    drive = getattr(loop, "drive", None)
    if drive is None or drive.Ts is None:
        return loop, None
    where = f"the sampled loop at Ts = {drive.Ts:g} s" + (
        f", {drive.delay}-sample delay" if drive.delay else "")
    if not isinstance(spec, str):
        return loop, f"{where}, linearised as built (discrete time)"
    if not drive.sensors:
        return loop, f"{where} (discrete time)"
    fine = dataclasses.replace(drive, encoder_counts=2**53, noise_std=0.0)
    design = getattr(loop, "design", None)
    if design is not None:
        # a design made for the drive's encoders (smc-discrete): the same
        # gains and horizon, not a new design for the finer encoders
        analysed = smc_loop(design.gains, drive=dataclasses.replace(
            design.drive, encoder_counts=2**53, noise_std=0.0),
            discretization="implicit", horizon=design.horizon)
    else:
        analysed = build_loop(spec, drive=fine)
    return analysed, (
        f"{where} (discrete time), its speed estimators kept and the "
        "encoders' quantisation left out (no small-signal slope)")


#: Columns of the frequency-domain table (and its records).
FREQUENCY_COLUMNS = ("gain margin (dB)", "phase margin (deg)",
                     "crossover (rad/s)", "stability degree (1/s)",
                     "peak |S| (dB)", "peak |e_l/T_L| (dB)")


def _frequency_values(fr, i):
    def fin(v):
        v = float(v)
        return v if math.isfinite(v) else None
    gm = fr.gain_margin[i]
    return {"gain margin (dB)": fin(20 * math.log10(gm)) if gm > 0 else None,
            "phase margin (deg)": fin(fr.phase_margin[i]),
            "crossover (rad/s)": fin(fr.crossover[i]),
            "stability degree (1/s)": fin(-np.max(fr.poles[i].real)),
            "peak |S| (dB)": fin(20 * np.log10(fr.sens[i].max())),
            "peak |e_l/T_L| (dB)": fin(20 * np.log10(fr.dist[i].max()))}


def _img(fig, alt):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,' \
           f'{data}"></p>'


def _versions():
    import control
    import numba
    import scipy
    try:
        from importlib.metadata import version
        cyrk = version("CyRK")
    except Exception:                                  # pragma: no cover
        cyrk = "?"
    return {"twomass_ctrl": __version__, "control": control.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba.__version__, "CyRK": cyrk,
            "python": platform.python_version()}


# C901: the comparison's steps in order; to split with the report (issue 23,
# item 5)
# PLR0913: the comparison's steps in order; to split with the report (issue 23,
# item 5)
def compare(controllers=DEFAULT_CONTROLLERS, scenarios=DEFAULT_SCENARIOS,  # noqa: C901, PLR0913
            robust_K_s=DEFAULT_ROBUST_K_S, t_final=None, engine="auto",
            progress=True, sweep_n=DEFAULT_SWEEP_N, drive=REPORT_DRIVE,
            frequency=True, requirements=None, stress=None,
            robust_scenario=None) -> Comparison:
    """Run every controller on every scenario and over a K_s grid.

    Parameters
    ----------
    controllers : sequence of str, or dict, optional
        Names from :data:`twomass_ctrl.control.registry.CONTROLLERS` (default
        :data:`~twomass_ctrl.control.registry.DEFAULT_CONTROLLERS`; add
        ``'smc-tuned-c'`` for the exported C in the loop), or a dict
        ``{label: loop or name}``: a user's own loop (same inputs and
        signal names as the toolbox's loops) beside the built-in ones.
    scenarios : sequence of str or Scenario, optional
        Scenario names (default the paper's four) or
        :class:`~twomass_ctrl.run.scenarios.Scenario` objects
        (``tm.scenario("ks22", K_s=24)``); one that differs from the
        registry's scenario of its name is labelled with the difference.
    robust_K_s : sequence of float, optional
        True stiffnesses of the robustness pass (``ks22``'s sine reference
        and load torque); empty to skip.
    t_final : float, optional
        Horizon override for every run (s).
    engine : str, optional
        Simulation engine.
    progress : bool, optional
        Show a tqdm progress bar.
    sweep_n : int, optional
        Parameter sets of the robustness sweep (Latin hypercube over
        :func:`~twomass_ctrl.studies.sweep_space.default_space`: K_s, J_l, B_m, B_l,
        load amplitude; every controller on each); 0 skips it.
    drive : DriveSpec or None, optional
        The drive every controller runs on, the same for all (default
        :data:`twomass_ctrl.model.drive.REPORT_DRIVE`: continuous time, the
        torque limit :data:`~twomass_ctrl.model.drive.DEFAULT_T_MAX`). A named
        controller is built on it; a user's loop must have been built on
        it (its ``drive`` attribute equal), else ``ValueError``: a
        comparison on unequal terms is refused. None: every loop as built,
        unchecked (said in the report).
    frequency : bool, optional
        Add the frequency-domain analysis (:mod:`twomass_ctrl.model.frequency`)
        of every loop over K_s = 21, 30, 39.
    requirements : Requirements, optional
        The numbers the runs are judged by (default
        :data:`~twomass_ctrl.run.requirements.PAPER_REQUIREMENTS`).
    stress : sequence of str, optional
        Scenario labels left out of the recommendation (default those of
        :data:`DEFAULT_STRESS` that are compared).
    robust_scenario : Scenario or str, optional
        The robustness pass's run (default ``'ks22'``).

    Returns
    -------
    Comparison
    """
    from tqdm.auto import tqdm
    loops, descriptions = _controller_loops(controllers)
    controllers = list(loops)
    if not controllers:
        raise ValueError("give at least one controller")
    scenario_objects = _scenario_objects(scenarios)
    scenarios = list(scenario_objects)
    if requirements is None:
        requirements = PAPER_REQUIREMENTS
    if not isinstance(requirements, Requirements):
        raise ValueError(f"requirements = {requirements!r} must be a "
                         "twomass_ctrl.run.requirements.Requirements")
    stress = tuple(s for s in DEFAULT_STRESS if s in scenarios) \
        if stress is None else tuple(stress)
    for s in stress:
        if s not in scenarios:
            raise ValueError(f"stress scenario {s!r} is not compared; "
                             f"compared: {', '.join(scenarios)}")
    if isinstance(robust_K_s, (str, bytes)) or not hasattr(robust_K_s,
                                                             "__iter__"):
        raise ValueError(f"robust_K_s = {robust_K_s!r} must be a sequence of "
                         "stiffnesses (N m/rad), e.g. [21, 30, 39], or []")
    ks = list(robust_K_s)
    for i, k in enumerate(ks):
        if not (is_number(k) and math.isfinite(k) and k > 0):
            raise ValueError(f"robust_K_s[{i}] = {k!r} must be a finite "
                             "number > 0 N m/rad")
    ks = [float(k) for k in ks]
    if t_final is not None and not (is_number(t_final) and
                                    math.isfinite(t_final)):
        raise ValueError(f"t_final = {t_final!r} must be a number of "
                         "seconds >= 2 (or None: each scenario's own)")
    over = {} if t_final is None else {"t_final": t_final}
    if t_final is not None and t_final < 2.0:
        raise ValueError(f"t_final = {t_final:g} s: the metrics (max |e_l| "
                         "over t >= 2 s) need a horizon of at least 2 s")
    if isinstance(sweep_n, bool) or not isinstance(sweep_n, int) or \
            sweep_n < 0:
        raise ValueError(f"sweep_n = {sweep_n!r} must be an integer >= 0")
    if drive is not None and not isinstance(drive, DriveSpec):
        raise ValueError(f"drive = {drive!r} must be a twomass_ctrl.DriveSpec "
                         "or None")
    for c, spec in loops.items():
        if drive is not None and not isinstance(spec, str) and \
                not _same_drive(getattr(spec, "drive", None), drive):
            raise ValueError(
                f"controller {c!r}: the loop was built for drive "
                f"{_describe(getattr(spec, 'drive', None))}, the comparison "
                f"runs every controller on {drive.describe()}; build it "
                "with drive=<the comparison's DriveSpec>, or pass drive=None "
                "to compare loops as built")
    start = time.perf_counter()
    bar = tqdm(total=len(controllers), desc="designs", disable=not progress,
               unit="loop")
    built = {}
    for c, spec in loops.items():
        bar.set_postfix_str(c)
        built[c] = build_loop(spec, drive=drive) if isinstance(spec, str) \
            else spec
        bar.update()
    bar.close()
    names = loops
    loops = built
    if t_final is not None:
        scenario_objects = {k: dataclasses.replace(v, t_final=t_final)
                            for k, v in scenario_objects.items()}
    # the robustness pass's scenario (its runs vary K_s)
    robust_sc = as_scenario(robust_scenario or "ks22")
    if over:
        robust_sc = dataclasses.replace(robust_sc, **over)
    if engine != "python":
        # every loop's code at once, over the CPUs (one module per
        # structure: the pid variants share theirs)
        precompile(loops.values(), [scenario_objects[s] for s in scenarios]
                   + ([robust_sc] if ks else []), progress=progress)
    bar = tqdm(total=len(controllers) * (len(scenarios) + bool(ks)),
               desc="runs", disable=not progress, unit="run")
    runs, metrics, undefined = {}, {}, {}
    for c in controllers:
        for s in scenarios:
            bar.set_postfix_str(f"{c} on {s}")
            r = simulate(loops[c], scenario_objects[s], engine=engine)
            runs[(c, s)] = r
            metrics[(c, s)], why = _metric_values(r)
            undefined.update({f"{m} of {c} on {s}": w
                              for m, w in why.items()})
            bar.update()
    robustness = {}
    if ks:
        for c in controllers:
            bar.set_postfix_str(f"{c}: {len(ks)} stiffnesses")
            res = simulate_batch(loops[c], robust_sc, [{"K_s": k} for k in ks],
                                 errors="return")
            robustness[c] = [
                (k, None, r.time) if isinstance(r, SimulationError) else
                (k, _metric_values(r, ("max|e_l| t>=2s",))[0][
                    "max|e_l| t>=2s"], None)
                for k, r in zip(ks, res)]
            bar.update()
    bar.close()
    freq, freq_notes = {}, {}
    if frequency:
        for c in tqdm(controllers, desc="frequency", disable=not progress,
                      unit="loop"):
            loop, note = _analysed_loop(loops[c], names[c])
            if note:
                freq_notes[c] = note
            try:
                freq[c] = loop_frequency(loop, FREQUENCY_K_S)
            except ValueError as err:
                freq_notes[c] = f"not analysed: {err}"
    sweep_res, sweep_settings = None, None
    if sweep_n:
        space = default_space()
        sweep_res = run_sweep(loops, scenario("ks22", **over), space,
                              sweep_n, sampler="lhs", seed=0,
                              metrics=list(SWEEP_METRICS), progress=progress)
        sweep_settings = {"n": sweep_n, "sampler": "lhs", "seed": 0,
                          "space": {k: d.spec() for k, d in space.items()},
                          "metrics": list(SWEEP_METRICS)}
    settings = {
        "drive": None if drive is None else {
            "description": drive.describe(), **dataclasses.asdict(drive)},
        "controllers": descriptions,
        "scenarios": {s: sc.description
                      + "".join(f"; {k} = {v:g}" for k, v in
                                _overrides(sc).items())
                      for s, sc in scenario_objects.items()},
        "t_final": t_final, "robust_K_s": ks,
        "robust scenario": robust_sc.name, "engine": engine,
        "solver": {"method": DEFAULT_METHOD, "rtol": DEFAULT_RTOL,
                   "atol": DEFAULT_ATOL},
        "gains": {c: _loop_gains(loops[c]) for c in controllers},
        "nominal": dict(NOMINAL_PARAMS),
        "presets": {k: dict(v) for k, v in GAIN_PRESETS.items()},
        "sweep": sweep_settings,
        # a metric whose window lies past a short run: undefined (nan in
        # the tables, null in the JSON), with the reason
        "undefined metrics": undefined,
        "versions": _versions(),
    }
    return Comparison(controllers, scenarios, runs, metrics, robustness,
                      settings, time.perf_counter() - start, sweep_res,
                      scenario_objects=scenario_objects,
                      drives={c: getattr(loops[c], "drive", None)
                              for c in controllers},
                      drive=drive, frequency=freq, frequency_notes=freq_notes,
                      requirement_values=requirements, stress=stress)


def _metric_values(r, names=None):
    """``({metric: value}, {metric: why undefined})`` of one run: a metric
    that cannot be measured on it (a window past the end of a short run)
    is nan, with the reason, instead of aborting the comparison."""
    values, why = {}, {}
    for m in METRICS if names is None else names:
        try:
            values[m] = METRICS[m][0](r)
        except ValueError as err:
            values[m], why[m] = math.nan, str(err)
    return values, why


def _loop_gains(loop):
    """A loop's gains for the settings: its params but the plant's, the
    nominal model's and the sources'; for an LTI design whose gains are
    matrices (the RRC) the numbers of its ``design`` attribute."""
    out = {k: v for k, v in dict(loop.params).items()
           if k not in PLANT_PARAMS and k not in NOMINAL_PARAMS
           and not k.startswith(("ref_", "T_L_"))}
    d = getattr(loop, "design", None)
    if dataclasses.is_dataclass(d):
        for f in dataclasses.fields(d):
            v = getattr(d, f.name)
            if isinstance(v, (int, float)) and not isinstance(v, bool) \
                    and f.name not in out:
                out[f.name] = float(v)
    return out


def _same_drive(built, drive):
    # the speed estimators' filter is the controller's software (the
    # discrete SMC sets its own): every other field must be the drive's
    if built is None or drive is None:
        return built == drive
    return dataclasses.replace(built, speed_filter=drive.speed_filter) == \
        drive


def _describe(d):
    return "none (the ideal loop)" if d is None else d.describe()


def _controller_loops(controllers):
    """``({label: name or loop}, {label: description})`` of what
    :func:`compare` was given, checked."""
    if isinstance(controllers, str) or not hasattr(controllers, "__iter__"):
        raise ValueError(f"controllers = {controllers!r} must be a list of "
                         f"names (e.g. [{controllers!r}]) or a dict "
                         "{label: loop or name}")
    items = list(controllers.items()) if isinstance(controllers, Mapping) \
        else [(c, c) for c in controllers]
    out, desc = {}, {}
    for label, spec in items:
        if not isinstance(label, str) or not label:
            raise ValueError(f"controller label {label!r} must be a "
                             "non-empty string")
        if isinstance(spec, str):
            if spec not in CONTROLLERS:
                raise ValueError(f"unknown controller {spec!r}; known: "
                                 f"{', '.join(CONTROLLERS)}")
            desc[label] = CONTROLLERS[spec]
        elif isinstance(spec, ct.InputOutputSystem):
            desc[label] = f"a user's loop ({spec.name})"
        else:
            raise ValueError(f"controller {label!r}: {spec!r} is neither a "
                             "controller name nor a python-control loop")
        out[label] = spec
    return out, desc


def _overrides(sc):
    """The params of a Scenario that differ from its registry namesake."""
    if sc.name not in scenario_names():
        return dict(sc.params)
    base = scenario(sc.name)
    return {k: v for k, v in sc.params.items() if base.params.get(k) != v}


def _scenario_objects(scenarios):
    """``{label: Scenario}`` of names and Scenario objects, labels unique
    (a modified scenario is labelled with what differs)."""
    if isinstance(scenarios, (str, Scenario)) or not hasattr(scenarios,
                                                            "__iter__"):
        raise ValueError(f"scenarios = {scenarios!r} must be a list of "
                         "scenario names or Scenario objects (e.g. "
                         "['ks22'])")
    out = {}
    for s in scenarios:
        if isinstance(s, Scenario):
            sc = s
            # a registry namesake that was modified says how; a scenario
            # of the user's own is labelled by its name (its params are in
            # the settings)
            diff = _overrides(sc) if sc.name in scenario_names() else {}
            label = sc.name + (" (" + ", ".join(
                f"{k}={v:g}" for k, v in diff.items()) + ")" if diff else "")
        elif isinstance(s, str):
            if s not in scenario_names():
                raise ValueError(f"unknown scenario {s!r}; known scenarios: "
                                 f"{', '.join(scenario_names())}")
            sc, label = scenario(s), s
        else:
            raise ValueError(f"scenario {s!r} is neither a name nor a "
                             "twomass_ctrl.Scenario")
        base, k = label, 2
        while label in out:
            label = f"{base} #{k}"
            k += 1
        out[label] = sc
    return out


