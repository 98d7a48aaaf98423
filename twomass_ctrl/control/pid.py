"""The PID baseline: its law, block, design rules and loop.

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
"""

from __future__ import annotations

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
    check_params,
    jit,
    nonnegative,
    positive,
    stack_empty,
)
from ..core.sampled import lowpass_step
from ..model.drive import TORQUE_LIMIT_SPEC, saturate
from ..model.plant import (
    STATES,
    linear_plant,
    resonance_frequencies,
)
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

__all__ = ["pid_law", "pid_block", "PIDDesign", "pid_controller_ss",
           "tune_pid", "PID_SEARCHED", "pid_searched_design", "pid_design",
           "pid_state_controller", "PID_BANDWIDTH", "pid_fast_design",
           "pid_blocks", "pid_loop"]


# ----------------------------------------------------------------- PID law
PID_SPECS = {
    "Kp_pid": nonnegative("N m/rad", "PID proportional gain Kp_pid"),
    "Ki_pid": nonnegative("N m/(rad s)", "PID integral gain Ki_pid"),
    "Kd_pid": nonnegative("N m s/rad", "PID derivative gain Kd_pid"),
    "Tf_pid": positive("s", "PID derivative filter time constant Tf_pid"),
    "Tt_pid": positive("s", "PID anti-windup tracking time Tt_pid"),
    "T_max": TORQUE_LIMIT_SPEC,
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
    return saturate(u, T_max), u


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


#: The rule's result on the nominal model and :data:`~.ROBUST_K_S`
#: (``Kp, Ki, Kd, worst stability degree``): the rule takes 2.4 s of
#: Nelder-Mead, so the default design is shipped as its numbers (a test
#: runs the rule and checks them); any other model or grid runs it.
ROBUST_PID = (7.039436106362624, 12.17919349438688, 1.598532881101746,
              3.839420698535437)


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


#: Gains of ``pid-searched``: the held-out design search of
#: :mod:`twomass_ctrl.design.search` (``twomass-ctrl design --family pid``), the
#: same budget and objective as the tuned SMC; ``T_f`` by the rule,
#: ``T_t = sqrt(T_i T_d)``.
PID_SEARCHED = {"Kp_pid": 5.4237862795872385, "Ki_pid": 9.57689890011255,
                "Kd_pid": 1.4950018485711505}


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
    """A :class:`PIDDesign` of given gains (as :func:`~.rrc_design` is the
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


def pid_state_controller(Kp, Ki, Kd, Tf) -> ct.StateSpace:
    """:func:`pid_controller_ss` read from the plant states at rest
    (``e_l = theta_l``, ``e_m = theta_m``): ``T_m = K x``."""
    K = pid_controller_ss(Kp, Ki, Kd, Tf)
    M = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    return ct.ss(K.A, K.B @ M, K.C, K.D @ M, inputs=STATES, outputs=["T_m"])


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


#: The PID bandwidth rule's result on the nominal model and
#: :data:`~.ROBUST_K_S` (``Kp, Ki, Kd, worst sensitivity bandwidth omega_B in
#: rad/s``), shipped as numbers (the rule takes 2.3 s; a test reruns
#: it). ``pid-fast``.
PID_BANDWIDTH = (10.330509786760992, 5.364425970707042, 5.332992366912959,
                 8.675409532073592)


def pid_fast_design(nominal=None, K_s_grid=ROBUST_K_S) -> PIDDesign:
    """The ``pid-fast`` design: the bandwidth-maximising PID rule.

    ``Kp, Ki, Kd`` maximise the worst-case sensitivity bandwidth
    ``omega_B`` (first frequency where ``|S|`` reaches -3 dB at the plant
    input) over ``K_s_grid``, subject to ``max |S| <= 2`` (6 dB,
    :data:`~twomass_ctrl.model.frequency.MODULUS_MARGIN`) and a stability degree
    of at least :data:`~.BANDWIDTH_MIN_DEGREE` on every K_s; ``T_f`` as the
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


@loop_factory("pid_loop", old_T_max=True)
def pid_loop(design: PIDDesign | None = None, *, feedforward: bool = True,
             options: LoopOptions) -> ct.InterconnectedSystem:
    """PID position loop around the two-mass plant.

    Parameters
    ----------
    design : PIDDesign, optional
        Default :func:`tune_pid` on the nominal model.
    feedforward : bool, optional
        Flatness feedforward (two-degree-of-freedom) on, or rigid only.

    Returns
    -------
    control.InterconnectedSystem
        Inputs ``theta_ref`` and its four derivatives, ``T_L``; outputs
        :data:`~.BASELINE_OUTPUTS`.

    Notes
    -----
    On a sampled drive the PID steps with its own discrete update
    (forward-Euler integral, exact derivative filter; the feedforward and
    error junctions at the samples). A finite torque limit of the drive
    activates the anti-windup (back-calculation, ``T_t = sqrt(T_i T_d)``).
    """
    d = design if design is not None else tune_pid(options.nominal)
    return _baseline_loop(options, pid_blocks(
        d, nominal=options.nominal, feedforward=feedforward,
        T_max=options.torque_limit()), BASELINE_OUTPUTS)
