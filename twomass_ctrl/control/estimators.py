"""Sliding-mode perturbation estimator (SMPE) and differentiators (SMD).

Both are first-order sliding-mode observers with a smooth injection
``eta = k atan(gamma s)`` whose equivalent value is recovered by a first-order
low-pass filter of time constant ``tau`` (Eq. 29-31).

Sampled (:func:`twomass_ctrl.core.sampled.sampled`), both step the injection by explicit
Euler, which for the SMD is Levant's discrete differentiator (Levant 2003),
and the filter exactly for a held injection
(:func:`~twomass_ctrl.core.sampled.lowpass_step`): the tuned preset's filter
constants (tau ~ 5e-5 s) are shorter than the sample periods of interest,
where an Euler step of the filter would diverge beyond Ts = 2 tau.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from numba import carray

from ..core.blocks import BlockSystem, Kernel, check_params, jit, positive, stack_empty
from ..core.sampled import lowpass_step
from ..model.plant import NOMINAL_PARAMS, NOMINAL_SPECS, model_coefficients
from ..paper import TABLE3
from .smc import DISCRETIZATIONS, check_discretization, implicit_switching

__all__ = ["ESTIMATOR_GAINS", "ESTIMATOR_SPECS", "injection", "smpe_rates",
           "smd_rates", "smpe", "smd", "implicit_injection",
           "smpe_implicit_step", "smd_implicit_step"]

#: Table 3 of the paper; Remark 4: ``tau_3 = tau_2``, ``gamma_3 = gamma_2``.
ESTIMATOR_GAINS = {k: TABLE3[k] for k in (
    "k_o1", "gamma_1", "tau_1", "k_o2", "gamma_2", "tau_2", "k_o3", "gamma_3",
    "tau_3")}


def _specs(i):
    return {f"k_o{i}": positive("", f"observer {i} injection gain k_o{i}"),
            f"gamma_{i}": positive("", f"observer {i} sharpness gamma_{i}"),
            f"tau_{i}": positive("s", f"observer {i} filter time constant "
                                 f"tau_{i}")}


ESTIMATOR_SPECS = {**_specs(1), **_specs(2), **_specs(3)}


@jit
def injection(s, k, gamma):
    """Smooth sliding-mode injection ``k atan(gamma s)`` of Eq. (29)-(31)."""
    return k * math.atan(gamma * s)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def smpe_rates(omega_l_hat, v1, theta_l, omega_l, theta_m, a1n, a2n, b1n,  # noqa: PLR0913
               k_o1, gamma_1, tau_1):
    """SMPE, Eq. (29): rates of ``(omega_l_hat, v1)``; ``delta_l_hat = v1``.

    Driven by the measured motor angle ``theta_m``, not by u_l (the
    reading notes, ``docs/paper-notes.md``).
    """
    eta1 = injection(omega_l - omega_l_hat, k_o1, gamma_1)
    return (a1n * theta_l + a2n * omega_l + b1n * theta_m + eta1,
            (-v1 + eta1) / tau_1)


@jit
def smd_rates(eta, v, u, k_o, gamma, tau):
    """SMD, Eq. (30) (and Eq. 31): rates of ``(eta, v)``; ``v ~ u'``."""
    w = injection(u - eta, k_o, gamma)
    return w, (-v + w) / tau


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _smpe_update(t, x, u, dx, a1n, a2n, b1n, k_o, gamma, tau):  # noqa: PLR0913
    dx[0], dx[1] = smpe_rates(x[0], x[1], u[0], u[1], u[2], a1n, a2n, b1n,
                              k_o, gamma, tau)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _smpe_output(t, x, u, y, a1n, a2n, b1n, k_o, gamma, tau):  # noqa: PLR0913
    y[0] = x[1]


@jit
def _smd_update(t, x, u, dx, k_o, gamma, tau):
    dx[0], dx[1] = smd_rates(x[0], x[1], u[0], k_o, gamma, tau)


@jit
def _smd_output(t, x, u, y, k_o, gamma, tau):
    y[0] = x[1]


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _smpe_step(t, x, u, xn, a1n, a2n, b1n, k_o, gamma, tau, Ts):  # noqa: PLR0913
    r = carray(stack_empty(2), (2,))
    _smpe_update(t, x, u, r, a1n, a2n, b1n, k_o, gamma, tau)
    xn[0] = x[0] + Ts * r[0]                   # Euler: the observer
    xn[1] = lowpass_step(x[1], r[1], tau, Ts)  # exact: the filter


@jit
def implicit_injection(s, k_o, H):
    """The injection ``k_o atan(gamma s)`` of Eq. (29)-(31) as the
    set-valued sign it approximates, ``K Sgn(s)`` with its bound
    ``K = k_o pi/2``, taken implicitly over ``H``: the injection that
    brings the observer error ``s`` to zero within the step if the bound
    allows, ``clip(s/H, -K, K)`` (:func:`twomass_ctrl.control.smc.implicit_switching`
    with the sign of an injection); ``gamma`` has no part in it."""
    return -implicit_switching(s, k_o * 0.5 * math.pi, H)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def smpe_implicit_step(omega_l_hat, v1, theta_l, omega_l, theta_m, a1n, a2n,  # noqa: PLR0913
                       b1n, k_o1, tau_1, Ts):
    """One implicit step of Eq. (29): ``(omega_l_hat+, v1+, eta1)``.

    ``omega_l_hat+ = omega_l_hat + Ts (f + eta1)`` with ``f`` Eq. (29)'s
    model part and ``eta1`` the implicit injection that makes
    ``omega_l_hat+`` equal the reading ``omega_l`` (within the bound);
    ``v1`` filters ``eta1`` exactly for a held input."""
    f = a1n * theta_l + a2n * omega_l + b1n * theta_m
    eta1 = implicit_injection(omega_l - omega_l_hat - Ts * f, k_o1, Ts)
    return (omega_l_hat + Ts * (f + eta1),
            lowpass_step(v1, (eta1 - v1) / tau_1, tau_1, Ts), eta1)


@jit
def smd_implicit_step(eta, v, u, k_o, tau, Ts):
    """One implicit step of Eq. (30)/(31): ``(eta+, v+, w)``.

    ``w = clip((u - eta)/Ts, -K, K)`` (:func:`implicit_injection`), so
    ``eta+ = eta + Ts w`` equals the reading ``u`` once the bound allows:
    on a ramp input ``w`` is then its exact slope from the next step on
    (the implicit first-order differentiator's finite-time exactness);
    ``v`` filters ``w`` exactly for a held input."""
    w = implicit_injection(u - eta, k_o, Ts)
    return eta + Ts * w, lowpass_step(v, (w - v) / tau, tau, Ts), w


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _smpe_implicit_step(t, x, u, xn, a1n, a2n, b1n, k_o, gamma, tau, Ts):  # noqa: PLR0913
    xn[0], xn[1], _ = smpe_implicit_step(x[0], x[1], u[0], u[1], u[2], a1n,
                                         a2n, b1n, k_o, tau, Ts)


@jit
def _smd_implicit_step(t, x, u, xn, k_o, gamma, tau, Ts):
    xn[0], xn[1], _ = smd_implicit_step(x[0], x[1], u[0], k_o, tau, Ts)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _smpe_sampled_output(t, x, u, y, a1n, a2n, b1n, k_o, gamma, tau, Ts):  # noqa: PLR0913
    y[0] = x[1]


@jit
def _smd_step(t, x, u, xn, k_o, gamma, tau, Ts):
    r = carray(stack_empty(2), (2,))
    _smd_update(t, x, u, r, k_o, gamma, tau)
    xn[0] = x[0] + Ts * r[0]                   # Levant's discrete SMD
    xn[1] = lowpass_step(x[1], r[1], tau, Ts)  # exact: the filter


@jit
def _smd_sampled_output(t, x, u, y, k_o, gamma, tau, Ts):
    y[0] = x[1]


#: How :func:`twomass_ctrl.core.sampled.sampled` discretises the SMPE and the
#: SMDs, per ``discretization``.
OBSERVER_RULE = {
    "explicit": ("explicit Euler of the sliding-mode injection (for the SMD "
                 "Levant's discrete differentiator), exact zero-order-hold "
                 "step of the equivalent-injection filter"),
    "implicit": ("implicit (backward-Euler) sliding-mode injection, the "
                 "projection onto its bound k_o pi/2; exact zero-order-hold "
                 "step of the equivalent-injection filter"),
}

def _discrete(output, steps, param_names, derive_jit, discretization):
    """``discrete(Ts)`` of an observer block: its step-map kernel
    (``steps``: the explicit and the implicit step)."""
    step = steps[DISCRETIZATIONS.index(discretization)]

    def discrete(Ts):
        return Kernel(output=output, update=step, param_names=param_names,
                      derive_jit=derive_jit, constants={"Ts": Ts},
                      feedthrough=False), OBSERVER_RULE[discretization]
    return discrete


@jit
def _smpe_arguments(K_s_n, J_m_n, J_l_n, B_m_n, B_l_n, k_o1, gamma_1, tau_1):
    """The SMPE's arguments: Eq. (5)'s nominal coefficients and its gains
    (once per run, and in the exported C)."""
    a1n, a2n, b1n, _, _, _, _ = model_coefficients(K_s_n, J_m_n, J_l_n,
                                                   B_m_n, B_l_n)
    return a1n, a2n, b1n, k_o1, gamma_1, tau_1


@jit
def _smd_arguments(k_o, gamma, tau):
    """An SMD's arguments: its three gains (``k_o<i>`` ... by position)."""
    return k_o, gamma, tau


def smpe(params: Mapping | None = None, name: str = "smpe", *,
         discretization: str = "explicit") -> BlockSystem:
    """Sliding-mode perturbation estimator of Eq. (29).

    Parameters
    ----------
    params : dict, optional
        Overrides of the nominal model (``*_n`` keys) and of ``k_o1``,
        ``gamma_1``, ``tau_1``.
    name : str, optional
        System name.
    discretization : {'explicit', 'implicit'}, optional
        How the block steps when sampled (:func:`twomass_ctrl.core.sampled.sampled`):
        explicit Euler of the injection (the default, the paper's law
        sampled), or :func:`smpe_implicit_step`. The continuous block is
        the same.

    Returns
    -------
    BlockSystem
        Inputs ``theta_l``, ``omega_l``, ``theta_m``; states
        ``omega_l_hat``, ``delta_l_hat``; output ``delta_l_hat``
        (rad/s^2), the estimate of ``delta_l`` of Eq. (7).

    Notes
    -----
    ::

        s_o1 = x2 - x2_hat,  eta1 = k_o1 atan(gamma_1 s_o1)
        x2_hat' = a1n x1 + a2n x2 + b1n x3 + eta1
        v1' = (-v1 + eta1) / tau_1,  delta_l_hat = v1           (29)

    On the sliding surface ``s_o1 = 0`` the equivalent injection equals
    ``delta_l``; the filter extracts it with a lag of about ``tau_1``.
    """
    keys = tuple(NOMINAL_PARAMS) + ("k_o1", "gamma_1", "tau_1")
    specs = {**NOMINAL_SPECS, **_specs(1)}
    values = {**NOMINAL_PARAMS,
              **{k: ESTIMATOR_GAINS[k] for k in _specs(1)}}
    values.update(check_params(params or {}, specs, where=name))
    kernel = Kernel(output=_smpe_output, update=_smpe_update,
                    param_names=keys, derive_jit=_smpe_arguments,
                    feedthrough=False)
    return BlockSystem(kernel, params=values, param_specs=specs,
                       inputs=["theta_l", "omega_l", "theta_m"],
                       outputs=["delta_l_hat"],
                       states=["omega_l_hat", "delta_l_hat"], name=name,
                       discrete=_discrete(
                           _smpe_sampled_output,
                           (_smpe_step, _smpe_implicit_step), keys,
                           _smpe_arguments,
                           check_discretization(discretization)))


def smd(index: int = 2, input: str = "u_l", output: str = "u_l_dot_hat",
        params: Mapping | None = None, name: str | None = None, *,
        discretization: str = "explicit") -> BlockSystem:
    """First-order sliding-mode differentiator of Eq. (30)/(31).

    Parameters
    ----------
    index : {2, 3}, optional
        The paper's observer number; selects the parameter keys ``k_o<i>``,
        ``gamma_<i>``, ``tau_<i>`` so that two SMDs in one loop never share
        a key. 2 is the first SMD (Eq. 30), 3 the second (Eq. 31).
    input, output : str, optional
        Names of the signal to differentiate and of its derivative estimate.
    params : dict, optional
        Overrides of the three gains.
    name : str, optional
        System name, ``'smd<index>'`` by default.
    discretization : {'explicit', 'implicit'}, optional
        How the block steps when sampled: explicit Euler (Levant's
        discrete differentiator, the default) or :func:`smd_implicit_step`.

    Returns
    -------
    BlockSystem
        One input, states ``eta``, ``v``, one output ``v``.

    Notes
    -----
    ::

        s_o = u - eta,  eta' = k_o atan(gamma s_o)
        v'  = (-v + k_o atan(gamma s_o)) / tau                  (30)

    ``eta`` tracks ``u`` and the filtered injection ``v`` estimates ``u'``
    as long as ``|u'| < k_o pi/2``.
    """
    if index not in (2, 3):
        raise ValueError(f"index={index!r}: the paper's SMDs are numbered 2 "
                         "(first derivative) and 3 (second derivative)")
    specs = _specs(index)
    values = {k: ESTIMATOR_GAINS[k] for k in specs}
    name = name or f"smd{index}"
    values.update(check_params(params or {}, specs, where=name))
    kernel = Kernel(output=_smd_output, update=_smd_update,
                    param_names=tuple(specs), derive_jit=_smd_arguments,
                    feedthrough=False)
    return BlockSystem(kernel, params=values, param_specs=specs,
                       inputs=[input], outputs=[output], states=["eta", "v"],
                       name=name, discrete=_discrete(
                           _smd_sampled_output,
                           (_smd_step, _smd_implicit_step), tuple(specs),
                           _smd_arguments,
                           check_discretization(discretization)))
