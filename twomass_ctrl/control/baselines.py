"""Linear baselines: PID position control and resonance-ratio control (RRC).

This module is the face of three modules of one job each, with every
public name of theirs:

* :mod:`~twomass_ctrl.control.pid`: the PID's law, block, design rules
  (robust, bandwidth, searched) and loop;
* :mod:`~twomass_ctrl.control.rrc`: the resonance-ratio control's (Hori
  1999) observer, blocks, design rules and loop;
* :mod:`~twomass_ctrl.control.linear`: what both share: the nominal model,
  the two-degree-of-freedom flatness feedforward, the loop builder, the
  robust rules' stiffness grid and the bandwidth rules' measure.

Both are designed on the nominal linear plant by stated rules and run
around the same plant block, reference and load torque as the SMC.
"""

from .linear import (
    BANDWIDTH_MIN_DEGREE,
    BANDWIDTH_OMEGA,
    BASELINE_OUTPUTS,
    FF_OUTPUTS,
    ROBUST_K_S,
    feedforward_block,
    stability_degree,
)
from .pid import (
    PID_BANDWIDTH,
    PID_SEARCHED,
    PID_SPECS,
    ROBUST_PID,
    PIDDesign,
    pid_block,
    pid_blocks,
    pid_controller_ss,
    pid_design,
    pid_fast_design,
    pid_law,
    pid_loop,
    pid_searched_design,
    pid_state_controller,
    tune_pid,
)
from .rrc import (
    ROBUST_RRC,
    RRC_BANDWIDTH,
    RRC_SEARCHED,
    RRC_TRACKING_FACTOR,
    RRCDesign,
    rrc_blocks,
    rrc_design,
    rrc_fast_design,
    rrc_loop,
    rrc_searched_design,
    rrc_speed_poles,
    rrc_state_controller,
    rrc_tracking_time,
    tune_rrc,
)

__all__ = ["BASELINE_OUTPUTS", "ROBUST_K_S", "PIDDesign", "RRCDesign",
           "tune_pid", "tune_rrc", "feedforward_block", "pid_law", "pid_block",
           "pid_controller_ss", "pid_blocks", "rrc_blocks", "pid_loop",
           "rrc_loop", "rrc_speed_poles", "stability_degree", "rrc_design",
           "PID_SEARCHED", "RRC_SEARCHED", "pid_searched_design",
           "rrc_searched_design", "pid_fast_design", "rrc_fast_design",
           "PID_BANDWIDTH", "RRC_BANDWIDTH", "BANDWIDTH_MIN_DEGREE",
           "BANDWIDTH_OMEGA", "pid_state_controller", "rrc_state_controller",
           "pid_design", "ROBUST_PID", "ROBUST_RRC", "PID_SPECS", "FF_OUTPUTS",
           "rrc_tracking_time", "RRC_TRACKING_FACTOR"]
