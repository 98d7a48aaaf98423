"""Closed loops wired with ``control.interconnect``.

A loop built here has the reference signals and the load torque as external
inputs, so it can be driven by any signals through
``control.input_output_response``.
:func:`twomass_ctrl.core.engine.structure.close_loop` attaches source blocks (a
scenario's reference and load torque) to those inputs and returns a
single-level interconnect, so python-control evaluates the sources exactly
at every solver time instead of interpolating sampled inputs.
"""

from __future__ import annotations

from collections.abc import Mapping

import control as ct

from ..core.blocks import check_params, output_specs
from ..core.engine.discrete import mark_sampled
from ..model.drive import (
    DEFAULT_T_MAX,
    implement,
)
from ..model.plant import (
    NOMINAL_PARAMS,
    nominal_coefficients,
    perturbation_block,
)
from .estimators import ESTIMATOR_GAINS, ESTIMATOR_SPECS, smd, smpe
from .options import LoopOptions, loop_factory
from .smc import (
    SMC_GAINS,
    SMC_SPECS,
    check_discretization,
    implicit_horizon,
    lower_smc,
    upper_smc,
)

__all__ = ["GAIN_PRESETS", "SMC_OUTPUTS", "LOOP_INPUTS", "smc_gains",
           "smc_loop", "trajectory_limits"]

#: Named gain sets of the SMC loop.
#:
#: ``'paper'``: Table 3 with Section V's ``k_m = 450|x1| + 450|x3|``.
#:
#: ``'tuned'``: the first tuned preset (a settling-time search on the sine
#: alone, ``twomass-ctrl tune --budget 150 --seed 2 --T-max 100``) with the
#: two remedies of its limit cycle on ``piecewise``: SMD headroom (``k_o2 =
#: k_o3 = 2000``, output bound ``k_o pi/2 = 3142``) and a switching-gain
#: floor (``k_m0 = 2000 rad/s^2``; with 0 the motor stalls short of a
#: step, since ``u_mn`` has no term in ``e_m``). No limit cycle and no
#: stall on any shipped scenario (``tests/test_fair.py``); it keeps the
#: 100 N m limit. It is :data:`twomass_ctrl.design.search.SMC_START`, the start of
#: the equal-effort search. The headroom sits above the largest reachable
#: ``|u_l'|``, ``|u_l''|`` and costs the sampled drive (measured on ks22,
#: 2 s, 100 N m, ``k_m0 = 2000``): with ``k_o2 = k_o3 = 2000`` the loop
#: loses the load from Ts = 50 us on (a large SMD gain chatters between
#: samples); 1000 keeps it at 50 us, 500 and 700 at 0.1 ms, 350 at 0.2 ms;
#: but 155 cycles on ``piecewise`` and 350 on the design search's 1.5 rad
#: steps, and below the reachable derivatives (700 and less) the SMDs
#: saturate at start-up, which makes the float export's replay drift from
#: the double one by half a state's range. No value does all; a preset for
#: a sampled drive is left open (the trajectory generator,
#: :func:`trajectory_limits`, is the way to need less headroom).
#:
#: ``'searched'``: that search's result (:mod:`twomass_ctrl.design.search`,
#: ``twomass-ctrl design --family smc --budget 150 --seed 0``; the same
#: budget and held-out objective as ``statefb``, ``pid-searched`` and
#: ``rrc-searched``). Better on the design objective (-6.19 against -5.31) and
#: also safe on every shipped scenario, but 50 to 200 times costlier to
#: simulate (2.2 s on ks22 and 8 s on piecewise against 0.04 s and 1.2 s:
#: ``k_m0 = 6000`` and ``k_o = 4233`` make the loop stiff), so the report's
#: ``smc-tuned`` is ``'tuned'``: the SMC's shipped design had *less* search
#: than the linear ones, never more.
GAIN_PRESETS = {
    "paper": {**SMC_GAINS, **ESTIMATOR_GAINS},
    "tuned": {
        "k_l": 57.005686569369715,
        "lambda_l": 49.32745009096111,
        "lambda_m": 116.46405840135154,
        "q_m": 10.84443878729421,
        "k_m0": 2000.0,
        "k_m1": 3246.8743655402777,
        "k_m3": 3246.8743655402777,
        "T_max": 100.0,
        "k_o1": 116.90763053090151,
        "gamma_1": 13.65417107746785,
        "tau_1": 4.330785275734035e-05,
        "k_o2": 2000.0,
        "gamma_2": 26.97680224137605,
        "tau_2": 6.206841014240396e-05,
        "k_o3": 2000.0,
        "gamma_3": 26.97680224137605,
        "tau_3": 6.206841014240396e-05,
    },
    "searched": {
        "k_l": 78.68139721931819,
        "lambda_l": 65.77165566117924,
        "lambda_m": 122.33126562752652,
        "q_m": 13.181661917746077,
        "k_m0": 5999.999999999995,
        "k_m1": 2959.1257509051225,
        "k_m3": 2959.1257509051225,
        "T_max": 100.0,
        "k_o1": 657.9907059893087,
        "gamma_1": 126.11963372784665,
        "tau_1": 2.7810440829759913e-05,
        "k_o2": 4233.127166334961,
        "gamma_2": 27.10187886557151,
        "tau_2": 5.5059766563950875e-05,
        "k_o3": 4233.127166334961,
        "gamma_3": 27.10187886557151,
        "tau_3": 5.5059766563950875e-05,
    },
}

#: External inputs of every loop built here.
LOOP_INPUTS = ["theta_ref", "theta_ref_dot", "theta_ref_ddot", "T_L"]

#: Outputs of :func:`smc_loop`: every signal the paper plots, and more.
SMC_OUTPUTS = ["theta_l", "omega_l", "theta_m", "omega_m", "T_sp",
               "theta_ref", "T_L", "u_l", "T_m", "s_l", "s_m", "e_l",
               "e_l_dot", "e_m", "delta_l", "delta_l_hat", "u_l_dot_hat",
               "u_l_ddot_hat"]


def smc_gains(gains: str | Mapping = "paper") -> dict:
    """Resolve a gain preset name or dict into a full, checked gain dict.

    Parameters
    ----------
    gains : str or dict, optional
        A key of :data:`GAIN_PRESETS`, or a dict of overrides of the paper
        preset (a dict may itself hold ``'preset'``: the base preset name).

    Returns
    -------
    dict
        Every SMC and estimator gain.
    """
    if not isinstance(gains, (str, Mapping)):
        raise ValueError(f"gains = {gains!r} must be a preset name "
                         f"({', '.join(GAIN_PRESETS)}) or a dict of gains")
    if isinstance(gains, str):
        if gains not in GAIN_PRESETS:
            raise ValueError(f"unknown gain preset {gains!r}; known presets: "
                             f"{', '.join(GAIN_PRESETS)}")
        return dict(GAIN_PRESETS[gains])
    gains = dict(gains)
    out = smc_gains(gains.pop("preset", "paper"))
    out.update(check_params(gains, {**SMC_SPECS, **ESTIMATOR_SPECS},
                            where="SMC gains"))
    return out


def _pick(values, keys):
    return {k: values[k] for k in keys if k in values}


def trajectory_limits(gains="tuned", T_max=None, share=0.5,
                      nominal=None) -> dict:
    """Acceleration and snap limits of a reference that an SMC can follow.

    Two bounds, each used at ``share`` of its value (the rest is headroom
    for the load torque and the feedback terms):

    - torque: the rigid inertia needs ``(J_m + J_l) theta_ref''`` of motor
      torque, so ``a_max = share T_max / (J_m + J_l)``;
    - differentiators: Eq. (15)'s ``u_l`` carries ``theta_ref''/b1n``, so
      ``u_l''`` carries ``theta_ref''''/b1n``, and the second SMD cannot
      report a derivative above its output bound ``k_o3 pi/2``:
      ``s_max = share k_o3 (pi/2) b1n``.

    With the tuned preset and 100 N m: 270 rad/s^2 and 2.9e5 rad/s^4 (the
    ``piecewise-limited`` scenario). Measured on that staircase: within
    these limits the tuned SMC tracks to 4.3e-6 rad 0.3 s after each blend;
    with the acceleration limit alone (snap 1.0e6 rad/s^4, beyond the
    SMDs' range) it loses the load (16 rad).

    Parameters
    ----------
    gains : str or dict, optional
        The SMC's gains (:func:`smc_gains`), for ``k_o3``.
    T_max : float, optional
        Torque limit (N m); default the gains' own ``T_max`` if finite, else
        :data:`twomass_ctrl.model.drive.DEFAULT_T_MAX`.
    share : float, optional
        Fraction of each bound used, in (0, 1].
    nominal : dict, optional
        Nominal model (``*_n`` keys; default Table 2).

    Returns
    -------
    dict
        ``{'a_max': rad/s^2, 's_max': rad/s^4}``, the keywords of
        :func:`twomass_ctrl.model.signals.trajectory_reference`.
    """
    import math

    if not (isinstance(share, (int, float)) and 0 < share <= 1):
        raise ValueError(f"share = {share!r} must lie in (0, 1]")
    g = smc_gains(gains)
    if T_max is None:
        T_max = g["T_max"] if math.isfinite(g["T_max"]) else DEFAULT_T_MAX
    if not (isinstance(T_max, (int, float)) and 0 < T_max < math.inf):
        raise ValueError(f"T_max = {T_max!r} N m must be finite and > 0")
    n = {**NOMINAL_PARAMS, **(nominal or {})}
    b1n = nominal_coefficients(n)["b1n"]
    return {"a_max": share * T_max / (n["J_m_n"] + n["J_l_n"]),
            "s_max": share * g["k_o3"] * math.pi / 2 * b1n}


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
@loop_factory("smc_loop")
def smc_loop(gains: str | Mapping = "paper", *, smoothing: str = "atan",  # noqa: PLR0913
             upper=None, lower=None, estimator=None, differentiators=None,
             perturbation=None, discretization: str = "explicit",
             horizon: float | None = None, options: LoopOptions
             ) -> ct.InterconnectedSystem:
    """The paper's back-stepping SMC loop around the two-mass plant.

    Parameters
    ----------
    gains : str or dict, optional
        Gain preset name or overrides (see :func:`smc_gains`).
    smoothing : {'atan', 'tanh', 'sat', 'sign'}, optional
        Replacement of sgn(s_m) in the lower block.
    upper, lower, estimator, perturbation : IO system, optional
        Replacements of the upper and lower SMC, the SMPE and the
        true-perturbation probe. A replacement must use the same signal names
        (see :data:`SMC_OUTPUTS`); anything python-control can interconnect
        works, e.g. a block that outputs a constant ``delta_l_hat = 0``.
    differentiators : list of IO systems, optional
        Replacement of the two SMDs: systems that together produce
        ``u_l_dot_hat`` and ``u_l_ddot_hat`` from ``u_l``.
    discretization : {'explicit', 'implicit'}, optional
        How the sliding-mode blocks step on a sampled drive: ``'explicit'``
        (the default: the laws held over the period, explicit Euler of the
        injections; the paper's controller sampled) or ``'implicit'``: the
        backward-Euler switching of both laws over the horizon
        :func:`twomass_ctrl.control.smc.implicit_horizon` of the drive's delay, and
        the implicit SMPE and SMDs (:mod:`twomass_ctrl.control.estimators`). The
        continuous loop is the same either way.
    horizon : float, optional
        The implicit laws' horizon in samples (>= 1), in place of
        :func:`~twomass_ctrl.control.smc.implicit_horizon` of the delay (a design
        for a drive, :mod:`twomass_ctrl.control.discrete_smc`, sets it).

    Returns
    -------
    control.InterconnectedSystem
        Inputs :data:`LOOP_INPUTS`, outputs :data:`SMC_OUTPUTS`; its params
        hold the true plant (``K_s`` ...), the nominal model (``K_s_n`` ...)
        and every gain, each under its own key.

    Notes
    -----
    ::

        theta_ref,'.''  +----------+ u_l  +----------+ T_m  +-------+
        --------------->| upper SMC|----->| lower SMC|----->| plant |--+-> theta_l
                        +----------+  |   +----------+      +-------+  |
                  delta_l_hat ^       +-> SMD2 -> SMD3 --^ u_l', u_l''  |
                              +-- SMPE <------ theta_l, omega_l, theta_m

    Examples
    --------
    >>> import twomass_ctrl as tm
    >>> loop = tm.smc_loop()
    >>> loop.input_labels
    ['theta_ref', 'theta_ref_dot', 'theta_ref_ddot', 'T_L']
    """
    g = smc_gains(gains)
    nom = {**NOMINAL_PARAMS, **(options.nominal or {})}
    spec = options.drive
    g["T_max"] = options.torque_limit(g["T_max"])
    how = {"discretization": check_discretization(discretization)}
    law = {**how, "horizon": implicit_horizon(spec.delay if spec else 0)
           if horizon is None else horizon}
    blocks = [
        options.plant(),
        upper if upper is not None else upper_smc(
            {**nom, **_pick(g, ("k_l", "lambda_l", "twist_max"))}, **law),
        lower if lower is not None else lower_smc(
            {**nom, **_pick(g, ("lambda_m", "q_m", "k_m0", "k_m1", "k_m3",
                                "T_max"))},
            smoothing=smoothing, **law),
        estimator if estimator is not None else smpe(
            {**nom, **_pick(g, ("k_o1", "gamma_1", "tau_1"))}, **how),
    ]
    if differentiators is None:
        differentiators = [
            smd(2, "u_l", "u_l_dot_hat", _pick(g, ("k_o2", "gamma_2", "tau_2")),
                **how),
            smd(3, "u_l_dot_hat", "u_l_ddot_hat",
                _pick(g, ("k_o3", "gamma_3", "tau_3")), **how)]
    blocks += list(differentiators)
    controller, notes = implement(blocks[1:], spec)
    blocks = [blocks[0], *controller,
              perturbation if perturbation is not None
              else perturbation_block(nom)]
    loop = ct.interconnect(blocks, inplist=LOOP_INPUTS, inputs=LOOP_INPUTS,
                           outlist=output_specs(blocks, SMC_OUTPUTS),
                           outputs=SMC_OUTPUTS, name=options.name,
                           check_unused=spec is None or spec.ideal)
    loop.drive, loop.implementation_notes = spec, notes
    return mark_sampled(loop)
