"""The controllers and their closed loops.

* :mod:`.smc`: the back-stepping SMC's upper and lower laws;
* :mod:`.estimators`: the SMPE and the SMDs;
* :mod:`.smc_loop`: the paper's loop (:func:`~.smc_loop.smc_loop`) and the
  SMC's gain presets;
* :mod:`.discrete_smc`: the implicit (backward-Euler) sliding-mode laws for
  a sampled drive;
* :mod:`.pid`, :mod:`.rrc`: the PID and the resonance-ratio control, their
  design rules and loops; :mod:`.linear`: what they share;
  :mod:`.baselines`: the face of the three;
* :mod:`.statefb`: full-state feedback with extended-state observers;
* :mod:`.registry`: every controller by name (:func:`~.registry.build_loop`).
"""
