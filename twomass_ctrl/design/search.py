"""Equal design effort: one search, one budget, one held-out objective.

A comparison says something about control laws only if every controller
was designed as hard as the others, for the same drive and on the same
goal. This module gives each *family* (the SMC, the PID, the RRC, the
state feedback) the same seeded (1+1) evolution strategy
(:func:`twomass_ctrl.design.smc_tuning.es_minimise`), the same budget of candidate
evaluations, the same torque limit and the same objective, and the
objective is measured on *design scenarios* that the report does not
score (:data:`DESIGN_SCENARIOS`: another sine, another load torque, large
steps, at K_s = 21, 30, 39; the report scores the paper's runs at K_s =
22, 26, 36).

Objective (:func:`objective`): per design scenario the worst score over
the stiffnesses, summed over the scenarios (so the sine's accuracy counts
as much as the steps' speed; a plain worst case would be the steps' alone),
the score of a run being::

    log10(RMS e_l / 1 rad) over t >= T_SKIP      tracking, step transients in
    + 0.5 max(0, log10(TV(T_m)/t_final / TV_BUDGET))     smooth torque
    + 3 if |T_m| is at the limit in the last LIMIT_WINDOW s (limit cycle)
    + max(0, log10(max |e_l| over the last LIMIT_WINDOW s
                   / (SETTLE_FRACTION x the reference's range)))
                                        a stall or a slow drift at the end
    + 10 if the run fails (diverges, step size collapses)

Why this objective: RMS of the error over the whole run rewards both speed
after a step and accuracy on a sine, which is what a drive's user buys;
the torque limit is in the loop (the drive's actuator), so a design cannot
buy speed with torque it does not have; the variation term refuses
chattering designs (the paper's claim is a *smooth* torque); the last term
refuses a preset that ends a step in a bang-bang cycle (found on
``piecewise`` with the first tuned preset), and the settling term one that
stalls short of a step (the sum of logarithms would otherwise let a sine
that is 1e4 times better pay for a step that is never reached: the first
search without it did exactly that).

The shipped designs (``pid-searched``, ``rrc-searched``, ``statefb`` and
the ``searched`` SMC preset) are this search's results, reproduced by
``twomass-ctrl design --family F --budget 150 --seed 0``; they are constants
of the toolbox (no search at import or at report time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control.pid import pid_loop, tune_pid
from ..control.rrc import rrc_design, rrc_loop, tune_rrc
from ..control.smc_loop import GAIN_PRESETS, smc_loop
from ..control.statefb import design_statefb, statefb_loop
from ..core.engine import SimulationError
from ..model.drive import DEFAULT_T_MAX, DriveSpec
from ..model.signals import sine_load_torque, sine_reference, staircase_reference
from ..paper import K_S_CHECKS, K_S_NOMINAL
from ..run.metrics import load_error, rms, total_variation
from ..run.scenarios import Scenario
from ..run.simulate import simulate_batch
from .smc_tuning import SEARCH_SPACE, _full, es_minimise

__all__ = ["DESIGN_SCENARIOS", "DESIGN_K_S", "DESIGN_T_MAX", "FAMILIES", "T_SKIP",
           "DesignResult", "objective", "design_search", "TV_BUDGET",
           "SETTLE_FRACTION",
           "LIMIT_WINDOW", "DEFAULT_BUDGET"]

#: Torque limit every design is searched under (N m): the report's default
#: drive (:data:`twomass_ctrl.model.drive.DEFAULT_T_MAX`).
DESIGN_T_MAX = DEFAULT_T_MAX
#: True stiffnesses of the design runs (N m/rad): both ends of the
#: uncertainty range and the nominal value.
DESIGN_K_S = K_S_CHECKS
#: Torque variation per second above which the objective penalises (N m/s).
TV_BUDGET = 1000.0
#: Final window in which the torque must be off its limit (s).
LIMIT_WINDOW = 0.3
#: Largest error in the final window, as a fraction of the reference's
#: range, before the objective calls a run unsettled.
SETTLE_FRACTION = 0.01
#: Start of the scored window (s): the start-up from rest against a
#: moving reference is the same for every design and not what is tuned.
T_SKIP = 0.5
#: Candidate evaluations of every shipped design.
DEFAULT_BUDGET = 150

DESIGN_STEPS = ((0.6, 1.6), (0.0, 1.0, -0.5))


def _design_sine():
    # 1 rad at 1.2 Hz: the reference starts at 7.5 rad/s against a plant
    # at rest, a harder start than any shipped scenario's 6.3 rad/s (a
    # first search on 0.8 rad at 0.7 Hz gave an SMC preset that cycled on
    # ks22's start, which its design runs never showed)
    return sine_reference(1.0, 1.2)


def _design_load():
    return sine_load_torque(0.5, 1.5)


def _design_steps():
    return staircase_reference(*DESIGN_STEPS)


#: The held-out design scenarios (none of them is scored by the report).
DESIGN_SCENARIOS = {
    "design-sine": Scenario(
        "design-sine", "theta_ref = sin(2 pi 1.2 t), T_L = 0.5 sin(2 pi "
        "1.5 t) (design set, not scored by the report)",
        _design_sine, _design_load, params={"K_s": K_S_NOMINAL},
        t_final=2.5),
    "design-steps": Scenario(
        "design-steps", "steps of +1.0 rad at 0.6 s and -1.5 rad at 1.6 s, "
        "T_L = 0.5 sin(2 pi 1.5 t) (design set, not scored by the report)",
        _design_steps, _design_load, params={"K_s": K_S_NOMINAL},
        t_final=2.6),
}


def run_score(r, T_max, failed=None):
    """The objective's score of one run (module notes); ``failed``: the
    exception of a failed run."""
    if failed is not None or r is None:
        return 10.0
    t, e, T = r.time, load_error(r), r.outputs["T_m"]
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(T))):
        return 10.0
    window = t >= T_SKIP
    score = math.log10(max(rms(t[window], e[window]), 1e-12))
    tv_rate = total_variation(t, T) / (t[-1] - t[0])
    score += 0.5 * max(0.0, math.log10(max(tv_rate, 1e-12) / TV_BUDGET))
    if math.isfinite(T_max):
        tail = t >= t[-1] - LIMIT_WINDOW
        if np.any(np.abs(T[tail]) >= 0.98 * T_max):
            score += 3.0
    ref = r.outputs["theta_ref"]
    tail = t >= t[-1] - LIMIT_WINDOW
    end = np.abs(e[tail]).max() / (SETTLE_FRACTION * (ref.max() - ref.min()))
    return score + max(0.0, math.log10(max(end, 1e-300)))


def objective(loop, T_max=DESIGN_T_MAX, K_s_values=DESIGN_K_S,
              scenarios=DESIGN_SCENARIOS, params=None, max_steps=200_000):
    """Worst design-run score of a loop (smaller is better).

    Parameters
    ----------
    loop : control.InputOutputSystem
        A closed loop (toolbox signal names), with the torque limit in it.
    T_max : float, optional
        The limit the loop runs under (for the limit-cycle term).
    K_s_values : sequence of float, optional
        True stiffnesses.
    scenarios : dict of Scenario, optional
        The design runs.
    params : dict, optional
        Param overrides of the loop (e.g. the candidate's gains).
    max_steps : int, optional
        Solver step limit per run (a chattering candidate fails).

    Returns
    -------
    value : float
        Sum over the scenarios of the worst score over ``K_s_values``.
    scores : dict
        ``(scenario, K_s) -> score``.
    """
    scores = {}
    for name, sc in scenarios.items():
        runs = simulate_batch(loop, sc, [{**(params or {}), "K_s": float(k)}
                                         for k in K_s_values],
                              errors="return", max_steps=max_steps)
        for k, r in zip(K_s_values, runs):
            bad = isinstance(r, (SimulationError, ValueError))
            scores[(name, float(k))] = run_score(None if bad else r, T_max,
                                                 r if bad else None)
    return _value(scores), scores


def _value(scores):
    worst = {}
    for (name, _), v in scores.items():
        worst[name] = max(worst.get(name, -math.inf), v)
    return sum(worst.values())


# ------------------------------------------------------------- families
@dataclass(frozen=True)
class Family:
    """A controller family the search designs: its searched values with
    log-uniform bounds, the start (the family's rule-based design), and the
    loop of a set of values (``build(values, T_max)``)."""

    name: str
    description: str
    space: dict
    start: object = field(repr=False)
    build: object = field(repr=False)


def _smc_start():
    return dict(SMC_START)


#: Start of the state feedback search: an engineer's first choice, the
#: feedback a decade under the observers and the observers a decade above
#: the resonance (``omega_r`` = 42 rad/s at K_s = 30).
STATEFB_START = {"omega_c": 40.0, "omega_ol": 500.0, "omega_om": 500.0}


def _smc_build(values, T_max):
    g = _full(values)                 # Remark 4's ties, gains checked
    g["T_max"] = T_max
    return _cached_loop(("smc", T_max), lambda: smc_loop(
        {**SMC_START, "T_max": T_max})), g


_LOOPS = {}


def _cached_loop(key, make):
    # one loop per family and limit; the candidates are its params (the
    # compiled engine takes new params without compiling again)
    if key not in _LOOPS:
        _LOOPS[key] = make()
    return _LOOPS[key]


#: The SMC's searched gains: the one SMC search space
#: (:data:`twomass_ctrl.design.smc_tuning.SEARCH_SPACE`, with its remedies).
_SMC_SPACE = SEARCH_SPACE

#: Start of the SMC search: the tuned preset
#: (:data:`twomass_ctrl.control.smc_loop.GAIN_PRESETS`, the one home of its numbers:
#: the first tuned preset of a settling-time search on the sine alone with
#: the two remedies of its limit cycle, ``k_m0 = 2000`` and ``k_o2 = k_o3 =
#: 2000``), its gains of the search space.
SMC_START = {k: GAIN_PRESETS["tuned"][k] for k in _SMC_SPACE}


def _pid_start():
    d = tune_pid()
    return {"Kp_pid": d.Kp, "Ki_pid": d.Ki, "Kd_pid": d.Kd}


def _pid_build(values, T_max):
    Kp, Ki, Kd = (values[k] for k in ("Kp_pid", "Ki_pid", "Kd_pid"))
    loop = _cached_loop(("pid", T_max), lambda: pid_loop(
        drive=DriveSpec(T_max=T_max)))
    return loop, {**values, "Tt_pid": math.sqrt(Kd / Ki)}


def _rrc_start():
    d = tune_rrc()
    return {"H": d.H, "K_P": d.K_P, "K_I": d.K_I, "K_pos": d.K_pos}


def _rrc_build(values, T_max):
    return rrc_loop(rrc_design(**values), drive=DriveSpec(T_max=T_max)), {}


def _sfb_start():
    return dict(STATEFB_START)


def _sfb_build(values, T_max):
    loop = _cached_loop(("statefb", T_max), lambda: statefb_loop(
        drive=DriveSpec(T_max=T_max)))
    return loop, design_statefb(**values, K_s_grid=()).params(T_max)


#: The searched families (``twomass-ctrl design --family NAME``).
FAMILIES = {
    "smc": Family("smc", "back-stepping SMC gains (Remark 4's ties kept)",
                  _SMC_SPACE, _smc_start, _smc_build),
    "pid": Family("pid", "PID gains Kp, Ki, Kd (T_f = 1/(10 omega_r), "
                  "T_t = sqrt(T_i T_d))",
                  {"Kp_pid": (1.0, 3000.0), "Ki_pid": (0.1, 3e4),
                   "Kd_pid": (0.05, 100.0)}, _pid_start, _pid_build),
    "rrc": Family("rrc", "RRC: resonance ratio H, speed loop K_P, K_I, "
                  "position gain K_pos (observer g = 10 omega_r)",
                  {"H": (1.05, 6.0), "K_P": (0.05, 50.0),
                   "K_I": (0.5, 5e3), "K_pos": (0.1, 300.0)},
                  _rrc_start, _rrc_build),
    "statefb": Family("statefb", "state feedback bandwidth omega_c and "
                      "the observers' omega_ol, omega_om",
                      {"omega_c": (5.0, 300.0), "omega_ol": (20.0, 5000.0),
                       "omega_om": (20.0, 5000.0)},
                      _sfb_start, _sfb_build),
}


@dataclass
class DesignResult:
    """Outcome of :func:`design_search`."""

    family: str
    values: dict
    worst: float
    scores: dict
    budget: int
    seed: int
    history: list = field(default_factory=list)

    def to_dict(self):
        return {"family": self.family, "values": self.values,
                "worst": self.worst, "budget": self.budget,
                "seed": self.seed,
                "scores": {f"{s} K_s={k:g}": v
                           for (s, k), v in self.scores.items()},
                "history": self.history}


def design_search(family, budget=DEFAULT_BUDGET, seed=0, T_max=DESIGN_T_MAX,
                  sigma=0.5, progress=None, start=None) -> DesignResult:
    """Search a family's design on the held-out objective.

    Parameters
    ----------
    family : str
        A key of :data:`FAMILIES`.
    budget : int, optional
        Candidate evaluations after the start (the same for every family).
    seed : int, optional
        Seed of the search.
    T_max : float, optional
        Torque limit of the drive (N m, > 0).
    sigma : float, optional
        Initial log-step.
    progress : callable, optional
        ``progress(i, best)`` after each evaluation.
    start : dict, optional
        Start values (default the family's rule-based design).

    Returns
    -------
    DesignResult
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown design family {family!r}; known: "
                         f"{', '.join(FAMILIES)}")
    if not (isinstance(T_max, (int, float)) and T_max > 0):
        raise ValueError(f"T_max = {T_max!r} must be a number > 0 N m")
    fam = FAMILIES[family]
    keys = list(fam.space)
    base = dict(fam.start() if start is None else start)

    def run(v):
        values = dict(zip(keys, np.exp(v).tolist()))
        try:
            loop, params = fam.build(values, T_max)
        except (ValueError, np.linalg.LinAlgError, ArithmeticError):
            return 100.0, {}                  # no design for these values
        return objective(loop, T_max, params=params)
    x, scores, history = es_minimise(
        run, [base[k] for k in keys], [fam.space[k] for k in keys], budget,
        seed, sigma, progress)
    values = dict(zip(keys, np.exp(x).tolist()))
    return DesignResult(family, values, _value(scores), scores,
                        budget, seed, history)
