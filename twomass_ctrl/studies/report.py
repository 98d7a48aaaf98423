"""Baseline-vs-SMC comparison: one call, one HTML report.

:func:`compare` runs every controller on every scenario and over a K_s grid
(robustness), measures :data:`~twomass_ctrl.run.metrics.METRICS`, and returns a
:class:`Comparison` that shows as a table in Jupyter, converts to a pandas
DataFrame, plots, and writes ``report.html`` (self-contained: figures are
embedded PNGs, no external URL), ``metrics.csv`` and ``metrics.json``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
from tqdm.auto import tqdm

from ..control.registry import CONTROLLERS, DEFAULT_CONTROLLERS, build_loop
from ..control.smc_loop import GAIN_PRESETS, smc_loop
from ..core.blocks import is_number
from ..core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, SimulationError
from ..core.files import output_folder, strict_json
from ..model.drive import REPORT_DRIVE, DriveSpec
from ..model.frequency import loop_frequency
from ..model.plant import NOMINAL_PARAMS, PLANT_PARAMS
from ..paper import k_s_grid
from ..run.metrics import METRICS
from ..run.requirements import (
    PAPER_REQUIREMENTS,
    Requirements,
    assess,
    conclusion,
    ranking,
    recommendation,
)
from ..run.scenarios import Scenario, as_scenario, scenario, scenario_names
from ..run.simulate import precompile, simulate, simulate_batch
from .report_figures import ComparisonFigures
from .report_html import (
    FREQUENCY_COLUMNS,
    FREQUENCY_K_S,
    ROBUST_METRIC,
    STAR_MARGIN,
    SUMMARY_METRICS,
    SWEEP_QUANTILES,
    ComparisonHTML,
    _fmt,
    _frequency_values,
    _versions,
)
from .sweeps import default_space
from .sweeps import sweep as run_sweep

__all__ = ["DEFAULT_SCENARIOS", "DEFAULT_STRESS", "DEFAULT_ROBUST_K_S",
           "Comparison", "compare", "REPORT_FILES", "FREQUENCY_COLUMNS"]

#: The paper's runs and the staircase twice: through the trajectory
#: generator (judged, a settling window after each step) and as ideal
#: steps (:data:`DEFAULT_STRESS`).
DEFAULT_SCENARIOS = ("ks22", "ks26", "ks36", "piecewise-limited",
                     "piecewise")
#: Shown but not judged by the recommendation: ideal steps ask for an
#: infinite acceleration, which no drive's profile generator makes.
DEFAULT_STRESS = ("piecewise",)
DEFAULT_ROBUST_K_S = k_s_grid(10)
#: The files a report folder holds (anything else there is refused).
REPORT_FILES = ("report.html", "metrics.csv", "metrics.json")

#: Parameter sets of the default robustness sweep (``--sweep-n``), and
#: what it reports.
DEFAULT_SWEEP_N = 24
SWEEP_METRICS = ("RMS e_l", "max|e_l| t>=2s", "peak|T_m|")


@dataclass
class Comparison(ComparisonHTML, ComparisonFigures):
    """Result of :func:`compare`.

    Its HTML (``to_html``, the notebook's ``_repr_html_``) is
    :class:`~.report_html.ComparisonHTML`'s, its figures (``plot``,
    ``plot_frequency``, ``plot_robustness``)
    :class:`~.report_figures.ComparisonFigures`'.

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
        """Per scenario, per controller, the
        :data:`~.report_html.SUMMARY_METRICS`: ``{scenario: {controller:
        {metric: value}}}`` (no worst case over unlike scenarios)."""
        return {s: {c: {m: self.metrics[(c, s)][m] for m in SUMMARY_METRICS}
                    for c in self.controllers} for s in self.scenarios}

    def best(self):
        """``{(scenario, metric): controller}`` where one controller is
        clearly best: only among the controllers that meet every
        requirement on that scenario, and only where its value is more
        than :data:`~.report_html.STAR_MARGIN` better than the next one's
        (a near tie marks nobody, nor does a scenario nobody passes)."""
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

    def to_pandas(self):
        """The per-scenario metrics as a DataFrame (needs pandas)."""
        import pandas as pd
        df = pd.DataFrame([{"controller": c, "scenario": s, **ms}
                           for (c, s), ms in self.metrics.items()])
        return df.set_index(["controller", "scenario"])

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


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def compare(controllers=DEFAULT_CONTROLLERS, scenarios=DEFAULT_SCENARIOS,  # noqa: PLR0913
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
    loops, descriptions = _controller_loops(controllers)
    controllers = list(loops)
    if not controllers:
        raise ValueError("give at least one controller")
    scenario_objects = _scenario_objects(scenarios)
    scenarios = list(scenario_objects)
    requirements = _check_requirements(requirements)
    stress = _check_stress(stress, scenarios)
    ks = _check_K_s(robust_K_s)
    over = _check_t_final(t_final)
    if isinstance(sweep_n, bool) or not isinstance(sweep_n, int) or \
            sweep_n < 0:
        raise ValueError(f"sweep_n = {sweep_n!r} must be an integer >= 0")
    _check_drives(loops, drive)
    start = time.perf_counter()
    names, loops = loops, _built_loops(loops, drive, progress)
    scenario_objects = {k: dataclasses.replace(v, **over)
                        for k, v in scenario_objects.items()}
    # the robustness pass's scenario (its runs vary K_s)
    robust_sc = dataclasses.replace(as_scenario(robust_scenario or "ks22"),
                                    **over)
    if engine != "python":
        # every loop's code at once, over the CPUs (one module per
        # structure: the pid variants share theirs)
        precompile(loops.values(), [scenario_objects[s] for s in scenarios]
                   + ([robust_sc] if ks else []), progress=progress)
    bar = tqdm(total=len(controllers) * (len(scenarios) + bool(ks)),
               desc="runs", disable=not progress, unit="run")
    runs, metrics, undefined = _scenario_runs(
        loops, {s: scenario_objects[s] for s in scenarios}, engine, bar)
    robustness = _robustness_runs(loops, robust_sc, ks, bar)
    bar.close()
    freq, freq_notes = (_frequency_pass(loops, names, progress) if frequency
                        else ({}, {}))
    sweep_res, sweep_settings = _sweep_pass(loops, scenario("ks22", **over),
                                            sweep_n, progress)
    settings = _settings(drive, descriptions, scenario_objects, t_final, ks,
                         robust_sc, engine, loops, sweep_settings, undefined)
    return Comparison(controllers, scenarios, runs, metrics, robustness,
                      settings, time.perf_counter() - start, sweep_res,
                      scenario_objects=scenario_objects,
                      drives={c: getattr(loops[c], "drive", None)
                              for c in controllers},
                      drive=drive, frequency=freq, frequency_notes=freq_notes,
                      requirement_values=requirements, stress=stress)


# PLR0913: the settings' parts, each its own key of the report's JSON
def _settings(drive, descriptions, scenario_objects, t_final, ks,  # noqa: PLR0913
              robust_sc, engine, loops, sweep_settings, undefined):
    """The comparison's settings, as the report's JSON keeps them."""
    return {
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
        "gains": {c: _loop_gains(loop) for c, loop in loops.items()},
        "nominal": dict(NOMINAL_PARAMS),
        "presets": {k: dict(v) for k, v in GAIN_PRESETS.items()},
        "sweep": sweep_settings,
        # a metric whose window lies past a short run: undefined (nan in
        # the tables, null in the JSON), with the reason
        "undefined metrics": undefined,
        "versions": _versions(),
    }


def _check_requirements(requirements):
    """The requirements to judge by (default the paper's), checked."""
    if requirements is None:
        return PAPER_REQUIREMENTS
    if not isinstance(requirements, Requirements):
        raise ValueError(f"requirements = {requirements!r} must be a "
                         "twomass_ctrl.run.requirements.Requirements")
    return requirements


def _check_stress(stress, scenarios):
    """The stress scenarios (default those of :data:`DEFAULT_STRESS`
    compared), each one of the compared scenarios."""
    if stress is None:
        return tuple(s for s in DEFAULT_STRESS if s in scenarios)
    for s in stress:
        if s not in scenarios:
            raise ValueError(f"stress scenario {s!r} is not compared; "
                             f"compared: {', '.join(scenarios)}")
    return tuple(stress)


def _check_K_s(robust_K_s):
    """The robustness pass's stiffnesses as floats, each finite and > 0."""
    if isinstance(robust_K_s, (str, bytes)) or not hasattr(robust_K_s,
                                                             "__iter__"):
        raise ValueError(f"robust_K_s = {robust_K_s!r} must be a sequence of "
                         "stiffnesses (N m/rad), e.g. [21, 30, 39], or []")
    ks = list(robust_K_s)
    for i, k in enumerate(ks):
        if not (is_number(k) and math.isfinite(k) and k > 0):
            raise ValueError(f"robust_K_s[{i}] = {k!r} must be a finite "
                             "number > 0 N m/rad")
    return [float(k) for k in ks]


def _check_t_final(t_final):
    """The scenarios' override of a horizon override (``{}`` for each
    scenario's own); at least the metrics' 2 s."""
    if t_final is None:
        return {}
    if not (is_number(t_final) and math.isfinite(t_final)):
        raise ValueError(f"t_final = {t_final!r} must be a number of "
                         "seconds >= 2 (or None: each scenario's own)")
    if t_final < 2.0:
        raise ValueError(f"t_final = {t_final:g} s: the metrics (max |e_l| "
                         "over t >= 2 s) need a horizon of at least 2 s")
    return {"t_final": t_final}


def _check_drives(loops, drive):
    """Refuse a user's loop built for another drive than the comparison's
    (unequal terms), or a drive that is not a DriveSpec."""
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


def _built_loops(loops, drive, progress):
    """``{label: loop}``: each name built on ``drive``, each loop as given."""
    bar = tqdm(total=len(loops), desc="designs", disable=not progress,
               unit="loop")
    built = {}
    for c, spec in loops.items():
        bar.set_postfix_str(c)
        built[c] = build_loop(spec, drive=drive) if isinstance(spec, str) \
            else spec
        bar.update()
    bar.close()
    return built


def _scenario_runs(loops, scenario_objects, engine, bar):
    """``(runs, metrics, undefined)`` of every loop on every scenario, keyed
    ``(controller, scenario)``; ``undefined`` says why a metric is nan."""
    runs, metrics, undefined = {}, {}, {}
    for c, loop in loops.items():
        for s, sc in scenario_objects.items():
            bar.set_postfix_str(f"{c} on {s}")
            r = simulate(loop, sc, engine=engine)
            runs[(c, s)] = r
            metrics[(c, s)], why = _metric_values(r)
            undefined.update({f"{m} of {c} on {s}": w
                              for m, w in why.items()})
            bar.update()
    return runs, metrics, undefined


def _robustness_runs(loops, robust_sc, ks, bar):
    """``{controller: [(K_s, max|e_l| t>=2s or None, time of failure or
    None)]}``: each loop on ``robust_sc`` at each stiffness."""
    robustness = {}
    if not ks:
        return robustness
    for c, loop in loops.items():
        bar.set_postfix_str(f"{c}: {len(ks)} stiffnesses")
        res = simulate_batch(loop, robust_sc, [{"K_s": k} for k in ks],
                             errors="return")
        robustness[c] = [
            (k, None, r.time) if isinstance(r, SimulationError) else
            (k, _metric_values(r, ("max|e_l| t>=2s",))[0][
                "max|e_l| t>=2s"], None)
            for k, r in zip(ks, res)]
        bar.update()
    return robustness


def _frequency_pass(loops, names, progress):
    """``(frequency, notes)``: each loop's frequency analysis over
    :data:`FREQUENCY_K_S`, and a note where it was analysed otherwise or
    not at all."""
    freq, notes = {}, {}
    for c in tqdm(list(loops), desc="frequency", disable=not progress,
                  unit="loop"):
        loop, note = _analysed_loop(loops[c], names[c])
        if note:
            notes[c] = note
        try:
            freq[c] = loop_frequency(loop, FREQUENCY_K_S)
        except ValueError as err:
            notes[c] = f"not analysed: {err}"
    return freq, notes


def _sweep_pass(loops, sweep_scenario, sweep_n, progress):
    """``(SweepResult, settings)`` of the robustness sweep, or ``(None,
    None)`` for ``sweep_n = 0``."""
    if not sweep_n:
        return None, None
    space = default_space()
    res = run_sweep(loops, sweep_scenario, space, sweep_n, sampler="lhs",
                    seed=0, metrics=list(SWEEP_METRICS), progress=progress)
    return res, {"n": sweep_n, "sampler": "lhs", "seed": 0,
                 "space": {k: d.spec() for k, d in space.items()},
                 "metrics": list(SWEEP_METRICS)}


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


