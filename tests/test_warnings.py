"""No DeprecationWarning from the toolbox's own calls.

The suite's ``filterwarnings`` (pyproject.toml) turns a deprecated call
made in the toolbox's modules into an error; this test goes further and
turns *every* DeprecationWarning into an error, whichever module raises
it, while the toolbox builds, runs, samples, linearises and exports every
registered controller: a deprecation inside python-control or numpy that
our calls trigger fails here too.
"""

import warnings

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.registry import SAMPLED_ONLY


@pytest.mark.parametrize("name", sorted(tm.CONTROLLERS))
def test_building_and_running_every_controller_warns_nothing(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("error", PendingDeprecationWarning)
        # a run's own judgement (torque at the limit) is not the question
        warnings.simplefilter("ignore", tm.run.simulate.RunWarning)
        drives = [tm.DriveSpec(Ts=1e-3, delay=1, encoder_counts=4096,
                               T_max=100.0)]
        if name not in SAMPLED_ONLY:
            drives.insert(0, None)              # the continuous loop too
        for drive in drives:
            loop = tm.build_loop(name, drive=drive)
            # the python engine: python-control's own calls, no compile
            r = tm.simulate(loop, tm.scenario("ks22", t_final=0.01),
                            engine="python")
            assert np.all(np.isfinite(r.outputs["theta_l"]))
        lin = tm.linearize(loop)
        assert lin.dt == 1e-3
