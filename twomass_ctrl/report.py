"""Baseline-vs-SMC comparison: one call, one HTML report.

:func:`compare` runs every controller on every scenario and over a K_s grid
(robustness), measures :data:`~twomass_ctrl.metrics.METRICS`, and returns a
:class:`Comparison` that shows as a table in Jupyter, converts to a pandas
DataFrame, plots, and writes ``report.html`` (self-contained: figures are
embedded PNGs, no external URL), ``metrics.csv`` and ``metrics.json``.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import json
import math
import platform
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from .controllers import CONTROLLERS, DEFAULT_CONTROLLERS, build_loop
from .engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, SimulationError
from .files import json_default, output_folder, strict_json
from .metrics import METRICS, max_abs_after
from .paper import TRACKING_BAND, k_s_grid
from .scenarios import Scenario, scenario, scenario_names
from .simulation import simulate, simulate_batch
from .sweeps import default_space
from .sweeps import sweep as run_sweep

__all__ = ["DEFAULT_SCENARIOS", "DEFAULT_ROBUST_K_S", "Comparison",
           "compare", "REPORT_FILES"]

DEFAULT_SCENARIOS = ("ks22", "ks26", "ks36", "piecewise")
DEFAULT_ROBUST_K_S = k_s_grid(10)
#: The files a report folder holds (anything else there is refused).
REPORT_FILES = ("report.html", "metrics.csv", "metrics.json")

#: Metrics in the summary table (worst case over the scenarios) and whether
#: a smaller value is better (all are).
SUMMARY_METRICS = ["IAE", "RMS e_l", "max|e_l| t>=2s", "t_settle 2e-4",
                   "peak|T_m|", "RMS T_m", "TV T_m", "RMS T_sp"]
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
        The robustness sweep (:func:`twomass_ctrl.sweeps.sweep` over
        :func:`~twomass_ctrl.sweeps.default_space`), if one was run.
    settings : dict
        Everything needed to reproduce the runs.
    wall_time : float
        Seconds the comparison took.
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

    # ---------------------------------------------------------------- tables
    def summary(self):
        """Worst case over the scenarios, per controller and metric."""
        out = {}
        for c in self.controllers:
            out[c] = {m: max(self.metrics[(c, s)][m] for s in self.scenarios)
                      for m in SUMMARY_METRICS}
        return out

    def best(self):
        """Per summary metric, the controllers with the best value."""
        summ = self.summary()
        res = {}
        for m in SUMMARY_METRICS:
            vals = [summ[c][m] for c in self.controllers]
            lo = min(vals)
            res[m] = [c for c, v in zip(self.controllers, vals) if v == lo]
        return res

    def records(self):
        """Every number of the report as flat records (CSV/JSON rows)."""
        rows = []
        for (c, s), ms in self.metrics.items():
            for m, v in ms.items():
                rows.append({"table": "scenario", "controller": c,
                             "scenario": s, "K_s": None, "metric": m,
                             "value": v, "diverged_at": None})
        for c, ms in self.summary().items():
            for m, v in ms.items():
                rows.append({"table": "summary", "controller": c,
                             "scenario": "worst of " + "+".join(
                                 self.scenarios), "K_s": None, "metric": m,
                             "value": v, "diverged_at": None})
        for c, pts in self.robustness.items():
            for k, v, d in pts:
                rows.append({"table": "robustness", "controller": c,
                             "scenario": "ks22 reference, K_s swept",
                             "K_s": k, "metric": ROBUST_METRIC, "value": v,
                             "diverged_at": d})
        if self.sweep is not None:
            for m in self.sweep.metrics:
                for c, qs in self.sweep.percentiles(m, SWEEP_QUANTILES
                                                    ).items():
                    for q, v in qs.items():
                        rows.append({"table": "sweep", "controller": c,
                                     "scenario": f"ks22, p{q} over "
                                     f"{self.sweep_runs(c)} runs",
                                     "K_s": None, "metric": m,
                                     "value": None if v != v else v,
                                     "diverged_at": None})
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
                f"<table class='sweep'><tr><th>controller</th>{head}"
                f"<th>failed runs</th></tr>{''.join(rows)}</table>")

    def to_pandas(self):
        """The per-scenario metrics as a DataFrame (needs pandas)."""
        import pandas as pd
        df = pd.DataFrame([{"controller": c, "scenario": s, **ms}
                           for (c, s), ms in self.metrics.items()])
        return df.set_index(["controller", "scenario"])

    def _summary_html(self):
        summ, best = self.summary(), self.best()
        head = "".join(f"<th>{html.escape(m)}<br><small>"
                       f"{html.escape(METRICS[m][1])}</small></th>"
                       for m in SUMMARY_METRICS)
        body = []
        for c in self.controllers:
            cells = []
            for m in SUMMARY_METRICS:
                v = summ[c][m]
                txt = _fmt(v)
                if c in best[m]:
                    cells.append(f'<td class="best" data-value="{_num(v)}">'
                                 f'<b>{txt}</b> &#9733;</td>')
                else:
                    cells.append(f'<td data-value="{_num(v)}">{txt}</td>')
            body.append(f"<tr><th>{html.escape(c)}</th>{''.join(cells)}"
                        "</tr>")
        return (f'<table class="summary"><tr><th>controller</th>{head}</tr>'
                f"{''.join(body)}</table>")

    def _repr_html_(self):
        return self._summary_html()

    def __repr__(self):
        summ = self.summary()
        width = max(len(c) for c in self.controllers) + 2
        lines = [" " * width + "  ".join(f"{m:>15s}" for m in
                                         SUMMARY_METRICS)]
        for c in self.controllers:
            lines.append(f"{c:<{width}}" + "  ".join(
                f"{_fmt(summ[c][m]):>15s}" for m in SUMMARY_METRICS))
        return "\n".join(lines)

    # ---------------------------------------------------------------- plots
    def plot(self, scenario_name):
        """Overlay of every controller on one scenario (4 panels)."""
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True,
                                 layout="constrained")
        for i, c in enumerate(self.controllers):
            r = self.runs[(c, scenario_name)]
            t = r.time
            if i == 0:
                axes[0].plot(t, r.outputs["theta_ref"], "k--", lw=1.0,
                             label="theta_ref")
            axes[0].plot(t, r.outputs["theta_l"], lw=1.1, label=c)
            axes[1].semilogy(t, np.maximum(np.abs(r.outputs["e_l"]), 1e-9),
                             lw=1.0, label=c)
            axes[2].plot(t, r.outputs["T_m"], lw=1.0, label=c)
            axes[3].plot(t, r.outputs["T_sp"], lw=1.0, label=c)
        for ax, lab in zip(axes, ("theta_l (rad)", "|e_l| (rad)",
                                  "T_m (N m)", "T_sp (N m)")):
            ax.set_ylabel(lab)
            ax.grid(True, alpha=0.3)
        axes[1].axhline(TRACKING_BAND, color="k", ls=":", lw=0.8)
        axes[0].legend(loc="upper right", fontsize=8, ncol=3)
        axes[2].legend(loc="upper right", fontsize=8, ncol=2)
        axes[-1].set_xlabel("time (s)")
        sc = self.scenario_objects.get(scenario_name) or \
            scenario(scenario_name)
        axes[0].set_title(f"{scenario_name}: {sc.description}", fontsize=10)
        _clip_torque_axis(axes[2], [self.runs[(c, scenario_name)].outputs[
                                           "T_m"]
                                    for c in self.controllers])
        return fig

    def plot_robustness(self):
        """``max |e_l|`` over t >= 2 s against the true K_s."""
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
        for c, pts in self.robustness.items():
            ks = [k for k, v, _ in pts if v is not None]
            ax.semilogy(ks, [v for _, v, _ in pts if v is not None], "o-",
                        label=c)
            for k, v, d in pts:
                if d is not None:
                    ax.annotate(f"diverged at {d:.2f} s", (k, 1.0),
                                rotation=90, fontsize=7)
        ax.axvline(30.0, color="0.5", ls=":", lw=0.8)
        ax.set_xlabel("true K_s (N m/rad); nominal 30")
        ax.set_ylabel("max |e_l| over t >= 2 s (rad)")
        ax.set_title("Robustness over the stiffness range (sine reference, "
                     "T_L = 0.35 sin 2 pi t)", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        return fig

    # ---------------------------------------------------------------- files
    def write(self, out):
        """Write ``report.html``, ``metrics.csv``, ``metrics.json`` in ``out``.

        The folder is built beside ``out`` and switched in as a whole
        (:func:`twomass_ctrl.files.output_folder`), so an existing report
        is replaced whole or left as it was; a folder that holds files other
        than a report's is refused (``ValueError``).
        """
        out = Path(out)
        records = self.records()
        with output_folder(out, lambda n: n in REPORT_FILES,
                           "report folder") as tmp:
            (tmp / "metrics.json").write_text(strict_json(
                {"settings": self.settings, "records": records,
                 "null": "an infinite or undefined number (no torque "
                         "limit, never reached)"}))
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

        from .analysis import plant_bode
        parts = [f"<h1>twomass_ctrl: baseline vs SMC</h1>"
                 f"<p>{len(self.runs)} runs and "
                 f"{sum(len(v) for v in self.robustness.values())} "
                 f"robustness runs in {self.wall_time:.1f} s.</p>",
                 "<h2>Summary</h2><p>Worst case over the scenarios "
                 f"({', '.join(self.scenarios)}); smaller is better; "
                 "&#9733; marks the best per column.</p>",
                 self._summary_html(), "<h3>Metrics</h3><ul>"]
        parts += [f"<li><b>{html.escape(m)}</b> ({html.escape(u)}): "
                  f"{html.escape(d)}</li>"
                  for m, (_, u, d) in METRICS.items()]
        parts.append("</ul><h2>Per scenario</h2>")
        for s in self.scenarios:
            parts.append(f"<h3>{html.escape(s)}</h3>")
            parts.append(self._scenario_table(s))
            fig = self.plot(s)
            parts.append(_img(fig, f"{s}: theta_l, |e_l|, T_m, T_sp"))
            plt.close(fig)
        if self.robustness:
            parts.append("<h2>Robustness</h2>")
            parts.append(self._robust_table())
            fig = self.plot_robustness()
            parts.append(_img(fig, "robustness"))
            plt.close(fig)
        if self.sweep is not None:
            parts.append("<h2>Robustness sweep</h2>")
            parts.append(self._sweep_html())
            fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
            self.sweep.plot_cdf(self.sweep.metrics[0], ax=ax)
            ax.set_title(f"{self.sweep.metrics[0]} over the sweep "
                         "(empirical CDF)", fontsize=10)
            parts.append(_img(fig, "sweep CDF"))
            plt.close(fig)
        parts.append("<h2>Plant</h2>")
        cplt = plant_bode()
        cplt.figure.set_size_inches(8, 6)
        parts.append(_img(cplt.figure, "Bode plot of the plant"))
        plt.close(cplt.figure)
        parts.append("<h2>Settings</h2><pre>" + html.escape(json.dumps(
            self.settings, indent=2, default=json_default)) + "</pre>")
        style = ("body{font-family:sans-serif;max-width:1000px;margin:auto;"
                 "padding:1em}table{border-collapse:collapse;margin:1em 0}"
                 "td,th{border:1px solid #bbb;padding:3px 7px;"
                 "text-align:right}td.best{background:#e3f4e3}"
                 "img{max-width:100%}pre{background:#f6f6f6;padding:1em;"
                 "overflow-x:auto}")
        return ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
                "<title>twomass_ctrl comparison report</title>"
                f"<style>{style}</style></head><body>"
                + "\n".join(parts) + "</body></html>\n")

    def _scenario_table(self, s):
        names = list(METRICS)
        head = "".join(f"<th>{html.escape(m)}</th>" for m in names)
        rows = "".join(
            f"<tr><th>{html.escape(c)}</th>" + "".join(
                f'<td data-value="{_num(self.metrics[(c, s)][m])}">'
                f"{_fmt(self.metrics[(c, s)][m])}</td>" for m in names)
            + "</tr>" for c in self.controllers)
        return (f'<table class="scenario"><tr><th>controller</th>{head}'
                f"</tr>{rows}</table>")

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
                "(N m/rad):</p><table class='robustness'><tr><th>"
                f"controller</th>{head}</tr>{''.join(rows)}</table>")


def _clip_torque_axis(ax, series):
    # a start-up spike of one controller must not flatten the others
    tails = [np.abs(s[len(s) // 10:]).max() for s in series]
    lim = 1.5 * max(tails)
    if max(np.abs(s).max() for s in series) > 3 * lim:
        ax.set_ylim(-lim, lim)
        ax.set_title("clipped: start-up spikes exceed the axis", fontsize=8,
                     loc="right")


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float) and math.isinf(v):
        return "not reached"
    return f"{v:.4g}"


def _num(v):
    return "inf" if isinstance(v, float) and math.isinf(v) else f"{v:.17g}"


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

    from . import __version__
    try:
        from importlib.metadata import version
        cyrk = version("CyRK")
    except Exception:                                  # pragma: no cover
        cyrk = "?"
    return {"twomass_ctrl": __version__, "control": control.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba.__version__, "CyRK": cyrk,
            "python": platform.python_version()}


def compare(controllers=DEFAULT_CONTROLLERS, scenarios=DEFAULT_SCENARIOS,
            robust_K_s=DEFAULT_ROBUST_K_S, t_final=None, engine="auto",
            progress=True, sweep_n=DEFAULT_SWEEP_N) -> Comparison:
    """Run every controller on every scenario and over a K_s grid.

    Parameters
    ----------
    controllers : sequence of str, or dict, optional
        Names from :data:`twomass_ctrl.controllers.CONTROLLERS` (default
        :data:`~twomass_ctrl.controllers.DEFAULT_CONTROLLERS`; add
        ``'smc-tuned-c'`` for the exported C in the loop), or a dict
        ``{label: loop or name}``: a user's own loop (same inputs and
        signal names as the toolbox's loops) beside the built-in ones.
    scenarios : sequence of str or Scenario, optional
        Scenario names (default the paper's four) or
        :class:`~twomass_ctrl.scenarios.Scenario` objects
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
        :func:`~twomass_ctrl.sweeps.default_space`: K_s, J_l, B_m, B_l,
        load amplitude; every controller on each); 0 skips it.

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
    ks = [float(k) for k in robust_K_s]
    for k in ks:
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"K_s = {k:g} in the robustness grid must be a "
                             "finite number > 0 N m/rad")
    over = {} if t_final is None else {"t_final": t_final}
    if t_final is not None and t_final < 2.0:
        raise ValueError(f"t_final = {t_final:g} s: the metrics (max |e_l| "
                         "over t >= 2 s) need a horizon of at least 2 s")
    if isinstance(sweep_n, bool) or not isinstance(sweep_n, int) or \
            sweep_n < 0:
        raise ValueError(f"sweep_n = {sweep_n!r} must be an integer >= 0")
    start = time.perf_counter()
    loops = {c: build_loop(spec) if isinstance(spec, str) else spec
             for c, spec in loops.items()}
    if t_final is not None:
        scenario_objects = {k: dataclasses.replace(v, t_final=t_final)
                            for k, v in scenario_objects.items()}
    bar = tqdm(total=len(controllers) * (len(scenarios) + bool(ks)),
               desc="runs", disable=not progress, unit="run")
    runs, metrics = {}, {}
    for c in controllers:
        for s in scenarios:
            bar.set_postfix_str(f"{c} on {s}")
            r = simulate(loops[c], scenario_objects[s], engine=engine)
            runs[(c, s)] = r
            metrics[(c, s)] = {m: fn(r) for m, (fn, _, _) in METRICS.items()}
            bar.update()
    robustness = {}
    if ks:
        sc = scenario("ks22", **over)
        for c in controllers:
            bar.set_postfix_str(f"{c}: {len(ks)} stiffnesses")
            res = simulate_batch(loops[c], sc, [{"K_s": k} for k in ks],
                                 errors="return")
            robustness[c] = [
                (k, None, r.time) if isinstance(r, SimulationError) else
                (k, max_abs_after(r.time, r.outputs["e_l"], 2.0), None)
                for k, r in zip(ks, res)]
            bar.update()
    bar.close()
    sweep_res, sweep_settings = None, None
    if sweep_n:
        space = default_space()
        sweep_res = run_sweep(loops, scenario("ks22", **over), space,
                              sweep_n, sampler="lhs", seed=0,
                              metrics=list(SWEEP_METRICS), progress=progress)
        sweep_settings = {"n": sweep_n, "sampler": "lhs", "seed": 0,
                          "space": {k: d.spec() for k, d in space.items()},
                          "metrics": list(SWEEP_METRICS)}
    from .loops import GAIN_PRESETS
    settings = {
        "controllers": descriptions,
        "scenarios": {s: sc.description
                      + "".join(f"; {k} = {v:g}" for k, v in
                                _overrides(sc).items())
                      for s, sc in scenario_objects.items()},
        "t_final": t_final, "robust_K_s": ks, "engine": engine,
        "solver": {"method": DEFAULT_METHOD, "rtol": DEFAULT_RTOL,
                   "atol": DEFAULT_ATOL},
        "gains": {c: dict(loops[c].params) for c in controllers},
        "presets": {k: dict(v) for k, v in GAIN_PRESETS.items()},
        "sweep": sweep_settings,
        "versions": _versions(),
    }
    return Comparison(controllers, scenarios, runs, metrics, robustness,
                      settings, time.perf_counter() - start, sweep_res,
                      scenario_objects=scenario_objects)


def _controller_loops(controllers):
    """``({label: name or loop}, {label: description})`` of what
    :func:`compare` was given, checked."""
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
    out = {}
    for s in scenarios:
        if isinstance(s, Scenario):
            sc = s
            diff = _overrides(sc)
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


