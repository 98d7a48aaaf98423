"""The drive: plant, reference and load signals, the implementation.

* :mod:`.plant`: the two-mass plant (Eqs. (1)-(2)), its nominal model,
  linearisation and resonances;
* :mod:`.signals`: the references and the load torque;
* :mod:`.drive`: the implementation of a controller on a drive
  (:class:`~.drive.DriveSpec`: sample period, delay, encoders, speed
  estimation, actuator, torque limit);
* :mod:`.frequency`: the frequency-domain measures of the plant and of any
  loop around it.
"""
