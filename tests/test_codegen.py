"""The generated module, read as text; the solver binding, read as a C
signature."""

import ctypes
import inspect
from pathlib import Path

import control as ct
import numpy as np
import pytest
from conftest import assert_golden

import twomass_ctrl as tm
from twomass_ctrl.core.engine import EngineError, flatten, solvers
from twomass_ctrl.core.engine.codegen import check_identifier

EXPECTED = Path(__file__).parent / "data" / "tiny_loop_generated.py.txt"


def _tiny_loop():
    # the plant driven by a lagged, scaled copy of its load torque: one
    # kernel block, one dynamic and one static LTI block, a loop input
    # that feeds two blocks
    lag = ct.ss([[-2.0]], [[2.0]], [[1.0]], [[0.0]], inputs="T_L",
                outputs="T_f", states="z", name="lag")
    gain = ct.ss([], [], [], [[-0.5]], inputs="T_f", outputs="T_m",
                 name="gain")
    return ct.interconnect([tm.plant(), lag, gain],
                           inplist=[["plant.T_L", "lag.T_L"]], inputs=["T_L"],
                           outlist=["theta_l", "T_m"],
                           outputs=["theta_l", "T_m"], name="tiny",
                           check_unused=False)


def test_generated_source_of_a_small_loop_is_the_expected_text():
    # pydy's way: the generated code is compared as text, so a change of
    # the generator shows up as a diff a reviewer reads (TWOMASS_REGENERATE=1
    # rewrites the file from this loop when the change is meant)
    source = inspect.getsource(flatten(_tiny_loop()).module)
    assert_golden(EXPECTED.name, source)


def test_generated_lines_name_blocks_and_signals():
    source = inspect.getsource(flatten(tm.smc_loop()).module)
    assert "U[11] = Y[5]  # lower_smc.u_l <- upper_smc.u_l" in source
    assert "p[18],  # k_m1" in source and "p[19],  # k_m3" in source
    assert "p[10])  # twist_max" in source
    # the perturbation probe feeds no derivative: the body evaluates it
    # for the outputs only, and returns before the updates when it does
    body = source[source.index("def rhs_c"):source.index("def rhs(")]
    probe = body.index("perturbation_output(")
    assert body.rfind("\n    if outputs:", 0, probe) > \
        body.rfind("\n    # upper_smc.output", 0, probe)
    assert "\n    perturbation_output(" not in body        # under the if
    assert body.index("        return") < body.index("plant_update(")


@pytest.mark.parametrize("text, dotted", [
    ("os.system('x')", True), ("a\nimport os", True), ("1abc", False),
    ("class", False), ("a.b", False), ("", True)])
def test_names_pasted_into_source_are_identifiers(text, dotted):
    with pytest.raises(EngineError, match="not a.*identifier"):
        check_identifier(text, "name", dotted=dotted)
    assert check_identifier("pkg.mod_1", "m", dotted=True) == "pkg.mod_1"


def test_cyrk_c_signature_is_the_one_bound():
    import CyRK.nb.numba_solver as ns
    solvers.check_signature(ns.solve_func_sig)      # the installed CyRK
    assert len(solvers.C_SIGNATURE) == 25
    # a release that changed one argument would be refused by name
    wrong = ctypes.CFUNCTYPE(ctypes.c_void_p, *[
        ctypes.c_int if name == "t_eval_len" else t
        for name, t in solvers.C_SIGNATURE])
    with pytest.raises(EngineError, match="another C signature"):
        solvers.check_signature(wrong)


@pytest.mark.parametrize("build", [
    lambda: tm.scenario("ks22").close(tm.smc_loop()),      # closed, rhs_c
    _tiny_loop])                                           # inputs: loop_into
def test_one_body_gives_python_controls_derivatives_and_outputs(build):
    # the generated body is the right-hand side or, with the parameter
    # vector's last slot set (in a copy: the packed vector stays the
    # right-hand side's), the outputs; both against python-control's own
    # interconnect of the same blocks, at a state off the equilibrium
    loop = build()
    flat = flatten(loop)
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.3, size=loop.nstates)
    u = rng.normal(size=loop.ninputs)
    p = flat.pack(flat.params)
    kept = p.copy()
    t = 0.37
    y = flat.module.outputs(t, x, u, p)
    dx = flat.module.rhs(t, x, u, p)
    assert p[-1] == 0.0 and np.array_equal(p, kept)
    np.testing.assert_allclose(y, loop.output(t, x, u), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(dx, loop.dynamics(t, x, u), rtol=1e-12,
                               atol=1e-12)
