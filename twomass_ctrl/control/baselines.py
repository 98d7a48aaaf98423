"""Linear baselines: PID position control and resonance-ratio control (RRC).

Both are designed on the *nominal* linear plant (Table 2, K_s = 30) by the
rules stated below, built from python-control blocks (``ss``, summing
junctions; an ``nlsys`` only for the PID's torque saturation) around the same
plant block as the SMC, and driven by the same reference and load torque.

Two-degree-of-freedom structure (on by default). The plant is flat in
``theta_l`` (:func:`~twomass_ctrl.model.plant.flatness_matrix`): from
``theta_ref`` and its first four derivatives follow the nominal
``theta_m``, ``omega_m``, ``T_sp`` and ``T_m``. Each baseline feeds those
forward and its feedback acts only on the deviations from them, so on the
nominal plant without load torque the feedback has nothing to do. With
``feedforward=False`` only the rigid-body references remain (``theta_m_ff =
theta_ref``, ``omega_m_ff = theta_ref'``, no torque feedforward): the
classical one-degree-of-freedom loops, for study.

PID (``pid_loop``)
    ``T_m = sat(T_ff - Kp e_l - Ki int(e_l) - Kd s/(T_f s + 1) e_m)`` with
    ``e_l = theta_l - theta_ref`` and ``e_m = theta_m - theta_m_ff``. The
    derivative acts on the *motor* angle: a derivative of the load angle
    cannot damp the shaft resonance (non-collocated; maximising the decay
    rate of P/I/D on ``theta_l`` alone gives 0.047 1/s, the plant's own
    damping), while the collocated motor-side derivative is the damping a
    drive engineer adds. Tuning rule: ``T_f = 1/(10 omega_r)`` (a decade
    above the resonance), and ``Kp, Ki, Kd`` maximise the worst-case
    *stability degree* (distance of the right-most closed-loop pole from the
    imaginary axis) over K_s in {21, 25.5, 30, 34.5, 39} on the linear plant
    (:func:`tune_pid`). Anti-windup by back-calculation with tracking time
    ``T_t = sqrt(T_i T_d)`` when a torque limit ``T_max`` is finite.

RRC (``rrc_loop``), after Hori, Iseki and Sugiura (IEEE TIE 46(2), 1999)
    A disturbance observer estimates the shaft torque,
    ``T_sp_hat = g/(s + g) (T_m - J_m s omega_m)``, realised properly as
    ``z' = -g z + g (T_m + g J_m omega_m)``, ``T_sp_hat = z - g J_m
    omega_m``. The torque ``T_m = T_ref + (1 - K) T_sp_hat`` makes the motor
    act as an inertia ``J_m/K``; the resonance ratio ``H`` sets
    ``K = (H^2 - 1)/R``, ``R = J_l/J_m``. An I-P speed loop on the motor,
    ``T_ref = K_I int(omega_ref - omega_m) - K_P (omega_m - omega_m_ff) +
    T_ref_ff``, is tuned by the identical-radius placement, which at
    ``H = sqrt 5`` gives a four-fold pole at ``-omega_a``:
    ``K_I = J_m omega_a^2``, ``K_P = 4 J_m omega_a``. The outer loop is
    ``omega_ref = omega_m_ff + K_pos (theta_ref - theta_l)`` (velocity
    feedforward), with ``K_pos`` maximising the same worst-case stability
    degree as the PID (:func:`tune_rrc`). The feedforward torque is
    ``T_ref_ff = T_m_ff - (1 - K) T_sp_hat_ff``, with ``T_sp_hat_ff =
    g/(s + g) (T_sp_ff + B_m omega_m_ff)`` what the observer reports on the
    nominal trajectory, so the torque feedback returns exactly ``T_m_ff``
    there (the observer lags ``T_sp`` and lumps in ``B_m omega_m``; feeding
    ``T_sp_ff`` itself leaves a 1e-2 rad error). Both filters start at zero,
    as the observer does at rest. Observer bandwidth ``g``
    defaults to ``10 omega_r``; a slow observer (``g`` near ``omega_a``)
    destroys the placement (see :func:`rrc_speed_poles`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.optimize
from numba import carray

from ..core.blocks import (
    BlockSystem,
    Kernel,
    ParamSpec,
    check_params,
    jit,
    nonnegative,
    output_specs,
    positive,
    stack_empty,
)
from ..core.engine.discrete import mark_sampled
from ..core.sampled import lowpass_step
from ..model.drive import DriveSpec, implement, resolve_drive, torque_limit
from ..model.frequency import MODULUS_MARGIN, loop_measures
from ..model.plant import (
    NOMINAL_PARAMS,
    NOMINAL_SPECS,
    STATES,
    flatness_matrix,
    linear_plant,
    plant,
    resonance_frequencies,
)
from ..model.signals import REFERENCE_OUTPUTS
from ..paper import k_s_grid

__all__ = ["BASELINE_OUTPUTS", "ROBUST_K_S", "PIDDesign", "RRCDesign",
           "tune_pid", "tune_rrc", "feedforward_block", "pid_law",
           "pid_block", "pid_controller_ss", "pid_blocks", "rrc_blocks",
           "pid_loop", "rrc_loop", "rrc_speed_poles", "stability_degree",
           "rrc_design", "PID_SEARCHED", "RRC_SEARCHED",
           "pid_searched_design", "rrc_searched_design", "pid_fast_design",
           "rrc_fast_design", "PID_BANDWIDTH", "RRC_BANDWIDTH",
           "BANDWIDTH_MIN_DEGREE", "BANDWIDTH_OMEGA", "pid_state_controller",
           "rrc_state_controller", "pid_design"]

#: K_s grid over which the tuning rules require stability (N m/rad).
ROBUST_K_S = k_s_grid(5)

#: Outputs of both baseline loops (names shared with the SMC loop).
BASELINE_OUTPUTS = ["theta_l", "omega_l", "theta_m", "omega_m", "T_sp",
                    "theta_ref", "T_L", "T_m", "e_l"]

FF_OUTPUTS = ["theta_m_ff", "omega_m_ff", "T_sp_ff", "T_m_ff"]


def _nominal(nominal):
    """Nominal model as plain plant keys (``K_s`` ...), checked."""
    nom = dict(NOMINAL_PARAMS)
    nom.update(check_params(nominal or {}, NOMINAL_SPECS, where="nominal"))
    return {k[:-2]: v for k, v in nom.items()}


def stability_degree(A):
    """Distance of the right-most eigenvalue of ``A`` from the imaginary axis
    (positive when stable)."""
    return -np.max(np.linalg.eigvals(np.asarray(A)).real)


def feedforward_block(nominal=None, enabled=True, name="feedforward"):
    """Static flatness feedforward: nominal motor signals from the reference.

    Parameters
    ----------
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    enabled : bool, optional
        False gives the rigid-body references only.
    name : str, optional
        System name.

    Returns
    -------
    control.StateSpace
        Inputs :data:`~twomass_ctrl.model.signals.REFERENCE_OUTPUTS`, outputs
        ``theta_m_ff``, ``omega_m_ff``, ``T_sp_ff``, ``T_m_ff``.
    """
    if enabled:
        n = _nominal(nominal)
        D = flatness_matrix(n["K_s"], n["J_m"], n["J_l"], n["B_m"], n["B_l"])
    else:
        D = np.zeros((4, 5))
        D[0, 0] = D[1, 1] = 1.0
    return ct.ss([], [], [], D, inputs=REFERENCE_OUTPUTS, outputs=FF_OUTPUTS,
                 name=name)


# ----------------------------------------------------------------- PID law
PID_SPECS = {
    "Kp_pid": nonnegative("N m/rad", "PID proportional gain Kp_pid"),
    "Ki_pid": nonnegative("N m/(rad s)", "PID integral gain Ki_pid"),
    "Kd_pid": nonnegative("N m s/rad", "PID derivative gain Kd_pid"),
    "Tf_pid": positive("s", "PID derivative filter time constant Tf_pid"),
    "Tt_pid": positive("s", "PID anti-windup tracking time Tt_pid"),
    "T_max": ParamSpec(0.0, math.inf, True, False, "N m",
                       "motor torque limit T_max (inf: none)"),
}


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def pid_law(e_l, e_m, T_ff, integral, x_f, Kp, Kd, Tf, T_max):  # noqa: PLR0913
    """PID torque: ``sat(T_ff - Kp e_l + I - Kd (e_m - x_f)/Tf)``.

    ``integral`` (``I``) is the integral torque and ``x_f`` the derivative filter state;
    returns ``(T_m, T_m_unsaturated)``.
    """
    u = T_ff - Kp * e_l + integral - Kd * (e_m - x_f) / Tf
    return min(T_max, max(-T_max, u)), u


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _pid_output(t, x, u, y, Kp, Ki, Kd, Tf, Tt, T_max):  # noqa: PLR0913
    y[0], _ = pid_law(u[0], u[1], u[2], x[0], x[1], Kp, Kd, Tf, T_max)


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _pid_update(t, x, u, dx, Kp, Ki, Kd, Tf, Tt, T_max):  # noqa: PLR0913
    T_m, raw = pid_law(u[0], u[1], u[2], x[0], x[1], Kp, Kd, Tf, T_max)
    dx[0] = -Ki * u[0] + (T_m - raw) / Tt         # back-calculation
    dx[1] = (u[1] - x[1]) / Tf                    # Kd s/(Tf s + 1) filter


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _pid_step(t, x, u, xn, Kp, Ki, Kd, Tf, Tt, T_max, Ts):  # noqa: PLR0913
    r = carray(stack_empty(2), (2,))
    _pid_update(t, x, u, r, Kp, Ki, Kd, Tf, Tt, T_max)
    xn[0] = x[0] + Ts * r[0]                  # Euler: the integral
    xn[1] = lowpass_step(x[1], r[1], Tf, Ts)  # exact: the D filter


# PLR0913: a numba kernel takes the block's arguments positionally (the
# engine's call convention)
@jit
def _pid_sampled_output(t, x, u, y, Kp, Ki, Kd, Tf, Tt, T_max, Ts):  # noqa: PLR0913
    _pid_output(t, x, u, y, Kp, Ki, Kd, Tf, Tt, T_max)


def _pid_discrete(Ts):
    """The sampled PID: forward-Euler integral (with back-calculation),
    the derivative filter stepped exactly, so D stays stable for any Ts."""
    return Kernel(output=_pid_sampled_output, update=_pid_step,
                  param_names=tuple(PID_SPECS), derive_jit=_pid_arguments,
                  constants={"Ts": Ts}, feedthrough=True), (
        "forward-Euler integral with back-calculation, exact "
        "zero-order-hold step of the derivative filter")


@jit
def _pid_arguments(Kp_pid, Ki_pid, Kd_pid, Tf_pid, Tt_pid, T_max):
    """The PID law's arguments: its params, by position."""
    return Kp_pid, Ki_pid, Kd_pid, Tf_pid, Tt_pid, T_max


def pid_block(params, name="pid"):
    """PID controller block with derivative filter and anti-windup.

    Parameters
    ----------
    params : dict
        ``Kp_pid``, ``Ki_pid``, ``Kd_pid``, ``Tf_pid``, ``Tt_pid``, ``T_max``.
    name : str, optional
        System name.

    Returns
    -------
    BlockSystem
        Inputs ``e_l``, ``e_m``, ``T_ff``; states ``I`` (integral torque),
        ``x_f`` (filtered ``e_m``); output ``T_m``.
    """
    values = check_params(params, PID_SPECS, where=name)
    kernel = Kernel(output=_pid_output, update=_pid_update,
                    param_names=tuple(PID_SPECS), derive_jit=_pid_arguments,
                    feedthrough=True)
    return BlockSystem(kernel, params=values, param_specs=PID_SPECS,
                       inputs=["e_l", "e_m", "T_ff"], outputs=["T_m"],
                       states=["I", "x_f"], name=name,
                       discrete=_pid_discrete)


# --------------------------------------------------------------- designs
@dataclass(frozen=True)
class PIDDesign:
    """Result of :func:`tune_pid`: gains, the rule's data and the poles."""

    Kp: float
    Ki: float
    Kd: float
    Tf: float
    Tt: float
    worst_degree: float
    nominal_poles: np.ndarray = field(repr=False)

    def params(self, T_max=math.inf):
        """python-control parameters of :func:`pid_block`."""
        return {"Kp_pid": self.Kp, "Ki_pid": self.Ki, "Kd_pid": self.Kd,
                "Tf_pid": self.Tf, "Tt_pid": self.Tt, "T_max": T_max}


def pid_controller_ss(Kp, Ki, Kd, Tf):
    """The PID's design model: :func:`pid_law` below the torque limit.

    From ``(e_l, e_m)`` to ``T_m``, states ``(I, x_f)``. The tests check it
    against ``control.linearize`` of :func:`pid_block`, the way the linear
    plant is checked against the nonlinear one.
    """
    return ct.ss([[0, 0], [0, -1 / Tf]], [[-Ki, 0], [0, 1 / Tf]],
                 [[1, Kd / Tf]], [[-Kp, -Kd / Tf]], inputs=["e_l", "e_m"],
                 outputs=["T_m"], states=["I", "x_f"])


def _pid_closed_A(Kp, Ki, Kd, Tf, K_s, nominal):
    P = linear_plant({**nominal, "K_s": K_s})[[0, 2], 0]   # theta_l, theta_m
    return ct.feedback(P, -pid_controller_ss(Kp, Ki, Kd, Tf), sign=-1).A


def tune_pid(nominal: Mapping | None = None, K_s_grid=ROBUST_K_S
             ) -> PIDDesign:
    """The PID tuning rule (see the module notes).

    Parameters
    ----------
    nominal : dict, optional
        Nominal model (``*_n`` keys); its K_s is replaced by the grid's.
    K_s_grid : sequence of float, optional
        Shaft stiffnesses over which stability is required.

    Returns
    -------
    PIDDesign
    """
    return _tune_pid(tuple(sorted((nominal or {}).items())),
                     tuple(float(k) for k in K_s_grid))


#: The rule's result on the nominal model and :data:`ROBUST_K_S`
#: (``Kp, Ki, Kd, worst stability degree``): the rule takes 2.4 s of
#: Nelder-Mead, so the default design is shipped as its numbers (a test
#: runs the rule and checks them); any other model or grid runs it.
ROBUST_PID = (7.039436106362624, 12.17919349438688, 1.598532881101746,
              3.839420698535437)
#: The same for the RRC: ``K_pos`` and the worst stability degree.
ROBUST_RRC = (1.1035236941204578, 2.622586371337209)


@functools.lru_cache(maxsize=32)
def _tune_pid(nominal_items, K_s_grid):
    if not nominal_items and K_s_grid == tuple(ROBUST_K_S):
        return _pid_design(*ROBUST_PID, {})
    return _pid_rule(dict(nominal_items), K_s_grid)


def _pid_Tf(n):
    """The PID's derivative filter rule, ``T_f = 1/(10 omega_r)``."""
    _, w_r = resonance_frequencies(n)
    return 1.0 / (10.0 * w_r)


def _pid_design(Kp, Ki, Kd, degree, nominal):
    n = _nominal(nominal)
    Tf = _pid_Tf(n)
    Tt = math.sqrt((Kp / Ki) * (Kd / Kp)) if Ki > 0 and Kp > 0 else Tf
    poles = np.linalg.eigvals(_pid_closed_A(Kp, Ki, Kd, Tf, n["K_s"], n))
    return PIDDesign(float(Kp), float(Ki), float(Kd), Tf, Tt, float(degree),
                     poles)


def _pid_rule(nominal, K_s_grid):
    n = _nominal(nominal)
    Tf = _pid_Tf(n)

    def worst(x):
        Kp, Ki, Kd = np.exp(x)
        return min(stability_degree(_pid_closed_A(Kp, Ki, Kd, Tf, k, n))
                   for k in K_s_grid)
    # deterministic multi-start Nelder-Mead on log-gains
    starts = [np.log([7.0, 12.0, 1.6]), np.log([3.0, 4.0, 1.0]),
              np.log([15.0, 30.0, 3.0])]
    best = min((scipy.optimize.minimize(lambda x: -worst(x), x0,
                                        method="Nelder-Mead",
                                        options={"xatol": 1e-8,
                                                 "fatol": 1e-10,
                                                 "maxiter": 4000})
                for x0 in starts), key=lambda r: r.fun)
    Kp, Ki, Kd = (float(v) for v in np.exp(best.x))
    return _pid_design(Kp, Ki, Kd, -float(best.fun), nominal)


@dataclass(frozen=True)
class RRCDesign:
    """Result of :func:`tune_rrc`."""

    H: float
    K: float
    K_P: float
    K_I: float
    K_pos: float
    g: float
    worst_degree: float
    speed_poles: np.ndarray = field(repr=False)
    nominal_poles: np.ndarray = field(repr=False)


def rrc_speed_poles(H, K_P, K_I, nominal=None, K_s=None):
    """Poles of the ideal-observer RRC speed loop (undamped plant).

    Roots of ``s^4 + (K_P/J_m) s^3 + (omega_a^2 (1 + K R) + K_I/J_m) s^2 +
    (K_P/J_m) omega_a^2 s + (K_I/J_m) omega_a^2`` with ``K = (H^2-1)/R``.
    """
    n = _nominal(nominal)
    if K_s is not None:
        n["K_s"] = K_s
    J_m, R = n["J_m"], n["J_l"] / n["J_m"]
    w_a2 = n["K_s"] / n["J_l"]
    K = _rrc_K(H, n)
    return np.roots([1, K_P / J_m, w_a2 * (1 + K * R) + K_I / J_m,
                     K_P / J_m * w_a2, K_I / J_m * w_a2])


def _rrc_K(H, n):
    """The RRC's torque feedback gain ``K = (H^2 - 1)/R`` (``R = J_l/J_m``)
    for the resonance ratio ``H``, on the nominal model ``n``."""
    return (H**2 - 1) / (n["J_l"] / n["J_m"])


def _rrc_g(g, n):
    """The RRC's observer bandwidth: ``g``, or ``10 omega_r`` when None."""
    if g is not None:
        return float(g)
    _, w_r = resonance_frequencies(n)
    return 10.0 * w_r


def _check_H_g(H, g):
    if not (isinstance(H, (int, float)) and math.isfinite(H) and H > 1):
        raise ValueError(f"resonance ratio H = {H!r} must be a finite number "
                         "> 1 (H = 1 is no torque feedback)")
    if g is not None and not (isinstance(g, (int, float)) and
                              math.isfinite(g) and g > 0):
        raise ValueError(f"observer bandwidth g = {g!r} must be a finite "
                         "number > 0 rad/s")


def rrc_blocks(design, *, nominal=None, feedforward=True, K_pos=None):
    """The RRC loop's blocks, all but the plant (for analysis by hand)."""
    n = _nominal(nominal)
    d = design
    K_pos = d.K_pos if K_pos is None else K_pos
    g, J_m = d.g, n["J_m"]
    dob = ct.ss([[-g]], [[g, g * g * J_m]], [[1.0]], [[0.0, -g * J_m]],
                inputs=["T_m", "omega_m"], outputs=["T_sp_hat"],
                states=["z"], name="dob")
    position = ct.ss([], [], [], [[K_pos, -K_pos, 1.0]],
                     inputs=["theta_ref", "theta_l", "omega_m_ff"],
                     outputs=["omega_ref"], name="position")
    # I-P: T_ref = K_I int(omega_ref - omega_m) - K_P (omega_m - omega_m_ff)
    #              + T_ref_ff
    speed = ct.ss([[0.0]], [[1.0, -1.0, 0.0, 0.0]], [[d.K_I]],
                  [[0.0, -d.K_P, d.K_P, 1.0]],
                  inputs=["omega_ref", "omega_m", "omega_m_ff", "T_ref_ff"],
                  outputs=["T_ref"], states=["w_int"], name="speed")
    # the observer's answer to the nominal signals, so T_m = T_m_ff exactly
    # on the nominal trajectory: its estimate obeys T_sp_hat' = g (T_m -
    # J_m omega_m' - T_sp_hat), and on the trajectory T_m - J_m omega_m' =
    # T_sp + B_m omega_m (it lags T_sp and lumps in the friction)
    extra = []
    if feedforward:
        extra.append(ct.ss([[-g]], [[g, g * n["B_m"]]], [[1.0]], [[0.0, 0.0]],
                           inputs=["T_sp_ff", "omega_m_ff"],
                           outputs=["T_sp_hat_ff"], states=["z"],
                           name="dob_ff"))
        ff_torque = ct.ss([], [], [], [[1.0, -(1.0 - d.K)]],
                          inputs=["T_m_ff", "T_sp_hat_ff"],
                          outputs=["T_ref_ff"], name="rrc_ff")
    else:
        ff_torque = ct.ss([], [], [], [[0.0]], inputs=["T_m_ff"],
                          outputs=["T_ref_ff"], name="rrc_ff")
    torque = ct.ss([], [], [], [[1.0, 1.0 - d.K]],
                   inputs=["T_ref", "T_sp_hat"], outputs=["T_m"],
                   name="rrc_torque")
    return [feedforward_block(nominal, feedforward), position, speed,
            ff_torque, dob, *extra, torque,
            ct.summing_junction(["theta_l", "-theta_ref"], "e_l",
                                name="err_l")]


def _rrc_closed_A(design, K_s, nominal, K_pos=None):
    blocks = rrc_blocks(design, nominal=nominal, K_pos=K_pos)
    n = _nominal(nominal)
    P = linear_plant({**n, "K_s": K_s})
    sys = ct.interconnect([P, *blocks], inplist=REFERENCE_OUTPUTS + ["T_L"],
                          outlist=["theta_l"], check_unused=False)
    return sys.A


def tune_rrc(H: float = math.sqrt(5), g: float | None = None,
             nominal: Mapping | None = None, K_s_grid=ROBUST_K_S
             ) -> RRCDesign:
    """The RRC design rule (see the module notes).

    Parameters
    ----------
    H : float, optional
        Resonance ratio, > 1 (default sqrt 5: four-fold pole at -omega_a).
    g : float, optional
        Observer bandwidth in rad/s (default ``10 omega_r``).
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    K_s_grid : sequence of float, optional
        Shaft stiffnesses over which ``K_pos`` must keep the loop stable.

    Returns
    -------
    RRCDesign
    """
    _check_H_g(H, g)
    return _tune_rrc(float(H), None if g is None else float(g),
                     tuple(sorted((nominal or {}).items())),
                     tuple(float(k) for k in K_s_grid))


@functools.lru_cache(maxsize=32)
def _tune_rrc(H, g, nominal_items, K_s_grid):
    shipped = (H == math.sqrt(5) and g is None and not nominal_items
               and K_s_grid == tuple(ROBUST_K_S))
    return _rrc_rule(H, g, dict(nominal_items), K_s_grid,
                     ROBUST_RRC if shipped else None)


def _rrc_rule(H, g, nominal, K_s_grid, known=None):
    n = _nominal(nominal)
    w_a, _ = resonance_frequencies(n)
    g = _rrc_g(g, n)
    K = _rrc_K(H, n)
    # identical-radius placement (Hori 1999): all four speed-loop poles on
    # the circle of radius omega_a; at H = sqrt 5 all at -omega_a
    # the circle's radius is omega_a and both pole pairs get the damping
    # ratio zeta = sqrt(H^2 - 1)/2 (zeta = 1 at H = sqrt 5)
    K_I = n["J_m"] * w_a**2
    K_P = 2.0 * n["J_m"] * w_a * math.sqrt(H**2 - 1.0)
    base = RRCDesign(H, K, K_P, K_I, 0.0, g, 0.0, rrc_speed_poles(
        H, K_P, K_I, nominal), np.zeros(0))

    def worst(K_pos):
        return min(stability_degree(_rrc_closed_A(base, k, nominal, K_pos))
                   for k in K_s_grid)
    if known is None:
        res = scipy.optimize.minimize_scalar(lambda kp: -worst(kp),
                                             bounds=(0.1, 2.0 * w_a),
                                             method="bounded",
                                             options={"xatol": 1e-8})
        known = (float(res.x), -float(res.fun))
    return dataclasses.replace(
        rrc_design(H, K_P, K_I, known[0], g, nominal, K_s_grid=()),
        worst_degree=known[1])


def rrc_design(H, K_P, K_I, K_pos, g=None, nominal=None,
               K_s_grid=ROBUST_K_S) -> RRCDesign:
    """An RRC design from its values, by no rule (e.g. a search's result).

    Parameters
    ----------
    H : float
        Resonance ratio, > 1; ``K = (H^2 - 1)/R``.
    K_P, K_I, K_pos : float
        Speed loop (I-P) and position gains, > 0.
    g : float, optional
        Observer bandwidth (rad/s; default ``10 omega_r``).
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    K_s_grid : sequence of float, optional
        Stiffnesses of the reported worst stability degree.

    Returns
    -------
    RRCDesign
    """
    _check_H_g(H, g)
    for k, v in (("K_P", K_P), ("K_I", K_I), ("K_pos", K_pos)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"RRC gain {k} = {v!r} must be a finite number "
                             "> 0")
    n = _nominal(nominal)
    g = _rrc_g(g, n)
    K = _rrc_K(H, n)
    d = RRCDesign(float(H), K, float(K_P), float(K_I), float(K_pos), g, 0.0,
                  rrc_speed_poles(H, K_P, K_I, nominal), np.zeros(0))
    worst = min((stability_degree(_rrc_closed_A(d, k, nominal))
                 for k in K_s_grid), default=math.nan)
    return dataclasses.replace(d, worst_degree=float(worst),
                               nominal_poles=np.linalg.eigvals(
                                   _rrc_closed_A(d, n["K_s"], nominal)))


#: Gains of ``pid-searched``: the held-out design search of
#: :mod:`twomass_ctrl.design.search` (``twomass-ctrl design --family pid``), the
#: same budget and objective as the tuned SMC; ``T_f`` by the rule,
#: ``T_t = sqrt(T_i T_d)``.
PID_SEARCHED = {"Kp_pid": 5.4237862795872385, "Ki_pid": 9.57689890011255,
                "Kd_pid": 1.4950018485711505}
#: Values of ``rrc-searched``: the same search (``--family rrc``); observer
#: bandwidth by the rule (``10 omega_r``).
RRC_SEARCHED = {"H": 2.3048191605281776, "K_P": 0.8814187903365648,
                "K_I": 5.965470177647472, "K_pos": 2.0483749508535145}


def pid_searched_design(nominal=None) -> PIDDesign:
    """The ``pid-searched`` design: :data:`PID_SEARCHED`, the rule's
    ``T_f``."""
    return pid_design(*(PID_SEARCHED[k] for k in ("Kp_pid", "Ki_pid",
                                                  "Kd_pid")), nominal)


def _pid_from_gains(Kp, Ki, Kd, nominal, K_s_grid):
    """A :class:`PIDDesign` of given gains, its worst stability degree
    over ``K_s_grid`` (nan for none) and the rule's ``T_f``."""
    n = _nominal(nominal)
    Tf = _pid_Tf(n)
    degree = min((stability_degree(_pid_closed_A(Kp, Ki, Kd, Tf, k, n))
                  for k in K_s_grid), default=math.nan)
    return _pid_design(Kp, Ki, Kd, degree, nominal)


def pid_design(Kp, Ki, Kd, nominal=None, K_s_grid=ROBUST_K_S) -> PIDDesign:
    """A :class:`PIDDesign` of given gains (as :func:`rrc_design` is the
    RRC's): the rule's derivative filter ``T_f = 1/(10 omega_r)`` and
    tracking time ``T_t = sqrt(Kd/Ki)``, the worst stability degree over
    ``K_s_grid`` (nan for an empty grid).

    Parameters
    ----------
    Kp, Ki, Kd : float
        The gains (N m/rad, N m/(rad s), N m s/rad).
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    K_s_grid : sequence of float, optional
        Stiffnesses of the reported worst stability degree.

    Returns
    -------
    PIDDesign
    """
    return _pid_from_gains(float(Kp), float(Ki), float(Kd), nominal,
                           tuple(K_s_grid))


def rrc_searched_design(nominal=None) -> RRCDesign:
    """The ``rrc-searched`` design: :func:`rrc_design` of
    :data:`RRC_SEARCHED`."""
    return rrc_design(**RRC_SEARCHED, nominal=nominal)


# ------------------------------------------ the bandwidth-maximising rules
#: Smallest stability degree the bandwidth rules accept (1/s): no
#: closed-loop mode slower than a 1 s time constant on any K_s of the band
#: (without it the integral action drifts to a barely damped slow mode).
BANDWIDTH_MIN_DEGREE = 1.0
#: Frequency grid of the bandwidth rules (rad/s; above 3e3 rad/s nothing
#: of these loops changes).
BANDWIDTH_OMEGA = np.logspace(-1, 3.5, 250)


def pid_state_controller(Kp, Ki, Kd, Tf) -> ct.StateSpace:
    """:func:`pid_controller_ss` read from the plant states at rest
    (``e_l = theta_l``, ``e_m = theta_m``): ``T_m = K x``."""
    K = pid_controller_ss(Kp, Ki, Kd, Tf)
    M = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    return ct.ss(K.A, K.B @ M, K.C, K.D @ M, inputs=STATES, outputs=["T_m"])


def rrc_state_controller(H, K_P, K_I, K_pos, g=None, nominal=None
                         ) -> ct.StateSpace:
    """The RRC's blocks (:func:`rrc_blocks`) solved for ``T_m`` at rest.

    With ``K = (H^2 - 1)/R`` and the observer's own ``T_m`` input closed:
    states ``(z, w_int)``, ``z' = -g K z + g K_I w + (K g^2 J_m - g K_P)
    omega_m``, ``w' = -K_pos theta_l - omega_m``, ``T_m = (1 - K) z + K_I
    w - (K_P + (1 - K) g J_m) omega_m``. The tests check it against
    :func:`twomass_ctrl.model.frequency.controller_lti` of the RRC loop.
    """
    n = _nominal(nominal)
    g = _rrc_g(g, n)
    J_m = n["J_m"]
    K = _rrc_K(H, n)
    return ct.ss([[-g * K, g * K_I], [0.0, 0.0]],
                 [[0.0, 0.0, 0.0, K * g * g * J_m - g * K_P],
                  [-K_pos, 0.0, 0.0, -1.0]],
                 [[1.0 - K, K_I]], [[0.0, 0.0, 0.0, -K_P - (1 - K) * g * J_m]],
                 inputs=STATES, outputs=["T_m"], states=["z", "w_int"])


def _bandwidth_cost(K, K_s_grid, nominal):
    degree, peak, w_B = loop_measures(K, K_s_grid, _nominal(nominal),
                                      BANDWIDTH_OMEGA)
    miss = max(0.0, peak - MODULUS_MARGIN) + max(0.0, BANDWIDTH_MIN_DEGREE
                                                 - degree)
    return -w_B if miss == 0 and math.isfinite(w_B) else 100.0 + miss


def _maximise_bandwidth(cost, starts):
    # deterministic multi-start Nelder-Mead, as the robust rules
    best = min((scipy.optimize.minimize(cost, x0, method="Nelder-Mead",
                                        options={"xatol": 1e-6,
                                                 "fatol": 1e-8,
                                                 "maxiter": 3000})
                for x0 in starts), key=lambda r: r.fun)
    if best.fun >= 0:                                  # pragma: no cover
        raise ValueError("bandwidth rule: no start meets max |S| <= 2 and "
                         f"the stability degree {BANDWIDTH_MIN_DEGREE:g} 1/s")
    return best


def _pid_bandwidth_rule(nominal, K_s_grid):
    Tf = _pid_Tf(_nominal(nominal))
    start = _tune_pid(tuple(sorted(nominal.items())), K_s_grid)
    x0 = np.log([start.Kp, start.Ki, start.Kd])
    best = _maximise_bandwidth(
        lambda x: _bandwidth_cost(pid_state_controller(*np.exp(x), Tf),
                                  K_s_grid, nominal),
        [x0, x0 + math.log(1.5)])
    Kp, Ki, Kd = (float(v) for v in np.exp(best.x))
    return Kp, Ki, Kd, -float(best.fun)


def _rrc_bandwidth_rule(nominal, K_s_grid):
    start = _tune_rrc(math.sqrt(5), None, tuple(sorted(nominal.items())),
                      K_s_grid)
    x0 = np.log([start.H - 1, start.K_P, start.K_I, start.K_pos])

    def cost(x):
        H = 1.0 + math.exp(x[0])
        return _bandwidth_cost(rrc_state_controller(H, *np.exp(x[1:]),
                                                    nominal=nominal),
                               K_s_grid, nominal)
    best = _maximise_bandwidth(cost, [x0, x0 + np.log([1, 2, 4, 2])])
    H = 1.0 + math.exp(best.x[0])
    K_P, K_I, K_pos = (float(v) for v in np.exp(best.x[1:]))
    return float(H), K_P, K_I, K_pos, -float(best.fun)


#: The PID bandwidth rule's result on the nominal model and
#: :data:`ROBUST_K_S` (``Kp, Ki, Kd, worst sensitivity bandwidth omega_B in
#: rad/s``), shipped as numbers (the rule takes 2.3 s; a test reruns
#: it). ``pid-fast``.
PID_BANDWIDTH = (10.330509786760992, 5.364425970707042, 5.332992366912959,
                 8.675409532073592)
#: The RRC bandwidth rule's result (``H, K_P, K_I, K_pos, omega_B``).
#: ``rrc-fast``.
RRC_BANDWIDTH = (1.3810920305683918, 1.1929801044997452, 2.378823950283352,
                 0.5177910833750771, 10.022057400092237)


def pid_fast_design(nominal=None, K_s_grid=ROBUST_K_S) -> PIDDesign:
    """The ``pid-fast`` design: the bandwidth-maximising PID rule.

    ``Kp, Ki, Kd`` maximise the worst-case sensitivity bandwidth
    ``omega_B`` (first frequency where ``|S|`` reaches -3 dB at the plant
    input) over ``K_s_grid``, subject to ``max |S| <= 2`` (6 dB,
    :data:`~twomass_ctrl.model.frequency.MODULUS_MARGIN`) and a stability degree
    of at least :data:`BANDWIDTH_MIN_DEGREE` on every K_s; ``T_f`` as the
    robust rule's. Deterministic multi-start Nelder-Mead from the robust
    design. Within the torque limit: the drive's saturation and the PID's
    back-calculation anti-windup bound ``T_m``, as for every controller;
    the rule bounds the small-signal gain through ``max |S|``.
    """
    grid = tuple(float(k) for k in K_s_grid)
    if nominal is None and grid == tuple(ROBUST_K_S):
        Kp, Ki, Kd, _ = PID_BANDWIDTH
    else:
        Kp, Ki, Kd, _ = _pid_bandwidth_rule(dict(nominal or {}), grid)
    return _pid_from_gains(Kp, Ki, Kd, nominal, grid)


def rrc_fast_design(nominal=None, K_s_grid=ROBUST_K_S) -> RRCDesign:
    """The ``rrc-fast`` design: the bandwidth-maximising RRC rule.

    ``H, K_P, K_I, K_pos`` maximise the same worst-case ``omega_B`` under
    the same ``max |S| <= 2`` and stability degree as :func:`pid_fast_design`
    (observer bandwidth ``10 omega_r``), from the robust design.
    """
    grid = tuple(float(k) for k in K_s_grid)
    if nominal is None and grid == tuple(ROBUST_K_S):
        H, K_P, K_I, K_pos, _ = RRC_BANDWIDTH
    else:
        H, K_P, K_I, K_pos, _ = _rrc_bandwidth_rule(dict(nominal or {}), grid)
    return rrc_design(H, K_P, K_I, K_pos, nominal=nominal, K_s_grid=grid)


# ----------------------------------------------------------------- loops
def pid_blocks(design, *, nominal=None, feedforward=True, T_max=math.inf):
    """The PID loop's blocks, all but the plant (for analysis by hand)."""
    return [
        feedforward_block(nominal, feedforward),
        ct.summing_junction(["theta_l", "-theta_ref"], "e_l", name="err_l"),
        ct.summing_junction(["theta_m", "-theta_m_ff"], "e_m", name="err_m"),
        ct.ss([], [], [], [[1.0]], inputs=["T_m_ff"], outputs=["T_ff"],
              name="torque_ff"),
        pid_block(design.params(T_max)),
    ]


def _baseline_loop(plant_block, controller_blocks, outputs, name,
                   drive=None):
    """Plant (default :func:`plant`) and controller blocks, implemented on
    ``drive`` (:func:`twomass_ctrl.model.drive.implement`) and closed; inputs the
    reference and its derivatives and ``T_L``."""
    controller, notes = implement(controller_blocks, drive)
    blocks = [plant_block if plant_block is not None else plant(),
              *controller]
    inputs = REFERENCE_OUTPUTS + ["T_L"]
    loop = ct.interconnect(blocks, inplist=inputs, inputs=inputs,
                           outlist=output_specs(blocks, outputs),
                           outputs=outputs, check_unused=False, name=name)
    loop.drive, loop.implementation_notes = drive, notes
    return mark_sampled(loop)


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def pid_loop(design: PIDDesign | None = None, *, feedforward: bool = True,  # noqa: PLR0913
             T_max: float = math.inf, nominal: Mapping | None = None,
             plant_block=None, Ts: float | None = None, delay: int = 0,
             drive: DriveSpec | None = None, name: str = "pid_loop"
             ) -> ct.InterconnectedSystem:
    """PID position loop around the two-mass plant.

    Parameters
    ----------
    design : PIDDesign, optional
        Default :func:`tune_pid` on the nominal model.
    feedforward : bool, optional
        Flatness feedforward (two-degree-of-freedom) on, or rigid only.
    T_max : float, optional
        Motor torque limit in N m (default none; the drive's actuator limit
        where that is smaller, :func:`twomass_ctrl.model.drive.torque_limit`);
        a finite limit activates the anti-windup.
    nominal : dict, optional
        Nominal model (``*_n`` keys) used by design and feedforward.
    plant_block : IO system, optional
        Replacement plant (same signal names).
    Ts, delay, drive : optional
        The implementation, as for
        :func:`twomass_ctrl.control.smc_loop.smc_loop` (the PID
        sampled with its own discrete update: forward-Euler integral,
        exact derivative filter; the feedforward and error junctions at
        the samples). Default: continuous time.
    name : str, optional
        System name.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`BASELINE_OUTPUTS`.
    """
    d = design if design is not None else tune_pid(nominal)
    spec = resolve_drive(Ts, delay, drive)
    return _baseline_loop(plant_block, pid_blocks(
        d, nominal=nominal, feedforward=feedforward,
        T_max=torque_limit(T_max, spec)), BASELINE_OUTPUTS, name, spec)


def rrc_loop(design: RRCDesign | None = None, *, feedforward: bool = True,
             nominal: Mapping | None = None, plant_block=None,
             Ts: float | None = None, delay: int = 0,
             drive: DriveSpec | None = None,
             name: str = "rrc_loop", **design_kwargs
             ) -> ct.InterconnectedSystem:
    """Resonance-ratio-control loop around the two-mass plant.

    Parameters
    ----------
    design : RRCDesign, optional
        Default :func:`tune_rrc` with ``design_kwargs`` (``H``, ``g``).
    feedforward : bool, optional
        Flatness feedforward on, or rigid (velocity) feedforward only.
    nominal : dict, optional
        Nominal model (``*_n`` keys).
    plant_block : IO system, optional
        Replacement plant.
    Ts, delay, drive : optional
        The implementation, as for :func:`twomass_ctrl.control.smc_loop.smc_loop` (every
        RRC block is LTI: exact zero-order-hold discretisation). Default:
        continuous time.
    name : str, optional
        System name.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`BASELINE_OUTPUTS` and ``T_sp_hat``; ``loop.design`` holds
        the :class:`RRCDesign` (its gains are the LTI blocks' matrices,
        not params, so this is where a report reads them).
    """
    d = design if design is not None else tune_rrc(nominal=nominal,
                                                   **design_kwargs)
    loop = _baseline_loop(plant_block, rrc_blocks(
        d, nominal=nominal, feedforward=feedforward),
        BASELINE_OUTPUTS + ["T_sp_hat"], name, resolve_drive(Ts, delay, drive))
    loop.design = d
    return loop

