"""Full-state linear control with a load-side disturbance observer.

The strongest linear design to put beside the SMC on *equal terms*: it
reads what the SMC reads (``theta_l``, ``omega_l``, ``theta_m``,
``omega_m``), uses the same nominal model and the same flatness feedforward
as the baselines (:func:`twomass_ctrl.baselines.feedforward_block`), and,
like the SMC's perturbation estimator (SMPE), estimates the load-side
perturbation and compensates it.

Law (:func:`statefb_law`), on the deviations from the flatness trajectory::

    T_L_hat = g/(s + g) (K_s_n (theta_m - theta_l) - B_l_n omega_l
                         - J_l_n s omega_l)                (load observer)
    e = [theta_l - theta_ref, omega_l - theta_ref',
         theta_m - theta_m_ff - T_L_hat/K_s_n, omega_m - omega_m_ff]
    T_m = sat(T_m_ff + T_L_hat - K e + I),   I' = -K_I e_l + (T_m - u)/T_t

The observer is the load-side twin of the RRC's torque observer, realised
properly as ``z' = -g z + g (K_s_n (theta_m - theta_l) - B_l_n omega_l + g
J_l_n omega_l)``, ``T_L_hat = z - g J_l_n omega_l``: on the nominal plant it
reports ``g/(s + g) T_L`` whatever the control does, so its pole ``-g``
joins the state feedback's unchanged (separation). The compensation is the
flatness answer to a constant load torque ``d``: the shaft must carry ``d``
more, so the motor angle shifts by ``d/K_s_n`` and the motor torque by
``d``. The integral of ``e_l`` removes what model error leaves.

Design rule (:func:`design_statefb`): LQR on the nominal model (Table 2)
augmented with the integral of ``e_l``, states ``[int e_l, theta_l,
omega_l, theta_m, omega_m]``, weights ``Q = diag(q_I, q_theta, q_omega_l,
q_theta_m, q_omega_m)`` and ``R = 1 (N m)^-2``. The weights and ``g`` of
the shipped design come from the same search, with the same budget and on
the same held-out objective, as the tuned SMC
(:mod:`twomass_ctrl.design`); anti-windup by back-calculation with ``T_t``
the integral time ``K_theta / K_I``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import control as ct
import numpy as np
from numba import carray

from ._blocks import (
    BlockSystem,
    Kernel,
    ParamSpec,
    check_params,
    jit,
    nonnegative,
    positive,
    stack_empty,
)
from .baselines import BASELINE_OUTPUTS, _baseline_loop, feedforward_block
from .drive import DriveSpec, resolve_drive
from .paper import k_s_grid
from .plant import NOMINAL_PARAMS, NOMINAL_SPECS, linear_plant
from .sampling import lowpass_step

__all__ = ["STATEFB_SPECS", "StateFBDesign", "design_statefb",
           "statefb_law", "statefb_block", "statefb_controller_ss",
           "statefb_blocks", "statefb_loop", "STATEFB_WEIGHTS",
           "STATEFB_INPUTS", "statefb_design", "augmented_model",
           "load_torque_estimate"]

#: LQR weights and observer bandwidth of the shipped ``statefb`` design:
#: the held-out design search of :mod:`twomass_ctrl.design` with the same
#: budget as the tuned SMC (``twomass-ctrl design --family statefb``).
STATEFB_WEIGHTS = {"q_I": 516363.0683352306,
                   "q_theta": 1325659.2647287557,
                   "q_omega_l": 814.6611173626726,
                   "q_theta_m": 68.62087285912925,
                   "q_omega_m": 2.580791719368493,
                   "g": 234.91531927816547}

#: Params of :func:`statefb_block`: the gains, the observer, the limit
#: and the nominal model it reads, with ranges and units.
STATEFB_SPECS = {
    "K_I_sfb": nonnegative("N m/(rad s)", "state feedback integral gain "
                           "K_I_sfb"),
    "K_thl_sfb": nonnegative("N m/rad", "state feedback theta_l gain"),
    "K_oml_sfb": ParamSpec(-math.inf, math.inf, True, True, "N m s/rad",
                           "state feedback omega_l gain"),
    "K_thm_sfb": ParamSpec(-math.inf, math.inf, True, True, "N m/rad",
                           "state feedback theta_m gain"),
    "K_omm_sfb": ParamSpec(-math.inf, math.inf, True, True, "N m s/rad",
                           "state feedback omega_m gain"),
    "g_sfb": positive("rad/s", "load observer bandwidth g_sfb"),
    "Tt_sfb": positive("s", "anti-windup tracking time Tt_sfb"),
    "T_max": ParamSpec(0.0, math.inf, True, False, "N m",
                       "motor torque limit T_max (inf: none)"),
    **{k: NOMINAL_SPECS[k] for k in ("K_s_n", "J_l_n", "B_l_n")},
}

#: Inputs of :func:`statefb_block` (the four plant states, the reference
#: and the flatness feedforward).
STATEFB_INPUTS = ["theta_l", "omega_l", "theta_m", "omega_m", "theta_ref",
                  "theta_ref_dot", "theta_m_ff", "omega_m_ff", "T_m_ff"]


@jit
def load_torque_estimate(z, omega_l, g, J_l):
    """The load observer's output, ``T_L_hat = z - g J_l_n omega_l``."""
    return z - g * J_l * omega_l


@jit
def statefb_law(theta_l, omega_l, theta_m, omega_m, theta_ref,
                theta_ref_dot, theta_m_ff, omega_m_ff, T_m_ff, integral,
                T_L_hat, K_thl, K_oml, K_thm, K_omm, K_s, T_max):
    """State feedback torque about the flatness trajectory, with the load
    observer's compensation (module notes). Returns ``(T_m, u)``: the
    saturated and the raw torque."""
    u = (T_m_ff + T_L_hat + integral
         - K_thl * (theta_l - theta_ref) - K_oml * (omega_l - theta_ref_dot)
         - K_thm * (theta_m - theta_m_ff - T_L_hat / K_s)
         - K_omm * (omega_m - omega_m_ff))
    return min(T_max, max(-T_max, u)), u


@jit
def _sfb_output(t, x, u, y, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt, T_max,
                K_s, J_l, B_l):
    T_L_hat = load_torque_estimate(x[1], u[1], g, J_l)
    y[0], _ = statefb_law(u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7],
                          u[8], x[0], T_L_hat, K_thl, K_oml, K_thm, K_omm,
                          K_s, T_max)
    y[1] = T_L_hat


@jit
def _sfb_update(t, x, u, dx, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt, T_max,
                K_s, J_l, B_l):
    T_L_hat = load_torque_estimate(x[1], u[1], g, J_l)
    T_m, raw = statefb_law(u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7],
                           u[8], x[0], T_L_hat, K_thl, K_oml, K_thm, K_omm,
                           K_s, T_max)
    dx[0] = -K_I * (u[0] - u[4]) + (T_m - raw) / Tt     # back-calculation
    dx[1] = -g * x[1] + g * (K_s * (u[2] - u[0]) - B_l * u[1]
                             + g * J_l * u[1])        # load observer


@jit
def _sfb_step(t, x, u, xn, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt, T_max,
              K_s, J_l, B_l, Ts):
    r = carray(stack_empty(2), (2,))
    _sfb_update(t, x, u, r, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt, T_max,
                K_s, J_l, B_l)
    xn[0] = x[0] + Ts * r[0]                      # Euler: the integral
    xn[1] = lowpass_step(x[1], r[1], 1.0 / g, Ts)  # exact: the observer


@jit
def _sfb_sampled_output(t, x, u, y, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt,
                        T_max, K_s, J_l, B_l, Ts):
    _sfb_output(t, x, u, y, K_I, K_thl, K_oml, K_thm, K_omm, g, Tt, T_max,
                K_s, J_l, B_l)


@jit
def _sfb_arguments(K_I_sfb, K_thl_sfb, K_oml_sfb, K_thm_sfb, K_omm_sfb,
                   g_sfb, Tt_sfb, T_max, K_s_n, J_l_n, B_l_n):
    """The state feedback law's arguments: its params, by position."""
    return (K_I_sfb, K_thl_sfb, K_oml_sfb, K_thm_sfb, K_omm_sfb, g_sfb,
            Tt_sfb, T_max, K_s_n, J_l_n, B_l_n)


def _sfb_discrete(Ts):
    """The sampled law: forward-Euler integral (with back-calculation),
    the load observer stepped exactly (stable for any Ts)."""
    return Kernel(output=_sfb_sampled_output, update=_sfb_step,
                  param_names=tuple(STATEFB_SPECS),
                  derive_jit=_sfb_arguments, constants={"Ts": Ts},
                  feedthrough=True), (
        "forward-Euler integral with back-calculation, exact "
        "zero-order-hold step of the load observer")


def statefb_block(params, name="statefb"):
    """The state feedback controller with its load observer.

    Parameters
    ----------
    params : dict
        Every key of :data:`STATEFB_SPECS` (gains, ``g_sfb``, ``Tt_sfb``,
        ``T_max`` and the nominal ``K_s_n``, ``J_l_n``, ``B_l_n``).
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Inputs :data:`STATEFB_INPUTS`; states ``I`` (integral torque),
        ``z`` (load observer); outputs ``T_m``, ``T_L_hat``.
    """
    values = check_params(params, STATEFB_SPECS, where=name)
    kernel = Kernel(output=_sfb_output, update=_sfb_update,
                    param_names=tuple(STATEFB_SPECS),
                    derive_jit=_sfb_arguments, feedthrough=True)
    return BlockSystem(kernel, params=values, param_specs=STATEFB_SPECS,
                       inputs=STATEFB_INPUTS, outputs=["T_m", "T_L_hat"],
                       states=["I", "z"], name=name, discrete=_sfb_discrete)


# --------------------------------------------------------------- design
@dataclass(frozen=True)
class StateFBDesign:
    """Result of :func:`design_statefb`: weights, gains and poles.

    ``K`` is the LQR gain on ``[int e_l, theta_l, omega_l, theta_m,
    omega_m]``; ``poles`` the state feedback's closed-loop poles on the
    nominal model (the loop adds the observer's ``-g``); ``worst_degree``
    the smallest stability degree of the whole linear loop (observer and
    integral included) over ``K_s_grid``.
    """

    weights: dict
    g: float
    K: np.ndarray
    Tt: float
    poles: np.ndarray = field(repr=False)
    worst_degree: float = 0.0

    def params(self, T_max=math.inf, nominal=None):
        """python-control parameters of :func:`statefb_block`."""
        nom = _nominal(nominal)
        K_I, K_thl, K_oml, K_thm, K_omm = (float(v) for v in self.K)
        return {"K_I_sfb": K_I, "K_thl_sfb": K_thl, "K_oml_sfb": K_oml,
                "K_thm_sfb": K_thm, "K_omm_sfb": K_omm, "g_sfb": self.g,
                "Tt_sfb": self.Tt, "T_max": T_max,
                **{k: nom[k] for k in ("K_s_n", "J_l_n", "B_l_n")}}


def _nominal(nominal):
    nom = dict(NOMINAL_PARAMS)
    nom.update(check_params(nominal or {}, NOMINAL_SPECS, where="nominal"))
    return nom


def _plant_params(nom):
    return {k[:-2]: v for k, v in nom.items()}


def augmented_model(nominal=None):
    """``(A, B)`` of the nominal plant with the integral of ``theta_l``
    prepended (the LQR's design model; ``T_m`` the only input)."""
    P = linear_plant(_plant_params(_nominal(nominal)))
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1:, 1:] = P.A
    B = np.zeros((5, 1))
    B[1:, 0] = P.B[:, 0]
    return A, B


def design_statefb(q_I, q_theta, q_omega_l, q_theta_m, q_omega_m, g,
                   nominal=None, K_s_grid=k_s_grid(5)) -> StateFBDesign:
    """The LQR design rule (module notes).

    Parameters
    ----------
    q_I, q_theta, q_omega_l, q_theta_m, q_omega_m : float
        Diagonal of ``Q`` (>= 0; ``q_I`` and ``q_theta`` > 0) on
        ``[int e_l, theta_l, omega_l, theta_m, omega_m]``; ``R = 1``.
    g : float
        Load observer bandwidth (rad/s, > 0).
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    K_s_grid : sequence of float, optional
        Stiffnesses for the reported worst stability degree.

    Returns
    -------
    StateFBDesign
    """
    q = {"q_I": q_I, "q_theta": q_theta, "q_omega_l": q_omega_l,
         "q_theta_m": q_theta_m, "q_omega_m": q_omega_m}
    for k, v in q.items():
        strict = k in ("q_I", "q_theta")
        if not (isinstance(v, (int, float)) and math.isfinite(v)
                and (v > 0 if strict else v >= 0)):
            raise ValueError(f"LQR weight {k} = {v!r} must be a finite "
                             f"number {'>' if strict else '>='} 0")
    if not (isinstance(g, (int, float)) and math.isfinite(g) and g > 0):
        raise ValueError(f"observer bandwidth g = {g!r} must be a finite "
                         "number > 0 rad/s")
    A, B = augmented_model(nominal)
    K, _, poles = ct.lqr(A, B, np.diag(list(q.values())), np.eye(1))
    K = np.asarray(K).ravel()
    design = StateFBDesign(dict(q), float(g), K, float(K[1] / K[0]),
                           np.asarray(poles))
    worst = min((-np.max(np.linalg.eigvals(_closed_A(design, k, nominal)).real)
                 for k in K_s_grid), default=math.nan)
    return StateFBDesign(dict(q), float(g), K, design.Tt,
                         np.asarray(poles), float(worst))


def statefb_controller_ss(design, nominal=None):
    """The controller's design model: :func:`statefb_block` below the
    torque limit, reference and feedforward zero. From ``(theta_l,
    omega_l, theta_m, omega_m)`` to ``T_m``, states ``(I, z)``; the tests
    check it against ``control.linearize`` of the block."""
    nom = _nominal(nominal)
    K_s, J_l, B_l = nom["K_s_n"], nom["J_l_n"], nom["B_l_n"]
    K_I, K_thl, K_oml, K_thm, K_omm = design.K
    g = design.g
    c = 1.0 + K_thm / K_s             # gain of T_L_hat in T_m
    A = [[0.0, 0.0], [0.0, -g]]
    B = [[-K_I, 0.0, 0.0, 0.0],
         [-g * K_s, g * (g * J_l - B_l), g * K_s, 0.0]]
    C = [[1.0, c]]
    D = [[-K_thl, -K_oml - c * g * J_l, -K_thm, -K_omm]]
    return ct.ss(A, B, C, D, inputs=["theta_l", "omega_l", "theta_m",
                                     "omega_m"],
                 outputs=["T_m"], states=["I", "z"])


def _closed_A(design, K_s, nominal=None):
    nom = _nominal(nominal)
    P = linear_plant({**_plant_params(nom), "K_s": K_s})[0:4, 0]
    return ct.feedback(P, statefb_controller_ss(design, nominal),
                       sign=1).A


def statefb_design(nominal=None):
    """The shipped design: :func:`design_statefb` with
    :data:`STATEFB_WEIGHTS`."""
    return design_statefb(**STATEFB_WEIGHTS, nominal=nominal)


def statefb_blocks(design, *, nominal=None, T_max=math.inf):
    """The state feedback loop's blocks, all but the plant."""
    return [feedforward_block(nominal, True),
            ct.summing_junction(["theta_l", "-theta_ref"], "e_l",
                                name="err_l"),
            statefb_block(design.params(T_max, nominal))]


def statefb_loop(design: StateFBDesign | None = None, *,
                 T_max: float = math.inf, nominal: Mapping | None = None,
                 plant_block=None, Ts: float | None = None, delay: int = 0,
                 drive: DriveSpec | None = None, name: str = "statefb_loop"
                 ) -> ct.InterconnectedSystem:
    """Full-state feedback with load observer around the two-mass plant.

    Parameters
    ----------
    design : StateFBDesign, optional
        Default :func:`statefb_design` (the shipped weights).
    T_max : float, optional
        Motor torque limit in N m (default none); activates anti-windup.
    nominal : dict, optional
        Nominal model (``*_n`` keys) of design, observer and feedforward.
    plant_block : IO system, optional
        Replacement plant (same signal names).
    Ts, delay, drive : optional
        The implementation, as for :func:`twomass_ctrl.loops.smc_loop`.
    name : str, optional
        System name.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`twomass_ctrl.baselines.BASELINE_OUTPUTS` and ``T_L_hat``.
    """
    d = design if design is not None else statefb_design(nominal)
    return _baseline_loop(plant_block, statefb_blocks(
        d, nominal=nominal, T_max=T_max), BASELINE_OUTPUTS + ["T_L_hat"],
        name, resolve_drive(Ts, delay, drive))
