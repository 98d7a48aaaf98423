"""The FMI 2.0 C headers (FMI 2.0.1, 2-Clause BSD License, Modelica
Association Project "FMI"; ``LICENSE.txt`` here), vendored unchanged so
that :func:`twomass_ctrl.core.fmu.export_fmu` needs no FMI tool to write an FMU:
it copies them into the FMU's ``sources/`` and compiles against them."""
