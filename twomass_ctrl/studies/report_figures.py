"""The comparison's figures: each scenario's response, the loops'
frequency responses and the robustness over the stiffness.

:class:`ComparisonFigures` is the plotting half of
:class:`~twomass_ctrl.studies.report.Comparison` (a mixin).
"""

from __future__ import annotations

import numpy as np

from ..paper import K_S_NOMINAL, TRACKING_BAND
from ..run.metrics import load_error
from ..run.plotting import clip_start_up, controller_styles, envelope
from ..run.scenarios import scenario
from .report_html import FREQUENCY_K_S

__all__ = ["ComparisonFigures"]


class ComparisonFigures:
    """The figures of a :class:`~twomass_ctrl.studies.report.Comparison`."""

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
