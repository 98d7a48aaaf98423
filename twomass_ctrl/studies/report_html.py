"""The comparison's HTML: its tables, sections and page.

:class:`ComparisonHTML` is the rendering half of
:class:`~twomass_ctrl.studies.report.Comparison` (a mixin: the runs, the
metrics and the verdict are the comparison's own), with the formatting
helpers of its cells.
"""

from __future__ import annotations

import base64
import html
import io
import math
import platform

import matplotlib.pyplot as plt
import numpy as np

from .._version import __version__
from ..design.analysis import plant_bode
from ..paper import K_S_CHECKS
from ..run.metrics import METRICS, format_time
from ..run.requirements import requirement_list, room_text

__all__ = ["ComparisonHTML", "STAR_MARGIN", "SUMMARY_METRICS", "FREQUENCY_K_S",
           "ROBUST_METRIC", "SWEEP_QUANTILES"]

#: How much better than the next a value must be for a star (a share).
STAR_MARGIN = 0.10
#: Metrics of the per-scenario summary tables (smaller is better for all).
SUMMARY_METRICS = ["RMS e_l", "max|e_l| t>=2s", "t_settle 2e-4",
                   "peak|T_m|", "RMS T_m", "TV T_m", "HF T_m", "peak|T_sp|"]
#: Stiffnesses of the frequency-domain band (N m/rad).
FREQUENCY_K_S = K_S_CHECKS
#: Robustness measure per K_s.
ROBUST_METRIC = "max|e_l| t>=2s"
#: Quantiles of the sweep section (%).
SWEEP_QUANTILES = (50, 90, 99)


def _fmt(v):
    if v is None:
        return ""
    v = float(v)                 # np.float64 prints as its value, not repr
    if math.isinf(v):
        return format_time(v, unit="") if v > 0 else "-inf"
    return f"{v:.4g}"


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



#: The report page's style sheet.
_STYLE = ("body{font-family:sans-serif;max-width:1200px;margin:auto;"
          "padding:1em}table{border-collapse:collapse;margin:0.5em 0}"
          "td,th{border:1px solid #bbb;padding:3px 6px;"
          "text-align:right;white-space:nowrap;font-size:13px}"
          "td.best{background:#e3f4e3}td.pass{background:#e3f4e3}"
          "td.fail{background:#fbe4e4}td.pass,td.fail{text-align:left}"
          "div.wide{max-width:100%;overflow-x:auto}"
          "img{max-width:100%}pre{background:#f6f6f6;padding:1em;"
          "overflow-x:auto}")


class ComparisonHTML:
    """The HTML of a :class:`~twomass_ctrl.studies.report.Comparison`."""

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

    def to_html(self):
        """The whole report as one self-contained HTML page."""
        sections = self._verdict_sections() + self._figure_sections() + [
            ("metrics", "Metrics", "<ul>" + "".join(
                f"<li><b>{html.escape(m)}</b>{_unit(u)}: "
                f"{html.escape(d)}</li>"
                for m, (_, u, d) in METRICS.items()) + "</ul>"),
            ("settings", "Settings", self._settings_html())]
        body = "\n".join(f"<h2 id='{k}'>{html.escape(t)}</h2>{b}"
                         for k, t, b in sections)
        return ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
                "<meta name='viewport' content='width=device-width'>"
                "<title>twomass_ctrl comparison report</title>"
                f"<style>{_STYLE}</style></head><body>"
                + self._page_head(sections) + body + "</body></html>\n")

    def _page_head(self, sections):
        """The title, the drive, the runs' count and time, the contents."""
        drive = (self.drive.describe() if self.drive is not None else
                 "each loop as built (not checked equal)")
        toc = "".join(f"<li><a href='#{k}'>{html.escape(t)}</a></li>"
                      for k, t, _ in sections)
        ideal = self.ideal
        return (f"<h1>twomass_ctrl: which controller for "
                f"{html.escape(self.title) if self.title else 'this drive'}"
                f"?</h1>"
                f"<p><b>Drive</b> (every controller alike): "
                f"{html.escape(drive)}.</p>"
                f"<p>{len(self.runs)} runs and "
                f"{sum(len(v) for v in self.robustness.values())} "
                f"robustness runs in {self.wall_time:.1f} s"
                + (f"; the ideal drive's column {len(ideal.runs)} and "
                   f"{sum(len(v) for v in ideal.robustness.values())}"
                   f" in {ideal.wall_time:.1f} s"
                   if ideal is not None else "") + ".</p>"
                f"<nav><b>Contents</b><ol>{toc}</ol></nav>")

    def _verdict_sections(self):
        """``[(anchor, title, html)]``: the recommendation, the conclusion,
        the ideal world's, the requirements and the summary."""
        sections = [
            ("recommendation", "Recommendation", self._ranking_html()),
            ("conclusion", "Conclusion", "<ul>" + "".join(
                f"<li>{html.escape(line)}</li>" for line in self.conclusion())
             + "</ul>")]
        if self.ideal is not None:
            sections.append((
                "ideal", "The ideal world", "<p>The same controller "
                "families, plant, duty and requirements on "
                f"{html.escape(self.ideal.drive.describe())}, each "
                "family designed for that drive "
                f"({html.escape(self.settings.get('ideal designs', ''))}"
                "):</p>" + self.ideal._requirements_html() + "<ul>"
                + "".join(f"<li>{html.escape(line)}</li>"
                          for line in self.ideal.conclusion()) + "</ul>"))
        sections.append((
            "requirements", "Requirements",
            "<p>Pass/fail per controller and scenario (values measured "
            "from the runs; units: tracking rad, smooth and off limit "
            "fractions, shaft N m).</p>" + self._requirements_html()))
        sections.append((
            "summary", "Summary per scenario",
            "<p>Smaller is better; &#9733; marks the best value in its "
            "column among the controllers that meet every requirement "
            "on the scenario, where it is more than "
            f"{STAR_MARGIN:.0%} better than the next (a near tie, or a "
            "scenario nobody passes, marks nothing).</p>"
            + self._summary_html()))
        return sections

    def _figure_sections(self):
        """``[(anchor, title, html)]``: the sections with figures (each
        figure drawn, embedded and closed): per scenario, frequency,
        robustness, sweep, plant."""
        def embedded(fig, alt):
            out = _img(fig, alt)
            plt.close(fig)
            return out

        sections = [("scenarios", "Per scenario", "".join(
            f"<h3 id='run-{_anchor(s)}'>{html.escape(s)}</h3>"
            + self._scenario_table(s)
            + embedded(self.plot(s), f"{s}: theta_l, |e_l|, T_m, T_sp")
            for s in self.scenarios))]
        if self.frequency:
            sections.append(("frequency", "Frequency domain",
                             self._frequency_html() + embedded(
                                 self.plot_frequency(), "disturbance "
                                 "rejection, sensitivity, poles")))
        if self.robustness:
            sections.append(("robustness", "Robustness",
                             self._robust_table() + embedded(
                                 self.plot_robustness(), "robustness")))
        if self.sweep is not None:
            fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
            self.sweep.plot_cdf(self.sweep.metrics[0], ax=ax)
            ax.set_title(f"{self.sweep.metrics[0]} over the sweep "
                         "(empirical CDF)", fontsize=10)
            sections.append(("sweep", "Robustness sweep", self._sweep_html()
                             + embedded(fig, "sweep CDF")))
        cplt = plant_bode(self.plant_params)
        cplt.figure.set_size_inches(8, 6)
        sections.append(("plant", "Plant", embedded(
            cplt.figure, "Bode plot of the plant")))
        return sections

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
