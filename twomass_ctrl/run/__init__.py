"""Running a loop: scenarios, simulation, metrics, requirements.

* :mod:`.scenarios`: the paper's scenarios and the user's own;
* :mod:`.simulate`: :func:`~.simulate.simulate` on a scenario, on either
  engine, and :func:`~.simulate.precompile`;
* :mod:`.metrics`: the measures of a run, on true quantities;
* :mod:`.requirements`: what a drive demands of a run;
* :mod:`.drivefile`: a drive described in a TOML file;
* :mod:`.plotting`: a run's figures.
"""
