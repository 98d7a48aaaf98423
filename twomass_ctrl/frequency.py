"""Frequency-domain view of any closed loop, over the stiffness band.

Every loop of the toolbox (the SMC included) is linearised at rest with
``control.linearize``, names kept: the loop is cut at the motor torque,
the controller (every block but the plant) becomes ``K(s)`` from the four
plant states to ``T_m``, and the plant is the exact linear model
(:func:`twomass_ctrl.plant.linear_plant`) at each true ``K_s``. From them:

- the loop gain at the plant input ``L = -K P`` (cut at ``T_m``), its
  gain and phase margins, and the input sensitivity ``S = 1/(1 + L)``;
- the closed-loop disturbance response ``e_l / T_L`` (reference at rest);
- the closed-loop poles.

For the SMC this is the small-signal behaviour at rest: the switching term
contributes its slope ``k_m q_m 2/pi`` at ``s_m = 0`` with ``k_m = k_m0``
there (zero for Table 3's gains), and the SMDs their linear part. It says
nothing about large signals (a step, the saturation), which the time
domain shows. A sampled loop is analysed as its continuous design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from .plant import PLANT_PARAMS, STATES, linear_plant

__all__ = ["LoopFrequency", "loop_frequency", "controller_lti",
           "DEFAULT_OMEGA"]

#: Frequency grid of the analysis (rad/s).
DEFAULT_OMEGA = np.logspace(-1, 4, 400)


def controller_lti(loop):
    """The loop's controller linearised at rest: ``control.StateSpace``
    from the plant states (``theta_l`` ... ``omega_m``) to ``T_m``.

    Raises
    ------
    ValueError
        If the loop has no subsystem named ``plant`` or its controller
        does not produce ``T_m`` from the plant's states.
    """
    subs = list(getattr(loop, "syslist", []))
    if not any(s.name == "plant" for s in subs):
        raise ValueError(f"loop {loop.name!r} has no subsystem named "
                         "'plant' to cut the loop at")
    ctrl_blocks = [s for s in subs if s.name != "plant"]
    ext = [n for n in STATES + ["T_sp"] +
           list(loop.input_labels)
           if any(n in s.input_labels for s in ctrl_blocks)]
    ctrl = ct.interconnect(ctrl_blocks, inputs=ext, outputs=["T_m"],
                           check_unused=False, name="controller")
    lin = ct.linearize(ctrl, np.zeros(ctrl.nstates), np.zeros(ctrl.ninputs),
                       params=dict(loop.params))
    K_s = dict(loop.params).get("K_s", PLANT_PARAMS["K_s"])
    # T_sp read by a controller is K_s (theta_m - theta_l) of the plant
    D = np.zeros((len(ext), 4))
    for i, n in enumerate(ext):
        if n in STATES:
            D[i, STATES.index(n)] = 1.0
        elif n == "T_sp":
            D[i, 0], D[i, 2] = -K_s, K_s
    return ct.ss(lin.A, lin.B @ D, lin.C, lin.D @ D, inputs=STATES,
                 outputs=["T_m"], name="controller_lin")


@dataclass
class LoopFrequency:
    """Result of :func:`loop_frequency` for one loop.

    Attributes
    ----------
    K_s : numpy.ndarray
        True stiffnesses (N m/rad).
    omega : numpy.ndarray
        Frequencies (rad/s).
    dist : numpy.ndarray
        ``|e_l / T_L|`` (rad/(N m)), shape ``(len(K_s), len(omega))``.
    sens : numpy.ndarray
        ``|S|`` at the plant input, same shape.
    gain_margin, phase_margin, crossover : numpy.ndarray
        Per ``K_s``: gain margin (factor), phase margin (deg), gain
        crossover (rad/s); inf or nan where undefined.
    poles : list of numpy.ndarray
        Closed-loop poles per ``K_s``.
    """

    K_s: np.ndarray
    omega: np.ndarray
    dist: np.ndarray
    sens: np.ndarray
    gain_margin: np.ndarray
    phase_margin: np.ndarray
    crossover: np.ndarray
    poles: list = field(repr=False)

    @property
    def stable(self):
        """Per ``K_s``: every closed-loop pole in the open left half-plane."""
        return np.array([np.max(p.real) < 0 for p in self.poles])

    @property
    def worst_degree(self):
        """Smallest stability degree over the band (1/s)."""
        return float(min(-np.max(p.real) for p in self.poles))


def loop_frequency(loop, K_s_values=(21.0, 30.0, 39.0), omega=None,
                   params=None):
    """The loop's frequency-domain analysis over true stiffnesses.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A toolbox loop (or one with a subsystem ``plant`` and a ``T_m``).
    K_s_values : sequence of float, optional
        True stiffnesses (N m/rad).
    omega : array, optional
        Frequencies (rad/s), default :data:`DEFAULT_OMEGA`.
    params : dict, optional
        True plant parameters besides ``K_s`` (default the loop's).

    Returns
    -------
    LoopFrequency
    """
    w = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float)
    K = controller_lti(loop)
    Kfb = ct.ss(K.A, K.B, np.vstack([K.C, np.zeros_like(K.C)]),
                np.vstack([K.D, np.zeros_like(K.D)]), inputs=STATES,
                outputs=["T_m", "T_L"])
    base = {k: v for k, v in dict(loop.params).items() if k in PLANT_PARAMS}
    base.update(params or {})
    dist, sens, gm, pm, wc, poles = [], [], [], [], [], []
    for k in K_s_values:
        P = linear_plant({**base, "K_s": float(k)})[0:4, :]
        cl = ct.feedback(P, Kfb, sign=1)
        poles.append(np.asarray(cl.poles()))
        dist.append(np.abs(cl[0, 1](1j * w)).ravel())
        L = -K * P[:, 0]
        sens.append(np.abs(1.0 / (1.0 + L(1j * w))).ravel())
        g, p, _, _, c, _ = ct.stability_margins(L, returnall=False)
        gm.append(g if g is not None else math.inf)
        pm.append(p if p is not None else math.nan)
        wc.append(c if c is not None else math.nan)
    return LoopFrequency(np.asarray(K_s_values, dtype=float), w,
                         np.array(dist), np.array(sens), np.array(gm),
                         np.array(pm), np.array(wc), poles)
