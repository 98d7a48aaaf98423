"""A sweep's table of runs and its analyses and figures.

A run that diverges, fails in the solver or whose parameters are out of
range is a row with ``status`` ``'diverged'``, ``'failed'`` or
``'invalid'``, its failure time and message, and no metric values (NaN
there means "no value", never a measured number; every analysis method
leaves those rows out and counts them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..run.metrics import METRICS

__all__ = ["SweepResult"]


# ------------------------------------------------------------------- result
@dataclass
class SweepResult:
    """What :func:`~.sweep` measured.

    Attributes
    ----------
    rows : list of dict
        One per run and controller: ``run``, ``controller``,
        ``param_hash``, the parameters, ``status``, ``fail_time``,
        ``message`` and the metrics (NaN where a run has no value).
    parameters, metrics : list of str
    traces : dict
        ``(run, controller) -> {signal: list}``: downsampled traces of the
        worst runs (see ``keep_worst``).
    wall_time : float
    """

    rows: list
    parameters: list
    metrics: list
    traces: dict = field(default_factory=dict)
    wall_time: float = 0.0
    store: Path | None = None

    def to_pandas(self):
        """The table as a DataFrame (needs pandas)."""
        import pandas as pd
        return pd.DataFrame(self.rows).sort_values(
            ["run", "controller"]).reset_index(drop=True)

    def _ok(self, controller=None):
        return [r for r in self.rows if r["status"] == "ok" and
                (controller is None or r["controller"] == controller)]

    @property
    def controllers(self):
        return list(dict.fromkeys(r["controller"] for r in self.rows))

    def counts(self) -> dict:
        """``controller -> {status: count}``."""
        out = {}
        for r in self.rows:
            d = out.setdefault(r["controller"], {})
            d[r["status"]] = d.get(r["status"], 0) + 1
        return out

    def percentiles(self, metric, q=(50, 90, 99)) -> dict:
        """``controller -> {q: value}`` over the successful runs."""
        self._metric(metric)
        out = {}
        for c in self.controllers:
            v = np.array([r[metric] for r in self._ok(c)], dtype=float)
            out[c] = {p: float(np.percentile(v, p)) if v.size else math.nan
                      for p in q}
        return out

    def worst(self, metric, k=5, controller=None) -> list:
        """The ``k`` runs with the largest ``metric`` (failed runs first:
        a failure is worse than any value)."""
        self._metric(metric)
        rows = [r for r in self.rows if controller is None or
                r["controller"] == controller]
        return sorted(rows, key=lambda r: (r["status"] == "ok",
                                           -(r[metric] if r["status"] ==
                                             "ok" else 0.0)))[:k]

    def sensitivity(self, metric) -> dict:
        """``controller -> {parameter: Spearman rank correlation}`` of each
        parameter with the metric, over the successful runs."""
        from scipy.stats import spearmanr
        self._metric(metric)
        out = {}
        for c in self.controllers:
            ok = self._ok(c)
            y = np.array([r[metric] for r in ok], dtype=float)
            out[c] = {}
            for p in self.parameters:
                x = np.array([r[p] for r in ok], dtype=float)
                if y.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                    out[c][p] = math.nan
                else:
                    out[c][p] = float(spearmanr(x, y).statistic)
        return out

    def _metric(self, metric):
        if metric not in self.metrics:
            raise ValueError(f"metric {metric!r} was not kept by this "
                             f"sweep; kept: {', '.join(self.metrics)}")

    def summary(self) -> str:
        """One line: runs, failures per controller, wall time."""
        parts = []
        for c, d in self.counts().items():
            bad = sum(v for s, v in d.items() if s != "ok")
            parts.append(f"{c}: {d.get('ok', 0)} ok" +
                         (f", {bad} failed" if bad else ""))
        n = len({r["run"] for r in self.rows})
        return (f"{n} parameter sets x {len(self.controllers)} controllers "
                f"({'; '.join(parts)}) in {self.wall_time:.1f} s")

    def plot_cdf(self, metric, ax=None):
        """Empirical CDF of a metric per controller (log x)."""
        import matplotlib.pyplot as plt
        self._metric(metric)
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        for c in self.controllers:
            v = np.sort([r[metric] for r in self._ok(c)])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post",
                        label=f"{c} ({v.size} runs)")
        ax.set_xscale("log")
        _log_ticks(ax.xaxis)
        ax.set_xlabel(_label(metric))
        ax.set_ylabel("fraction of runs <= value")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        return ax

    def plot_worst(self, metric, controller=None, ax=None):
        """The metric against the parameter it correlates with most."""
        import matplotlib.pyplot as plt
        self._metric(metric)
        controller = controller or self.controllers[0]
        sens = self.sensitivity(metric)[controller]
        finite = {p: abs(v) for p, v in sens.items() if not math.isnan(v)}
        p = max(finite, key=finite.get) if finite else self.parameters[0]
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        ok = self._ok(controller)
        ax.semilogy([r[p] for r in ok], [r[metric] for r in ok], ".",
                    ms=4, label=controller)
        _log_ticks(ax.yaxis)
        ax.set_xlabel(f"{p} (rank correlation {sens[p]:+.2f})")
        ax.set_ylabel(_label(metric))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        return ax


def _label(metric):
    unit = METRICS[metric][1] if metric in METRICS else ""
    return f"{metric} ({unit})" if unit else metric


def _log_ticks(axis):
    # labels at 1, 2 and 5 per decade, none in between: a range of less
    # than a decade stays labelled, and minor labels never collide
    from matplotlib import ticker
    axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0),
                                             numticks=30))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())
