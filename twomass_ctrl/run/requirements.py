"""Requirements, pass/fail and a conclusion computed from the metrics.

The paper claims (Section V) that the load angle settles within 0.3 s and
then stays within 2e-4 rad of the reference, with a smooth torque. A drive
adds its own limits. :data:`REQUIREMENTS` states each as a measured value
and a limit; :func:`assess` measures every run of a comparison against
them, and :func:`conclusion` writes the few sentences an engineer acts on
*from those numbers* (nothing in it is fixed text that a changed result
would leave standing).

The windows: a requirement "after the transient" is measured outside the
first :data:`~twomass_ctrl.paper.TRACKING_CLAIM_TIME` = 0.3 s of the run
and of the 0.3 s after each reference step (the reference block's
breakpoints), so a staircase is judged step by step as the sine is judged
from its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..paper import TRACKING_BAND, TRACKING_CLAIM_TIME
from .metrics import high_frequency_fraction, load_error, time_at_limit

__all__ = ["Requirement", "Requirements", "PAPER_REQUIREMENTS",
           "REQUIREMENTS", "SMOOTH_HF_LIMIT", "LIMIT_SHARE", "settled_mask",
           "steps_of", "requirement_list", "assess", "conclusion",
           "margins", "ranking", "recommendation", "SMC_FAMILY",
           "LINEAR_FAMILIES", "room_text"]

#: Largest share of the torque's power above 50 Hz that counts as smooth.
#: Why 1 %: a sampled or switched torque whose power above 50 Hz is a
#: percent of the total is what a drive engineer hears and sees on a
#: scope; the linear designs of the toolbox sit below 1e-3 and the SMCs'
#: chattering candidates above 1e-1.
SMOOTH_HF_LIMIT = 0.01
#: Largest share of the settled time spent at the torque limit (a limit
#: cycle or a design that leans on the saturation).
LIMIT_SHARE = 0.01


@dataclass(frozen=True)
class Requirement:
    """One requirement: ``measure(run, steps, T_max) <= limit`` passes.

    ``source`` says where the limit comes from (the paper's claim or the
    drive).
    """

    key: str
    text: str
    unit: str
    source: str
    measure: Callable
    limit: Callable            # T_max -> limit


@dataclass(frozen=True)
class Requirements:
    """The numbers a drive's requirements are judged by (a drive file's
    ``[requirements]``, :mod:`twomass_ctrl.run.drivefile`).

    Attributes
    ----------
    band : float
        Largest ``|e_l|`` once settled (rad); the paper's 2e-4.
    settling_time : float
        Time after the start and after each step that is not judged (s);
        the paper's 0.3.
    smooth_hf_limit : float
        Largest share of the torque's power above 50 Hz.
    limit_share : float
        Largest share of the settled time at the torque limit.
    """

    band: float = TRACKING_BAND
    settling_time: float = TRACKING_CLAIM_TIME
    smooth_hf_limit: float = SMOOTH_HF_LIMIT
    limit_share: float = LIMIT_SHARE


#: The paper's claims and the report drive's limits.
PAPER_REQUIREMENTS = Requirements()


def settled_mask(t, steps, after=TRACKING_CLAIM_TIME):
    """True where ``t`` is at least ``after`` seconds past the start and
    past every reference step in ``steps``."""
    t = np.asarray(t)
    mask = t >= t[0] + after
    for s in steps:
        mask &= ~((t >= s) & (t < s + after))
    return mask


def _tracking(r, steps, T_max, after=TRACKING_CLAIM_TIME):
    m = settled_mask(r.time, steps, after)
    return float(np.abs(load_error(r)[m]).max()) if m.any() else math.nan


def _at_limit(r, steps, T_max, after=TRACKING_CLAIM_TIME):
    if not math.isfinite(T_max):
        return 0.0
    m = settled_mask(r.time, steps, after)
    if m.sum() < 2:
        return math.nan
    return time_at_limit(r.time[m], r.outputs["T_m"][m], T_max)


def _smooth(r, steps, T_max):
    return float(high_frequency_fraction(r.time, r.outputs["T_m"]))


def _shaft(r, steps, T_max):
    return float(np.abs(r.outputs["T_sp"]).max())


def requirement_list(req: Requirements = PAPER_REQUIREMENTS) -> tuple:
    """The report's requirements, in its order, for the numbers ``req``
    (the one place where a measure, its window and its limit meet)."""
    after = req.settling_time
    paper = req == PAPER_REQUIREMENTS
    return (
        Requirement("tracking", f"|e_l| <= {req.band:g} rad from "
                    f"{after:g} s after the start and after each step",
                    "rad", "the paper's claim (Section V)" if paper else
                    "the drive file", lambda r, st, T: _tracking(
                        r, st, T, after), lambda T_max: req.band),
        Requirement("smooth", f"share of T_m power above 50 Hz <= "
                    f"{req.smooth_hf_limit:g}", "fraction",
                    "the paper's claim of a smooth torque" if paper else
                    "the drive file", _smooth,
                    lambda T_max: req.smooth_hf_limit),
        Requirement("off limit", f"time at the torque limit from {after:g} "
                    f"s after the start and after each step <= "
                    f"{req.limit_share:.0%}", "fraction",
                    "the drive (no limit cycle)", lambda r, st, T:
                    _at_limit(r, st, T, after),
                    lambda T_max: req.limit_share),
        Requirement("shaft", "peak |T_sp| <= T_max (the shaft is rated for "
                    "the motor)", "N m", "the drive", _shaft,
                    lambda T_max: T_max),
    )


#: The requirements of the report on the paper's numbers, in its order.
REQUIREMENTS = requirement_list()


def steps_of(sc):
    """The reference steps of a scenario (its reference block's
    breakpoints: where a settling window starts)."""
    return tuple(getattr(getattr(sc.reference(), "kernel", None),
                         "breakpoints", ()) or ())


def assess(comparison):
    """Every run of a comparison against its requirements
    (:func:`requirement_list` of ``comparison.requirement_values``, default the
    paper's).

    Returns
    -------
    dict
        ``(controller, scenario) -> {key: (value, limit, passed)}``; a
        value that cannot be measured (nan) fails.
    """
    reqs = requirement_list(getattr(comparison, "requirement_values", None)
                            or PAPER_REQUIREMENTS)
    out = {}
    for s in comparison.scenarios:
        steps = steps_of(comparison.scenario_objects[s])
        for c in comparison.controllers:
            r = comparison.runs[(c, s)]
            T_max = comparison.T_max(c)
            res = {}
            for q in reqs:
                v, lim = q.measure(r, steps, T_max), q.limit(T_max)
                res[q.key] = (v, lim, bool(v <= lim))
            out[(c, s)] = res
    return out


def _margin(value, limit):
    # limit/value: > 1 passes with room, < 1 fails by that factor
    if not math.isfinite(value):
        return 0.0
    if value <= 0:
        return math.inf if limit >= 0 else 0.0
    return limit / value


def margins(assessment, controller, scenarios):
    """``{(scenario, key): limit/value}`` of one controller: above 1 a
    requirement passes with that much room, below 1 it fails by the
    inverse (0: not measurable)."""
    return {(s, k): _margin(v, lim)
            for s in scenarios
            for k, (v, lim, _) in assessment[(controller, s)].items()}


def ranking(assessment, controllers, scenarios):
    """The controllers from the best to the worst, each with its failures.

    A controller's standing is its smallest margin (:func:`margins`) over
    every requirement of every scenario: the one that meets every
    requirement with the most room first; among those that fail, the one
    whose worst failure is smallest.

    Returns
    -------
    list of dict
        ``{'controller', 'passes', 'margin', 'binding', 'failures'}``:
        ``binding`` is the ``(scenario, key)`` of the smallest margin,
        ``failures`` a list of ``(scenario, key, value, limit)``, the
        worst first.
    """
    rows = []
    for c in controllers:
        m = margins(assessment, c, scenarios)
        binding = min(m, key=lambda k: (m[k], k))
        fails = sorted(((s, k, *assessment[(c, s)][k][:2]) for (s, k), v
                        in m.items() if not assessment[(c, s)][k][2]),
                       key=lambda f: _margin(f[2], f[3]))
        rows.append({"controller": c, "passes": not fails,
                     "margin": m[binding], "binding": binding,
                     "failures": fails})
    rows.sort(key=lambda r: (not r["passes"], -r["margin"], r["controller"]))
    return rows


def recommendation(assessment, controllers, scenarios):
    """One sentence: the controller that meets every requirement with the
    largest margin, or "none meets them; closest: X, failing Y by Z"."""
    rows = ranking(assessment, controllers, scenarios)
    if not rows:
        return "No controller was compared."
    top = rows[0]
    s, k = top["binding"]
    if top["passes"]:
        room = top["margin"]
        room_txt = "any" if math.isinf(room) else f"{_ratio(room)}x"
        return (f"Recommended: {top['controller']}: it meets every "
                f"requirement on every scenario, with {room_txt} room on "
                f"its tightest ({k} on {s}).")
    fails = top["failures"]
    worst = fails[0]
    factor = 1.0 / max(_margin(worst[2], worst[3]), 1e-300)
    more = f" and {len(fails) - 1} more" if len(fails) > 1 else ""
    return (f"None meets every requirement; closest: {top['controller']}, "
            f"failing {worst[1]} on {worst[0]} by {_ratio(factor)}x "
            f"({_fmt(worst[2])} against {_fmt(worst[3])}){more}.")


def _fmt(v):
    return f"{v:.2g}"


def _ratio(v):
    """A ratio for a sentence, two significant digits without an exponent:
    ``7.3``, ``120``, ``4,600`` (not ``1.2e+02``)."""
    if math.isinf(v):
        return "inf"
    return f"{v:.2g}" if v < 10 else f"{float(f'{v:.2g}'):,.0f}"


def room_text(margin: float) -> str:
    """A ranking's room (limit/value) in words: ``'2.7x room'`` when it
    passes, ``'fails by 120x'`` when it does not (:func:`margins`)."""
    if math.isinf(margin):
        return "unbounded room"           # every value measured is zero
    if margin >= 1:
        return f"{_ratio(margin)}x room"
    if margin <= 0:
        return "not measurable"
    return f"fails by {_ratio(1 / margin)}x"


#: Label prefix of the sliding-mode family (the registry's names and a
#: drive report's ``smc-designed``).
SMC_FAMILY = ("smc",)
#: Label prefixes of the linear families.
LINEAR_FAMILIES = ("statefb", "pid", "rrc")


def conclusion(comparison, assessment=None, smc=None, linear=None):
    """Sentences computed from the assessment (a list of str).

    Per scenario: who meets every requirement; the most accurate
    controller in the settled window and its RMS torque (with its failed
    requirements beside it); the size of the best sliding-mode
    controller's advantage over the best linear one (ratio of their
    settled errors); and whether Table 3's gains meet the paper's
    tracking claim. ``smc`` and ``linear`` name the two sides (default:
    the labels that start with :data:`SMC_FAMILY` and
    :data:`LINEAR_FAMILIES`).
    """
    a = assessment if assessment is not None else assess(comparison)
    cs, lines = comparison.controllers, []
    req = getattr(comparison, "requirement_values", None) or \
        PAPER_REQUIREMENTS
    window = (f"from {req.settling_time:g} s after the start and after "
              "each step")
    for s in comparison.scenarios:
        passed = [c for c in cs if all(p for _, _, p in a[(c, s)].values())]
        err = {c: a[(c, s)]["tracking"][0] for c in cs}
        best = min(cs, key=lambda c: (err[c], c))
        rms_tm = comparison.metrics[(best, s)]["RMS T_m"]
        verb = "meets" if len(passed) == 1 else "meet"
        text = (f"{s}: " + (f"{', '.join(passed)} {verb} every requirement"
                            if passed else "no controller meets every "
                            "requirement")
                + f"; the most accurate {window} is {best} "
                f"(max |e_l| {_fmt(err[best])} rad, RMS T_m over the run "
                f"{_fmt(rms_tm)} N m)")
        sm = [c for c in cs if (c in smc if smc is not None else
                                c.startswith(SMC_FAMILY))]
        ln = [c for c in cs if (c in linear if linear is not None else
                                c.startswith(LINEAR_FAMILIES))]
        if sm and ln:
            bs = min(sm, key=lambda c: (err[c], c))
            bl = min(ln, key=lambda c: (err[c], c))
            ratio = err[bl] / err[bs] if err[bs] > 0 else math.inf
            if ratio >= 1:
                text += (f"; the best SMC ({bs}) is {_ratio(ratio)}x more "
                         f"accurate than the best linear design ({bl}), "
                         "same window")
            else:
                text += (f"; the best linear design ({bl}) is "
                         f"{_ratio(1 / ratio)}x more accurate than the best "
                         f"SMC ({bs}), same window")
        fails = [k for k, (_, _, p) in a[(best, s)].items() if not p]
        if fails:
            text += f" (it fails: {', '.join(fails)})"
        lines.append(text + ".")
    if "smc" in cs:
        miss = [(s, a[("smc", s)]["tracking"][0])
                for s in comparison.scenarios
                if not a[("smc", s)]["tracking"][2]]
        if miss:
            worst = max(miss, key=lambda m: m[1])
            lines.append(
                f"Table 3's gains (smc) miss the paper's tracking claim "
                f"(|e_l| <= {TRACKING_BAND:g} rad after "
                f"{TRACKING_CLAIM_TIME:g} s) on {len(miss)} of "
                f"{len(comparison.scenarios)} scenarios; worst "
                f"{worst[0]}: {_fmt(worst[1])} rad.")
        else:
            lines.append("Table 3's gains (smc) meet the paper's tracking "
                         "claim on every scenario.")
    return lines
