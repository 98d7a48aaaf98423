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
    (:func:`~.tune_pid`). Anti-windup by back-calculation with tracking time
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
    degree as the PID (:func:`~.tune_rrc`). The feedforward torque is
    ``T_ref_ff = T_m_ff - (1 - K) T_sp_hat_ff``, with ``T_sp_hat_ff =
    g/(s + g) (T_sp_ff + B_m omega_m_ff)`` what the observer reports on the
    nominal trajectory, so the torque feedback returns exactly ``T_m_ff``
    there (the observer lags ``T_sp`` and lumps in ``B_m omega_m``; feeding
    ``T_sp_ff`` itself leaves a 1e-2 rad error). Both filters start at zero,
    as the observer does at rest. Observer bandwidth ``g``
    defaults to ``10 omega_r``; a slow observer (``g`` near ``omega_a``)
    destroys the placement (see :func:`~.rrc_speed_poles`).

The baselines are three modules of one job each, and this one is their
face (every name of theirs that a user reaches for):
:mod:`~twomass_ctrl.control.linear` (the nominal model, the feedforward,
the loop builder, the rules' shared measures),
:mod:`~twomass_ctrl.control.pid` and :mod:`~twomass_ctrl.control.rrc`.
"""

from .linear import (
    BANDWIDTH_MIN_DEGREE,
    BANDWIDTH_OMEGA,
    BASELINE_OUTPUTS,
    ROBUST_K_S,
    feedforward_block,
    stability_degree,
)
from .pid import (
    PID_BANDWIDTH,
    PID_SEARCHED,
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
    RRC_BANDWIDTH,
    RRC_SEARCHED,
    RRCDesign,
    rrc_blocks,
    rrc_design,
    rrc_fast_design,
    rrc_loop,
    rrc_searched_design,
    rrc_speed_poles,
    rrc_state_controller,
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
           "pid_design"]
