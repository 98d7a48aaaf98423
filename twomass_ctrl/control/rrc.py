"""Resonance-ratio control (RRC): its blocks, design rules and loop.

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
    destroys the placement (see :func:`rrc_speed_poles`). On a drive with a
    torque limit the RRC limits ``T_m`` itself and the speed integral winds
    back by back-calculation, tracking time ``3 K_P/K_I``
    (:func:`rrc_tracking_time`); the observer reads the limited torque.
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

from ..core.blocks import (
    BlockSystem,
    Kernel,
    check_params,
    check_value,
    jit,
    positive,
)
from ..model.drive import TORQUE_LIMIT_SPEC, saturate
from ..model.plant import (
    STATES,
    linear_plant,
    resonance_frequencies,
)
from ..model.signals import REFERENCE_OUTPUTS
from .linear import (
    BASELINE_OUTPUTS,
    ROBUST_K_S,
    _bandwidth_cost,
    _baseline_loop,
    _maximise_bandwidth,
    _nominal,
    feedforward_block,
    stability_degree,
)
from .options import LoopOptions, loop_factory

__all__ = ["RRCDesign", "rrc_speed_poles", "rrc_blocks", "tune_rrc",
           "rrc_design", "RRC_SEARCHED", "rrc_searched_design",
           "rrc_state_controller", "RRC_BANDWIDTH", "rrc_fast_design",
           "rrc_tracking_time", "RRC_TRACKING_FACTOR", "rrc_loop"]


#: The robust rule's result on the nominal model and :data:`~.ROBUST_K_S`
#: (``K_pos`` and the worst stability degree), shipped as numbers as
#: :data:`~.ROBUST_PID` is (a test runs the rule).
ROBUST_RRC = (1.1035236941204578, 2.622586371337209)


@dataclass(frozen=True)
class RRCDesign:
    """Result of :func:`tune_rrc`.

    ``T_t`` is the anti-windup tracking time of a loop on a torque-limited
    drive (set by :func:`rrc_loop` in its ``loop.design``); None where no
    limit applies.
    """

    H: float
    K: float
    K_P: float
    K_I: float
    K_pos: float
    g: float
    worst_degree: float
    speed_poles: np.ndarray = field(repr=False)
    nominal_poles: np.ndarray = field(repr=False)
    T_t: float | None = None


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


def _rrc_feedback(K, K_P, K_I, K_pos, g, J_m, aw=None):
    """The RRC's feedback blocks: position P, I-P speed, disturbance
    observer and torque feedback (``T_m = T_ref + (1 - K) T_sp_hat``).

    With ``aw`` (``1/(K_I T_t)``, :func:`_rrc_limit`) the torque block
    gives ``T_m_raw`` and the speed integral reads the limit's excess
    ``T_m_excess``: back-calculation, ``w_int' = omega_ref - omega_m +
    (sat(T_m_raw) - T_m_raw)/(K_I T_t)``."""
    dob = ct.ss([[-g]], [[g, g * g * J_m]], [[1.0]], [[0.0, -g * J_m]],
                inputs=["T_m", "omega_m"], outputs=["T_sp_hat"],
                states=["z"], name="dob")
    position = ct.ss([], [], [], [[K_pos, -K_pos, 1.0]],
                     inputs=["theta_ref", "theta_l", "omega_m_ff"],
                     outputs=["omega_ref"], name="position")
    # I-P: T_ref = K_I int(omega_ref - omega_m) - K_P (omega_m - omega_m_ff)
    #              + T_ref_ff
    inputs = ["omega_ref", "omega_m", "omega_m_ff", "T_ref_ff"]
    B, D = [[1.0, -1.0, 0.0, 0.0]], [[0.0, -K_P, K_P, 1.0]]
    if aw is not None:
        inputs, B, D = inputs + ["T_m_excess"], [B[0] + [aw]], [D[0] + [0.0]]
    speed = ct.ss([[0.0]], B, [[K_I]], D, inputs=inputs, outputs=["T_ref"],
                  states=["w_int"], name="speed")
    torque = ct.ss([], [], [], [[1.0, 1.0 - K]],
                   inputs=["T_ref", "T_sp_hat"],
                   outputs=["T_m" if aw is None else "T_m_raw"],
                   name="rrc_torque")
    return position, speed, dob, torque


RRC_LIMIT_SPECS = {"T_max": TORQUE_LIMIT_SPEC}
_TRACKING_SPEC = positive("s", "RRC anti-windup tracking time T_t")


@jit
def _rrc_limit_output(t, x, u, y, T_max):
    y[0] = saturate(u[0], T_max)
    y[1] = y[0] - u[0]


def _rrc_limit(T_max):
    """The RRC's own torque limit: ``T_m = sat(T_m_raw)`` and the excess
    ``T_m_excess = T_m - T_m_raw`` that its back-calculation feeds to the
    speed integral (:func:`_rrc_feedback`); the observer reads the limited
    ``T_m``, the torque the motor is given."""
    kernel = Kernel(output=_rrc_limit_output, param_names=("T_max",),
                    feedthrough=True)
    return BlockSystem(kernel, params={"T_max": T_max},
                       param_specs=RRC_LIMIT_SPECS,
                       inputs=["T_m_raw"], outputs=["T_m", "T_m_excess"],
                       name="rrc_limit")


def rrc_blocks(design, *, nominal=None, feedforward=True, K_pos=None,
               T_max=math.inf, T_t=None):
    """The RRC loop's blocks, all but the plant (for analysis by hand).

    A finite ``T_max`` adds the RRC's own limit with back-calculation
    anti-windup of tracking time ``T_t`` (default
    :func:`rrc_tracking_time`); with none the blocks are all LTI.
    """
    n = _nominal(nominal)
    d = design
    K_pos = d.K_pos if K_pos is None else K_pos
    g = d.g
    T_max = check_params({"T_max": T_max}, RRC_LIMIT_SPECS,
                         where="rrc_blocks")["T_max"]
    if T_t is not None:
        T_t = check_value("T_t", T_t, _TRACKING_SPEC)
    aw = None
    T_t = _tracking_time(d, T_max, T_t)
    if T_t is not None:
        aw = 1.0 / (d.K_I * T_t)
        if not (math.isfinite(aw) and aw > 0):
            raise ValueError(f"RRC tracking time T_t = {T_t!r} s gives the "
                             f"anti-windup gain 1/(K_I T_t) = {aw!r}: it "
                             "must be a finite number > 0")
    position, speed, dob, torque = _rrc_feedback(d.K, d.K_P, d.K_I, K_pos, g,
                                                 n["J_m"], aw)
    limit = [] if aw is None else [_rrc_limit(T_max)]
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
    return [feedforward_block(nominal, feedforward), position, speed,
            ff_torque, dob, *extra, torque, *limit,
            ct.summing_junction(["theta_l", "-theta_ref"], "e_l",
                                name="err_l")]


#: The RRC's tracking time in integral times (:func:`rrc_tracking_time`).
RRC_TRACKING_FACTOR = 3.0


def rrc_tracking_time(design) -> float:
    """The RRC's anti-windup tracking time ``T_t = 3 T_i``, three times
    the speed loop's integral time ``T_i = K_P/K_I``.

    Åström and Hägglund put a PI's ``T_t`` near ``T_i``. Here ``T_i``
    itself lost up to 2x against no anti-windup on ``rrc-fast``, whose
    ``T_i`` is 0.5 s. The factor 3 was chosen on the load error's
    integral (IAE) of ``piecewise-limited`` and ``ks22`` under limits of
    3 and 10 N m, for the ``rrc``, ``rrc-searched`` and ``rrc-fast``
    designs: those are the runs where the limit binds. There ``3 T_i``
    beat or matched no anti-windup in 9 of the 12 runs, by up to 2x
    (``rrc-searched``, ``piecewise-limited`` at 3 N m: IAE 1.38 against
    2.71 rad s). It lost 6 % in two runs and 30 % in one (``rrc-fast``
    there: 1.71 against 1.32). A limit that never binds leaves every run
    as it is (the excess is exactly zero).
    """
    return RRC_TRACKING_FACTOR * design.K_P / design.K_I


def _tracking_time(design, T_max, T_t):
    """The tracking time the limit ``T_max`` winds back with: ``T_t`` as
    given, or :func:`rrc_tracking_time`'s for None; None where there is no
    limit (``T_max = inf``)."""
    if not math.isfinite(T_max):
        return None
    return rrc_tracking_time(design) if T_t is None else float(T_t)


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


#: Values of ``rrc-searched``: the same search (``--family rrc``); observer
#: bandwidth by the rule (``10 omega_r``).
RRC_SEARCHED = {"H": 2.3048191605281776, "K_P": 0.8814187903365648,
                "K_I": 5.965470177647472, "K_pos": 2.0483749508535145}


def rrc_searched_design(nominal=None) -> RRCDesign:
    """The ``rrc-searched`` design: :func:`rrc_design` of
    :data:`RRC_SEARCHED`."""
    return rrc_design(**RRC_SEARCHED, nominal=nominal)


def rrc_state_controller(H, K_P, K_I, K_pos, g=None, nominal=None
                         ) -> ct.StateSpace:
    """The RRC's feedback blocks (those of :func:`rrc_blocks`) closed and
    read from the plant states at rest: ``T_m`` from ``(theta_l,
    omega_l, theta_m, omega_m)``, states ``(w_int, z)``.

    The blocks' own algebra (``control.interconnect`` of the LTI blocks,
    the observer's ``T_m`` input closed), with ``K = (H^2 - 1)/R``; the
    tests check it against :func:`twomass_ctrl.model.frequency.controller_lti`
    of the RRC loop.
    """
    n = _nominal(nominal)
    blocks = _rrc_feedback(_rrc_K(H, n), K_P, K_I, K_pos, _rrc_g(g, n),
                           n["J_m"])
    # at rest: the reference, its feedforward and T_ref_ff are zero
    closed = ct.interconnect(blocks, inputs=["theta_l", "omega_m"],
                             outputs=["T_m"], check_unused=False)
    read = np.zeros((2, 4))
    read[0, STATES.index("theta_l")] = read[1, STATES.index("omega_m")] = 1.0
    return ct.ss(closed.A, closed.B @ read, closed.C, closed.D @ read,
                 inputs=STATES, outputs=["T_m"], states=["w_int", "z"])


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


#: The RRC bandwidth rule's result (``H, K_P, K_I, K_pos, omega_B``).
#: ``rrc-fast``.
RRC_BANDWIDTH = (1.3810920305683918, 1.1929801044997452, 2.378823950283352,
                 0.5177910833750771, 10.022057400092237)


def rrc_fast_design(nominal=None, K_s_grid=ROBUST_K_S) -> RRCDesign:
    """The ``rrc-fast`` design: the bandwidth-maximising RRC rule.

    ``H, K_P, K_I, K_pos`` maximise the same worst-case ``omega_B`` under
    the same ``max |S| <= 2`` and stability degree as :func:`~.pid_fast_design`
    (observer bandwidth ``10 omega_r``), from the robust design.
    """
    grid = tuple(float(k) for k in K_s_grid)
    if nominal is None and grid == tuple(ROBUST_K_S):
        H, K_P, K_I, K_pos, _ = RRC_BANDWIDTH
    else:
        H, K_P, K_I, K_pos, _ = _rrc_bandwidth_rule(dict(nominal or {}), grid)
    return rrc_design(H, K_P, K_I, K_pos, nominal=nominal, K_s_grid=grid)


@loop_factory("rrc_loop")
def rrc_loop(design: RRCDesign | None = None, *, feedforward: bool = True,
             T_t: float | None = None, options: LoopOptions,
             **design_kwargs
             ) -> ct.InterconnectedSystem:
    """Resonance-ratio-control loop around the two-mass plant.

    Parameters
    ----------
    design : RRCDesign, optional
        Default :func:`tune_rrc` with ``design_kwargs`` (``H``, ``g``).
    feedforward : bool, optional
        Flatness feedforward on, or rigid (velocity) feedforward only.
    T_t : float, optional
        Anti-windup tracking time in s, > 0 (default
        :func:`rrc_tracking_time`); used where the drive limits the
        torque.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`~.BASELINE_OUTPUTS` and ``T_sp_hat``; ``loop.design`` holds
        the :class:`RRCDesign` (its gains are the LTI blocks' matrices,
        not params, so this is where a report reads them), with the
        tracking time ``T_t`` the loop's limit uses.

    Notes
    -----
    Where the drive limits the torque (a finite ``drive.T_max``,
    :func:`twomass_ctrl.model.drive.torque_limit`), the RRC limits its
    command itself. The speed integral then winds back by
    back-calculation (:func:`rrc_blocks`), and the observer reads the
    limited torque. Without a limit every block is LTI. On a sampled drive
    the LTI blocks are discretised exactly (zero-order hold) and the limit
    is evaluated at the samples.
    """
    d = design if design is not None else tune_rrc(nominal=options.nominal,
                                                   **design_kwargs)
    T_max = options.torque_limit()
    loop = _baseline_loop(options, rrc_blocks(
        d, nominal=options.nominal, feedforward=feedforward, T_max=T_max,
        T_t=T_t), BASELINE_OUTPUTS + ["T_sp_hat"])
    # the tracking time the limit winds back with, for the reports
    loop.design = dataclasses.replace(d, T_t=_tracking_time(d, T_max, T_t))
    return loop
