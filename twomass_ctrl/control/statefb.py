"""Full-state linear control with extended-state observers and dynamic
load compensation: the strongest linear rival of the SMC.

It reads what the SMC reads (``theta_l``, ``omega_l``, ``theta_m``,
``omega_m``), uses the same nominal model and the same flatness
feedforward as the baselines (:func:`twomass_ctrl.control.linear.feedforward_block`),
and, like the SMC's perturbation estimator (SMPE) and differentiators,
estimates the load-side perturbation *and its derivatives* and feeds them
through the plant's inverse. An expert's linear design, so that the
comparison is not against a strawman.

Observers (:func:`eso_rates`; extended-state observers, Han's ADRC in its
linear form, Gao 2003). On the nominal model the load accelerates as
``omega_l' = f_l + a`` with ``f_l = (K_s_n (theta_m - theta_l) - B_l_n
omega_l)/J_l_n`` known and ``a`` the lumped perturbation (``-T_L/J_l`` plus
every model error: the unknown stiffness's ``(K_s - K_s_n) (theta_m -
theta_l)/J_l``). A fourth-order observer of ``omega_l`` with ``a`` modelled
as a cubic (``a''' = 0``)::

    eps = omega_l - w_hat
    w_hat' = f_l + a0 + l1 eps,  a0' = a1 + l2 eps,  a1' = a2 + l3 eps,
    a2' = l4 eps,   (l1, l2, l3, l4) = (4 w, 6 w^2, 4 w^3, w^4)

(all four error poles at ``-w = -omega_ol``) estimates ``a`` and its first
two derivatives; the motor side has the same with three states
(``omega_m`` and a linear model of ``b``, the motor's perturbation; error
poles at ``-omega_om``), fed with the torque the block commands. A
sinusoidal perturbation at ``omega`` is estimated to a relative error of
about ``4 (omega/omega_ol)^3`` (load) and ``3 (omega/omega_om)^2`` (motor).

On a drive with encoders a speed is a difference of counts, whose noise
(a count over a sample) the observers would amplify; the angle-fed
observers (``observer="angle"``, :func:`angle_eso_rates`) read only the
angles and carry the speeds as states of their own: the load chain
``(theta_l, omega_l, a, a', a'')`` with five error poles at ``-omega_ol``,
the motor chain ``(theta_m, omega_m, b, b')`` with four at ``-omega_om``,
the gains corrected for the model's known damping so that the poles are
exactly there (:func:`angle_eso_gains`), and the law fed the observers'
angles and speeds. :func:`twomass_ctrl.design.for_drive.statefb_observer`
chooses it wherever encoders measure the angles.

Compensation (:func:`statefb_law`): with ``T_L_hat = -J_l_n a0`` and its
derivatives, the motor trajectory that carries the estimated load exactly
(the plant's inverse, :func:`twomass_ctrl.model.plant.flatness_matrix` applied
to the perturbation)::

    theta_m* = theta_m_ff + T_L_hat/K_s_n,  omega_m* = omega_m_ff + T_L_hat'/K_s_n
    T_m*     = T_m_ff + T_L_hat + (B_m_n T_L_hat' + J_m_n T_L_hat'')/K_s_n
               - J_m_n b0
    T_m      = sat(T_m* - K [theta_l - theta_ref, omega_l - theta_ref',
                             theta_m - theta_m*, omega_m - omega_m*])

Both observers integrate the model's own acceleration, so a perturbation
that is a cubic (load) or a line (motor) in time is rejected without an
integrator and without windup: the motor observer is fed the *saturated*
torque. No slow mode exists: on the nominal plant the loop's poles are the
state feedback's and the observers' (separation; a test checks the
characteristic polynomial).

Design rule (:func:`design_statefb`): the feedback ``K`` places the
nominal plant's four poles at ``-omega_c (1, 1.25, 1.5, 1.75)`` (real,
distinct, no overshoot of their own), the observers at ``-omega_ol`` and
``-omega_om``. Three bandwidths in rad/s, each an engineer's knob: the
shipped values come from the design search of :mod:`twomass_ctrl.design.search`
with the same budget and objective as the other families.

Sampled (the block's ``discrete`` kernel): the observers are stepped by forward Euler
with each bandwidth replaced by ``(1 - exp(-omega Ts))/Ts``, which puts
the discrete observer's error poles exactly at ``z = exp(-omega Ts)``
(a discrete-time design: stable for any ``omega`` and ``Ts``, where plain
Euler of the continuous gains diverges beyond ``omega Ts = 2``). Given
the sample period (``design_statefb(..., Ts=Ts)``, as a design for a
sampled drive does) the feedback is placed in discrete time too: ``K``
places the zero-order-hold nominal plant's poles at ``z = exp(-omega_c
Ts (1, 1.25, 1.5, 1.75))``. The drive's delay is in neither placement
(it is the drive's, not the model's: a design search on the drive sees
it; :func:`twomass_ctrl.design.for_drive.statefb_rule` keeps the observers
below a quarter of the loop's rate ``1/((delay + 1) Ts)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np
from numba import carray

from ..core.blocks import (
    BlockSystem,
    Kernel,
    ParamSpec,
    check_params,
    jit,
    positive,
    stack_empty,
)
from ..model.drive import TORQUE_LIMIT_SPEC, saturate
from ..model.plant import NOMINAL_PARAMS, NOMINAL_SPECS, linear_plant
from ..paper import k_s_grid
from .linear import BASELINE_OUTPUTS, _baseline_loop, feedforward_block
from .options import LoopOptions, loop_factory

__all__ = ["STATEFB_SPECS", "StateFBDesign", "design_statefb",
           "statefb_law", "statefb_block", "statefb_controller_ss",
           "statefb_blocks", "statefb_loop", "STATEFB_BANDWIDTHS",
           "STATEFB_INPUTS", "STATEFB_STATES", "POLE_PATTERN",
           "statefb_design", "eso_rates", "eso_gains", "discrete_bandwidth",
           "STATEFB_ANGLE_STATES", "OBSERVERS", "angle_eso_gains",
           "angle_eso_rates"]

#: Bandwidths of the shipped ``statefb`` design (rad/s): the best of three
#: held-out design searches of :mod:`twomass_ctrl.design.search` (budget 150,
#: seeds 0, 1, 2: objective -5.67, -5.91, -5.82; seed 1 here,
#: ``twomass-ctrl design --family statefb --seed 1``). The searches agree
#: on ``omega_c`` (40.6-40.9) and spread in the observers' bandwidths
#: (``omega_ol`` 838-1336), along which the objective is flat.
STATEFB_BANDWIDTHS = {"omega_c": 40.87960978181359,
                      "omega_ol": 1335.6889234552075,
                      "omega_om": 575.6346650116868}

#: The state feedback's nominal poles, in units of ``-omega_c``.
POLE_PATTERN = (1.0, 1.25, 1.5, 1.75)

_FINITE = lambda unit, doc: ParamSpec(-math.inf, math.inf, True, True,
                                      unit, doc)

#: Params of :func:`statefb_block`: the gains, the observers, the limit
#: and the nominal model it reads, with ranges and units.
STATEFB_SPECS = {
    "K_thl_sfb": _FINITE("N m/rad", "state feedback theta_l gain"),
    "K_oml_sfb": _FINITE("N m s/rad", "state feedback omega_l gain"),
    "K_thm_sfb": _FINITE("N m/rad", "state feedback theta_m gain"),
    "K_omm_sfb": _FINITE("N m s/rad", "state feedback omega_m gain"),
    "omega_ol_sfb": positive("rad/s", "load observer bandwidth "
                             "omega_ol_sfb"),
    "omega_om_sfb": positive("rad/s", "motor observer bandwidth "
                             "omega_om_sfb"),
    "T_max": TORQUE_LIMIT_SPEC,
    **{k: NOMINAL_SPECS[k] for k in ("K_s_n", "J_l_n", "B_l_n", "J_m_n",
                                     "B_m_n")},
}

#: Inputs of :func:`statefb_block` (the four plant states, the reference
#: and the flatness feedforward).
STATEFB_INPUTS = ["theta_l", "omega_l", "theta_m", "omega_m", "theta_ref",
                  "theta_ref_dot", "theta_m_ff", "omega_m_ff", "T_m_ff"]
#: States of :func:`statefb_block`: the load observer (``omega_l`` and the
#: perturbation ``a`` with two derivatives, scaled to rad/s^2 as
#: ``a1/omega_ol``, ``a2/omega_ol^2``), the motor observer (``omega_m``,
#: ``b`` and its derivative as ``b1/omega_om``); :func:`eso_rates`.
STATEFB_STATES = ["w_l", "a0", "a1", "a2", "w_m", "b0", "b1"]


@jit
def eso_gains(w):
    """Gains of the load and motor observers for the bandwidth ``w``:
    ``(4w, 6w^2, 4w^3, w^4)`` and ``(3w, 3w^2, w^3)``, the coefficients of
    ``(s + w)^4`` and ``(s + w)^3``."""
    w2 = w * w
    return 4.0 * w, 6.0 * w2, 4.0 * w2 * w, w2 * w2, 3.0 * w, 3.0 * w2, \
        w2 * w


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def eso_rates(x, theta_l, omega_l, theta_m, omega_m, T_m, w_ol, w_om,  # noqa: PLR0913
              K_s, J_l, B_l, J_m, B_m):
    """Time derivatives of the two observers' states (module notes), in
    :data:`STATEFB_STATES` order; ``T_m`` the torque the block commands.

    The states are scaled so that all of a side's perturbation states are
    in rad/s^2: ``(a0, a1/w_ol, a2/w_ol^2)`` and ``(b0, b1/w_om)``. The same
    observer, but one whose states an integrator's error control can hold
    to one absolute tolerance (unscaled, ``a2`` is ``w_ol^2`` times larger
    and takes its error from ``w_ol^4`` times the speed's)."""
    l1, l2, l3, l4, _, _, _ = eso_gains(w_ol)
    _, _, _, _, m1, m2, m3 = eso_gains(w_om)
    T_sp = K_s * (theta_m - theta_l)
    e_l = omega_l - x[0]
    e_m = omega_m - x[4]
    return ((T_sp - B_l * omega_l) / J_l + x[1] + l1 * e_l,
            w_ol * x[2] + l2 * e_l, w_ol * x[3] + l3 / w_ol * e_l,
            l4 / (w_ol * w_ol) * e_l,
            (T_m - T_sp - B_m * omega_m) / J_m + x[5] + m1 * e_m,
            w_om * x[6] + m2 * e_m, m3 / w_om * e_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def statefb_law(theta_l, omega_l, theta_m, omega_m, theta_ref,  # noqa: PLR0913
                theta_ref_dot, theta_m_ff, omega_m_ff, T_m_ff, a0, a1, a2,
                b0, K_thl, K_oml, K_thm, K_omm, K_s, J_l, J_m, B_m, T_max):
    """State feedback about the motor trajectory that carries the estimated
    load (module notes). Returns ``(T_m, T_L_hat)``: the saturated torque
    and the load torque estimate ``-J_l_n a0``."""
    T_L, T_L1, T_L2 = -J_l * a0, -J_l * a1, -J_l * a2
    theta_m_s = theta_m_ff + T_L / K_s
    omega_m_s = omega_m_ff + T_L1 / K_s
    u = (T_m_ff + T_L + (B_m * T_L1 + J_m * T_L2) / K_s - J_m * b0
         - K_thl * (theta_l - theta_ref) - K_oml * (omega_l - theta_ref_dot)
         - K_thm * (theta_m - theta_m_s) - K_omm * (omega_m - omega_m_s))
    return saturate(u, T_max), T_L


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max, K_s, J_l, J_m,  # noqa: PLR0913
                B_m):
    # the law on the observers' scaled states (eso_rates); its results
    # unpacked, so that the C translator takes it (export_c)
    T_m, T_L = statefb_law(u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7],
                           u[8], x[1], w_ol * x[2], w_ol * w_ol * x[3], x[5],
                           K_thl, K_oml, K_thm, K_omm, K_s, J_l, J_m, B_m,
                           T_max)
    return T_m, T_L


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
                K_s, J_l, B_l, J_m, B_m):
    y[0], y[1] = _sfb_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max,
                             K_s, J_l, J_m, B_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_update(t, x, u, dx, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
                K_s, J_l, B_l, J_m, B_m):
    T_m, _ = _sfb_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max, K_s,
                         J_l, J_m, B_m)
    dx[0], dx[1], dx[2], dx[3], dx[4], dx[5], dx[6] = eso_rates(
        x, u[0], u[1], u[2], u[3], T_m, w_ol, w_om, K_s, J_l, B_l, J_m, B_m)


@jit
def discrete_bandwidth(w, Ts):
    """The bandwidth whose forward-Euler observer has its error poles at
    ``z = exp(-w Ts)``: ``(1 - exp(-w Ts))/Ts``."""
    return -math.expm1(-w * Ts) / Ts


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_step(t, x, u, xn, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
              K_s, J_l, B_l, J_m, B_m, Ts):
    r = carray(stack_empty(7), (7,))
    _sfb_update(t, x, u, r, K_thl, K_oml, K_thm, K_omm,
                discrete_bandwidth(w_ol, Ts), discrete_bandwidth(w_om, Ts),
                T_max, K_s, J_l, B_l, J_m, B_m)
    for i in range(7):
        xn[i] = x[i] + Ts * r[i]


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_sampled_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm, w_ol, w_om,  # noqa: PLR0913
                        T_max, K_s, J_l, B_l, J_m, B_m, Ts):
    # the states are scaled by the discrete bandwidths (_sfb_step)
    _sfb_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm,
                discrete_bandwidth(w_ol, Ts), discrete_bandwidth(w_om, Ts),
                T_max, K_s, J_l, B_l, J_m, B_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfb_arguments(K_thl_sfb, K_oml_sfb, K_thm_sfb, K_omm_sfb, omega_ol_sfb,  # noqa: PLR0913
                   omega_om_sfb, T_max, K_s_n, J_l_n, B_l_n, J_m_n, B_m_n):
    """The state feedback law's arguments: its params, by position."""
    return (K_thl_sfb, K_oml_sfb, K_thm_sfb, K_omm_sfb, omega_ol_sfb,
            omega_om_sfb, T_max, K_s_n, J_l_n, B_l_n, J_m_n, B_m_n)


def _sfb_discrete(Ts):
    """The sampled law: both observers stepped by forward Euler with the
    discrete bandwidths of :func:`discrete_bandwidth` (error poles at
    ``exp(-omega Ts)``)."""
    return Kernel(output=_sfb_sampled_output, update=_sfb_step,
                  param_names=tuple(STATEFB_SPECS),
                  derive_jit=_sfb_arguments, constants={"Ts": Ts},
                  feedthrough=True), (
        "forward-Euler observers with their error poles placed at "
        "z = exp(-omega Ts)")


# ------------------------------------------- angle-fed observers (encoders)
#: States of the angle-fed observers (``observer="angle"``): the load's
#: angle, speed and perturbation with two derivatives (scaled as in
#: :data:`STATEFB_STATES`), the motor's angle, speed and perturbation with
#: one.
STATEFB_ANGLE_STATES = ["th_l", "w_l", "a0", "a1", "a2", "th_m", "w_m",
                        "b0", "b1"]
#: The observer structures of :func:`statefb_block`.
OBSERVERS = ("speed", "angle")


@jit
def angle_eso_gains(w, beta, order):
    """Gains of an angle-fed observer chain with every error pole at
    ``-w``.

    The chain has ``order`` states (5: the load's, 4: the motor's) and a
    speed equation with the known damping ``-beta omega``; the error's
    characteristic polynomial is ``s^(n-1) (s + beta) + l1 s^(n-2) (s +
    beta) + l2 s^(n-3) + l3 s^(n-4) + ...``, so ``l1 = c1 - beta``,
    ``l2 = c2 - beta l1`` and ``l_k = c_k`` beyond, with ``c`` the
    coefficients of ``(s + w)^n``. Returns five gains (the fifth 0 for
    ``order`` 4)."""
    w2 = w * w
    if order == 5:
        c1, c2, c3, c4, c5 = 5.0 * w, 10.0 * w2, 10.0 * w2 * w, \
            5.0 * w2 * w2, w2 * w2 * w
    else:
        c1, c2, c3, c4, c5 = 4.0 * w, 6.0 * w2, 4.0 * w2 * w, w2 * w2, 0.0
    l1 = c1 - beta
    return l1, c2 - beta * l1, c3, c4, c5


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def angle_eso_rates(x, theta_l, theta_m, T_m, w_ol, w_om, K_s, J_l, B_l,  # noqa: PLR0913
                    J_m, B_m):
    """Time derivatives of the angle-fed observers' states
    (:data:`STATEFB_ANGLE_STATES`): the module notes' observers with the
    measured *angle* as output, so that a speed is the observer's, not a
    difference of encoder counts; the load chain's error poles at
    ``-w_ol`` (five), the motor's at ``-w_om`` (four)
    (:func:`angle_eso_gains`). Scaled as :func:`eso_rates` scales."""
    l1, l2, l3, l4, l5 = angle_eso_gains(w_ol, B_l / J_l, 5)
    m1, m2, m3, m4, _ = angle_eso_gains(w_om, B_m / J_m, 4)
    T_sp = K_s * (theta_m - theta_l)
    e_l = theta_l - x[0]
    e_m = theta_m - x[5]
    return (x[1] + l1 * e_l,
            (T_sp - B_l * x[1]) / J_l + x[2] + l2 * e_l,
            w_ol * x[3] + l3 * e_l, w_ol * x[4] + l4 / w_ol * e_l,
            l5 / (w_ol * w_ol) * e_l,
            x[6] + m1 * e_m,
            (T_m - T_sp - B_m * x[6]) / J_m + x[7] + m2 * e_m,
            w_om * x[8] + m3 * e_m, m4 / w_om * e_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfa_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max, K_s, J_l,  # noqa: PLR0913
                J_m, B_m):
    # the law on the observers' angles, speeds and scaled perturbations
    # (unpacked for the C translator, as in _sfb_torque)
    T_m, T_L = statefb_law(x[0], x[1], x[5], x[6], u[4], u[5], u[6], u[7],
                           u[8], x[2], w_ol * x[3], w_ol * w_ol * x[4], x[7],
                           K_thl, K_oml, K_thm, K_omm, K_s, J_l, J_m, B_m,
                           T_max)
    return T_m, T_L


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfa_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
                K_s, J_l, B_l, J_m, B_m):
    y[0], y[1] = _sfa_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max,
                             K_s, J_l, J_m, B_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfa_update(t, x, u, dx, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
                K_s, J_l, B_l, J_m, B_m):
    T_m, _ = _sfa_torque(x, u, K_thl, K_oml, K_thm, K_omm, w_ol, T_max, K_s,
                         J_l, J_m, B_m)
    (dx[0], dx[1], dx[2], dx[3], dx[4], dx[5], dx[6], dx[7],
     dx[8]) = angle_eso_rates(x, u[0], u[2], T_m, w_ol, w_om, K_s, J_l, B_l,
                              J_m, B_m)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfa_step(t, x, u, xn, K_thl, K_oml, K_thm, K_omm, w_ol, w_om, T_max,  # noqa: PLR0913
              K_s, J_l, B_l, J_m, B_m, Ts):
    # forward Euler with the discrete bandwidths: every error pole at
    # exp(-omega Ts), as for the speed-fed observers (the chain's
    # polynomial in (z - 1)/Ts)
    r = carray(stack_empty(9), (9,))
    _sfa_update(t, x, u, r, K_thl, K_oml, K_thm, K_omm,
                discrete_bandwidth(w_ol, Ts), discrete_bandwidth(w_om, Ts),
                T_max, K_s, J_l, B_l, J_m, B_m)
    for i in range(9):
        xn[i] = x[i] + Ts * r[i]


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _sfa_sampled_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm, w_ol, w_om,  # noqa: PLR0913
                        T_max, K_s, J_l, B_l, J_m, B_m, Ts):
    _sfa_output(t, x, u, y, K_thl, K_oml, K_thm, K_omm,
                discrete_bandwidth(w_ol, Ts), discrete_bandwidth(w_om, Ts),
                T_max, K_s, J_l, B_l, J_m, B_m)


def _sfa_discrete(Ts):
    """The sampled angle-fed law (:func:`_sfb_discrete`'s rule)."""
    return Kernel(output=_sfa_sampled_output, update=_sfa_step,
                  param_names=tuple(STATEFB_SPECS),
                  derive_jit=_sfb_arguments, constants={"Ts": Ts},
                  feedthrough=True), (
        "forward-Euler angle-fed observers with their error poles placed "
        "at z = exp(-omega Ts)")


def _check_observer(observer):
    if observer not in OBSERVERS:
        raise ValueError(f"observer = {observer!r} must be one of "
                         f"{', '.join(map(repr, OBSERVERS))}")
    return observer


def statefb_block(params, name="statefb", observer="speed"):
    """The state feedback controller with its two observers.

    Parameters
    ----------
    params : dict
        Every key of :data:`STATEFB_SPECS` (gains, ``omega_ol_sfb``,
        ``omega_om_sfb``, ``T_max`` and the nominal ``K_s_n``, ``J_l_n``,
        ``B_l_n``, ``J_m_n``, ``B_m_n``).
    name : str, optional
        System name.
    observer : {'speed', 'angle'}, optional
        What the observers read: the measured speeds (:func:`eso_rates`,
        the default) or only the angles (:func:`angle_eso_rates`: on a
        drive with encoders, the observers' own speeds instead of
        differenced counts; the speed inputs are then not read).

    Returns
    -------
    BlockSystem
        Inputs :data:`STATEFB_INPUTS`; states :data:`STATEFB_STATES` (or
        :data:`STATEFB_ANGLE_STATES`); outputs ``T_m``, ``T_L_hat``.
    """
    values = check_params(params, STATEFB_SPECS, where=name)
    angle = _check_observer(observer) == "angle"
    kernel = Kernel(output=_sfa_output if angle else _sfb_output,
                    update=_sfa_update if angle else _sfb_update,
                    param_names=tuple(STATEFB_SPECS),
                    derive_jit=_sfb_arguments, feedthrough=True)
    return BlockSystem(kernel, params=values, param_specs=STATEFB_SPECS,
                       inputs=STATEFB_INPUTS, outputs=["T_m", "T_L_hat"],
                       states=STATEFB_ANGLE_STATES if angle else
                       STATEFB_STATES, name=name,
                       discrete=_sfa_discrete if angle else _sfb_discrete)


# --------------------------------------------------------------- design
@dataclass(frozen=True)
class StateFBDesign:
    """Result of :func:`design_statefb`: bandwidths, gains and poles.

    ``K`` is the feedback on ``[theta_l, omega_l, theta_m, omega_m]`` (about
    the compensated trajectory); ``poles`` its closed-loop poles on the
    nominal model (the loop adds the observers'), in ``s`` or, for a
    design with a sample period ``Ts``, in ``z`` (of the zero-order-hold
    model); ``worst_degree`` the smallest stability degree of the whole
    continuous linear loop (observers included) over ``K_s_grid``.
    """

    omega_c: float
    omega_ol: float
    omega_om: float
    K: np.ndarray
    poles: np.ndarray = field(repr=False)
    worst_degree: float = 0.0
    Ts: float | None = None
    observer: str = "speed"

    @property
    def bandwidths(self) -> dict:
        """The design's three knobs, as :func:`design_statefb` takes them."""
        return {"omega_c": self.omega_c, "omega_ol": self.omega_ol,
                "omega_om": self.omega_om}

    def params(self, T_max=math.inf, nominal=None):
        """python-control parameters of :func:`statefb_block`."""
        nom = _nominal(nominal)
        K_thl, K_oml, K_thm, K_omm = (float(v) for v in self.K)
        return {"K_thl_sfb": K_thl, "K_oml_sfb": K_oml, "K_thm_sfb": K_thm,
                "K_omm_sfb": K_omm, "omega_ol_sfb": self.omega_ol,
                "omega_om_sfb": self.omega_om, "T_max": T_max,
                **{k: nom[k] for k in ("K_s_n", "J_l_n", "B_l_n", "J_m_n",
                                       "B_m_n")}}


def _nominal(nominal):
    nom = dict(NOMINAL_PARAMS)
    nom.update(check_params(nominal or {}, NOMINAL_SPECS, where="nominal"))
    return nom


def _plant_params(nom):
    return {k[:-2]: v for k, v in nom.items()}


def _check_bandwidth(name, value):
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0 "
                         "rad/s")
    return float(value)


def design_statefb(omega_c, omega_ol, omega_om, nominal=None,
                   K_s_grid=k_s_grid(5), Ts=None,
                   observer="speed") -> StateFBDesign:
    """The pole-placement design rule (module notes).

    Parameters
    ----------
    omega_c : float
        Feedback bandwidth (rad/s, > 0): the nominal poles sit at
        ``-omega_c`` times :data:`POLE_PATTERN`.
    omega_ol, omega_om : float
        Load and motor observer bandwidths (rad/s, > 0).
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    K_s_grid : sequence of float, optional
        Stiffnesses for the reported worst stability degree.
    Ts : float, optional
        Sample period (s, > 0) of a discrete-time design: the feedback
        places the zero-order-hold nominal plant's poles at ``z =
        exp(-omega_c Ts POLE_PATTERN)`` (default: continuous placement).
    observer : {'speed', 'angle'}, optional
        The observers' structure (:func:`statefb_block`).

    Returns
    -------
    StateFBDesign

    Examples
    --------
    >>> from twomass_ctrl.control.statefb import design_statefb
    >>> d = design_statefb(40.0, 500.0, 500.0)
    >>> [round(float(p), 6) for p in sorted(d.poles.real)]
    [-70.0, -60.0, -50.0, -40.0]
    """
    omega_c = _check_bandwidth("omega_c", omega_c)
    omega_ol = _check_bandwidth("omega_ol", omega_ol)
    omega_om = _check_bandwidth("omega_om", omega_om)
    P = linear_plant(_plant_params(_nominal(nominal)))[:, 0]
    poles = -omega_c * np.asarray(POLE_PATTERN)
    if Ts is not None:
        if not (isinstance(Ts, (int, float)) and not isinstance(Ts, bool)
                and math.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts = {Ts!r} must be a finite number > 0 s")
        P = ct.c2d(P, float(Ts), "zoh")
        poles = np.exp(poles * Ts)
    K = np.asarray(ct.place(P.A, P.B, poles)).ravel()
    observer = _check_observer(observer)
    design = StateFBDesign(omega_c, omega_ol, omega_om, K, poles, Ts=Ts,
                           observer=observer)
    worst = min((-np.max(np.linalg.eigvals(_closed_A(design, k, nominal)).real)
                 for k in K_s_grid), default=math.nan)
    return StateFBDesign(omega_c, omega_ol, omega_om, K, poles,
                         float(worst), Ts, observer)


def statefb_controller_ss(design, nominal=None):
    """The controller's design model: :func:`statefb_block` below the
    torque limit, reference and feedforward zero. From ``(theta_l,
    omega_l, theta_m, omega_m)`` to ``T_m``, states
    :data:`STATEFB_STATES`; the tests check it against
    ``control.linearize`` of the block. Written from the module notes'
    observers and :func:`statefb_law` in unscaled states, ``T_m = C x + D
    y`` and ``x' = A x + B y + E T_m`` with the torque fed back into the
    motor observer, then scaled as :func:`eso_rates` scales them."""
    nom = _nominal(nominal)
    K_s, J_l, B_l = nom["K_s_n"], nom["J_l_n"], nom["B_l_n"]
    J_m, B_m = nom["J_m_n"], nom["B_m_n"]
    K_thl, K_oml, K_thm, K_omm = design.K
    l1, l2, l3, l4, _, _, _ = eso_gains(design.omega_ol)
    _, _, _, _, m1, m2, m3 = eso_gains(design.omega_om)
    # T_m = C x + D y, y = (theta_l, omega_l, theta_m, omega_m)
    C = np.zeros(7)
    C[1] = -J_l * (1.0 + K_thm / K_s)            # T_L_hat and theta_m*
    C[2] = -J_l * (B_m + K_omm) / K_s            # T_L_hat' and omega_m*
    C[3] = -J_l * J_m / K_s                      # T_L_hat''
    C[5] = -J_m
    D = np.array([-K_thl, -K_oml, -K_thm, -K_omm])
    A = np.zeros((7, 7))
    B = np.zeros((7, 4))
    A[0, 0], A[0, 1], A[1, 2], A[2, 3] = -l1, 1.0, 1.0, 1.0
    A[1, 0], A[2, 0], A[3, 0] = -l2, -l3, -l4
    B[0] = [-K_s / J_l, -B_l / J_l + l1, K_s / J_l, 0.0]
    B[1, 1], B[2, 1], B[3, 1] = l2, l3, l4
    A[4, 4], A[4, 5], A[5, 6] = -m1, 1.0, 1.0
    A[5, 4], A[6, 4] = -m2, -m3
    B[4] = [K_s / J_m, 0.0, -K_s / J_m, -B_m / J_m + m1]
    B[5, 3], B[6, 3] = m2, m3
    E = np.zeros(7)
    E[4] = 1.0 / J_m                             # the commanded torque
    A = A + np.outer(E, C)
    B = B + np.outer(E, D)
    # to the block's scaled states (eso_rates): x_block = S x
    w, v = design.omega_ol, design.omega_om
    S = np.array([1.0, 1.0, 1.0 / w, 1.0 / w**2, 1.0, 1.0, 1.0 / v])
    A = S[:, None] * A / S[None, :]
    B = S[:, None] * B
    C = C / S
    return ct.ss(A, B, C.reshape(1, 7), D.reshape(1, 4),
                 inputs=["theta_l", "omega_l", "theta_m", "omega_m"],
                 outputs=["T_m"], states=STATEFB_STATES)


def _controller_ss(design, nominal=None):
    # the speed-fed design model (written out), or the angle-fed block
    # linearised (its states differ; the tests check its poles instead)
    if design.observer == "speed":
        return statefb_controller_ss(design, nominal)
    blk = statefb_block(design.params(math.inf, nominal), observer="angle")
    lin = ct.linearize(blk, np.zeros(9), np.zeros(9), params=blk.params)
    return ct.ss(lin.A, lin.B[:, :4], lin.C[:1], lin.D[:1, :4])


def _closed_A(design, K_s, nominal=None):
    nom = _nominal(nominal)
    P = linear_plant({**_plant_params(nom), "K_s": K_s})[0:4, 0]
    return ct.feedback(P, _controller_ss(design, nominal), sign=1).A


def statefb_design(nominal=None):
    """The shipped design: :func:`design_statefb` with
    :data:`STATEFB_BANDWIDTHS`."""
    return design_statefb(**STATEFB_BANDWIDTHS, nominal=nominal)


def statefb_blocks(design, *, nominal=None, T_max=math.inf):
    """The state feedback loop's blocks, all but the plant."""
    return [feedforward_block(nominal, True),
            ct.summing_junction(["theta_l", "-theta_ref"], "e_l",
                                name="err_l"),
            statefb_block(design.params(T_max, nominal),
                          observer=design.observer)]


@loop_factory("statefb_loop", old_T_max=True)
def statefb_loop(design: StateFBDesign | None = None, *,
                 options: LoopOptions) -> ct.InterconnectedSystem:
    """Full-state feedback with its observers around the two-mass plant.

    Parameters
    ----------
    design : StateFBDesign, optional
        Default :func:`statefb_design` (the shipped bandwidths).

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`twomass_ctrl.control.linear.BASELINE_OUTPUTS` and ``T_L_hat``.

    Notes
    -----
    The feedback limits its command to the drive's torque limit, and the
    motor observer reads the saturated torque, so it does not wind up.
    """
    d = design if design is not None else statefb_design(options.nominal)
    return _baseline_loop(options, statefb_blocks(
        d, nominal=options.nominal, T_max=options.torque_limit()),
        BASELINE_OUTPUTS + ["T_L_hat"])
