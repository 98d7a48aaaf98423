"""Each metric against a closed-form case."""

import math

import numpy as np
import pytest

from twomass_ctrl.run import metrics as m

T = np.linspace(0.0, 5.0, 50001)          # dt = 1e-4 s
# trapezoidal rule on dt = 1e-4: relative error ~ dt^2 f''/12 -> 1e-8 level
RTOL = 1e-6


def test_pure_exponential_error():
    a, tau = 0.5, 0.4
    e = a * np.exp(-T / tau)
    end = math.exp(-5 / tau)
    assert m.iae(T, e) == pytest.approx(a * tau * (1 - end), rel=RTOL)
    assert m.ise(T, e) == pytest.approx(a**2 * tau / 2 * (1 - end**2),
                                        rel=RTOL)
    # int t a e^{-t/tau} = a tau^2 (1 - e^{-T/tau} (1 + T/tau))
    assert m.itae(T, e) == pytest.approx(
        a * tau**2 * (1 - end * (1 + 5 / tau)), rel=RTOL)
    # |e| <= band from t = tau ln(a/band), to the grid's resolution
    band = 1e-3
    assert m.settling_time(T, e, band) == pytest.approx(
        tau * math.log(a / band), abs=1e-4)
    assert m.first_entry_time(T, e, band) == m.settling_time(T, e, band)
    assert m.max_abs_after(T, e, 1.0) == pytest.approx(
        a * math.exp(-1 / tau), rel=1e-12)


def test_known_sinusoid():
    A, f = 0.35, 2.0
    u = A * np.sin(2 * np.pi * f * T)       # 10 whole periods
    assert m.rms(T, u) == pytest.approx(A / math.sqrt(2), rel=RTOL)
    assert m.energy(T, u) == pytest.approx(A**2 / 2 * 5.0, rel=RTOL)
    assert m.peak(T, u) == pytest.approx(A, rel=1e-8)
    # total variation: 4 A per period, f periods per second
    assert m.total_variation(T, u) == pytest.approx(4 * A * f, rel=1e-6)
    assert m.high_frequency_fraction(T, u, f_cut=50.0) < 1e-12
    # never settles into a band smaller than its amplitude; the run ends on
    # a zero crossing, in the band for 23 ms, which a dwell rules out
    assert m.settling_time(T, u, 0.1, min_dwell=0.1) == math.inf
    assert m.settling_time(T, u, 0.1) == pytest.approx(
        5.0 - math.asin(0.1 / A) / (2 * np.pi * f), abs=2e-4)


def test_high_frequency_fraction_of_a_two_tone_signal():
    # power splits as the squared amplitudes: 1^2 : 0.5^2
    u = np.sin(2 * np.pi * 3 * T) + 0.5 * np.sin(2 * np.pi * 200 * T)
    assert m.high_frequency_fraction(T, u, 50.0) == pytest.approx(
        0.25 / 1.25, rel=1e-6)


@pytest.mark.parametrize("call, match", [
    (lambda: m.iae([0, 1], [1.0]), "same length"),
    (lambda: m.rms([1, 0], [0, 0]), "strictly increasing"),
    (lambda: m.iae([0, 1, 2], [0.0, np.nan, 1.0]), r"not finite .* t = 1"),
    (lambda: m.max_abs_after(T, T, 9.0), "no sample at or after"),
    (lambda: m.high_frequency_fraction([0, 1, 3], [0, 1, 0]), "uniform"),
])
def test_bad_metric_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_summary_on_a_response(paper_runs):
    s = m.summary(paper_runs["ks22"])
    assert set(s) == set(m.METRICS)
    assert all(np.isfinite(v) or v == math.inf for v in s.values())
    with pytest.raises(ValueError, match="unknown signal name 'x9'"):
        paper_runs["ks22"].outputs["x9"]
