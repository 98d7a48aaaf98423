"""Every controller family designed for the user's drive, at equal effort.

:func:`design_for_drive` takes a drive file (:mod:`twomass_ctrl.run.drivefile`)
and designs each family of :data:`DRIVE_FAMILIES` for *that* plant,
nominal model, drive and duty, on equal terms:

* **the start is the family's rule for the user's plant**: the PID's and
  the RRC's tuning rules on the nominal model over the file's stiffness
  range (:func:`~twomass_ctrl.control.pid.tune_pid`,
  :func:`~twomass_ctrl.control.rrc.tune_rrc`); the state feedback's
  bandwidths from the plant's resonance and the drive's sample period
  (:func:`statefb_rule`); the SMC's tuned preset on a continuous drive and
  the discrete SMC's rule
  (:func:`~twomass_ctrl.control.discrete_smc.smc_discrete_design`,
  implicit laws) on a sampled one. On a sampled drive every family runs
  discretised: the SMC's laws implicit, the state feedback's feedback
  and observers with their poles placed in ``z`` (the feedback on the
  zero-order-hold nominal plant; the observers fed by the angles where
  encoders measure them, :func:`statefb_observer`), the PID's own
  discrete law, the RRC's blocks by exact zero-order hold;
* **one search, one budget, one objective, several seeds**: the same
  seeded (1+1)-ES (:func:`twomass_ctrl.design.smc_tuning.es_minimise`) moves every
  searched value up to a decade either side of the start
  (:data:`SEARCH_DECADES`), with the same ``budget`` per seed and the same
  seeds for every family; the best seed's design is kept, the spread over
  the seeds is reported;
* **the objective is the report's requirements** (:func:`run_score`), on
  the file's drive and torque limit, on *design* variants of the duty
  (:func:`design_scenarios`: the sine 1.2x faster against a load torque
  1.4x larger at 1.5x its frequency, and the set points mirrored) at the
  ends and the middle of the stiffness range; the report then scores the
  duty itself (held out) at the ends and the thirds of the range (the
  thirds held out too, :data:`REPORT_K_S`).

Objective per run (smaller is better)::

    log10(max |e_l| settled / band)                       accuracy, margin
    + 3 sum over smooth, off limit, shaft of max(0, log10(value/limit))
    + 10 if the run fails

summed over the design scenarios of the worst over the stiffnesses; the
"settled" window is the file's ``settling_time`` after the start and
after each step (:func:`twomass_ctrl.run.requirements.settled_mask`).

Results are cached by the drive file's content, the budget, the seeds and
the families (``<cache>/designs/``), so the report on a drive designs once.
The shipped drive files' designs ship too (``twomass_ctrl/drives/``, the
same JSON under the same name, read when the cache has none), so the
default report does not design on a new machine; ``twomass-ctrl design
--drive paper_reference --no-cache --save twomass_ctrl/drives`` makes
them again (a test re-runs one of the shipped searches and checks that it
gives the shipped result).
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.discrete_smc import smc_discrete_design
from ..control.pid import pid_design, pid_loop, tune_pid
from ..control.registry import build_loop
from ..control.rrc import rrc_design, rrc_loop, tune_rrc
from ..control.smc_loop import smc_gains, smc_loop
from ..control.statefb import design_statefb, statefb_loop
from ..core.cachedir import cache_dir, private_dir, write_private
from ..core.engine import SimulationError
from ..model.plant import resonance_frequencies
from ..model.signals import (
    sine_load_torque,
    sine_reference,
    trajectory_reference,
)
from ..run.drivefile import DriveFile, drive_file_text, load_drive_file
from ..run.metrics import load_error
from ..run.requirements import requirement_list, steps_of
from ..run.scenarios import Scenario
from ..run.simulate import precompile, simulate_batch
from .search import DESIGN_T_MAX
from .smc_tuning import SEARCH_SPACE, TIES, es_minimise

__all__ = ["DRIVE_FAMILIES", "DRIVE_BUDGET", "DRIVE_SEEDS", "SEARCH_DECADES",
           "DriveDesign", "FamilyDesign", "design_for_drive",
           "design_scenarios", "run_score", "drive_objective",
           "design_file_name", "save_design", "SHIPPED_DESIGNS",
           "statefb_rule", "statefb_observer", "family_start",
           "family_loop", "family_params",
           "report_scenarios", "IDEAL_PRESETS",
           "DESIGN_K_S", "REPORT_K_S",
           "ideal_loops"]

#: The families designed for a drive.
DRIVE_FAMILIES = ("smc", "pid", "rrc", "statefb")
#: Candidate evaluations per seed and family (after the start).
DRIVE_BUDGET = 40
#: Seeds of every family's search.
DRIVE_SEEDS = (0, 1, 2)
#: How far a search may move each value from its rule's start (decades).
SEARCH_DECADES = 1.0
#: Bumped when the objective or the families change (part of the cache key;
#: 2: the state feedback's gain placed in z on a sampled drive; 3: its
#: observers fed by the angles on a drive with encoders; 4: the RRC limits
#: its own command, with anti-windup).
_VERSION = 4
#: Weight of a failed requirement other than tracking in the objective.
_PENALTY = 3.0


# ------------------------------------------------------------- objective
def design_scenarios(df: DriveFile) -> dict:
    """The design variants of the duty (module notes; not the report's)."""
    d = df.duty
    load = lambda: sine_load_torque(1.4 * d.load_torque_amplitude,
                                    1.5 * d.load_torque_frequency)
    mirrored = (tuple(d.step_times), tuple(-v for v in d.step_levels))
    limits = df.trajectory_limits()
    return {
        "design-sine": Scenario(
            "design-sine", "the duty's sine 1.2x faster, the load torque "
            "1.4x larger at 1.5x its frequency (design set)",
            lambda: sine_reference(d.reference_amplitude,
                                   1.2 * d.reference_frequency), load,
            params=dict(df.plant), t_final=d.duration),
        "design-steps": Scenario(
            "design-steps", "the duty's set points mirrored, through the "
            "trajectory generator (design set)",
            lambda: trajectory_reference(*mirrored, **limits), load,
            params=dict(df.plant), t_final=d.duration),
    }


def run_score(r, df: DriveFile, steps, failed=None) -> float:
    """The objective's score of one run (module notes)."""
    if failed is not None or r is None:
        return 10.0
    e, T = load_error(r), r.outputs["T_m"]
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(T))):
        return 10.0
    score = 0.0
    for q in requirement_list(df.requirements):
        v, lim = q.measure(r, steps, df.drive.T_max), q.limit(df.drive.T_max)
        if not math.isfinite(v):
            return 10.0
        if q.key == "tracking":
            score += math.log10(max(v, 1e-12) / lim)
        elif v > lim:
            score += _PENALTY * (math.log10(v / lim) if lim > 0 else 1.0)
    return score


def drive_objective(loop, df: DriveFile, params=None, scenarios=None,
                    K_s_values=None, max_steps=400_000):
    """Sum over the design scenarios of the worst :func:`run_score` over
    the stiffnesses (smaller is better); returns ``(value, scores)``."""
    scenarios = design_scenarios(df) if scenarios is None else scenarios
    K_s_values = df.K_s_values(DESIGN_K_S) if K_s_values is None else \
        K_s_values
    scores = {}
    for name, sc in scenarios.items():
        steps = steps_of(sc)
        runs = simulate_batch(loop, sc, [{**(params or {}), "K_s": float(k)}
                                         for k in K_s_values],
                              errors="return", max_steps=max_steps)
        for k, r in zip(K_s_values, runs):
            bad = isinstance(r, (SimulationError, ValueError))
            scores[(name, float(k))] = run_score(
                None if bad else r, df, steps, r if bad else None)
    worst = {}
    for (name, _), v in scores.items():
        worst[name] = max(worst.get(name, -math.inf), v)
    return sum(worst.values()), scores


# -------------------------------------------------------------- families
def statefb_rule(df: DriveFile) -> dict:
    """The state feedback's starting bandwidths for a drive: both
    observers twelve times the nominal resonance ``omega_r``, but no
    faster than a quarter of the loop's rate ``1/((delay + 1) Ts)`` on a
    sampled drive (the observers read the sampled speeds one delay late);
    the feedback at ``omega_r`` or a sixth of the observers, the slower
    (its fastest pole, 1.75 ``omega_c``, stays under a third of them)."""
    _, w_r = resonance_frequencies({k[:-2]: v for k, v in df.nominal.items()})
    w_o = 12.0 * w_r
    if df.drive.Ts is not None:
        w_o = min(w_o, 0.25 / ((df.drive.delay + 1) * df.drive.Ts))
    return {"omega_c": min(w_r, w_o / 6.0), "omega_ol": w_o,
            "omega_om": w_o}


def statefb_observer(df: DriveFile) -> str:
    """The state feedback's observer structure for a drive: fed by the
    angles where encoders measure them (the observers' own speeds, not
    differences of counts: at equal bandwidths on the reference drive, 2x
    less error and 6x less torque variation on the sine), by the speeds
    otherwise (:func:`twomass_ctrl.control.statefb.statefb_block`)."""
    return "angle" if df.drive.encoder_counts else "speed"


def _smc_rule(df):
    if df.drive.Ts is None:
        g = smc_gains("tuned")
        g["T_max"] = min(g["T_max"], df.drive.T_max)
        return g, None
    d = smc_discrete_design(df.drive, df.nominal)
    return dict(d.gains), d


#: The SMC's searched gains: the one SMC search space's (the others keep
#: the rule's values; Remark 4's ties are kept).
_SMC_KEYS = tuple(SEARCH_SPACE)


def family_start(family: str, df: DriveFile) -> dict:
    """The searched values' start: the family's rule for the drive."""
    _check_family(family)
    grid = df.K_s_values(5)
    if family == "pid":
        d = tune_pid(df.nominal, K_s_grid=grid)
        return {"Kp_pid": d.Kp, "Ki_pid": d.Ki, "Kd_pid": d.Kd}
    if family == "rrc":
        d = tune_rrc(nominal=df.nominal, K_s_grid=grid)
        return {"H": d.H, "K_P": d.K_P, "K_I": d.K_I, "K_pos": d.K_pos}
    if family == "statefb":
        return statefb_rule(df)
    g, _ = _smc_rule(df)
    return {k: g[k] for k in _SMC_KEYS if g[k] > 0}


def _bounds(family, start):
    f = 10.0 ** SEARCH_DECADES
    out = {k: (v / f, v * f) for k, v in start.items()}
    if family == "rrc":                       # a resonance ratio above 1
        out["H"] = (max(1.05, start["H"] / f), min(6.0, start["H"] * f))
    return out


def family_params(family: str, df: DriveFile, values) -> dict:
    """The python-control params that set ``values`` on the family's loop
    (``{}`` for the RRC, whose values are its blocks' matrices: its loop
    is built per design)."""
    _check_family(family)
    nom, T_max = df.nominal, df.drive.T_max
    if family == "pid":
        d = pid_design(values["Kp_pid"], values["Ki_pid"], values["Kd_pid"],
                       nominal=nom, K_s_grid=())
        return {**values, "Tt_pid": d.Tt}
    if family == "rrc":
        return {}
    if family == "statefb":
        return design_statefb(**values, nominal=nom, K_s_grid=(),
                              Ts=df.drive.Ts,
                              observer=statefb_observer(df)).params(T_max,
                                                                     nom)
    rule, _ = _smc_rule(df)
    g = smc_gains({**rule, **values})
    for tied, leader in TIES.items():
        if leader in values:
            g[tied] = values[leader]
    return g


def family_loop(family: str, df: DriveFile, values=None):
    """``(loop, params)``: the family's closed loop on the drive and the
    python-control params of ``values`` (default the start,
    :func:`family_params`)."""
    _check_family(family)
    values = family_start(family, df) if values is None else dict(values)
    drive, nom, pb = df.drive, df.nominal, df.plant_block()
    params = family_params(family, df, values)
    if family == "pid":
        base = pid_design(values["Kp_pid"], values["Ki_pid"],
                          values["Kd_pid"], nominal=nom, K_s_grid=())
        return pid_loop(base, nominal=nom, plant_block=pb,
                        drive=drive), params
    if family == "rrc":
        d = rrc_design(**values, nominal=nom, K_s_grid=())
        return rrc_loop(d, nominal=nom, plant_block=pb, drive=drive), params
    if family == "statefb":
        d = design_statefb(**values, nominal=nom, K_s_grid=(),
                           Ts=drive.Ts, observer=statefb_observer(df))
        return statefb_loop(d, nominal=nom, plant_block=pb,
                            drive=drive), params
    _, ddesign = _smc_rule(df)
    if ddesign is None:
        return smc_loop(params, nominal=nom, plant_block=pb,
                        drive=drive), params
    return smc_loop(params, nominal=nom, plant_block=pb, drive=ddesign.drive,
                    discretization="implicit",
                    horizon=ddesign.horizon), params


def _check_family(family):
    if family not in DRIVE_FAMILIES:
        raise ValueError(f"unknown family {family!r}; known: "
                         f"{', '.join(DRIVE_FAMILIES)}")


# ---------------------------------------------------------------- search
def _search(text, path, family, seed, budget, start=None):
    # one (family, seed) search; a process pool's or dask's task, so it
    # takes the file's text (the DriveFile's scenarios hold closures) and
    # the rule's start, computed once for every seed (the PID's and the
    # RRC's rules are seconds of Nelder-Mead each)
    df = drive_file_text(text, path)
    start = family_start(family, df) if start is None else dict(start)
    keys = list(start)
    bounds = _bounds(family, start)
    scenarios = design_scenarios(df)
    # the candidates share one loop where the values are its params (the
    # compiled engine takes new params without compiling), built once from
    # the start; the RRC's values are its blocks' matrices
    shared = None if family == "rrc" else family_loop(family, df, start)[0]

    def run(v):
        values = dict(zip(keys, np.exp(v).tolist()))
        try:
            if shared is None:
                loop, params = family_loop(family, df, values)
            else:
                loop, params = shared, family_params(family, df, values)
        except (ValueError, np.linalg.LinAlgError, ArithmeticError):
            return 100.0, {}                   # no design for these values
        return drive_objective(loop, df, params, scenarios)
    x, scores, history = es_minimise(
        run, [start[k] for k in keys], [bounds[k] for k in keys], budget,
        seed, 0.5)
    value = history[-1] if history else math.nan
    return {"family": family, "seed": seed,
            "values": dict(zip(keys, np.exp(x).tolist())), "value": value,
            "start": start, "history": history,
            "scores": {f"{s} K_s={k:g}": v for (s, k), v in scores.items()}}


@dataclass
class FamilyDesign:
    """One family's design for a drive: the best seed's values and the
    spread of the objective over the seeds."""

    family: str
    values: dict
    value: float
    seeds: dict                      # seed -> objective
    start: dict
    start_value: float = math.nan

    @property
    def spread(self) -> float:
        """Worst minus best objective over the seeds (decades of error)."""
        v = list(self.seeds.values())
        return max(v) - min(v) if v else math.nan


@dataclass
class DriveDesign:
    """Every family designed for one drive (:func:`design_for_drive`)."""

    drive_file: DriveFile
    families: dict                   # family -> FamilyDesign
    budget: int
    seeds: tuple
    seconds: float = 0.0
    cached: bool = False
    runs: list = field(default_factory=list, repr=False)

    def loop(self, family: str):
        """The family's designed loop on the drive."""
        return family_loop(family, self.drive_file,
                           self.families[family].values)

    def loops(self) -> dict:
        """``{'<family>-designed': loop}`` for every family, each loop's
        params set to its design (so a report runs it as designed)."""
        out = {}
        for fam in self.families:
            loop, params = self.loop(fam)
            if params:
                loop = _with_params(loop, params)
            out[f"{fam}-designed"] = loop
        return out

    def table(self) -> list:
        """One row per family: objective of the best seed, the spread, the
        rule's objective and the values."""
        return [{"family": f, "objective": d.value, "spread": d.spread,
                 "start": d.start_value, "values": d.values}
                for f, d in self.families.items()]

    def to_dict(self) -> dict:
        return {"drive": self.drive_file.name, "key": self.drive_file.key,
                "budget": self.budget, "seeds": list(self.seeds),
                "seconds": self.seconds, "runs": self.runs}


def _with_params(loop, params):
    # the loop with its defaults replaced, so every engine and the report
    # run the design without being told its params
    p = dict(loop.params)
    p.update({k: v for k, v in params.items() if k in p})
    loop.params = p
    return loop


def design_file_name(df, budget=DRIVE_BUDGET, seeds=DRIVE_SEEDS,
                     families=DRIVE_FAMILIES) -> str:
    """The name a design is filed under (cache, shipped, ``--save``): the
    drive file's content key, the budget, the seeds, the families and the
    objective's version."""
    return (f"{df.key[:20]}-b{budget}-s{'_'.join(map(str, seeds))}-"
            f"{'_'.join(families)}-v{_VERSION}.json")


def _cache_file(df, budget, seeds, families):
    return cache_dir() / "designs" / design_file_name(df, budget, seeds,
                                                      families)


#: Where the shipped drive files' designs are.
SHIPPED_DESIGNS = Path(__file__).parent.parent / "drives"


def _read_design(path, df, families, budget, seeds):
    try:
        data = json.loads(path.read_text())
        if data.get("key") != df.key:
            return None
        return _collect(df, families, budget, seeds, data["runs"])
    except (ValueError, KeyError, OSError):
        return None                                # a damaged file: redo


def save_design(design: DriveDesign, folder) -> Path:
    """Write a design into ``folder`` under :func:`design_file_name` (the
    JSON the cache holds; what ships in ``twomass_ctrl/drives/``)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{str(folder)!r} is not a folder")
    path = folder / design_file_name(design.drive_file, design.budget,
                                     design.seeds, tuple(design.families))
    path.write_text(json.dumps(design.to_dict(), indent=1) + "\n")
    return path


def _check_budget(budget, seeds):
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise ValueError(f"budget = {budget!r} must be an integer >= 0 "
                         "(candidate evaluations per seed)")
    seeds = tuple(seeds)
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int)
                        or s < 0 for s in seeds):
        raise ValueError(f"seeds = {seeds!r} must be one or more integers "
                         ">= 0")
    return seeds


def design_for_drive(drive_file, families=DRIVE_FAMILIES,
                     budget=DRIVE_BUDGET, seeds=DRIVE_SEEDS, *, workers=None,
                     client=None, progress=False, cache=True) -> DriveDesign:
    """Design every family for a drive, at equal effort (module notes).

    Parameters
    ----------
    drive_file : DriveFile or str or Path
        The drive (:func:`twomass_ctrl.run.drivefile.load_drive_file`).
    families : sequence of str, optional
        Of :data:`DRIVE_FAMILIES`.
    budget : int, optional
        Candidate evaluations per seed, the same for every family.
    seeds : sequence of int, optional
        The seeds of every family's search.
    workers : int, optional
        Processes (default the CPUs available); 1 searches in this one.
    client : dask.distributed.Client, optional
        Run the searches on a dask cluster instead of local processes.
    progress : bool, optional
        A tqdm bar over the searches ("designing").
    cache : bool, optional
        Read the result from the cache or the shipped designs (by the
        file's content) and write it to the cache.

    Returns
    -------
    DriveDesign
    """
    import time

    df = drive_file if isinstance(drive_file, DriveFile) else \
        load_drive_file(drive_file)
    families = tuple(families)
    for f in families:
        _check_family(f)
    if not families:
        raise ValueError("give at least one family")
    seeds = _check_budget(budget, seeds)
    if workers is not None and (isinstance(workers, bool) or not isinstance(
            workers, int) or workers < 1):
        raise ValueError(f"workers = {workers!r} must be an integer >= 1")
    path = _cache_file(df, budget, seeds, families)
    if cache:
        for p in (path, SHIPPED_DESIGNS / path.name):
            out = _read_design(p, df, families, budget, seeds) \
                if p.exists() else None
            if out is not None:
                out.cached = True
                return out
    text = df.text
    jobs = [(f, s) for f in families for s in seeds]
    t0 = time.perf_counter()
    starts = {f: family_start(f, df) for f in families}
    _precompile(df, starts, workers)
    runs = _run_jobs(text, df.path, jobs, budget, workers, client, progress,
                     starts)
    out = _collect(df, families, budget, seeds, runs)
    out.seconds = time.perf_counter() - t0
    if cache:
        private_dir(path.parent)
        write_private(path, json.dumps(out.to_dict(), indent=1))
    return out


def _precompile(df, starts, workers):
    loops = []
    for f, start in starts.items():
        try:
            loops.append(family_loop(f, df, start)[0])
        except ValueError:
            continue
    precompile(loops, list(design_scenarios(df).values()),
               workers=workers)


def _run_jobs(text, path, jobs, budget, workers, client, progress, starts):
    from tqdm.auto import tqdm
    bar = tqdm(total=len(jobs), desc="designing", disable=not progress)
    runs = []
    try:
        if client is not None:
            futures = [client.submit(_search, text, path, f, s, budget,
                                     starts[f], pure=False)
                       for f, s in jobs]
            from dask.distributed import as_completed as dask_completed
            for fut in dask_completed(futures):
                runs.append(fut.result())
                bar.update()
        elif workers == 1 or len(jobs) == 1:
            for f, s in jobs:
                runs.append(_search(text, path, f, s, budget, starts[f]))
                bar.update()
        else:
            n = workers or len(os.sched_getaffinity(0))
            with ProcessPoolExecutor(max_workers=min(n, len(jobs))) as ex:
                futs = [ex.submit(_search, text, path, f, s, budget,
                                  starts[f]) for f, s in jobs]
                for fut in as_completed(futs):
                    runs.append(fut.result())
                    bar.update()
    finally:
        bar.close()
    return runs


def _collect(df, families, budget, seeds, runs):
    fams = {}
    for f in families:
        mine = sorted((r for r in runs if r["family"] == f),
                      key=lambda r: r["seed"])
        if not mine:
            raise ValueError(f"no search result for family {f!r}")
        best = min(mine, key=lambda r: (r["value"], r["seed"]))
        fams[f] = FamilyDesign(
            f, best["values"], best["value"],
            {r["seed"]: r["value"] for r in mine}, best["start"],
            best["history"][0] if best["history"] else math.nan)
    return DriveDesign(df, fams, budget, tuple(seeds), runs=runs)


# ---------------------------------------------------------------- report
#: Stiffnesses of the design runs and of the report's, as counts of
#: :meth:`DriveFile.K_s_values <twomass_ctrl.run.drivefile.DriveFile.K_s_values>`:
#: the design sees the ends and the middle, the report the ends and the
#: thirds (two stiffnesses no design run saw).
DESIGN_K_S, REPORT_K_S = 3, 4


def report_scenarios(df: DriveFile) -> tuple:
    """``(scenarios, stress)`` of a drive's report: the duty's sine and
    generated steps at the ends and the thirds of the stiffness range
    (:data:`REPORT_K_S`; the thirds held out from the design runs), and
    its ideal steps at the plant's stiffness (the stress row)."""
    import dataclasses
    base = df.scenarios()
    seen = df.K_s_values(DESIGN_K_S)
    out = []
    for name in ("sine", "steps"):
        for k in df.K_s_values(REPORT_K_S):
            sc = base[name]
            held = "" if any(math.isclose(k, v) for v in seen) else \
                " (a stiffness held out from the design)"
            out.append(dataclasses.replace(
                sc, name=f"{name} K_s={k:.3g}",
                description=sc.description + held,
                params={**sc.params, "K_s": k}))
    ideal = dataclasses.replace(base["steps-ideal"],
                                name=f"steps-ideal K_s={df.plant['K_s']:g}")
    return out + [ideal], (ideal.name,)


#: Each family's shipped design for the paper's plant on the ideal drive
#: (registered controllers; each the best of its family's searches of
#: :mod:`twomass_ctrl.design.search` at one budget): the ideal column of a report
#: on the paper's plant.
IDEAL_PRESETS = {"smc": "smc-tuned", "pid": "pid-searched",
                 "rrc": "rrc-searched", "statefb": "statefb"}


def _presets_apply(df):
    # the shipped designs are the paper's plant's under the design limit
    return df.paper_plant and df.drive.T_max == DESIGN_T_MAX


def ideal_loops(df: DriveFile, families=DRIVE_FAMILIES, **design_options):
    """``({'<family>-designed': loop}, how)``: every family designed for
    the drive file's plant on the *ideal* drive (:meth:`DriveFile.ideal
    <twomass_ctrl.run.drivefile.DriveFile.ideal>`), and how they were
    designed: the shipped presets (:data:`IDEAL_PRESETS`) on the paper's
    plant under their design's 100 N m limit
    (:data:`twomass_ctrl.design.search.DESIGN_T_MAX`), else
    :func:`design_for_drive` of the ideal file (continuous
    runs: slower than a sampled drive's design; cached)."""
    ideal = df.ideal()
    if _presets_apply(df):
        loops = {f"{f}-designed": build_loop(IDEAL_PRESETS[f],
                                             drive=ideal.drive)
                 for f in families}
        return loops, "the shipped designs " + ", ".join(
            f"{IDEAL_PRESETS[f]} ({f})" for f in families)
    d = design_for_drive(ideal, families, **design_options)
    return d.loops(), (f"designed for the ideal drive at budget "
                       f"{d.budget}, seeds {', '.join(map(str, d.seeds))}")
