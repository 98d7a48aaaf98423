"""Implementation-effects study: every controller against the sample period.

Which controller keeps its tracking on a real drive? :func:`implementation_study`
runs each controller (SMC with the paper's and the tuned gains, the state
feedback, PID, RRC) on the same drive (:class:`~twomass_ctrl.model.drive.DriveSpec`,
the report's 100 N m torque limit for all, the ideal rows included) for a
grid of sample
periods and a set of *effects* (sampling alone, encoder quantisation, a
computation delay, friction and backlash, all together), and records the
tracking error and the torque's chattering. :meth:`StudyResult.lost_at`
gives the sample period beyond which each controller loses its tracking,
by a stated rule. The numbers come from the runs; nothing here is canned.

The tracking error is the true ``theta_l - theta_ref`` (with sensors the
controller's own ``e_l`` is what it measures). The output grid is the
sample period itself (or 1 ms if longer), so the held torque's every jump
is seen by the chattering measures (total variation, share of power above
50 Hz, :mod:`twomass_ctrl.run.metrics`).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..control.registry import CONTROLLERS, SAMPLED_ONLY, build_loop
from ..core.engine import SimulationError
from ..model.drive import DEFAULT_T_MAX, DriveSpec
from ..model.plant import plant
from ..paper import TRACKING_BAND
from ..run.metrics import (
    high_frequency_fraction,
    load_error,
    load_lost,
    max_abs_after,
    rms,
    total_variation,
)
from ..run.scenarios import scenario as get_scenario
from ..run.simulate import simulate

__all__ = ["STUDY_CONTROLLERS", "DEFAULT_TS", "EFFECTS", "FRICTION",
           "BACKLASH", "LOSS_FACTOR", "LOSS_FLOOR", "SAMPLED_ONLY",
           "StudyResult",
           "implementation_study", "plot_study"]

#: The study's controllers: both SMC presets, the SMC designed for the
#: sampled drive (``smc-discrete``), the strongest linear design
#: (``statefb``) and the robust PID and RRC.
STUDY_CONTROLLERS = ("smc", "smc-tuned", "smc-discrete", "statefb", "pid",
                     "rrc")

#: Sample periods of the study (s): 20 us to 2 ms.
DEFAULT_TS = (2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)

#: Friction of the study's plant (N m, rad/s): Coulomb 0.05 N m and a 0.08
#: N m breakaway on each mass, against the 0.35 N m load torque.
FRICTION = {"F_c_m": 0.05, "F_s_m": 0.08, "w_s_m": 0.1,
            "F_c_l": 0.05, "F_s_l": 0.08, "w_s_l": 0.1}
#: Backlash half-width of the study's shaft (rad).
BACKLASH = 1e-3

#: The effects on top of sampling: drive settings and whether the plant has
#: friction and backlash.
EFFECTS = {
    "sampling": ({}, False),
    "encoders 4096": ({"encoder_counts": 4096}, False),
    "encoders 2^20": ({"encoder_counts": 2 ** 20}, False),
    "1-sample delay": ({"delay": 1}, False),
    "friction+backlash": ({}, True),
    "all": ({"encoder_counts": 4096, "delay": 1}, True),
    # the reference drive's sensors and delay
    # (twomass_ctrl.model.drive.REFERENCE_DRIVE) at every sample period
    "reference drive": ({"encoder_counts": 2 ** 17, "delay": 1}, False),
}

#: A controller has lost its tracking at a sample period where its steady
#: error exceeds LOSS_FACTOR times its ideal (continuous, exact) steady error
#: plus LOSS_FLOOR rad, where it has lost the load
#: (:func:`twomass_ctrl.run.metrics.load_lost`, the rule ``simulate`` warns by),
#: or where the run fails.
LOSS_FACTOR = 2.0
LOSS_FLOOR = 1e-3


@dataclass
class StudyResult:
    """Rows of one study (one per controller, effect and sample period).

    Each row: ``controller``, ``effect``, ``Ts`` (None: the ideal loop),
    ``status`` (``'ok'`` or the failure), ``max|e| steady`` and ``RMS e``
    (rad, after ``t_steady``), ``TV T_m`` (N m/s), ``HF T_m``.
    """

    rows: list
    t_steady: float
    scenario: str
    loss_factor: float = LOSS_FACTOR
    loss_floor: float = LOSS_FLOOR
    effects: dict = field(default_factory=dict)
    #: the drive's torque limit of every row (N m)
    T_max: float = math.inf

    def ideal(self, controller):
        """The ideal (continuous, exact) row of a controller."""
        return next(r for r in self.rows if r["controller"] == controller
                    and r["Ts"] is None)

    def _series(self, controller, effect) -> list:
        """The sampled rows of one controller and effect, Ts ascending."""
        return sorted((r for r in self.rows if r["controller"] == controller
                       and r["effect"] == effect), key=lambda r: r["Ts"])

    def reference(self, row) -> float:
        """The error a row is judged against: its controller's ideal one,
        or, for a controller designed for a sampled drive only
        (``smc-discrete``: no continuous row), its own at the shortest
        sample period of the same effect."""
        ideal = self.ideal(row["controller"])
        if ideal["status"] == "ok":
            return ideal["max|e| steady"]
        first = self._series(row["controller"], row["effect"])[0]
        return first["max|e| steady"] if first["status"] == "ok" \
            else math.inf

    def lost(self, row) -> bool:
        """Whether a row has lost its tracking (the module's rule)."""
        if row["status"] != "ok" or row.get("load lost", False):
            return True
        return row["max|e| steady"] > self.loss_factor * \
            self.reference(row) + self.loss_floor

    def largest_ts(self, controller, effect, band=None):
        """The largest sample period of the grid up to which (every
        shorter one included) ``controller`` keeps its tracking under
        ``effect`` (:meth:`lost`) and, with ``band`` (rad), its steady
        error within it; None if it fails at the shortest."""
        best = None
        for r in self._series(controller, effect):
            ok = not self.lost(r) and (
                band is None or r["max|e| steady"] <= band)
            if not ok:
                break
            best = r["Ts"]
        return best

    def lost_at(self, controller, effect):
        """The shortest sample period at which ``controller`` has lost its
        tracking under ``effect``, None if it keeps it on the whole grid."""
        return next((r["Ts"] for r in self._series(controller, effect)
                     if self.lost(r)), None)

    def table(self, value="max|e| steady"):
        """``{(controller, effect): [(Ts, value), ...]}``, Ts ascending."""
        out = {}
        for r in self.rows:
            if r["Ts"] is None:
                continue
            out.setdefault((r["controller"], r["effect"]), []).append(
                (r["Ts"], r[value] if r["status"] == "ok" else math.nan))
        return {k: sorted(v) for k, v in out.items()}

    def headline(self) -> list:
        """One line per controller: where it loses its tracking, per
        effect, computed from the rows."""
        lines = []
        controllers = list(dict.fromkeys(r["controller"] for r in self.rows))
        effects = list(dict.fromkeys(r["effect"] for r in self.rows
                                     if r["Ts"] is not None))
        for c in controllers:
            parts = []
            for e in effects:
                ts = self.lost_at(c, e)
                top = max(r["Ts"] for r in self.rows if r["Ts"] is not None)
                parts.append(f"{e}: " + (f"keeps it to {top * 1e3:g} ms"
                                         if ts is None else
                                         f"lost at Ts = {ts * 1e3:g} ms"))
            ideal = self.ideal(c)
            what = (f"ideal steady error {ideal['max|e| steady']:.2g} rad"
                    if ideal["status"] == "ok" else ideal["status"])
            lines.append(f"{c} ({what}): " + "; ".join(parts))
        return lines


def _row(resp, t_steady):
    o = dict(zip(resp.output_labels, resp.outputs))
    t = resp.time
    e = load_error(resp)
    sel = t >= t_steady
    return {"status": "ok",
            "load lost": load_lost(t, e, o["theta_ref"]),
            "max|e| steady": max_abs_after(t, e, t_steady),
            "RMS e": rms(t[sel], e[sel]),
            "TV T_m": total_variation(t[sel], o["T_m"][sel]),
            "HF T_m": high_frequency_fraction(t[sel], o["T_m"][sel])}


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def implementation_study(controllers=STUDY_CONTROLLERS,  # noqa: PLR0913
                         Ts_values=DEFAULT_TS, effects=None, *,
                         scenario="ks22", t_final=2.0, t_steady=1.0,
                         T_max=DEFAULT_T_MAX, workers=None,
                         engine="compiled") -> StudyResult:
    """Run every controller on the same drive over sample periods and
    effects.

    Parameters
    ----------
    controllers : sequence of str
        Keys of :data:`twomass_ctrl.control.registry.CONTROLLERS`.
    Ts_values : sequence of float
        Sample periods (s).
    effects : dict, optional
        Name -> ``(DriveSpec keyword arguments, friction and backlash on)``;
        default :data:`EFFECTS`.
    scenario : str, optional
        The scenario (default ks22: the paper's sine and load torque).
    t_final, t_steady : float, optional
        Horizon, and the time after which the error counts as steady (s).
    T_max : float, optional
        The drive's torque limit (N m), the same for every controller and
        every row, the ideal one included (default
        :data:`~twomass_ctrl.model.drive.DEFAULT_T_MAX`, the report's; ``inf``:
        none).
    workers : int, optional
        Threads (the compiled engine runs in parallel).
    engine : str, optional
        ``'compiled'`` (default) or ``'python'``.

    Returns
    -------
    StudyResult
    """
    effects = dict(EFFECTS if effects is None else effects)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(f"unknown controller {c!r}; known: "
                             f"{', '.join(CONTROLLERS)}")
    Ts_values = [float(v) for v in Ts_values]
    for v in Ts_values:
        DriveSpec(Ts=v, T_max=T_max)            # the range checks
    if not (0 <= t_steady < t_final):
        raise ValueError(f"t_steady = {t_steady!r} must lie in [0, t_final "
                         f"= {t_final!r})")
    base = get_scenario(scenario, t_final=t_final)
    jobs = [(c, "ideal", None, {}, False) for c in controllers]
    jobs += [(c, name, Ts, kw, fb) for c in controllers
             for name, (kw, fb) in effects.items() for Ts in Ts_values]

    def one(job):
        c, name, Ts, kw, fb = job
        row = {"controller": c, "effect": name, "Ts": Ts}
        if Ts is None and c in SAMPLED_ONLY:
            row.update({"status": "designed for sampled drives only",
                        **dict.fromkeys(("max|e| steady", "RMS e", "TV T_m",
                                         "HF T_m"), math.nan)})
            return row
        try:
            drive = DriveSpec(Ts=Ts, T_max=T_max, **kw)
            loop = build_loop(c, drive=drive, plant_block=plant(
                friction=FRICTION, backlash=BACKLASH) if fb else None)
            sc = dataclasses.replace(base, dt=min(base.dt, Ts or base.dt))
            resp = simulate(loop, sc, engine=engine)
            row.update(_row(resp, t_steady))
        except SimulationError as err:
            row.update({"status": f"failed at t = {err.time:.3g} s",
                        "max|e| steady": math.nan, "RMS e": math.nan,
                        "TV T_m": math.nan, "HF T_m": math.nan})
        return row
    with ThreadPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(one, jobs))
    return StudyResult(rows, t_steady, scenario, effects=effects,
                       T_max=T_max)


def plot_study(result: StudyResult, effects=None, fig=None):
    """Steady tracking error and torque total variation against ``Ts``.

    One column per effect, one line per controller; the dotted line of a
    controller's colour is its ideal (continuous) error, a cross marks
    where it has lost its tracking (:meth:`StudyResult.lost`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    table_e, table_tv = result.table(), result.table("TV T_m")
    controllers = list(dict.fromkeys(r["controller"] for r in result.rows))
    effects = effects or list(dict.fromkeys(
        r["effect"] for r in result.rows if r["Ts"] is not None))
    if fig is None:
        fig = plt.figure(figsize=(max(3.2 * len(effects), 6.4), 5.6),
                         layout="constrained")
    axes = fig.subplots(2, len(effects), sharex=True, sharey="row",
                        squeeze=False)
    colours = dict(zip(controllers, plt.rcParams["axes.prop_cycle"]
                       .by_key()["color"]))
    for j, eff in enumerate(effects):
        ax_e, ax_tv = axes[0, j], axes[1, j]
        for c in controllers:
            if (c, eff) not in table_e:
                continue
            ts, e = np.array(table_e[(c, eff)]).T
            _, tv = np.array(table_tv[(c, eff)]).T
            ax_e.loglog(ts * 1e3, e, "o-", color=colours[c], label=c, ms=3)
            ideal = result.ideal(c)["max|e| steady"]
            if np.isfinite(ideal):
                ax_e.axhline(ideal, color=colours[c], ls=":", lw=0.8)
            lost = result.lost_at(c, eff)
            if lost is not None:
                k = int(np.argmin(np.abs(ts - lost)))
                ax_e.plot(ts[k] * 1e3, e[k] if np.isfinite(e[k]) else
                          ax_e.get_ylim()[1], "x", color=colours[c], ms=9,
                          mew=2)
            ax_tv.loglog(ts * 1e3, tv, "o-", color=colours[c], ms=3)
        ax_e.axhline(TRACKING_BAND, color="k", ls="--", lw=0.8,
                     label="the paper's 2e-4 rad band" if j == 0 else None)
        ax_e.set_title(eff, fontsize=10)
        ax_tv.set_xlabel("Ts (ms)")
        grid = sorted({r["Ts"] * 1e3 for r in result.rows
                       if r["effect"] == eff and r["Ts"] is not None})
        ax_tv.set_xticks(grid, [f"{v:g}" for v in grid])
        ax_tv.xaxis.set_minor_locator(plt.NullLocator())
    axes[0, 0].set_ylabel(f"steady max|e| (rad), t >= {result.t_steady:g} s")
    axes[1, 0].set_ylabel("total variation T_m (N m/s)")
    fig.legend(*axes[0, 0].get_legend_handles_labels(),
               loc="outside right center", fontsize=8)
    limit = (f", T_max = {result.T_max:g} N m" if math.isfinite(result.T_max)
             else "")
    fig.suptitle(f"{result.scenario}: every controller on the same drive"
                 f"{limit}\n(x: tracking lost)", fontsize=11)
    return fig
