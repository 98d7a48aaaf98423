"""Design for the user's drive: equal effort, cached by content, judged
by the file's requirements; and the recommendation's rule."""

import math

import numpy as np
import pytest

from twomass_ctrl.control.statefb import design_statefb
from twomass_ctrl.design import for_drive as dd
from twomass_ctrl.model.drive import DriveSpec
from twomass_ctrl.run import requirements as rq
from twomass_ctrl.run.drivefile import drive_file_text
from twomass_ctrl.studies.drive_report import report_for_drive

# a short duty on the paper's plant, sampled at 1 kHz (so the report has
# an ideal column), so the searches stay cheap
SHORT = """name = "short test duty"
[drive]
Ts = 1e-3
[requirements]
band = 1e-3
[duty]
step_times = [0.5, 1.4]
step_levels = [0.0, 0.5, 0.0]
duration = 2.2
"""


@pytest.fixture(scope="module")
def design():
    df = drive_file_text(SHORT)
    return dd.design_for_drive(df, families=("pid", "statefb"), budget=2,
                               seeds=(0, 1), workers=1)


def test_every_family_gets_the_same_budget_and_seeds(design):
    assert design.budget == 2 and design.seeds == (0, 1)
    for fam in ("pid", "statefb"):
        d = design.families[fam]
        assert set(d.seeds) == {0, 1}
        # the kept seed is the best, and no search ends worse than its rule
        assert d.value == min(d.seeds.values())
        assert d.value <= d.start_value
        assert d.spread >= 0
    runs = design.runs
    assert sorted((r["family"], r["seed"]) for r in runs) == [
        ("pid", 0), ("pid", 1), ("statefb", 0), ("statefb", 1)]
    assert all(len(r["history"]) == 3 for r in runs)   # start + budget


def test_the_design_is_cached_by_the_files_content(design):
    again = dd.design_for_drive(drive_file_text(SHORT), families=("pid",
                                "statefb"), budget=2, seeds=(0, 1))
    assert again.cached
    assert again.families["pid"].values == design.families["pid"].values
    other = drive_file_text(SHORT.replace("band = 1e-3", "band = 2e-3"))
    assert other.key != design.drive_file.key


def test_a_dask_client_gives_the_same_design(design):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1,
                                  processes=False) as cluster, \
            distributed.Client(cluster) as client:
        d = dd.design_for_drive(design.drive_file, families=("pid",),
                                budget=2, seeds=(0, 1), client=client,
                                cache=False)
    assert d.families["pid"].seeds == design.families["pid"].seeds
    assert d.families["pid"].values == design.families["pid"].values


def test_the_designed_loops_carry_their_designs(design):
    loops = design.loops()
    assert set(loops) == {"pid-designed", "statefb-designed"}
    v = design.families["statefb"].values
    K = design_statefb(**v, K_s_grid=(), Ts=1e-3).K       # placed in z
    p = loops["statefb-designed"].params
    assert p["K_thl_sfb"] == pytest.approx(K[0])
    assert p["omega_ol_sfb"] == pytest.approx(v["omega_ol"])
    assert loops["pid-designed"].params["Kp_pid"] == pytest.approx(
        design.families["pid"].values["Kp_pid"])


def test_the_rules_start_from_the_users_plant():
    slow = drive_file_text("[plant]\nJ_l = 0.5\n")
    fast = drive_file_text("")
    assert dd.statefb_rule(slow)["omega_c"] < dd.statefb_rule(fast)[
        "omega_c"]
    sampled = drive_file_text("[drive]\nTs = 1e-3\ndelay = 1\n")
    # the observers no faster than a quarter of 1/((delay + 1) Ts)
    assert dd.statefb_rule(sampled)["omega_ol"] == pytest.approx(125.0)
    assert dd.statefb_rule(sampled)["omega_c"] == pytest.approx(125.0 / 6)


def test_the_design_runs_are_not_the_reports(design):
    df = design.drive_file
    report = dd.report_scenarios(df)[0]
    held = {sc.name for sc in report}
    assert not held & set(dd.design_scenarios(df))
    # the report's stiffnesses: the design's ends and two it never saw
    seen = set(df.K_s_values(dd.DESIGN_K_S))
    ks = {sc.params["K_s"] for sc in report[:dd.REPORT_K_S]}
    assert ks - seen == {27.0, 33.0} and {21.0, 39.0} <= ks
    assert "held out" in next(sc for sc in report if sc.params["K_s"] ==
                              27.0).description


def test_the_report_on_the_drive_judges_by_the_files_numbers(design):
    res = report_for_drive(design.drive_file, design=design)
    assert res.requirement_values.band == 1e-3
    assert res.stress == ("steps-ideal K_s=30",)
    assert set(res.controllers) == {"pid-designed", "statefb-designed"}
    rec = res.recommendation()
    assert rec.startswith(("Recommended: ", "None meets every requirement"))
    rows = res.ranking()
    assert [r["controller"] for r in rows][0] in rec
    html = res.to_html()
    assert html.index("id='recommendation'") < html.index("id='conclusion'")
    assert "short test duty" in html
    # the ideal world's column: the paper's plant's shipped designs on the
    # ideal drive, judged by the same numbers on the same scenarios
    ideal = res.ideal
    assert ideal.controllers == res.controllers
    assert ideal.drive == DriveSpec(T_max=res.drive.T_max)
    assert ideal.scenarios == res.scenarios
    assert ideal.requirement_values == res.requirement_values
    assert "pid-searched (pid)" in res.settings["ideal designs"]
    assert "What the ideal world would say" in html
    assert "ideal drive:<br>meets all" in html
    assert {r["table"] for r in res.records()} >= {"ideal scenario",
                                                    "ideal requirement"}
    assert "What the ideal world would say" in repr(res)
    assert res.settings["designs"]["pid"]["seeds"] == {0: design.families[
        "pid"].seeds[0], 1: design.families["pid"].seeds[1]}


def test_design_for_drive_refuses_bad_input():
    df = drive_file_text("")
    with pytest.raises(ValueError, match="unknown family 'lqg'"):
        dd.design_for_drive(df, families=("lqg",))
    with pytest.raises(ValueError, match="budget = -1"):
        dd.design_for_drive(df, budget=-1)
    with pytest.raises(ValueError, match="seeds"):
        dd.design_for_drive(df, seeds=())
    with pytest.raises(ValueError, match="workers = 0"):
        dd.design_for_drive(df, workers=0)


# ------------------------------------------------- the recommendation
def _assessment(table):
    # {(controller, scenario): {key: (value, limit)}} -> assess()'s shape
    return {k: {q: (v, lim, v <= lim) for q, (v, lim) in row.items()}
            for k, row in table.items()}


def test_the_recommendation_is_the_largest_margin_among_those_that_pass():
    a = _assessment({
        ("a", "s1"): {"tracking": (1e-4, 2e-4), "shaft": (10.0, 100.0)},
        ("a", "s2"): {"tracking": (1.5e-4, 2e-4), "shaft": (10.0, 100.0)},
        ("b", "s1"): {"tracking": (1e-5, 2e-4), "shaft": (10.0, 100.0)},
        ("b", "s2"): {"tracking": (5e-5, 2e-4), "shaft": (50.0, 100.0)},
        ("c", "s1"): {"tracking": (1e-7, 2e-4), "shaft": (150.0, 100.0)},
        ("c", "s2"): {"tracking": (1e-7, 2e-4), "shaft": (10.0, 100.0)},
    })
    rows = rq.ranking(a, ["a", "b", "c"], ["s1", "s2"])
    # b: tightest room min(20, 4, 10, 2) = 2 (shaft on s2); a: 1.33;
    # c, the most accurate, fails the shaft and ranks last
    assert [r["controller"] for r in rows] == ["b", "a", "c"]
    assert rows[0]["margin"] == pytest.approx(2.0)
    assert rows[0]["binding"] == ("s2", "shaft")
    assert rows[2]["failures"] == [("s1", "shaft", 150.0, 100.0)]
    rec = rq.recommendation(a, ["a", "b", "c"], ["s1", "s2"])
    assert rec.startswith("Recommended: b: it meets every requirement")
    assert "2x room on its tightest (shaft on s2)" in rec


def test_with_no_pass_the_closest_is_named_with_its_failure():
    a = _assessment({
        ("a", "s"): {"tracking": (1e-3, 2e-4), "smooth": (0.5, 0.01)},
        ("b", "s"): {"tracking": (4e-4, 2e-4), "smooth": (0.001, 0.01)},
    })
    rec = rq.recommendation(a, ["a", "b"], ["s"])
    assert rec == ("None meets every requirement; closest: b, failing "
                   "tracking on s by 2x (0.0004 against 0.0002).")
    # a stress row is left out of the judgement
    a[("b", "t")] = {"tracking": (1.0, 2e-4, False)}
    a[("a", "t")] = {"tracking": (1e-5, 2e-4, True)}
    assert rq.ranking(a, ["a", "b"], ["s"])[0]["controller"] == "b"


def test_margins_of_unmeasurable_and_zero_values():
    assert rq._margin(math.nan, 1.0) == 0.0
    assert rq._margin(0.0, 0.01) == math.inf
    assert rq._margin(2.0, 1.0) == 0.5
    assert np.isclose(rq._margin(1e-5, 2e-4), 20.0)


def test_requirements_follow_the_numbers_given():
    req = rq.Requirements(band=1e-3, settling_time=0.5)
    reqs = {q.key: q for q in rq.requirement_list(req)}
    assert reqs["tracking"].limit(100.0) == 1e-3
    assert "0.5 s after the start" in reqs["tracking"].text
    assert "the drive file" in reqs["tracking"].source
    assert rq.REQUIREMENTS[0].limit(100.0) == 2e-4


def test_room_in_words():
    assert rq.room_text(2.7) == "2.7x room"
    assert rq.room_text(1 / 120) == "fails by 120x"
    assert rq.room_text(1 / 4600) == "fails by 4,600x"
    assert rq.room_text(math.inf) == "unbounded room"
    assert rq.room_text(0.0) == "not measurable"
