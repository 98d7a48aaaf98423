"""The paper's simulation runs (Section V) as named, overridable presets.

=====================  ======  =========================================
name                   K_s     reference
=====================  ======  =========================================
``ks22``               22      ``sin(2 pi t)`` (Figs. 4-11)
``ks26``               26      ``sin(2 pi t)`` (Figs. 12-13)
``ks36``               36      ``sin(2 pi t)`` (Figs. 14-15)
``piecewise``          22      staircase, ideal steps (Fig. 16)
``piecewise-smooth``   22      the same staircase, C4-blended steps
``piecewise-limited``  22      the same set points through a trajectory
                               generator sized for the drive
=====================  ======  =========================================

All use ``T_L = 0.35 sin(2 pi t)`` N m, 5 s on a 1 ms output grid, and start
at rest (every state zero). The paper gives neither the staircase nor the
run length (the reading notes, ``docs/paper-notes.md``); the staircase
chosen here is :data:`STAIRCASE`: 0 rad, then 0.5 rad at 0.5 s, 1.0 rad at
1.5 s, 0.25 rad at 2.5 s, -0.5 rad at 3.5 s. Each hold lasts 1 s, five time
constants of ``s_l``'s decay only with the tuned gains: with Table 3's ``k_l
= 1`` the load does not settle within a hold, which is what the paper's
equations give. The smooth variant blends each step over
:data:`SMOOTH_RISE_TIME` = 0.5 s with the C4 smoothstep. Why 0.5 s: the SMC
feeds ``theta_ref''`` into ``u_l`` (Eq. 15), so ``u_l''`` carries
``theta_ref''''/b1n``, and an SMD can only follow a derivative below ``k_o
pi/2`` (157 with Table 3's ``k_o = 100``). The smoothstep's fourth
derivative peaks at 622 h/T^4 for a step h over T seconds; for the largest
step (0.75 rad) that stays below the SMD's limit only for T > 0.36 s. With
0.2 s the second SMD saturates and the tracking error after each step is
larger than with ideal steps.

``piecewise-limited`` is what a drive's profile generator makes of the
same set points (:func:`~twomass_ctrl.model.signals.trajectory_reference`): each
step its own C4 blend, the shortest within the limits of
:func:`twomass_ctrl.control.smc_loop.trajectory_limits` for the tuned SMC on the
report's 100 N m drive (acceleration 270 rad/s^2, half the torque of the
rigid inertia; snap 2.9e5 rad/s^4, half the second SMD's range), so the
blends last 0.18 s (0.5 rad steps) to 0.20 s (0.75 rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ..control.smc_loop import trajectory_limits
from ..core.blocks import check_params, is_number
from ..core.engine import closed_loop
from ..model.plant import PLANT_SPECS
from ..model.signals import (
    sine_load_torque,
    sine_reference,
    staircase_reference,
    trajectory_reference,
)

__all__ = ["Scenario", "SCENARIOS", "STAIRCASE", "SMOOTH_RISE_TIME",
           "scenario", "scenario_names", "as_scenario"]

#: Switching times (s) and levels (rad) of the piecewise-constant reference.
STAIRCASE = ((0.5, 1.5, 2.5, 3.5), (0.0, 0.5, 1.0, 0.25, -0.5))
#: Blend duration of ``piecewise-smooth`` (s).
SMOOTH_RISE_TIME = 0.5
#: Largest output grid accepted (points), to refuse a grid by mistake.
MAX_POINTS = 20_000_000


@dataclass(frozen=True)
class Scenario:
    """One simulation run: sources, true parameters, grid, initial state.

    Attributes
    ----------
    name, description : str
        Identification.
    reference, load_torque : callable
        Factories of the source blocks (no inputs; outputs ``theta_ref`` and
        its derivatives, and ``T_L``).
    params : dict
        python-control parameters of the run (the true plant, e.g.
        ``{'K_s': 22.0}``; any loop or source key).
    t_final, dt : float
        Horizon and output spacing (s).
    x0 : dict
        Initial values by state name (``'plant_theta_l'``, ...); states not
        named start at zero.
    """

    name: str
    description: str
    reference: Callable = field(repr=False)
    load_torque: Callable = field(repr=False)
    params: dict = field(default_factory=dict)
    t_final: float = 5.0
    dt: float = 1e-3
    x0: dict = field(default_factory=dict)

    #: The true plant's keys: a loop without the plant (a test rig, a bare
    #: filter) ignores them rather than refusing the scenario.
    optional_params = tuple(PLANT_SPECS)

    def __post_init__(self):
        for key in ("t_final", "dt"):
            v = getattr(self, key)
            if not (is_number(v) and math.isfinite(v)
                    and v > 0):
                raise ValueError(f"scenario {self.name!r}: {key} = {v!r} "
                                 "must be a finite number > 0 s")
            object.__setattr__(self, key, float(v))
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"scenario {self.name!r}: {key} = "
                                 f"{getattr(self, key)!r} must be text")
        if not isinstance(self.params, dict):
            raise ValueError(f"scenario {self.name!r}: params must be a "
                             f"dict (got {type(self.params).__name__})")
        if not isinstance(self.x0, dict):
            raise ValueError(f"scenario {self.name!r}: x0 must be a dict "
                             "by state name (got "
                             f"{type(self.x0).__name__})")
        if self.dt > self.t_final:
            raise ValueError(f"scenario {self.name!r}: dt = {self.dt:g} s "
                             f"exceeds t_final = {self.t_final:g} s")
        if self.t_final / self.dt + 1 > MAX_POINTS:
            raise ValueError(f"scenario {self.name!r}: t_final/dt gives more "
                             f"than {MAX_POINTS} output points; use a larger "
                             "dt")

    def time_grid(self):
        """Output times, 0 to ``t_final`` inclusive, spacing ``<= dt``."""
        n = int(math.ceil(self.t_final / self.dt - 1e-9)) + 1
        return np.linspace(0.0, self.t_final, n)

    def sources(self):
        """Fresh source blocks ``(reference, load_torque)``."""
        return self.reference(), self.load_torque()

    @property
    def source_key(self):
        """Equal for scenarios with the same sources (a closed, compiled
        loop is reused for them)."""
        return (self.reference, self.load_torque)

    def close(self, loop):
        """The loop closed with this scenario's sources (what both engines
        run); ``ValueError`` if an input is left undriven or a signal the
        scenario provides would be dropped."""
        return closed_loop(loop, self)


def _sine_run(name, K_s, figs):
    return Scenario(
        name=name, description=f"K_s = {K_s:g} N m/rad, theta_ref = "
        f"sin(2 pi t), T_L = 0.35 sin(2 pi t) ({figs})",
        reference=sine_reference, load_torque=sine_load_torque,
        params={"K_s": float(K_s)})


def _staircase(rise):
    return lambda: staircase_reference(*STAIRCASE, rise_time=rise)


def _limited_staircase():
    return trajectory_reference(*STAIRCASE, **trajectory_limits("tuned"))


SCENARIOS = {
    "ks22": _sine_run("ks22", 22, "Figs. 4-11"),
    "ks26": _sine_run("ks26", 26, "Figs. 12-13"),
    "ks36": _sine_run("ks36", 36, "Figs. 14-15"),
    "piecewise": Scenario(
        name="piecewise", description="K_s = 22 N m/rad, piecewise-constant "
        "theta_ref (ideal steps), T_L = 0.35 sin(2 pi t) (Fig. 16)",
        reference=_staircase(0.0), load_torque=sine_load_torque,
        params={"K_s": 22.0}),
    "piecewise-smooth": Scenario(
        name="piecewise-smooth", description="K_s = 22 N m/rad, the "
        f"staircase blended over {SMOOTH_RISE_TIME:g} s (C4), "
        "T_L = 0.35 sin(2 pi t)",
        reference=_staircase(SMOOTH_RISE_TIME), load_torque=sine_load_torque,
        params={"K_s": 22.0}),
    "piecewise-limited": Scenario(
        name="piecewise-limited", description="K_s = 22 N m/rad, the "
        "staircase's set points through a trajectory generator (acceleration "
        "and snap limited for the 100 N m drive), T_L = 0.35 sin(2 pi t)",
        reference=_limited_staircase, load_torque=sine_load_torque,
        params={"K_s": 22.0}),
}


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(SCENARIOS)


def scenario(name: str, **overrides) -> Scenario:
    """A built-in scenario, optionally modified.

    Parameters
    ----------
    name : str
        One of :func:`scenario_names`.
    **overrides
        ``t_final``, ``dt``, ``x0``, ``params`` (merged into the preset's),
        ``description``, or a true-plant key such as ``K_s=24.0``.

    Returns
    -------
    Scenario

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> tm.scenario("ks22", t_final=1.0).params
    {'K_s': 22.0}
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known scenarios: "
                         f"{', '.join(SCENARIOS)}")
    base = SCENARIOS[name]
    params = dict(base.params)
    params.update(overrides.pop("params", None) or {})
    plant_keys = {k: overrides.pop(k) for k in list(overrides)
                  if k in PLANT_SPECS}
    params.update(check_params(plant_keys, PLANT_SPECS, where=name))
    fields = {"t_final", "dt", "x0", "description"}
    bad = sorted(set(overrides) - fields)
    if bad:
        raise ValueError(f"scenario {name!r}: unknown override(s) "
                         f"{', '.join(bad)}; allowed: {', '.join(sorted(fields))}"
                         f" or a plant parameter ({', '.join(PLANT_SPECS)})")
    return replace(base, params=params, **overrides)




def as_scenario(value) -> Scenario:
    """A :class:`Scenario` itself, or the built-in one of that name."""
    if isinstance(value, Scenario):
        return value
    if isinstance(value, str):
        return scenario(value)
    raise ValueError(f"scenario must be a Scenario or the name of a "
                     f"built-in one ({', '.join(SCENARIOS)}); got {value!r}")
