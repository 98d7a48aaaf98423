"""Worst-case gain search for the SMC, and the reaching-condition check.

The objective is the paper's headline measured the hard way: the *worst*
settling time of ``|e_l| <= band`` (default 2e-4 rad) over a grid of true
shaft stiffnesses that includes both ends of the uncertainty range, on the
paper's sine reference and load torque. Strong gain sets can be fine at
K_s = 30 and diverge at K_s = 21, which is why every candidate is run on
the whole grid (on the compiled engine, as one threaded batch).

The search is a seeded (1+1) evolution strategy on log-gains with the 1/5
success rule: deterministic for a fixed seed, transparent, and with a budget
counted in candidate evaluations. ``k_m1`` and ``k_m3`` are bounded below by
450, the bound of ``|Delta c1| = |Delta c2|`` over K_s in [21, 39], so the
reaching condition Eq. (27), ``k_m > |delta_m|``, holds by construction
(:func:`reaching_check` verifies it along the runs). Remark 4's ties
(``tau_3 = tau_2``, ``gamma_3 = gamma_2``) and ``k_o3 = k_o2``,
``k_m3 = k_m1`` are kept.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..control.smc import switching_gain
from ..control.smc_loop import smc_gains, smc_loop
from ..core.engine import SimulationError
from ..model.plant import NOMINAL_PARAMS, PLANT_PARAMS, motor_perturbation
from ..paper import (
    K_M_COEFFICIENT,
    K_S_CHECKS,
    TRACKING_BAND,
    k_s_grid,
)
from ..run.metrics import load_error, settling_time
from ..run.scenarios import scenario
from ..run.simulate import simulate_batch

__all__ = ["SEARCH_SPACE", "ROBUST_GRID", "Evaluation", "SearchResult",
           "evaluate", "search", "es_minimise", "ReachingReport", "reaching_check"]

#: The SMC's searched gains, the one space of every SMC search (this
#: module's :func:`search` and :func:`twomass_ctrl.design.search.design_search`):
#: (low, high), log-uniform; tied keys follow their leader (``TIES``).
#: The bounds carry the two remedies of the piecewise limit cycle: SMD
#: headroom (``k_o2 >= 2000``: the output bound ``k_o pi/2`` of both SMDs
#: well above the ``|u_l'|`` of a smooth motion, so a step's jump of ``u_l``
#: is followed in milliseconds instead of being rate-limited into a
#: cycle) and a switching-gain floor (``k_m0 >= 500 rad/s^2``: with
#: ``k_m0 = 0`` the gain vanishes near the origin and, as ``u_mn`` has no
#: term in ``e_m``, the motor stalls short of ``u_l`` after a step).
#: ``k_m1`` stays above the paper's coefficient (``K_M_COEFFICIENT``).
#: A start outside (the paper's ``k_m0 = 0``) is clipped into it.
SEARCH_SPACE = {
    "k_l": (1.0, 80.0), "lambda_l": (10.0, 120.0),
    "lambda_m": (10.0, 250.0), "q_m": (1.0, 600.0),
    "k_m0": (500.0, 6000.0), "k_m1": (K_M_COEFFICIENT, 4000.0),
    "k_o1": (100.0, 6000.0), "gamma_1": (10.0, 300.0),
    "tau_1": (2e-5, 2e-3),
    "k_o2": (2000.0, 8000.0), "gamma_2": (10.0, 300.0),
    "tau_2": (2e-5, 2e-3),
}
TIES = {"k_m3": "k_m1", "k_o3": "k_o2", "gamma_3": "gamma_2",
        "tau_3": "tau_2"}

#: Solver step limit per candidate run (the paper gains need ~1,200 for
#: 2 s; the tuned preset ~20,000).
MAX_STEPS = 200_000

#: Default robustness grid: 7 stiffnesses over [21, 39], ends included.
ROBUST_GRID = k_s_grid(7)


@dataclass
class Evaluation:
    """One gain set on the robustness grid."""

    worst: float                   # objective (s); > horizon: not settled
                                   # (or in the band < 10 % of the horizon)
    settling: dict                 # K_s -> settling time (inf: not settled)
    diverged: dict                 # K_s -> time of divergence
    peak_torque: float             # worst peak |T_m| (N m)


def _full(gains):
    # smc_gains refuses a misspelled key (nothing is silently dropped)
    g = smc_gains(dict(gains))
    for tied, leader in TIES.items():
        if leader in gains:
            g[tied] = gains[leader]
    return g


def evaluate(gains, K_s_values=ROBUST_GRID, horizon=2.0, band=TRACKING_BAND,
             T_max=math.inf):
    """Worst-case settling time of a gain set over the K_s grid.

    Parameters
    ----------
    gains : dict or str
        Gain set (preset name or dict; tied keys follow their leader).
    K_s_values : sequence of float, optional
        True stiffnesses.
    horizon : float, optional
        Simulated time (s) on the ``ks22`` scenario's reference and load.
    band : float, optional
        Tracking band (rad).
    T_max : float, optional
        Actuator torque limit (N m) applied in the loop.

    Returns
    -------
    Evaluation
        ``worst`` is the largest settling time; an unsettled run scores
        ``horizon + log10(1 + e_end/band)`` with ``e_end`` its largest error
        over the last 10 % of the run, a diverged one ``2 horizon + 10``.
    """
    g = _full(smc_gains(gains) if isinstance(gains, str) else gains)
    g["T_max"] = T_max
    loop = smc_loop(g)
    sc = scenario("ks22", t_final=horizon)
    # a candidate that needs more than MAX_STEPS solver steps (a stiff or
    # chattering one) counts as failed rather than stalling the search
    runs = simulate_batch(loop, sc, [{"K_s": float(k)} for k in K_s_values],
                          errors="return", max_steps=MAX_STEPS)
    settle, diverged, scores, peak = {}, {}, [], 0.0
    for k, r in zip(K_s_values, runs):
        k = float(k)
        if isinstance(r, SimulationError):
            diverged[k] = r.time
            scores.append(2 * horizon + 10.0)
            continue
        e = load_error(r)
        t_s = settling_time(r.time, e, band, min_dwell=0.1 * horizon)
        settle[k] = t_s
        peak = max(peak, float(np.max(np.abs(r.outputs["T_m"]))))
        if math.isfinite(t_s):
            scores.append(t_s)
        else:
            tail = np.abs(e[r.time >= 0.9 * horizon]).max()
            scores.append(horizon + math.log10(1.0 + tail / band))
    return Evaluation(max(scores), settle, diverged, peak)


@dataclass
class SearchResult:
    """Outcome of :func:`search`; ``to_json`` gives the record."""

    gains: dict
    evaluation: Evaluation
    seed: int
    budget: int
    history: list = field(default_factory=list)

    def to_json(self):
        return json.dumps({"gains": self.gains, "seed": self.seed,
                           "budget": self.budget,
                           "evaluation": asdict(self.evaluation),
                           "history": self.history}, indent=2,
                          default=float)


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def search(budget=100, seed=0, start="paper", K_s_values=ROBUST_GRID,  # noqa: PLR0913
           horizon=2.0, band=TRACKING_BAND, T_max=math.inf, sigma=0.5,
           progress=None):
    """Seeded (1+1)-ES minimising the worst-case settling time.

    Parameters
    ----------
    budget : int
        Candidate evaluations after the start point.
    seed : int
        Seed of ``numpy.random.default_rng``; same seed, same result.
    start : str or dict
        Starting gain set.
    K_s_values, horizon, band, T_max
        As in :func:`evaluate`.
    sigma : float
        Initial step of the log-gains.
    progress : callable, optional
        Called with ``(i, best_value)`` after each evaluation.

    Returns
    -------
    SearchResult
    """
    keys = list(SEARCH_SPACE)
    base = _full(smc_gains(start) if isinstance(start, str) else start)

    def gains_of(v):
        return _full({**base, **dict(zip(keys, np.exp(v).tolist()))})

    def run(v):
        ev = evaluate(gains_of(v), K_s_values, horizon, band, T_max)
        return ev.worst, ev
    x, best, history = es_minimise(
        run, [base[k] for k in keys], [SEARCH_SPACE[k] for k in keys],
        budget, seed, sigma, progress)
    gains = {k: float(v) for k, v in gains_of(x).items()}
    gains["T_max"] = T_max
    return SearchResult(gains, best, seed, budget, history)


def es_minimise(objective, start, bounds, budget, seed=0, sigma=0.5,
                progress=None):
    """Seeded (1+1) evolution strategy on log-parameters, 1/5 success rule.

    The one search of the toolbox: :func:`search` and the equal-effort
    designs of :mod:`twomass_ctrl.design.search` both run it, so a budget means
    the same thing for every controller.

    Parameters
    ----------
    objective : callable
        ``objective(log_values) -> (value, record)``; smaller is better.
    start : sequence of float
        Starting values (>= 0), clipped into ``bounds``.
    bounds : sequence of (low, high)
        Log-uniform bounds (> 0) of each value.
    budget : int
        Candidate evaluations after the start point.
    seed : int, optional
        Seed of ``numpy.random.default_rng``; same seed, same result.
    sigma : float, optional
        Initial step of the log-values.
    progress : callable, optional
        Called with ``(i, best_value)`` after each evaluation.

    Returns
    -------
    x : numpy.ndarray
        Best log-values.
    record
        The objective's record of the best point.
    history : list of float
        Best value after the start and after each evaluation.
    """
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise ValueError(f"budget = {budget!r} must be an integer >= 0")
    rng = np.random.default_rng(seed)
    low = np.array([b[0] for b in bounds], dtype=float)
    high = np.array([b[1] for b in bounds], dtype=float)
    lo, hi = np.log(low), np.log(high)
    # clipped before the logarithm: a start of 0 (the paper's k_m0) is the
    # bound itself, not log(0)
    x = np.log(np.clip(np.asarray(start, dtype=float), low, high))
    best, rec = objective(x)
    history = [best]
    for i in range(budget):
        cand = np.clip(x + sigma * rng.standard_normal(len(lo)), lo, hi)
        val, r = objective(cand)
        if val < best:
            x, best, rec = cand, val, r
            sigma *= 1.5
        else:
            sigma *= 1.5 ** -0.25          # 1/5 success rule
        history.append(best)
        if progress:
            progress(i + 1, best)
    return x, rec, history


@dataclass
class ReachingReport:
    """Eq. (27) along one run: does ``k_m(t) > |delta_m(t)|`` hold?"""

    K_s: float
    holds: bool
    min_margin: float              # min of k_m - |delta_m| (rad/s^2)
    min_ratio: float               # min of k_m / |delta_m| where delta_m != 0


def reaching_check(gains="paper", K_s_values=K_S_CHECKS,
                   scenario_name="ks22"):
    """Check the reaching condition Eq. (27) along simulated runs.

    Parameters
    ----------
    gains : str or dict, optional
        Gain set.
    K_s_values : sequence of float, optional
        True stiffnesses (the uncertainty range).
    scenario_name : str, optional
        Scenario to simulate.

    Returns
    -------
    list of ReachingReport
        With ``k_m = k_m0 + k_m1|theta_l| + k_m3|theta_m|`` and
        ``delta_m`` of Eq. (11) from the true and nominal parameters.
    """
    g = smc_gains(gains) if isinstance(gains, str) else _full(gains)
    loop = smc_loop(g)
    sc = scenario(scenario_name)
    runs = simulate_batch(loop, sc, [{"K_s": float(k)} for k in K_s_values])
    out = []
    for k, r in zip(K_s_values, runs):
        x1, x3 = r.outputs["theta_l"], r.outputs["theta_m"]
        d_m = np.abs(motor_perturbation(
            x1, x3, r.outputs["omega_m"], r.outputs["T_m"],
            {**PLANT_PARAMS, "K_s": float(k)}, NOMINAL_PARAMS))
        k_m = switching_gain(np.asarray(x1), np.asarray(x3), g["k_m0"],
                             g["k_m1"], g["k_m3"])
        margin = k_m - d_m
        nz = d_m > 1e-12
        ratio = float(np.min(k_m[nz] / d_m[nz])) if np.any(nz) else math.inf
        out.append(ReachingReport(float(k), bool(np.all(margin > 0)),
                                  float(margin.min()), ratio))
    return out
