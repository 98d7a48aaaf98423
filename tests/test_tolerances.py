"""Absolute tolerances per state, on every engine path."""

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.core.engine import flatten
from twomass_ctrl.core.engine.integrate import DEFAULT_ATOL

SHORT = tm.scenario("ks22", t_final=0.2)
# the python engine (python-control, scipy, in Python at every step): a
# shorter run
BRIEF = tm.scenario("ks22", t_final=0.02)


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("drive", [None, tm.DriveSpec(Ts=1e-4)],
                         ids=["continuous", "sampled"])
def test_a_mapping_of_the_default_is_the_scalar_default(engine, drive):
    # the plumbing: every state at the default, named one by one, is the
    # run with the scalar, bit for bit (continuous: CyRK's per-state atols
    # or scipy's; sampled: the engine's own Radau over the integrated
    # states only)
    loop = tm.build_loop("smc", drive=drive)
    sc = SHORT if engine == "compiled" else BRIEF
    states = flatten(sc.close(loop)).state_labels
    a = tm.simulate(loop, sc, engine=engine)
    b = tm.simulate(loop, sc, engine=engine,
                    atol={s: DEFAULT_ATOL for s in states})
    np.testing.assert_array_equal(a.outputs, b.outputs)
    # and a value that differs is used (the plant's states are integrated
    # on every path; the sampled drive's estimators step at samples). On
    # the compiled sampled path the plant is affine between samples: its
    # Newton solve has no convergence test and every step ends on a sample,
    # so the motor speed's atol changes nothing there (1e-2 and 1e-14
    # alike, measured); a tight one on the load angle does (it scales the
    # error control and the Jacobian's increment)
    changed = {"plant_omega_m": 1e-2} if drive is None or \
        engine == "python" else {"plant_theta_l": 1e-14}
    c = tm.simulate(loop, sc, engine=engine, atol=changed)
    assert not np.array_equal(a.outputs, c.outputs)


def test_a_loose_derivative_estimate_keeps_the_plant_accurate():
    # the tuned loop at rtol 1e-8: with smd3_v (the estimate of u_l'') held
    # to 1e-3 instead of 1e-8 the load angle stays within 1e-9 rad of the
    # uniformly tight run (measured 4e-11), in a fraction of its steps
    # (docs/engines-measured.md)
    loop = tm.smc_loop("tuned")
    tight = tm.simulate(loop, SHORT, rtol=1e-8)
    loose = tm.simulate(loop, SHORT, rtol=1e-8, atol={"smd3_v": 1e-3})
    i = list(tight.output_labels).index("theta_l")
    assert np.abs(tight.outputs[i] - loose.outputs[i]).max() < 1e-9


@pytest.mark.parametrize("atol, match", [
    ({"smd4_v": 1e-3}, r"atol names 'smd4_v', not a state of .*smd3_v"),
    ({"smd3_v": 0.0}, r"atol\['smd3_v'\] = 0.0 must lie in \(0, 1\)"),
    ({"smd3_v": "1e-3"}, r"atol\['smd3_v'\] = '1e-3' must lie"),
    ({}, r"atol = \{\} names no state"),
    (2.0, r"atol = 2.0 must lie in \(0, 1\)"),
])
def test_bad_tolerances_are_named(atol, match):
    with pytest.raises(ValueError, match=match):
        tm.simulate(tm.smc_loop(), SHORT, atol=atol)
