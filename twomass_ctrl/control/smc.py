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

from ..core.blocks import (
    BlockSystem,
    Kernel,
    ParamSpec,
    check_params,
    is_number,
    jit,
    nonnegative,
    positive,
)
from ..model.drive import TORQUE_LIMIT_SPEC, saturate
from ..model.plant import NOMINAL_PARAMS, NOMINAL_SPECS, model_coefficients
from ..paper import K_M_COEFFICIENT, TABLE3

__all__ = ["SMC_GAINS", "SMC_SPECS", "SMOOTHING", "switching",
           "switching_gain", "upper_law", "lower_law", "upper_smc",
           "lower_smc", "implicit_switching", "upper_law_implicit",
           "lower_law_implicit", "implicit_horizon", "DISCRETIZATIONS",
           "check_discretization"]

#: The discretisations a sliding-mode block offers when sampled: the
#: paper's law held over the period, or its implicit (backward-Euler) form.
DISCRETIZATIONS = ("explicit", "implicit")


def check_discretization(discretization) -> str:
    """``discretization``, or ``ValueError`` naming the choices."""
    if discretization not in DISCRETIZATIONS:
        raise ValueError(f"discretization = {discretization!r}; choose one "
                         f"of {', '.join(DISCRETIZATIONS)}")
    return discretization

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
    "T_max": TORQUE_LIMIT_SPEC,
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
def implicit_switching(s, k, H):
    """Implicit (backward-Euler) discretisation of the switching term
    ``-k Sgn(s)`` over a horizon ``H``.

    The step ``s+ = s - H k zeta`` with ``zeta`` in the set-valued sign of
    ``s+`` (the backward-Euler inclusion of ``s' = -k Sgn(s)``) has the
    unique solution ``zeta = proj_[-1, 1](s / (k H))``, the projection
    (Acary and Brogliato, Systems & Control Letters 59, 2010). Returns
    ``-k zeta = -clip(s / H, -k, k)``: the bare sign ``-k sgn(s)`` outside
    the layer ``|s| <= k H``, the deadbeat ``-s/H`` inside it (which
    reaches ``s+ = 0`` in one step without chattering), and 0 for
    ``k = 0``.
    """
    return -min(k, max(-k, s / H))


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _upper_terms(theta_ref, theta_ref_dot, theta_ref_ddot, theta_l,  # noqa: PLR0913
                 omega_l, delta_l_hat, a1n, a2n, lambda_l):
    """Eq. (12), (13) and (15): ``(u_ln, s_l, e_l, e_l_dot)``."""
    e_l = theta_l - theta_ref                                 # Eq. (13)
    e_l_dot = omega_l - theta_ref_dot
    s_l = e_l_dot + lambda_l * e_l                            # Eq. (12)
    u_ln = (-a1n * theta_l - a2n * omega_l + theta_ref_ddot
            - lambda_l * e_l_dot - delta_l_hat)               # Eq. (15)
    return u_ln, s_l, e_l, e_l_dot


@jit
def _virtual_control(u_ln, u_ls, b1n, theta_l, twist_max):
    """Eq. (14), the commanded twist bounded by ``twist_max``."""
    u_l = (u_ln + u_ls) / b1n                                 # Eq. (14)
    # the commanded twist bounded (not in the paper; inf: Eq. 14 exactly)
    return min(theta_l + twist_max, max(theta_l - twist_max, u_l))


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def upper_law(theta_ref, theta_ref_dot, theta_ref_ddot, theta_l, omega_l,  # noqa: PLR0913
              delta_l_hat, a1n, a2n, b1n, k_l, lambda_l, twist_max):
    """Upper-subsystem SMC, Eq. (12)-(16).

    The virtual control is clipped to ``theta_l +- twist_max`` (a bound on
    the shaft twist it commands, not in the paper; ``inf`` leaves Eq. (14)
    exactly). Returns ``(u_l, s_l, e_l, e_l_dot)``.
    """
    u_ln, s_l, e_l, e_l_dot = _upper_terms(
        theta_ref, theta_ref_dot, theta_ref_ddot, theta_l, omega_l,
        delta_l_hat, a1n, a2n, lambda_l)
    u_ls = -k_l * s_l                                         # Eq. (16)
    u_l = _virtual_control(u_ln, u_ls, b1n, theta_l, twist_max)
    return u_l, s_l, e_l, e_l_dot


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def upper_law_implicit(theta_ref, theta_ref_dot, theta_ref_ddot, theta_l,  # noqa: PLR0913
                       omega_l, delta_l_hat, a1n, a2n, b1n, k_l, lambda_l,
                       twist_max, H):
    """Upper SMC with the reaching term of Eq. (16) taken implicitly over
    ``H``: ``s+ = s - H k_l s+`` gives ``u_ls = -k_l s_l / (1 + k_l H)``
    (stable for every ``H``, where the explicit ``-k_l s_l`` held over a
    period overshoots once ``k_l H > 2``). Returns as :func:`upper_law`.
    """
    u_ln, s_l, e_l, e_l_dot = _upper_terms(
        theta_ref, theta_ref_dot, theta_ref_ddot, theta_l, omega_l,
        delta_l_hat, a1n, a2n, lambda_l)
    u_ls = -k_l * s_l / (1.0 + k_l * H)
    u_l = _virtual_control(u_ln, u_ls, b1n, theta_l, twist_max)
    return u_l, s_l, e_l, e_l_dot


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _lower_terms(theta_l, theta_m, omega_m, u_l, u_l_dot, u_l_ddot, c1n, c2n,  # noqa: PLR0913
                 c3n, lambda_m, k_m0, k_m1, k_m3):
    """Eq. (20), (21), (23) and the switching gain: ``(u_mn, k_m, s_m,
    e_m)``."""
    e_m = theta_m - u_l                                       # Eq. (21)
    e_m_dot = omega_m - u_l_dot
    s_m = e_m_dot + lambda_m * e_m                            # Eq. (20)
    u_mn = (-c1n * theta_l - c2n * theta_m - c3n * omega_m + u_l_ddot
            - lambda_m * e_m_dot)                             # Eq. (23)
    k_m = switching_gain(theta_l, theta_m, k_m0, k_m1, k_m3)  # Section V
    return u_mn, k_m, s_m, e_m


@jit
def _motor_torque(u_mn, u_ms, b2n, T_max):
    """Eq. (22), clipped to ``+-T_max`` (an actuator limit, not in the
    paper)."""
    T_m = (u_mn + u_ms) / b2n                                 # Eq. (22)
    return saturate(T_m, T_max)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def lower_law(theta_l, theta_m, omega_m, u_l, u_l_dot, u_l_ddot, c1n, c2n,  # noqa: PLR0913
              c3n, b2n, lambda_m, q_m, k_m0, k_m1, k_m3, kind, T_max):
    """Lower-subsystem SMC, Eq. (20)-(28), with ``lambda_2 = lambda_m``.

    The torque is clipped to ``+-T_max`` (an actuator limit, not in the
    paper). Returns ``(T_m, s_m, e_m)``.
    """
    u_mn, k_m, s_m, e_m = _lower_terms(theta_l, theta_m, omega_m, u_l,
                                       u_l_dot, u_l_ddot, c1n, c2n, c3n,
                                       lambda_m, k_m0, k_m1, k_m3)
    u_ms = -k_m * switching(s_m, q_m, kind)                  # Eq. (24), (28)
    return _motor_torque(u_mn, u_ms, b2n, T_max), s_m, e_m


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def lower_law_implicit(theta_l, theta_m, omega_m, u_l, u_l_dot, u_l_ddot,  # noqa: PLR0913
                       c1n, c2n, c3n, b2n, lambda_m, k_m0, k_m1, k_m3, T_max,
                       H):
    """Lower SMC with Eq. (24)'s ``-k_m sgn(s_m)`` taken implicitly
    (:func:`implicit_switching` over ``H``) in place of the arctan of Eq.
    (28): the set-valued sign itself, discretised so that it does not
    chatter. Returns as :func:`lower_law`."""
    u_mn, k_m, s_m, e_m = _lower_terms(theta_l, theta_m, omega_m, u_l,
                                       u_l_dot, u_l_ddot, c1n, c2n, c3n,
                                       lambda_m, k_m0, k_m1, k_m3)
    u_ms = implicit_switching(s_m, k_m, H)                    # Eq. (24)
    return _motor_torque(u_mn, u_ms, b2n, T_max), s_m, e_m


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _upper_output(t, x, u, y, a1n, a2n, b1n, k_l, lambda_l, twist_max):  # noqa: PLR0913
    y[0], y[1], y[2], y[3] = upper_law(u[0], u[1], u[2], u[3], u[4], u[5],
                                       a1n, a2n, b1n, k_l, lambda_l,
                                       twist_max)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _lower_output(t, x, u, y, c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0, k_m1,  # noqa: PLR0913
                  k_m3, T_max, kind):
    y[0], y[1], y[2] = lower_law(u[0], u[1], u[2], u[3], u[4], u[5],
                                 c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0,
                                 k_m1, k_m3, int(kind), T_max)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _upper_implicit_output(t, x, u, y, a1n, a2n, b1n, k_l, lambda_l,  # noqa: PLR0913
                           twist_max, H):
    y[0], y[1], y[2], y[3] = upper_law_implicit(
        u[0], u[1], u[2], u[3], u[4], u[5], a1n, a2n, b1n, k_l, lambda_l,
        twist_max, H)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _lower_implicit_output(t, x, u, y, c1n, c2n, c3n, b2n, lambda_m, q_m,  # noqa: PLR0913
                           k_m0, k_m1, k_m3, T_max, kind, H):
    # q_m and kind (the smoothing) have no part in the implicit sign
    y[0], y[1], y[2] = lower_law_implicit(u[0], u[1], u[2], u[3], u[4], u[5],
                                          c1n, c2n, c3n, b2n, lambda_m, k_m0,
                                          k_m1, k_m3, T_max, H)


#: How a sampled SMC law is evaluated, per ``discretization``.
LAW_RULE = {
    "explicit": "static map evaluated at the samples (the switching term "
                "held over the period)",
    "implicit": "implicit (backward-Euler) switching over a horizon of "
                "{h:g} samples: the projection of the set-valued sign",
}


def _check_horizon(horizon) -> float:
    if not (is_number(horizon) and math.isfinite(horizon) and horizon >= 1):
        raise ValueError(f"horizon = {horizon!r} must be a number of samples"
                         " >= 1 (the implicit step's H = horizon * Ts)")
    return float(horizon)


def implicit_horizon(delay: int) -> float:
    """The horizon (in samples) of the implicit laws for a computation
    delay of ``delay`` samples.

    Inside its layer the implicit switching is the deadbeat ``s+ = s -
    (Ts/H) s`` applied ``delay`` samples late: ``s_{k+1} = s_k - a
    s_{k-delay}`` with ``a = Ts/H``, whose characteristic polynomial is
    ``z^(d+1) - z^d + a``. ``H = Ts`` (deadbeat, every root at 0) without a
    delay; with one, the ``a`` of smallest spectral radius (one sample:
    ``a = 1/4``, a double root at ``z = 1/2``, so ``H = 4 Ts``), found on
    a grid. The rule: the fastest reaching that the delay leaves
    well damped.
    """
    d = int(delay)
    if d == 0:
        return 1.0
    grid = np.linspace(0.01, 1.0, 991)
    radius = [np.max(np.abs(np.roots([1.0, -1.0] + [0.0] * (d - 1) + [a])))
              for a in grid]
    return float(1.0 / grid[int(np.argmin(radius))])


@jit
def _upper_arguments(K_s_n, J_m_n, J_l_n, B_m_n, B_l_n, k_l, lambda_l,
                     twist_max):
    """The upper law's arguments from its params: Eq. (5)'s nominal
    coefficients and the gains (once per run, and in the exported C)."""
    a1n, a2n, b1n, _, _, _, _ = model_coefficients(K_s_n, J_m_n, J_l_n,
                                                   B_m_n, B_l_n)
    return a1n, a2n, b1n, k_l, lambda_l, twist_max


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _lower_arguments(K_s_n, J_m_n, J_l_n, B_m_n, B_l_n, lambda_m, q_m, k_m0,  # noqa: PLR0913
                     k_m1, k_m3, T_max):
    """The lower law's arguments: Eq. (9)'s nominal coefficients and the
    gains."""
    _, _, _, c1n, c2n, c3n, b2n = model_coefficients(K_s_n, J_m_n, J_l_n,
                                                     B_m_n, B_l_n)
    return c1n, c2n, c3n, b2n, lambda_m, q_m, k_m0, k_m1, k_m3, T_max


# PLR0913: the named parts of one block: kernel, params, ranges, signals, name
def _block(kernels, derive_jit, gain_keys, params, constants, name, inputs,  # noqa: PLR0913
           outputs, discretization, horizon):
    """A law's block: ``kernels`` the continuous (explicit) output and the
    implicit one, which its ``discrete(Ts)`` gives when sampled."""
    specs = {**NOMINAL_SPECS, **{k: SMC_SPECS[k] for k in gain_keys}}
    values = {**NOMINAL_PARAMS, **{k: SMC_GAINS[k] for k in gain_keys}}
    values.update(check_params(params or {}, specs, where=name))
    keys = tuple(NOMINAL_PARAMS) + gain_keys
    kernel = Kernel(output=kernels[0], param_names=keys,
                    derive_jit=derive_jit, constants=constants)
    discrete = None
    if check_discretization(discretization) == "implicit":
        h = _check_horizon(horizon)

        def discrete(Ts):
            return Kernel(output=kernels[1], param_names=keys,
                          derive_jit=derive_jit,
                          constants={**constants, "H": h * Ts}), \
                LAW_RULE["implicit"].format(h=h)
    return BlockSystem(kernel, params=values, param_specs=specs,
                       inputs=inputs, outputs=outputs, name=name,
                       discrete=discrete)


def upper_smc(params: Mapping | None = None,
              name: str = "upper_smc", *, discretization: str = "explicit",
              horizon: float = 1.0) -> BlockSystem:
    """Upper (load) sliding-mode block, Eq. (12)-(16).

    Parameters
    ----------
    params : dict, optional
        Overrides of the nominal model (``*_n`` keys) and of ``k_l``,
        ``lambda_l``, ``twist_max``.
    name : str, optional
        System name.
    discretization : {'explicit', 'implicit'}, optional
        How the block is evaluated when sampled: the law at the samples
        (the default) or :func:`upper_law_implicit`.
    horizon : float, optional
        The implicit step's horizon ``H`` in samples (>= 1; see
        :func:`implicit_horizon`).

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
    return _block((_upper_output, _upper_implicit_output), _upper_arguments,
                  ("k_l", "lambda_l", "twist_max"),
                  params, {}, name,
                  ["theta_ref", "theta_ref_dot", "theta_ref_ddot", "theta_l",
                   "omega_l", "delta_l_hat"],
                  ["u_l", "s_l", "e_l", "e_l_dot"], discretization, horizon)


def lower_smc(params: Mapping | None = None, smoothing: str = "atan",
              name: str = "lower_smc", *, discretization: str = "explicit",
              horizon: float = 1.0) -> BlockSystem:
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
    discretization : {'explicit', 'implicit'}, optional
        How the block is evaluated when sampled: the law at the samples
        (the default) or :func:`lower_law_implicit`, the set-valued sign
        discretised implicitly (``smoothing`` is then not used: the
        implicit sign needs no smoothing).
    horizon : float, optional
        The implicit step's horizon ``H`` in samples (>= 1; see
        :func:`implicit_horizon`).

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
    return _block((_lower_output, _lower_implicit_output), _lower_arguments,
                  ("lambda_m", "q_m", "k_m0", "k_m1", "k_m3", "T_max"), params,
                  {"kind": SMOOTHING[smoothing]}, name,
                  ["theta_l", "theta_m", "omega_m", "u_l", "u_l_dot_hat",
                   "u_l_ddot_hat"],
                  ["T_m", "s_m", "e_m"], discretization, horizon)
