"""Property tests: whatever the input, a result without NaN or a clear error.

hypothesis draws parameter dicts (known and unknown keys; floats, ints,
bools, strings, NaN, inf, huge values), scenarios and command lines. The
only outcomes allowed are a response whose every output is finite, or a
``ValueError`` / ``EngineError`` / ``SimulationError`` with a message; any
other exception (a ``TypeError``, a ``KeyError``, a crash) fails.
Horizons are short (at most 30 ms) so that many examples fit the suite's
budget.
"""

import io
import math
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import twomass_ctrl as tm
from twomass_ctrl.cli import main

CLEAR = (ValueError, tm.EngineError, tm.SimulationError)
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

LOOP = tm.smc_loop()
KEYS = sorted(LOOP.params) + ["K_S", "bogus", "tau_4"]
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.integers(min_value=-10, max_value=10**6), st.booleans(),
    st.sampled_from(["22", "", "nan", None, [1.0], {"a": 1}]))


def _outcome(fn):
    try:
        r = fn()
    except CLEAR as err:
        assert str(err), "an error without a message"
        return err
    for name in r.output_labels:
        assert np.all(np.isfinite(r.outputs[name])), name
    return r


@SETTINGS
@given(st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=3))
def test_any_params_give_a_finite_result_or_a_clear_error(params):
    _outcome(lambda: tm.simulate(LOOP, tm.scenario("ks22", t_final=0.02),
                                 params=params, max_steps=20_000))


@SETTINGS
@given(name=st.sampled_from(["ks22", "piecewise", "piecewise-smooth",
                             "nope", ""]),
       t_final=st.one_of(st.floats(min_value=-1, max_value=0.03),
                         st.sampled_from([math.nan, math.inf, True, "1"])),
       dt=st.one_of(st.floats(min_value=-1e-3, max_value=0.05),
                    st.sampled_from([math.nan, 0.0])),
       K_s=st.one_of(st.floats(min_value=-50, max_value=100),
                     st.sampled_from([math.nan, math.inf])))
def test_any_scenario_gives_a_finite_result_or_a_clear_error(name, t_final,
                                                             dt, K_s):
    def run():
        sc = tm.scenario(name, t_final=t_final, dt=dt, K_s=K_s)
        return tm.simulate(LOOP, sc, max_steps=20_000)
    _outcome(run)


OPTIONS = {
    "--scenario": st.sampled_from(["ks22", "ks36", "piecewise", "bad"]),
    "--controller": st.sampled_from(["smc", "smc-tuned", "pid", "rrc",
                                     "lqr"]),
    "--K-s": st.sampled_from(["22", "-1", "abc", "nan", "1e9", "0"]),
    "--t-final": st.sampled_from(["0.02", "0", "-1", "inf", "x"]),
    "--gains": st.sampled_from(["paper", "tuned", "bogus"]),
    "--feedforward": st.sampled_from(["on", "off", "maybe"]),
    "--rtol": st.sampled_from(["1e-6", "2", "0"]),
    "--method": st.sampled_from(["Radau", "RK45", "Euler"]),
    "--engine": st.sampled_from(["auto", "compiled", "gpu"]),
}


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(sorted(OPTIONS)), st.just(None),
                       max_size=4).flatmap(
    lambda keys: st.fixed_dictionaries({k: OPTIONS[k] for k in keys})))
def test_any_command_line_exits_0_or_2_without_traceback(tmp_path, options):
    argv = ["simulate", "--t-final", "0.02"]
    for k, v in options.items():
        argv += [k, v]
    out = tmp_path / "run.csv"
    argv += ["--csv", str(out)]
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:           # argparse's own refusals
            code = exc.code
    assert code in (0, 2), (argv, err.getvalue())
    assert "Traceback" not in err.getvalue()
    if code == 0:
        data = np.loadtxt(out, delimiter=",", skiprows=1)
        assert np.all(np.isfinite(data))
    else:
        assert err.getvalue().count("\n") >= 1
        out.unlink(missing_ok=True)


@pytest.mark.parametrize("bad", [[1.0, 2.0], (("K_s", 1),), "K_s=22", 3])
def test_params_that_are_not_a_dict(bad):
    with pytest.raises(ValueError, match="params must be a dict"):
        tm.simulate(LOOP, tm.scenario("ks22", t_final=0.01), params=bad)
