"""The linear baselines' common parts: the nominal model, the flatness
feedforward, the loop builder and the design rules' shared measures.

The PID (:mod:`~twomass_ctrl.control.pid`) and the RRC
(:mod:`~twomass_ctrl.control.rrc`) are designed on the *nominal* linear
plant (Table 2, K_s = 30) by the rules their modules state, built from
python-control blocks (``ss``, summing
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
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.optimize

from ..core.blocks import (
    check_params,
    output_specs,
)
from ..core.engine.discrete import mark_sampled
from ..model.drive import implement
from ..model.frequency import MODULUS_MARGIN, loop_measures
from ..model.plant import (
    NOMINAL_PARAMS,
    NOMINAL_SPECS,
    flatness_matrix,
)
from ..model.signals import REFERENCE_OUTPUTS
from ..paper import k_s_grid

__all__ = ["ROBUST_K_S", "BASELINE_OUTPUTS", "stability_degree",
           "feedforward_block", "BANDWIDTH_MIN_DEGREE", "BANDWIDTH_OMEGA"]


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


# ------------------------------------------ the bandwidth-maximising rules
#: Smallest stability degree the bandwidth rules accept (1/s): no
#: closed-loop mode slower than a 1 s time constant on any K_s of the band
#: (without it the integral action drifts to a barely damped slow mode).
BANDWIDTH_MIN_DEGREE = 1.0
#: Frequency grid of the bandwidth rules (rad/s; above 3e3 rad/s nothing
#: of these loops changes).
BANDWIDTH_OMEGA = np.logspace(-1, 3.5, 250)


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


def _baseline_loop(options, controller_blocks, outputs):
    """The plant of ``options`` (:class:`~twomass_ctrl.control.options.LoopOptions`)
    and the controller blocks, implemented on its drive
    (:func:`twomass_ctrl.model.drive.implement`) and closed; inputs the
    reference and its derivatives and ``T_L``."""
    drive = options.drive
    controller, notes = implement(controller_blocks, drive)
    blocks = [options.plant(), *controller]
    inputs = REFERENCE_OUTPUTS + ["T_L"]
    loop = ct.interconnect(blocks, inplist=inputs, inputs=inputs,
                           outlist=output_specs(blocks, outputs),
                           outputs=outputs, check_unused=False,
                           name=options.name)
    loop.drive, loop.implementation_notes = drive, notes
    return mark_sampled(loop)
