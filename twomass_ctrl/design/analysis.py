"""Frequency-domain analysis of the plant and the linear baselines.

Everything here uses python-control's own tools (``bode_plot``,
``stability_margins``, ``interconnect``, ``linearize``) on the exact linear
plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..control.pid import pid_blocks, tune_pid
from ..control.rrc import rrc_blocks, tune_rrc
from ..model.plant import linear_plant, resonance_frequencies
from ..paper import K_S_CHECKS, K_S_NOMINAL

__all__ = ["LoopAnalysis", "plant_bode", "loop_transfer", "analyse_baseline"]


def plant_bode(params=None, omega=None, ax=None):
    """Bode plot of ``T_m -> omega_m`` and ``T_m -> omega_l``.

    Parameters
    ----------
    params : dict, optional
        Plant parameters (default Table 2).
    omega : array_like, optional
        Frequencies in rad/s (default 1 to 1000).
    ax : array of matplotlib axes, optional
        Two axes (magnitude, phase) to draw into.

    Returns
    -------
    control.ControlPlot
        With vertical lines at the anti-resonance ``omega_a`` (zero pair of
        T_m -> omega_m) and the resonance ``omega_r`` (pole pair of both).
    """
    P = linear_plant(params)
    omega = np.logspace(0, 3, 2000) if omega is None else omega
    w_a, w_r = resonance_frequencies(params)
    chans = [P[P.output_labels.index(k), 0] for k in ("omega_m", "omega_l")]
    for sys, label in zip(chans, ("T_m -> omega_m", "T_m -> omega_l")):
        sys.name = label
    cplt = ct.bode_plot(chans, omega, ax=ax, label=list(
        ("T_m -> omega_m (motor)", "T_m -> omega_l (load)")),
        title="Two-mass plant" + (f", K_s = {params['K_s']:g} N m/rad"
                                  if params and "K_s" in params else ""))
    for a in np.ravel(cplt.axes):
        for w, name in ((w_a, "omega_a"), (w_r, "omega_r")):
            a.axvline(w, color="0.4", lw=0.8, ls="--")
    top = np.ravel(cplt.axes)[0]
    # the magnitude's unit: omega per torque
    top.set_ylabel("Magnitude [(rad/s)/(N m)]")
    # each frequency named beside its line at the top, level and boxed, the
    # anti-resonance's to the left of its line and the resonance's to the
    # right (they are a factor of 3 apart), the legend bottom left, where
    # no curve runs (the notch and the peak stay visible)
    for w, name, side in ((w_a, r"\omega_a", "right"),
                          (w_r, r"\omega_r", "left")):
        top.annotate(f"${name}$ = {w:.1f} rad/s", (w, 0.96), xycoords=(
            "data", "axes fraction"), xytext=(-4 if side == "right" else 4,
                                              0),
            textcoords="offset points", va="top", ha=side, fontsize=9,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7",
                  "alpha": 0.9})
    for a in np.ravel(cplt.axes):
        if a.get_legend() is not None:
            a.get_legend().set_loc("lower left")
    return cplt


def loop_transfer(controller="pid", K_s=K_S_NOMINAL, design=None):
    """Loop transfer function ``L(s)`` cut at the motor torque.

    Parameters
    ----------
    controller : {'pid', 'rrc'}
        Baseline.
    K_s : float, optional
        True shaft stiffness of the (linear) plant.
    design : PIDDesign or RRCDesign, optional
        Default: the tuning rule's result.

    Returns
    -------
    control.StateSpace
        SISO ``L(s) = -T_m / T_m_cut``: the plant driven by ``T_m_cut``,
        the controller's torque ``T_m`` fed back; closing it with unit
        negative feedback gives the loop.
    """
    blocks = _controller_blocks(controller, design)
    P = linear_plant({"K_s": K_s}, inputs=("T_m_cut", "T_L"))
    sys = ct.interconnect([P, *blocks], inplist=["T_m_cut"],
                          inputs=["T_m_cut"], outlist=["T_m"],
                          outputs=["T_m"], check_unused=False)
    lin = ct.linearize(sys, np.zeros(sys.nstates), [0.0]) \
        if not isinstance(sys, ct.StateSpace) else sys
    return -lin


def _controller_blocks(controller, design):
    if controller == "pid":
        return pid_blocks(design or tune_pid())
    if controller == "rrc":
        return rrc_blocks(design or tune_rrc())
    raise ValueError(f"controller={controller!r}; choose 'pid' or 'rrc'")


@dataclass(frozen=True)
class LoopAnalysis:
    """Margins and poles of one baseline at one K_s."""

    controller: str
    K_s: float
    gain_margin_up: float
    gain_margin_down: float
    phase_margin: float
    gain_crossover: float
    closed_loop_poles: np.ndarray
    stable: bool

    @property
    def gain_margins_db(self):
        """``(up, down)`` in dB: how much the loop gain may rise or fall
        before instability (the double-integrator plant with an integrating
        controller is conditionally stable, so both exist)."""
        return tuple(20 * np.log10(g) if np.isfinite(g) and g > 0 else
                     np.inf for g in (self.gain_margin_up,
                                      self.gain_margin_down))


def analyse_baseline(controller="pid", K_s_values=K_S_CHECKS,
                     design=None):
    """Gain/phase margins and closed-loop poles of a baseline.

    Parameters
    ----------
    controller : {'pid', 'rrc'}
        Baseline.
    K_s_values : sequence of float, optional
        True shaft stiffnesses (default the range ends and the nominal).
    design : PIDDesign or RRCDesign, optional
        Default: the tuning rule's result.

    Returns
    -------
    list of LoopAnalysis
        One per K_s, from ``control.stability_margins`` on ``L(s)`` (all
        phase crossings: the smallest factor by which the gain may rise,
        ``gain_margin_up``, and fall, ``gain_margin_down``; the phase margin
        and crossover python-control reports) and the eigenvalues of the
        closed loop ``feedback(L)``.
    """
    out = []
    for K_s in K_s_values:
        L = loop_transfer(controller, K_s, design)
        gms = np.atleast_1d(ct.stability_margins(L, returnall=True)[0])
        up = [g for g in gms if g > 1]
        down = [g for g in gms if 0 < g < 1]
        _, pm, _, _, wgc, _ = ct.stability_margins(L)
        poles = ct.feedback(L).poles()
        out.append(LoopAnalysis(
            controller, float(K_s), min(up) if up else np.inf,
            1.0 / max(down) if down else np.inf, float(pm), float(wgc),
            poles, bool(np.all(poles.real < 0))))
    return out
