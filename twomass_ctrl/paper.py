"""The paper's facts, in one place: tables, ranges, claims.

*"Robust Controller Design for Flexible Joint Based on Back-Stepping
Approach"* (the paper this toolbox implements). Every module that needs one
of these numbers imports it from here; none types it again. Where the text
is ambiguous the reading notes shipped as ``docs/paper-notes.md`` decide,
and each constant below says which.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TABLE2", "TABLE3", "K_M_COEFFICIENT", "K_S_RANGE", "K_S_NOMINAL",
           "K_S_CHECKS",
           "k_s_grid", "LOAD_TORQUE_AMPLITUDE", "LOAD_TORQUE_FREQUENCY",
           "DISTURBANCE_BOUND", "TRACKING_BAND", "TRACKING_CLAIM_TIME",
           "S_M_CLAIM_TIME"]

#: Table 2: nominal two-mass parameters, SI units (N m/rad, kg m^2,
#: N m s/rad).
TABLE2 = {"K_s": 30.0, "J_m": 0.02, "J_l": 0.165, "B_m": 0.002,
          "B_l": 0.007}

#: Table 3: controller and observer gains. Remark 4: ``tau_3 = tau_2``,
#: ``gamma_3 = gamma_2``; Table 3 gives ``k_o2 = k_o3``.
TABLE3 = {"k_l": 1.0, "lambda_l": 25.0, "lambda_m": 25.0, "q_m": 34.0,
          "k_o1": 150.0, "gamma_1": 50.0, "tau_1": 1e-3,
          "k_o2": 100.0, "gamma_2": 50.0, "tau_2": 1e-3,
          "k_o3": 100.0, "gamma_3": 50.0, "tau_3": 1e-3}

#: Section V: ``k_m = 450 |x1| + 450 |x3|``; 450 is also the bound of
#: ``|Delta c1| = |Delta c2| = |K_s - 30|/J_m`` over :data:`K_S_RANGE`.
K_M_COEFFICIENT = 450.0

#: Section V: the true shaft stiffness lies in [21, 39] N m/rad.
K_S_RANGE = (21.0, 39.0)
#: Table 2's stiffness, the controller's nominal model.
K_S_NOMINAL = TABLE2["K_s"]
#: Where designs and frequency analyses are checked: the range's ends and
#: the nominal stiffness.
K_S_CHECKS = (K_S_RANGE[0], K_S_NOMINAL, K_S_RANGE[1])

#: Section V: ``T_L = 0.35 sin(2 pi t)`` N m.
LOAD_TORQUE_AMPLITUDE = 0.35
LOAD_TORQUE_FREQUENCY = 1.0

#: Table 4's bound on ``|d| = |T_L|/J_l`` (it matches ``|T_L| <= 0.5`` N m, not
#: the 0.35 N m of the simulations; the notes keep it as a parameter).
DISTURBANCE_BOUND = 3.03

#: Fig. 10's claim: the load follows the reference within
#: :data:`TRACKING_CLAIM_TIME` and stays within this band after (rad).
TRACKING_BAND = 2e-4
#: The time of Fig. 10's claim (s).
TRACKING_CLAIM_TIME = 0.3
#: Fig. 4's claim: s_m reaches zero in under this time (s).
S_M_CLAIM_TIME = 0.06


def k_s_grid(n: int) -> tuple:
    """``n`` true stiffnesses evenly over :data:`K_S_RANGE`, ends included.

    Parameters
    ----------
    n : int
        Number of values, at least 2.

    Returns
    -------
    tuple of float

    Examples
    --------
    >>> from twomass_ctrl.paper import k_s_grid
    >>> k_s_grid(5)
    (21.0, 25.5, 30.0, 34.5, 39.0)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n = {n!r} must be an integer >= 2")
    return tuple(float(k) for k in np.linspace(*K_S_RANGE, int(n)))
