"""Back-stepping sliding-mode controller: upper (load) and lower (motor) blocks.

The upper block, Eq. (12)-(16), makes the load angle track the reference by
commanding a *virtual control* ``u_l``: the motor angle the lower loop must
produce. The lower block, Eq. (20)-(28), makes the motor angle follow
``u_l`` with the motor torque. Both invert the controller's *nominal* model
(keys ``K_s_n``, ``J_m_n``, ``J_l_n``, ``B_m_n``, ``B_l_n``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ._blocks import (
    BlockSystem,
    Kernel,
    ParamSpec,
    check_params,
    jit,
    nonnegative,
    positive,
)
from .paper import K_M_COEFFICIENT, TABLE3
from .plant import NOMINAL_PARAMS, NOMINAL_SPECS, model_coefficients

__all__ = ["SMC_GAINS", "SMC_SPECS", "SMOOTHING", "switching",
           "switching_gain", "upper_law", "lower_law", "upper_smc",
           "lower_smc"]

#: Table 3 and Section V of the paper. ``k_m = k_m0 + k_m1 |x1| + k_m3 |x3|``
#: (:func:`switching_gain`; Section V: ``450 |x1| + 450 |x3|``). ``T_max``
#: is an actuator limit on ``T_m`` (the paper has none).
SMC_GAINS = {**{k: TABLE3[k] for k in ("k_l", "lambda_l", "lambda_m",
                                       "q_m")},
             "k_m0": 0.0, "k_m1": K_M_COEFFICIENT, "k_m3": K_M_COEFFICIENT,
             "T_max": math.inf, "twist_max": math.inf}

SMC_SPECS = {
    "k_l": positive("1/s", "upper reaching gain k_l"),
    "lambda_l": positive("1/s", "upper sliding-surface slope lambda_l"),
    "lambda_m": positive("1/s", "lower sliding-surface slope lambda_m"),
    "q_m": positive("", "smoothing sharpness q_m"),
    "k_m0": nonnegative("rad/s^2", "constant part of the switching gain k_m0"),
    "k_m1": nonnegative("1/s^2", "theta_l coefficient of the switching gain "
                        "k_m1"),
    "k_m3": nonnegative("1/s^2", "theta_m coefficient of the switching gain "
                        "k_m3"),
    "T_max": ParamSpec(0.0, math.inf, True, False, "N m",
                       "motor torque limit T_max (inf: none)"),
    "twist_max": ParamSpec(0.0, math.inf, True, False, "rad",
                           "bound on the commanded twist u_l - theta_l "
                           "(inf: none)"),
}

#: Approximations of sgn(s) selectable in the lower block.
SMOOTHING = {"atan": 0, "tanh": 1, "sat": 2, "sign": 3}


@jit
def switching(s, q, kind):
    """Approximation of ``sgn(s)`` used in Eq. (24).

    ``kind`` 0: the paper's Eq. (28), ``(2/pi) atan(q s)``; 1: ``tanh(q s)``;
    2: boundary layer ``sat(q s)`` of half-width ``1/q``; 3: the bare
    ``sgn(s)`` (discontinuous, for study).
    """
    if kind == 0:
        return 2.0 / math.pi * math.atan(q * s)         # Eq. (28)
    if kind == 1:
        return math.tanh(q * s)
    if kind == 2:
        return min(1.0, max(-1.0, q * s))
    return (s > 0.0) - (s < 0.0)


@jit
def switching_gain(theta_l, theta_m, k_m0, k_m1, k_m3):
    """Switching gain of Eq. (24), ``k_m = k_m0 + k_m1 |x1| + k_m3 |x3|``.

    Section V uses ``k_m0 = 0``, ``k_m1 = k_m3 = 450``: a state-dependent
    bound on ``|delta_m|`` of Eq. (11). Works on scalars and on arrays (a
    whole response).
    """
    return k_m0 + k_m1 * np.abs(theta_l) + k_m3 * np.abs(theta_m)


@jit
def upper_law(theta_ref, theta_ref_dot, theta_ref_ddot, theta_l, omega_l,
              delta_l_hat, a1n, a2n, b1n, k_l, lambda_l, twist_max):
    """Upper-subsystem SMC, Eq. (12)-(16).

    The virtual control is clipped to ``theta_l +- twist_max`` (a bound on
    the shaft twist it commands, not in the paper; ``inf`` leaves Eq. (14)
    exactly). Returns ``(u_l, s_l, e_l, e_l_dot)``.
    """
    e_l = theta_l - theta_ref                                 # Eq. (13)
    e_l_dot = omega_l - theta_ref_dot
    s_l = e_l_dot + lambda_l * e_l                            # Eq. (12)
    u_ln = (-a1n * theta_l - a2n * omega_l + theta_ref_ddot
            - lambda_l * e_l_dot - delta_l_hat)               # Eq. (15)
    u_ls = -k_l * s_l                                         # Eq. (16)
    u_l = (u_ln + u_ls) / b1n                                 # Eq. (14)
    # the commanded twist bounded (not in the paper; inf: Eq. 14 exactly)
    u_l = min(theta_l + twist_max, max(theta_l - twist_max, u_l))
    return u_l, s_l, e_l, e_l_dot


@jit
def lower_law(theta_l, theta_m, omega_m, u_l, u_l_dot, u_l_ddot, c1n, c2n,
              c3n, b2n, lambda_m, q_m, k_m0, k_m1, k_m3, kind, T_max):
    """Lower-subsystem SMC, Eq. (20)-(28), with ``lambda_2 = lambda_m``.

    The torque is clipped to ``+-T_max`` (an actuator limit, not in the
    paper). Returns ``(T_m, s_m, e_m)``.
    """
    e_m = theta_m - u_l                                       # Eq. (21)
    e_m_dot = omega_m - u_l_dot
    s_m = e_m_dot + lambda_m * e_m                            # Eq. (20)
    u_mn = (-c1n * theta_l - c2n * theta_m - c3n * omega_m + u_l_ddot
            - lambda_m * e_m_dot)                             # Eq. (23)
    k_m = switching_gain(theta_l, theta_m, k_m0, k_m1, k_m3)  # Section V
    u_ms = -k_m * switching(s_m, q_m, kind)                  # Eq. (24), (28)
    T_m = (u_mn + u_ms) / b2n                                 # Eq. (22)
    return min(T_max, max(-T_max, T_m)), s_m, e_m


@jit
def _upper_output(t, x, u, y, a1n, a2n, b1n, k_l, lambda_l, twist_max):
    y[0], y[1], y[2], y[3] = upper_law(u[0], u[1], u[2], u[3], u[4], u[5],
                                       a1n, a2n, b1n, k_l, lambda_l,
                                       twist_max)


@jit
def _lower_output(t, x, u, y, c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0, k_m1,
                  k_m3, T_max, kind):
    y[0], y[1], y[2] = lower_law(u[0], u[1], u[2], u[3], u[4], u[5],
                                 c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0,
                                 k_m1, k_m3, int(kind), T_max)


@jit
def _upper_arguments(K_s_n, J_m_n, J_l_n, B_m_n, B_l_n, k_l, lambda_l,
                     twist_max):
    """The upper law's arguments from its params: Eq. (5)'s nominal
    coefficients and the gains (once per run, and in the exported C)."""
    a1n, a2n, b1n, _, _, _, _ = model_coefficients(K_s_n, J_m_n, J_l_n,
                                                   B_m_n, B_l_n)
    return a1n, a2n, b1n, k_l, lambda_l, twist_max


@jit
def _lower_arguments(K_s_n, J_m_n, J_l_n, B_m_n, B_l_n, lambda_m, q_m, k_m0,
                     k_m1, k_m3, T_max):
    """The lower law's arguments: Eq. (9)'s nominal coefficients and the
    gains."""
    _, _, _, c1n, c2n, c3n, b2n = model_coefficients(K_s_n, J_m_n, J_l_n,
                                                     B_m_n, B_l_n)
    return c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0, k_m1, k_m3, T_max


def _block(kernel_fn, derive_jit, gain_keys, params, constants, name, inputs,
           outputs):
    specs = {**NOMINAL_SPECS, **{k: SMC_SPECS[k] for k in gain_keys}}
    values = {**NOMINAL_PARAMS, **{k: SMC_GAINS[k] for k in gain_keys}}
    values.update(check_params(params or {}, specs, where=name))
    kernel = Kernel(output=kernel_fn, param_names=tuple(NOMINAL_PARAMS)
                    + gain_keys, derive_jit=derive_jit, constants=constants)
    return BlockSystem(kernel, params=values, param_specs=specs,
                       inputs=inputs, outputs=outputs, name=name)


def upper_smc(params: Mapping | None = None,
              name: str = "upper_smc") -> BlockSystem:
    """Upper (load) sliding-mode block, Eq. (12)-(16).

    Parameters
    ----------
    params : dict, optional
        Overrides of the nominal model (``*_n`` keys) and of ``k_l``,
        ``lambda_l``, ``twist_max``.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Inputs ``theta_ref``, ``theta_ref_dot``, ``theta_ref_ddot``,
        ``theta_l``, ``omega_l``, ``delta_l_hat``; outputs the virtual
        control ``u_l`` (rad), ``s_l``, ``e_l``, ``e_l_dot``.

    Notes
    -----
    ::

        e_l  = x1 - x1d,   s_l = e_l' + lambda_l e_l               (12)-(13)
        u_ln = -a1n x1 - a2n x2 + x1d'' - lambda_l e_l' - delta_l_hat (15)
        u_ls = -k_l s_l                                              (16)
        u_l  = (u_ln + u_ls) / b1n                                   (14)

    With a perfect estimate, ``s_l' = -k_l s_l`` (Eq. 19): ``s_l`` decays
    with time constant ``1/k_l``.

    ``twist_max`` (rad, default inf: the paper's law) bounds the virtual
    control to ``theta_l +- twist_max``: a step makes Eq. (14) jump by
    ``k_l lambda_l h / b1n`` (7.7 rad for a 0.5 rad step with the tuned
    gains), a twist the shaft cannot carry within the torque limit
    (``T_max / K_s_n`` = 3.3 rad at 100 N m) and a jump that saturates the
    SMDs. The bound caps that jump (the SMDs see a smaller step, ``u_l``
    still jumps); while it is active ``s_l`` no longer obeys Eq. (19).
    """
    return _block(_upper_output, _upper_arguments,
                  ("k_l", "lambda_l", "twist_max"),
                  params, {}, name,
                  ["theta_ref", "theta_ref_dot", "theta_ref_ddot", "theta_l",
                   "omega_l", "delta_l_hat"],
                  ["u_l", "s_l", "e_l", "e_l_dot"])


def lower_smc(params: Mapping | None = None, smoothing: str = "atan",
              name: str = "lower_smc") -> BlockSystem:
    """Lower (motor) sliding-mode block, Eq. (20)-(28).

    Parameters
    ----------
    params : dict, optional
        Overrides of the nominal model (``*_n`` keys) and of ``lambda_m``,
        ``q_m``, ``k_m0``, ``k_m1``, ``k_m3``, ``T_max``.
    smoothing : {'atan', 'tanh', 'sat', 'sign'}, optional
        Replacement of ``sgn(s_m)``: the paper's arctan (Eq. 28, default),
        ``tanh(q_m s)``, a boundary layer ``sat(q_m s)``, or the bare sign.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Inputs ``theta_l``, ``theta_m``, ``omega_m``, ``u_l``,
        ``u_l_dot_hat``, ``u_l_ddot_hat``; outputs ``T_m`` (N m), ``s_m``,
        ``e_m``.

    Notes
    -----
    ::

        e_m  = x3 - u_l,   s_m = e_m' + lambda_m e_m            (20)-(21)
        u_mn = -c1n x1 - c2n x3 - c3n x4 + u_l'' - lambda_m e_m'   (23)
        u_ms = -k_m sgn(s_m),  k_m = k_m0 + k_m1|x1| + k_m3|x3|    (24)
        T_m  = (u_mn + u_ms) / b2n                                 (22)

    ``u_l'`` and ``u_l''`` come from the SMDs. The reaching condition is
    ``k_m > |delta_m|`` (Eq. 27).
    """
    if smoothing not in SMOOTHING:
        raise ValueError(f"smoothing={smoothing!r} is not known; choose one "
                         f"of {', '.join(SMOOTHING)}")
    return _block(_lower_output, _lower_arguments,
                  ("lambda_m", "q_m", "k_m0", "k_m1", "k_m3", "T_max"), params,
                  {"kind": SMOOTHING[smoothing]}, name,
                  ["theta_l", "theta_m", "omega_m", "u_l", "u_l_dot_hat",
                   "u_l_ddot_hat"],
                  ["T_m", "s_m", "e_m"])
