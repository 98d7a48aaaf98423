"""The worst-case search, the tuned preset and the reaching condition."""

import math

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.design import smc_tuning as tuning
from twomass_ctrl.run.metrics import max_abs_after, settling_time


def test_search_is_deterministic_for_a_seed():
    kw = dict(budget=3, seed=7, K_s_values=(21.0, 39.0), horizon=0.3)
    a, b = tuning.search(**kw), tuning.search(**kw)
    assert a.gains == b.gains and a.history == b.history
    assert len(a.history) == 4                     # start + 3 candidates
    assert all(x >= y for x, y in zip(a.history, a.history[1:]))
    c = tuning.search(**{**kw, "seed": 8})
    assert c.history != a.history or c.gains != a.gains
    # ties of Remark 4 and k_m3 = k_m1 hold in the result
    g = a.gains
    assert g["tau_3"] == g["tau_2"] and g["gamma_3"] == g["gamma_2"]
    assert g["k_m3"] == g["k_m1"] >= 450.0


def test_evaluate_paper_gains_do_not_settle():
    ev = tuning.evaluate("paper", K_s_values=(21.0, 39.0), horizon=1.0)
    # with k_l = 1 the error is still ~0.2 rad at 1 s: unsettled, scored
    # above the horizon
    assert all(math.isinf(v) for v in ev.settling.values())
    assert ev.worst > 1.0 and not ev.diverged


# The tuned preset's claim, as the README and the claims table state it:
# worst-case settling to |e_l| <= 2e-4 rad over K_s in [21, 39].
# The safe preset (SMD headroom, k_m0 floor): measured 0.282 s worst.
TUNED_WORST_SETTLING = 0.29


@pytest.mark.parametrize("K_s", list(np.linspace(21, 39, 7)) + [22.0, 26.0])
def test_tuned_preset_meets_its_stated_worst_case(K_s):
    r = tm.simulate(tm.smc_loop("tuned"), "ks22", params={"K_s": K_s})
    e = r.outputs["e_l"]
    assert settling_time(r.time, e, 2e-4, 0.5) <= TUNED_WORST_SETTLING
    assert max_abs_after(r.time, e, TUNED_WORST_SETTLING) <= 2e-4


@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_reaching_condition_holds_along_runs(gains):
    # k_m1 = k_m3 >= 450 >= |Delta c1| = |Delta c2| over [21, 39]; Eq. 27
    # is strict: Table 3's k_m = 450|x1| + 450|x3| is 0 at rest, where
    # delta_m is 0 too, so the paper's gains have a zero margin there and
    # do not "hold"; the tuned preset's floor k_m0 > 0 does
    for rep in tuning.reaching_check(gains, (21.0, 30.0, 39.0)):
        assert rep.min_margin >= 0
        assert rep.holds == (gains == "tuned")
        if rep.K_s != 30.0:
            assert rep.min_ratio >= 1.0


def test_reaching_condition_fails_when_k_m_is_too_small():
    g = {"k_m1": 100.0, "k_m3": 100.0}
    reps = tuning.reaching_check(g, (21.0,))
    assert not reps[0].holds and reps[0].min_ratio < 1


def test_bad_search_budget():
    with pytest.raises(ValueError, match="budget = -1 must be"):
        tuning.search(budget=-1)


def test_every_smc_search_walks_one_space_with_its_remedies():
    from twomass_ctrl.design import search as design
    assert design._SMC_SPACE is tuning.SEARCH_SPACE
    # the remedies of the piecewise limit cycle bound every search
    assert tuning.SEARCH_SPACE["k_m0"][0] >= 500.0
    assert tuning.SEARCH_SPACE["k_o2"][0] >= 2000.0
    # the paper's start (k_m0 = 0, k_o2 = 100) is clipped into the space,
    # without a log(0)
    with np.errstate(divide="raise"):
        r = tuning.search(budget=0, K_s_values=(30.0,), horizon=0.05)
    assert r.gains["k_m0"] == pytest.approx(500.0)
    assert r.gains["k_o2"] == pytest.approx(2000.0) == r.gains["k_o3"]
