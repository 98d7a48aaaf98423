"""Property tests: whatever the input, a result without NaN or a clear error.

hypothesis draws parameter dicts (known and unknown keys; floats, ints,
bools, strings, NaN, inf, huge values), scenarios and command lines. The
only outcomes allowed are a response whose every output is finite, or a
``ValueError`` / ``EngineError`` / ``SimulationError`` with a message; any
other exception (a ``TypeError``, a ``KeyError``, a crash) fails.
Horizons are short (at most 30 ms) so that many examples fit the suite's
budget.

The drive API (``DriveSpec``, ``encoder``, ``speed_estimator``,
``actuator``) and the sweep API (``parse_distribution``, the
distributions, ``samples``, ``sweep``'s arguments) are drawn the same way,
without simulating: an input is accepted and gives finite, in-range values
(a loop that builds, samples inside their distribution's support, the
same for the same seed), or it is a ``ValueError`` that names the
offending argument, before any run.
"""

import io
import math
import re
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import twomass_ctrl as tm
from twomass_ctrl.cli import main
from twomass_ctrl.core.engine import EngineError
from twomass_ctrl.core.sampled import MAX_DELAY
from twomass_ctrl.model.drive import (
    gaussian_noise,
    quantise,
    speed_estimate,
    torque_rate,
)
from twomass_ctrl.studies import sweeps

CLEAR = (ValueError, EngineError, tm.SimulationError)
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


# ----------------------------------------------------------- the drive API
# Values no field should take silently: NaN, infinities, zero and negative
# numbers, ints beyond a float (10**400) or beyond a float's whole numbers
# (2**53 + 1), bools, strings, None, containers, numpy scalars.
NASTY = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1.5,
                     5e-324, 1.7e308, 2**53 + 1, 2**64, 10**400, -10**400,
                     True, False, None, "1e-3", "", [1e-3],
                     np.float64(math.nan), np.int64(-3), np.bool_(True)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**20, max_value=10**20))


def _names_one_of(err, keys):
    """The error's message names one of ``keys`` (as a whole word)."""
    event("refused")                   # --hypothesis-show-statistics
    msg = str(err)
    assert any(re.search(rf"(?<![\w.]){re.escape(k)}(?!\w)", msg)
               for k in keys), (sorted(keys), msg)


DRIVE_FIELDS = {
    "Ts": st.one_of(st.none(), st.floats(1e-5, 1e-2), NASTY),
    "delay": st.one_of(st.integers(0, MAX_DELAY),
                       st.integers(MAX_DELAY + 1, 10**30), NASTY),
    "encoder_counts": st.one_of(st.none(), st.integers(1, 2**20), NASTY),
    "noise_std": st.one_of(st.just(0.0), st.floats(0.0, 1e-3), NASTY),
    "seed": st.one_of(st.integers(0, 2**53), NASTY),
    "speed_filter": st.one_of(st.floats(0.0, 1e-2), NASTY),
    "T_max": st.one_of(st.just(math.inf), st.floats(0.1, 1e3), NASTY),
    "slew_rate": st.one_of(st.just(math.inf), st.floats(1.0, 1e6), NASTY),
    "tau_torque": st.one_of(st.just(0.0), st.floats(0.0, 1e-2), NASTY),
}


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.fixed_dictionaries({}, optional=DRIVE_FIELDS))
def test_any_drive_spec_builds_a_loop_or_names_its_field(kwargs):
    try:
        spec = tm.DriveSpec(**kwargs)
    except ValueError as err:
        _names_one_of(err, kwargs)
        return
    # accepted: every field in its range, and the loop builds on it
    assert spec.Ts is None or (math.isfinite(spec.Ts) and spec.Ts > 0)
    assert 0 <= spec.delay <= MAX_DELAY
    assert spec.encoder_counts is None or 1 <= spec.encoder_counts <= 2**53
    assert 0 <= spec.seed <= 2**53
    for key in ("noise_std", "speed_filter", "tau_torque"):
        assert 0 <= float(getattr(spec, key)) < math.inf, key
    for key in ("T_max", "slew_rate"):
        assert float(getattr(spec, key)) > 0, key    # NaN fails too
    assert spec.describe()
    loop = tm.pid_loop(drive=spec)
    assert loop.drive == spec
    # the torque command is delayed by one held copy per sample
    assert sum("_buf" in s for s in loop.state_labels) == spec.delay


@settings(max_examples=100, deadline=None, derandomize=True)
@given(kwargs=st.fixed_dictionaries({}, optional={
    "signal": st.sampled_from(["theta_l", "theta_m", "", None, 5]),
    "counts": st.one_of(st.none(), st.integers(1, 2**20), NASTY),
    "noise_std": st.one_of(st.just(0.0), st.floats(0.0, 1e-3), NASTY),
    "seed": st.one_of(st.integers(0, 2**53), NASTY),
    "channel": st.one_of(st.integers(0, 3), NASTY),
    "Ts": st.one_of(st.none(), st.floats(1e-5, 1e-2), NASTY),
    "name": st.sampled_from([None, "enc", "", 5]),
}), theta=st.floats(-1e3, 1e3), k=st.integers(0, 10**6))
def test_any_encoder_reads_within_half_a_count_or_names_its_argument(
        kwargs, theta, k):
    try:
        blk = tm.encoder(**kwargs)
    except ValueError as err:
        _names_one_of(err, kwargs)
        return
    counts = kwargs.get("counts") or 0
    Ts = kwargs.get("Ts") or 1.0
    y = float(blk.output(k * Ts, np.zeros(0), np.array([theta]))[0])
    assert math.isfinite(y)
    if not kwargs.get("noise_std"):
        half = math.pi / counts if counts else 0.0
        assert abs(y - theta) <= half * (1 + 1e-9) + 1e-12 * abs(theta)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(theta=st.one_of(st.floats(-1e3, 1e3), st.floats(-1e300, 1e300)),
       counts=st.one_of(st.integers(1, 2**20), st.integers(1, 2**53)))
def test_quantise_reads_the_nearest_count_at_any_angle(theta, counts):
    # numba's math.floor gives an int64: beyond 2**63 counts it wrapped
    # (quantise(1e300, 4096) was -1.4e16)
    y = quantise(theta, float(counts))
    assert abs(y - theta) <= math.pi / counts * (1 + 1e-9) + 1e-15 * abs(theta)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**53), channel=st.integers(0, 2**53),
       k=st.integers(0, 2**62))
def test_encoder_noise_is_finite_and_repeatable(seed, channel, k):
    a = gaussian_noise(seed, channel, k)
    assert math.isfinite(a) and a == gaussian_noise(seed, channel, k)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(kwargs=st.fixed_dictionaries({"signal": st.sampled_from(
    ["theta_l_meas", "theta_m_meas", "", None, 5]),
    "Ts": st.one_of(st.floats(1e-5, 1e-2), NASTY)}, optional={
    "tau": st.one_of(st.just(0.0), st.floats(0.0, 1e-2), NASTY),
    "output": st.sampled_from([None, "w", "", 5]),
    "name": st.sampled_from([None, "speed", "", 5])}),
    theta=st.floats(-1e3, 1e3), prev=st.floats(-1e3, 1e3),
    w=st.floats(-1e6, 1e6))
def test_any_speed_estimator_is_finite_or_names_its_argument(kwargs, theta,
                                                             prev, w):
    try:
        blk = tm.speed_estimator(**kwargs)
    except ValueError as err:
        _names_one_of(err, kwargs)
        return
    assert blk.Ts == float(kwargs["Ts"]) and blk.nstates == 4
    tau = float(kwargs.get("tau", 0.0))
    for primed in (0.0, 1.0):
        v = speed_estimate(theta, prev, w, primed, tau, blk.Ts)
        assert not math.isnan(v)
        # finite wherever the backward difference is (a filter of tau =
        # 1e-320 s read inf: its rate (raw - w)/tau overflowed)
        if abs(theta - prev) <= 1e300 * blk.Ts:
            assert math.isfinite(v), (theta, prev, w, primed, tau, blk.Ts)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(theta=st.floats(-1e3, 1e3), prev=st.floats(-1e3, 1e3),
       w=st.floats(-1e6, 1e6), tau=st.one_of(st.floats(0.0, 1e-2),
                                              st.floats(0.0, 1e-300)),
       Ts=st.floats(1e-6, 1e-2))
def test_the_speed_filter_stays_between_its_start_and_the_difference(
        theta, prev, w, tau, Ts):
    raw = (theta - prev) / Ts
    v = speed_estimate(theta, prev, w, 1.0, tau, Ts)
    lo, hi = min(w, raw), max(w, raw)
    assert lo - 1e-9 * abs(lo) <= v <= hi + 1e-9 * abs(hi), (v, w, raw)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(kwargs=st.fixed_dictionaries({}, optional={
    "T_max": st.one_of(st.just(math.inf), st.floats(0.1, 1e3), NASTY),
    "slew_rate": st.one_of(st.just(math.inf), st.floats(1.0, 1e6), NASTY),
    "tau": st.one_of(st.just(0.0), st.floats(1e-5, 1e-2), NASTY),
    "command": st.sampled_from(["T_m_cmd", "", None, 5]),
    "output": st.sampled_from(["T_m", "", None, 5]),
    "name": st.sampled_from(["actuator", None, "", 5]),
}), cmd=st.floats(-1e6, 1e6), T_a=st.floats(-1e3, 1e3))
def test_any_actuator_limits_the_torque_or_names_its_argument(kwargs, cmd,
                                                              T_a):
    try:
        blk = tm.actuator(**kwargs)
    except ValueError as err:
        _names_one_of(err, kwargs)
        return
    T_max = float(kwargs.get("T_max", math.inf))
    slew = float(kwargs.get("slew_rate", math.inf))
    tau = float(kwargs.get("tau", 0.0))
    assert blk.nstates == (1 if tau > 0 else 0)
    if tau == 0:
        y = float(blk.output(0.0, np.zeros(0), np.array([cmd]))[0])
        assert -T_max <= y <= T_max and not math.isnan(y)
    else:
        rate = torque_rate(cmd, T_a, T_max, slew, tau)
        assert -slew <= rate <= slew and not math.isnan(rate)


def test_a_delay_no_drive_has_is_refused_at_once(tmp_path):
    # delay=1000 at Ts = 1 ms used to compile a 1000-slot delay line for
    # more than 14 minutes (the generated code shifts it slot by slot)
    for bad in (MAX_DELAY + 1, 1000, 10**30):
        match = rf"delay = {bad} must be a whole number of samples in \[0, 16\]"
        with pytest.raises(ValueError, match=match):
            tm.DriveSpec(Ts=1e-3, delay=bad)
        with pytest.raises(ValueError, match=match):
            tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3, delay=bad))
        with pytest.raises(ValueError, match=match):
            tm.sampled(tm.actuator(), 1e-3, delay=bad)
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        code = main(["simulate", "--controller", "pid", "--t-final", "0.01",
                     "--Ts", "1e-3", "--delay", "1000",
                     "--csv", str(tmp_path / "run.csv")])
    assert code == 2 and "delay = 1000" in err.getvalue()
    assert not (tmp_path / "run.csv").exists()


def test_the_longest_delay_builds_and_a_run_within_it_sees_no_command():
    loop = tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3, delay=MAX_DELAY))
    assert sum("_buf" in s for s in loop.state_labels) == MAX_DELAY
    # the delay line starts empty: a run of fewer than MAX_DELAY samples
    # applies no torque at all (python engine: nothing to compile)
    r = tm.simulate(loop, tm.scenario("ks22", t_final=0.01), engine="python")
    assert np.all(np.asarray(r.outputs["T_m"]) == 0.0)


# ----------------------------------------------------------- the sweep API
DISTRIBUTIONS = (sweeps.Uniform, sweeps.LogUniform, sweeps.Normal,
                 sweeps.Choice, sweeps.Grid)
#: Words an error about a distribution may name it by.
DIST_WORDS = ("distribution", "low", "high", "mean", "std", "value",
              "values", "Uniform", "LogUniform", "Normal", "Choice", "Grid")
NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-1e3, 1e3), NASTY)
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "", "x", " 3 ", "-0",
                     "1e-320", "1_0", "0x10"]))
DIST_TEXT = st.one_of(
    st.tuples(st.sampled_from(["uniform", "loguniform", "normal", "choice",
                               "grid", "Uniform", " normal ", "", "bogus"]),
              st.lists(NUMBER_TEXT, max_size=5)).map(
        lambda kv: ":".join([kv[0], *kv[1]])),
    NUMBER_TEXT, st.text(max_size=12))
NOT_TEXT = st.sampled_from([None, True, 10**400, math.nan, 5, 2.5, [1],
                            b"uniform:1:2", ("uniform", 1, 2)])


def _is_count(v, low=1):
    return (isinstance(v, (int, np.integer)) and not isinstance(v, bool)
            and v >= low)


def _dist_of(entry):
    """The distribution a space entry stands for (as the sweep reads it)."""
    if isinstance(entry, str):
        return sweeps.parse_distribution(entry)
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        return sweeps.Grid((entry,))
    return entry


def _in_support(dist, x):
    assert isinstance(x, float) and math.isfinite(x), (dist, x)
    if isinstance(dist, sweeps.Choice):
        assert x in dist.values, (dist, x)
    else:
        assert dist.low <= x <= dist.high, (dist, x)


def _draws_in_support(dist, sampler):
    """Samples of ``dist``: in its support, finite, and the same for the
    same seed (or a ``ValueError`` naming it, for one whose draws cannot
    be held)."""
    if sampler == "grid" and not isinstance(dist, sweeps.Choice):
        sampler = "lhs"
    n = None if sampler == "grid" else 8
    try:
        sets = sweeps.samples({"x": dist}, n, sampler, 7)
    except ValueError as err:
        _names_one_of(err, ("space", "x", *DIST_WORDS))
        return
    assert len(sets) == (len(dist.values) if n is None else n)
    for s in sets:
        _in_support(dist, s["x"])
    assert sets == sweeps.samples({"x": dist}, n, sampler, 7)


SAMPLER = st.sampled_from(sweeps.SAMPLERS)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.one_of(DIST_TEXT, NOT_TEXT), SAMPLER)
def test_any_distribution_text_parses_into_its_support_or_is_named(
        text, sampler):
    try:
        dist = sweeps.parse_distribution(text)
    except ValueError as err:
        _names_one_of(err, DIST_WORDS)
        return
    assert isinstance(dist, DISTRIBUTIONS)
    _draws_in_support(dist, sampler)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.one_of(
    st.tuples(st.sampled_from([sweeps.Uniform, sweeps.LogUniform]),
              st.lists(NUMBER, min_size=2, max_size=2)),
    st.tuples(st.just(sweeps.Normal), st.lists(NUMBER, min_size=2,
                                               max_size=4)),
    st.tuples(st.sampled_from([sweeps.Choice, sweeps.Grid]), st.one_of(
        st.lists(NUMBER, max_size=4).map(lambda v: [v]),
        NASTY.map(lambda v: [v])))), SAMPLER)
def test_any_distribution_samples_inside_its_support_or_names_a_field(
        cls_args, sampler):
    cls, args = cls_args
    try:
        dist = cls(*args)
    except ValueError as err:
        _names_one_of(err, DIST_WORDS)
        return
    _draws_in_support(dist, sampler)


GOOD_DISTS = [sweeps.Uniform(21, 39), sweeps.LogUniform(1e-4, 1e-2),
              sweeps.Normal(0.0, 1.0, -2.0, 3.0), sweeps.Choice((1, 2)),
              sweeps.Grid((0.5, 1.5, 2.5)), "uniform:0:1", "grid:1:2", 3.0]
GOOD_DIST = st.sampled_from(GOOD_DISTS)


def _good_samples_call(space, n, sampler, seed):
    """Whether ``samples(space, n, sampler, seed)`` must be accepted."""
    if not (isinstance(space, dict) and space and
            all(any(v is d for d in GOOD_DISTS) for v in space.values())
            and _is_count(seed, low=0)):
        return False
    if sampler == "grid":
        levels = all(isinstance(_dist_of(v), sweeps.Choice)
                     for v in space.values())
        return levels and n is None
    return sampler in sweeps.SAMPLERS and _is_count(n) and n <= 6


#: Run counts no sweep can take. Only ones refused (or failing) at once
#: before the bound on n exists: a count such as 10**8 is drawn, then
#: held as 10**8 dicts (10 GB), so none between 10**7 and 10**11 is here.
BAD_N = st.one_of(
    st.sampled_from([10**12, 2**63, 10**400, 0, -1, True, False, 2.0, "3",
                     None, math.nan, math.inf, np.int64(-3), [4]]),
    st.integers(-10**20, 0))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(args=st.fixed_dictionaries({
    "space": st.dictionaries(st.sampled_from(["K_s", "J_l", "x"]),
                             GOOD_DIST, min_size=1, max_size=3),
    "n": st.one_of(st.none(), st.integers(1, 6)),
    "sampler": st.sampled_from(sweeps.SAMPLERS),
    "seed": st.integers(0, 2**64)}),
       bad=st.one_of(st.none(), st.one_of(
           st.tuples(st.just("space"), st.one_of(NASTY, st.dictionaries(
               st.sampled_from(["K_s", "x"]), st.one_of(DIST_TEXT, NASTY),
               max_size=2))),
           st.tuples(st.just("n"), BAD_N),
           st.tuples(st.just("sampler"), st.sampled_from(
               ["LHS", "", None, 1])),
           st.tuples(st.just("seed"), NASTY))))
def test_any_samples_lie_in_their_support_and_repeat_or_name_the_argument(
        args, bad):
    if bad is not None:
        args = {**args, bad[0]: bad[1]}
    space, n, sampler, seed = (args[k] for k in ("space", "n", "sampler",
                                                 "seed"))
    try:
        sets = sweeps.samples(space, n, sampler, seed)
    except ValueError as err:
        assert not _good_samples_call(space, n, sampler, seed), err
        keys = list(space) if isinstance(space, dict) else []
        _names_one_of(err, ["space", "n", "sampler", "seed", "grid", *keys])
        return
    # accepted: the arguments were good ones
    assert sampler in sweeps.SAMPLERS
    assert not isinstance(seed, bool) and seed >= 0
    dists = {k: _dist_of(v) for k, v in space.items()}
    if sampler == "grid":
        assert n is None or (not isinstance(n, bool) and n == len(sets))
        assert len(sets) == math.prod(len(d.values) for d in dists.values())
    else:
        assert not isinstance(n, bool) and 1 <= n <= 6 and len(sets) == n
    for s in sets:
        assert list(s) == list(space)
        for k, x in s.items():
            _in_support(dists[k], x)
    assert sets == sweeps.samples(space, n, sampler, seed)


SWEEP_SC = tm.scenario("ks22", t_final=0.02)


#: sweep()'s run arguments: good values, and bad ones of each (the
#: sweep's space is continuous, so the grid sampler is a bad one).
SWEEP_GOOD = {
    "n": st.integers(1, 6),
    "sampler": st.sampled_from(["lhs", "sobol", "random"]),
    "seed": st.one_of(st.integers(0, 2**64), st.just(10**400)),
    "workers": st.one_of(st.none(), st.integers(1, 4)),
    "chunk_size": st.one_of(st.none(), st.integers(1, 5), st.just(10**400)),
    "keep_worst": st.one_of(st.none(), st.tuples(st.just("IAE"),
                                                 st.integers(0, 3))),
    "executor": st.just("threads"),
    "client": st.none(),
}
SWEEP_BAD = {
    "n": [0, -1, 10**12, 2**63, 10**400, True, 2.0, "3", None, math.nan],
    # (no count between 10**7 and 10**11: see BAD_N)
    "sampler": ["grid", "LHS", "", None, 3],
    "seed": [-1, True, 1.5, "0", None, math.nan],
    "workers": [0, -1, True, 1.5, "2", math.nan, math.inf],
    "chunk_size": [0, -1, True, 1.5, "2", math.nan],
    "keep_worst": [5, ("IAE",), ("IAE", -1), ("IAE", "2"), ("IAE", 2.5),
                   ("IAE", True), ("nope", 2), ("IAE", 1, 2), ("IAE", None)],
    "executor": ["Threads", "bogus", None, 5],
    "client": [5, True, [1]],
}


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kwargs=st.fixed_dictionaries(SWEEP_GOOD),
       bad=st.one_of(st.none(), st.sampled_from(sorted(SWEEP_BAD)).flatmap(
           lambda k: st.tuples(st.just(k), st.sampled_from(SWEEP_BAD[k])))))
def test_sweep_arguments_are_checked_before_any_run(monkeypatch, kwargs,
                                                    bad):
    """Good arguments run (without simulating: ``_run_chunk`` replaced);
    one bad one is a ``ValueError`` naming it before any run."""
    chunks = []

    def no_simulation(payload, token, items, trace_signals=()):
        # the runs, without running: one row per item, as _run_chunk's
        chunks.append(len(items))
        return [{"run": run, "controller": c,
                 "param_hash": sweeps._param_hash(p), **p, "status": "ok",
                 "fail_time": math.nan, "message": "", "IAE": float(run),
                 **({"_trace": {"time": [0.0], "e_l": [0.0]}}
                    if trace_signals else {})}
                for run, c, p in items]
    monkeypatch.setattr(sweeps, "_run_chunk", no_simulation)
    if bad is not None:
        kwargs = {**kwargs, bad[0]: bad[1]}
    n = kwargs.pop("n")
    try:
        result = tm.sweep(LOOP, SWEEP_SC, {"K_s": sweeps.Uniform(21, 39)}, n,
                          metrics=["IAE"], progress=False, **kwargs)
    except ValueError as err:
        assert bad is not None, f"good arguments refused: {err}"
        _names_one_of(err, [bad[0]])
        assert chunks == [], "refused after runs had started"
        return
    assert bad is None, f"accepted {bad[0]} = {bad[1]!r}"
    assert len(result.rows) == n and sum(chunks) == n
    if kwargs["chunk_size"]:
        assert max(chunks) <= kwargs["chunk_size"]
    if kwargs["keep_worst"]:
        assert len(result.traces) == min(n, kwargs["keep_worst"][1])
