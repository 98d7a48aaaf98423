"""The sample program (what one sample instant does) and its three
printers: the python engine's executor, the numba emitter and the C
emitter. Each printer is held to the program, and each one's text for a
small sampled loop is compared with a golden file (pydy's way: a change of
a printer is a diff a reviewer reads; regenerate the files with
``TWOMASS_REGENERATE=1 python -m pytest tests/test_program.py`` when the
change is meant)."""

import inspect
import re
from pathlib import Path

import control as ct
import numpy as np
import pytest
from conftest import assert_golden

import twomass_ctrl as tm
from twomass_ctrl.core.blocks import BlockSystem, Kernel, jit
from twomass_ctrl.core.engine import LoopStructure, flatten
from twomass_ctrl.core.engine import schedule as schedule_module
from twomass_ctrl.core.engine.program import Output, Step
from twomass_ctrl.core.engine.schedule import python_sample, sample_plan
from twomass_ctrl.core.export import export_c

DATA = Path(__file__).parent / "data"
TS = 1e-3


@jit
def _integ_output(t, x, u, y):
    y[0] = x[0]


@jit
def _integ_update(t, x, u, dx):
    dx[0] = u[0]


def _tiny_sampled_loop():
    # the plant under a sampled chain: an integrator of the load torque
    # (explicit Euler, no delay), an exactly discretised lag (the step
    # map) and a gain one sample late
    integ = BlockSystem(Kernel(output=_integ_output, update=_integ_update),
                        params={}, param_specs={}, inputs=["T_L"],
                        outputs=["z"], states=["z"], name="integ")
    lag = ct.ss([[-20.0]], [[20.0]], [[1.0]], [[0.0]], inputs="z",
                outputs="T_f", states="w", name="lag")
    gain = ct.ss([], [], [], [[-0.5]], inputs="T_f", outputs="T_m",
                 name="gain")
    return ct.interconnect(
        [tm.plant(), tm.sampled(integ, TS), tm.sampled(lag, TS),
         tm.sampled(gain, TS, delay=1)],
        inplist=[["plant.T_L", "integ.T_L"]], inputs=["T_L"],
        outlist=["theta_l", "T_m"], outputs=["theta_l", "T_m"],
        name="tiny_sampled", check_unused=False)


@pytest.fixture(scope="module")
def loop():
    return _tiny_sampled_loop()


@pytest.fixture(scope="module")
def c_source(loop, tmp_path_factory):
    """The exported C of the small loop."""
    folder = tmp_path_factory.mktemp("c")
    return export_c(loop, TS, folder, prefix="tiny").source.read_text()


def _program(loop):
    s = LoopStructure.of(loop)
    return s, sample_plan(s).program


# ------------------------------------------------------------ the program
def test_the_program_of_a_small_sampled_loop(loop):
    s, program = _program(loop)
    names = {op.name: op for op in program.outputs}
    # phase 1 in signal order: the integrator before the lag it feeds, the
    # lag before the gain; the plant (no feedthrough) anywhere before
    order = [op.name for op in program.outputs]
    assert order.index("integ") < order.index("lag") < order.index("gain")
    assert names["plant"] == Output(0, "plant", (), None, 0)
    assert names["gain"].delay == 1 and names["integ"].delay == 0
    assert [st.name for st in program.steps] == ["integ", "lag", "gain"]
    rules = {st.name: st.rule for st in program.steps}
    assert rules == {"integ": "euler", "lag": "discrete", "gain": None}
    assert program.step(s.leaves.index(next(
        leaf for leaf in s.leaves if leaf.name == "gain"))) == Step(
        3, "gain", 2, 1, 0, 1, 1, None, TS)
    assert_golden("tiny_sampled.program.txt", "\n".join(program.describe()) + "\n")


def test_the_c_printer_sees_only_the_sampled_blocks(c_source):
    # phase 1 of the C step evaluates the sampled blocks alone: the plant
    # is outside the controller, its signals the step's inputs
    c = c_source
    phase1 = c[c.index("/* phase 1"):c.index("/* phase 2")]
    assert "plant" not in phase1 and "in->T_L" in phase1
    called = re.findall(r"(?:Y_(\w+)\[i\] = s->x|, Y_(\w+), )", phase1)
    assert [a or b for a, b in called] == ["integ", "lag", "gain"]


# -------------------------------------------------------------- printers
def test_the_numba_printer_follows_the_program(loop):
    s, program = _program(loop)
    source = inspect.getsource(flatten(loop).module)
    body = source[source.index("def sample_c"):]
    phase1, phase2 = body.split("# phase 2")
    # phase 1: a due flag per sampled output, in the program's order
    marks = re.findall(r"if due\[(\d)\]:  # (\w+) samples", phase1)
    assert marks == [(str(op.due), op.name) for op in program.outputs
                     if op.sampled]
    gain = next(st for st in program.steps if st.name == "gain")
    buf = s.x_off[gain.leaf] + gain.n_held        # its delay line's y[k-1]
    assert f"= x[{buf}]  # gain applies y[k-1]" in phase1
    # copies element by element, no slice assignment (numba's general
    # broadcasting would cost about half the module's compile time)
    assert not re.search(r"^\s*\w+\[[^]]*:[^]]*\] = ", source, re.M)
    # phase 2: a step per sampled block, in order, each by its rule
    steps = re.findall(r"if due\[(\d)\]:  # (\w+): Ts", phase2)
    assert steps == [(str(st.due), st.name) for st in program.steps]
    assert "# explicit Euler" in phase2 and "# the step map" in phase2
    assert "# y[k] stored" in phase2 and "# held output" in phase2
    assert_golden("tiny_sampled_generated.py.txt", source)


def test_the_c_printer_follows_the_program(loop, c_source):
    s, program = _program(loop)
    c = c_source
    step = c[c.index("/* phase 2"):c.index("/* the applied outputs")]
    blocks = re.findall(r"/\* (\w+): ", step)
    assert blocks == [st.name for st in program.steps]
    # one call of a law a sample: without delay the held output is phase
    # 1's; with one, y[k] is its law on all its inputs, stored
    assert "= Y_integ[i];  /* held output */" in step
    assert "= Y_lag[i];  /* held output */" in step
    assert "= YK[i];  /* y[k] stored */" in step
    assert "_integ_output(" not in step       # the law once, in phase 1
    assert_golden("tiny_sampled.c.txt", c)


def test_the_python_printer_executes_the_program(loop, monkeypatch):
    s, program = _program(loop)
    plan = sample_plan(s)
    calls = []
    real_out = schedule_module.ctlapi.out

    def out(leaf, *args):
        calls.append(("output", leaf.name))
        return real_out(leaf, *args)
    monkeypatch.setattr(schedule_module.ctlapi, "out", out)
    for leaf in s.leaves:
        if isinstance(leaf, tm.core.sampled.SampledSystem):
            for what in ("applied_output", "sample"):
                def wrapped(*a, _f=getattr(leaf, what), _n=leaf.name,
                            _w=what):
                    calls.append(("output" if _w == "applied_output"
                                  else "step", _n))
                    return _f(*a)
                monkeypatch.setattr(leaf, what, wrapped)
    python_sample(s, plan, 0.0, np.zeros(s.x_off[-1]), 0)
    assert calls == [("output", op.name) for op in program.outputs] + \
        [("step", st.name) for st in program.steps]


def test_the_python_and_numba_printers_take_one_sample_alike(loop):
    # one sample from an arbitrary state: the python executor and the
    # generated sample_into agree to rounding (the kernels are the same
    # functions; python-control's LTI output is a matrix product)
    s, program = _program(loop)
    flat = flatten(loop)
    x = np.linspace(-0.3, 0.7, s.x_off[-1])
    ref = python_sample(s, sample_plan(s), 0.0, x, 0)
    got = x.copy()
    flat.module.sample_into(0.0, got, flat.pack(loop.params),
                            np.ones(len(program.steps), dtype=np.int64))
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-15)
    assert not np.array_equal(ref, x)        # the sample did something
