"""The comparison report: one call, one command, every number consistent."""

import json
import math
import re
from html.parser import HTMLParser

import pytest

from twomass_ctrl.cli import main
from twomass_ctrl.control.smc_loop import LOOP_INPUTS
from twomass_ctrl.run.metrics import METRICS
from twomass_ctrl.studies import report


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    res = report.compare(["smc", "pid", "rrc"], ["ks22"],
                         robust_K_s=[21.0, 39.0], t_final=2.0,
                         progress=False, sweep_n=6)
    res.write(out)
    return out, res


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.values, self.urls, self.tags = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if "data-value" in a:
            self.values.append(a["data-value"])
        for key in ("src", "href"):
            if key in a:
                self.urls.append(a[key])


def test_files_are_written_and_html_is_self_contained(small):
    out, _ = small
    for name in ("report.html", "metrics.csv", "metrics.json"):
        assert (out / name).stat().st_size > 0
    text = (out / "report.html").read_text()
    p = _Collect()
    p.feed(text)
    assert p.tags.count("img") >= 3
    # every image is embedded; no external resource anywhere
    assert all(u.startswith(("data:image/png;base64,", "#")) for u in p.urls)
    assert any(u == "#conclusion" for u in p.urls)     # table of contents
    assert not re.search(r"https?://", text)


def test_an_unbounded_gain_reads_inf_not_not_reached(small):
    # the SMC's twist_max = inf is a bound that is not there; "not reached"
    # is the settling time's word for inf, not the settings'
    _, res = small
    settings = res._settings_html()
    assert "twist_max = inf" in settings
    assert "not reached" not in settings


def test_every_number_in_the_html_is_in_metrics_json(small):
    out, res = small
    data = json.loads((out / "metrics.json").read_text())
    # strict JSON: an infinite value (never settled) is null there
    values = {r["value"] for r in data["records"] if r["value"] is not None}
    nulls = any(r["value"] is None for r in data["records"])
    p = _Collect()
    p.feed((out / "report.html").read_text())
    assert p.values
    for v in p.values:
        assert float(v) in values or (float(v) == float("inf") and nulls)
    # and the CSV holds the same records
    import csv
    with open(out / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(data["records"])


def test_summary_is_per_scenario_and_best_is_strict(small):
    _, res = small
    summ = res.summary()
    for s in res.scenarios:
        for c in res.controllers:
            assert summ[s][c]["RMS e_l"] == res.metrics[(c, s)]["RMS e_l"]
    stars = res.best()
    a = res.requirements()
    passing = {s: [c for c in res.controllers
                   if all(p for _, _, p in a[(c, s)].values())]
               for s in res.scenarios}
    for (s, m), c in stars.items():
        # a star only among those that pass, and only with a 10 % lead
        assert c in passing[s]
        assert all(summ[s][o][m] * (1 - report.STAR_MARGIN) > summ[s][c][m]
                   for o in passing[s] if o != c)
    for s in res.scenarios:
        if len(passing[s]) == 1:
            assert all((s, m) in stars for m in report.SUMMARY_METRICS)
        if not passing[s]:
            assert not any(k[0] == s for k in stars)
    assert res._repr_html_().count("&#9733;") == len(stars)


def test_robustness_covers_every_K_s(small):
    _, res = small
    for c in res.controllers:
        assert [k for k, _, _ in res.robustness[c]] == [21.0, 39.0]


def test_diverged_runs_are_shown_as_diverged(monkeypatch, tmp_path):
    # a controller whose robustness run diverges: reported with its time
    import control as ct

    import twomass_ctrl as tm
    # x' = 5 x + theta_ref crosses the divergence limit near t = 4.5 s;
    # it drives the plant (K_s, which the robustness pass sets) with 0
    unstable = ct.ss([[5.0]], [[1.0, 0, 0, 0]], [[1.0], [0.0]],
                     [[0.0] * 4, [0.0] * 4], inputs=LOOP_INPUTS,
                     outputs=["e_l", "T_m"], name="u")
    loop = ct.interconnect([unstable, tm.plant()], inplist=LOOP_INPUTS,
                           inputs=LOOP_INPUTS, outlist=["e_l"],
                           outputs=["e_l"], check_unused=False)
    monkeypatch.setitem(report.CONTROLLERS, "bad", "diverging test rig")
    orig = report.build_loop
    monkeypatch.setattr(report, "build_loop", lambda c, **k: loop
                        if c == "bad" else orig(c, **k))
    res = report.compare(["bad"], [], robust_K_s=[30.0], progress=False)
    (k, v, d), = res.robustness["bad"]
    assert v is None and 4.0 < d < 5.0
    assert "diverged at" in res._robust_table()


def test_to_pandas(small):
    pytest.importorskip("pandas")
    _, res = small
    df = res.to_pandas()
    assert df.loc[("pid", "ks22"), "IAE"] == res.metrics[("pid", "ks22")][
        "IAE"]
    assert set(METRICS) <= set(df.columns)


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "smc,lqr"], "unknown controller 'lqr'"),
    (["--scenarios", "ks99"], "unknown scenario 'ks99'"),
    (["--K-s", "21,-1"], "every value must be a finite number > 0"),
    (["--t-final", "1"], "need a horizon of at least 2 s"),
])
def test_bad_report_options_exit_2(tmp_path, capsys, argv, message):
    assert main(["report", "--out", str(tmp_path / "r"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r" / "report.html").exists()


def test_unwritable_report_dir(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["report", "--out", str(f)]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_existing_report_is_replaced_whole(small, tmp_path):
    out, res = small
    before = (out / "report.html").read_text()
    res.write(out)                          # rewrite: same content, no temp
    assert (out / "report.html").read_text() == before
    assert not [p for p in out.iterdir() if p.name.startswith(".report-")]


def test_cli_report_short(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", "--out", str(out), "--controllers", "smc,rrc",
                 "--scenarios", "ks26", "--K-s", "none", "--t-final",
                 "2"]) == 0
    text = capsys.readouterr().out
    # one wall time: the number printed is the one in the HTML
    m = re.search(r"runs (\d+\.\d) s \(as in the report\)", text)
    assert m and f"robustness runs in {m.group(1)} s" in \
        (out / "report.html").read_text()
    assert "T_max = 100 N m" in (out / "report.html").read_text()


def test_robustness_sweep_section(small):
    out, res = small
    sw = res.sweep
    assert sw.controllers == ["smc", "pid", "rrc"]
    assert len({r["run"] for r in sw.rows}) == 6
    text = (out / "report.html").read_text()
    assert "<h2 id='sweep'>Robustness sweep</h2>" in text
    assert "sweep CDF" in text
    # the table's percentiles are the sweep's
    import numpy as np
    ok = [r["peak|T_m|"] for r in sw.rows if r["controller"] == "pid"
          and r["status"] == "ok"]
    assert sw.percentiles("peak|T_m|")["pid"][90] == np.percentile(ok, 90)
    rows = [r for r in res.records() if r["table"] == "sweep"]
    assert {r["controller"] for r in rows} == {"smc", "pid", "rrc"}


def test_sweep_can_be_skipped(tmp_path):
    res = report.compare(["rrc"], [], robust_K_s=[], progress=False,
                         sweep_n=0)
    assert res.sweep is None
    with pytest.raises(ValueError, match="sweep_n = -1 must be"):
        report.compare(["rrc"], [], progress=False, sweep_n=-1)


def test_the_json_files_are_strict(small):
    # no bare Infinity or NaN: a strict parser reads them (null instead)
    out, _ = small

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    data = json.loads((out / "metrics.json").read_text(),
                      parse_constant=refuse)
    # what null means is said in the schema note, not as a record of data
    assert list(data) == ["schema", "settings", "records"]
    assert "infinite or undefined" in data["schema"]["null"]


def test_compare_takes_the_users_loops_and_scenarios(tmp_path):
    import twomass_ctrl as tm
    from twomass_ctrl.run.metrics import summary
    drive = tm.DriveSpec(Ts=1e-4, T_max=100.0)
    mine = tm.smc_loop("tuned", drive=drive)
    stiff = tm.scenario("ks22", K_s=24)
    # (the frequency analysis of a sampled loop has its own tests)
    res = tm.compare({"mine": mine, "PID": "pid"}, ["ks22", stiff],
                     robust_K_s=[], t_final=2.0, progress=False, sweep_n=0,
                     drive=drive, frequency=False)
    assert res.drives["PID"] == drive
    assert res.controllers == ["mine", "PID"]
    assert res.scenarios == ["ks22", "ks22 (K_s=24)"]
    ref = summary(tm.simulate(mine, tm.scenario("ks22", K_s=24,
                                                t_final=2.0)))
    assert res.metrics[("mine", "ks22 (K_s=24)")] == ref
    assert "K_s = 24" in res.settings["scenarios"]["ks22 (K_s=24)"]
    res.write(tmp_path / "rep")
    assert res.plot("ks22 (K_s=24)") is not None


@pytest.mark.parametrize("controllers, scenarios, match", [
    ({"x": 3}, ["ks22"], "neither a controller name nor"),
    (["nope"], ["ks22"], "unknown controller 'nope'"),
    (["pid"], [22], "neither a name nor a twomass_ctrl.Scenario"),
    (["pid"], ["ks99"], "unknown scenario 'ks99'"),
])
def test_compare_refuses_what_it_cannot_run(controllers, scenarios, match):
    import twomass_ctrl as tm
    with pytest.raises(ValueError, match=match):
        tm.compare(controllers, scenarios, robust_K_s=[], progress=False,
                   sweep_n=0)


def _chromium():
    import shutil
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_report_renders_in_a_browser_without_overflow(small, tmp_path):
    # a real headless browser at 1280 px: nothing makes the page scroll
    # sideways (wide tables scroll inside their own box), every image fits
    import subprocess
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium on this machine (.ci/run installs it from "
                    "the system's packages when it can)")
    out, _ = small
    page = (out / "report.html").read_text()
    probe = ("<script>window.onload=function(){var d=document."
             "documentElement,w=d.clientWidth,bad=[];"
             "document.querySelectorAll('img').forEach(function(i){"
             "if(i.getBoundingClientRect().right>w+1)bad.push('img');});"
             "document.title='W'+d.scrollWidth+'/'+w+' bad'+bad.length;};"
             "</script>")
    test_page = tmp_path / "probe.html"
    test_page.write_text(page.replace("</body>", probe + "</body>"))
    args = [exe, "--headless", "--no-sandbox", "--disable-gpu",
            "--window-size=1280,2000", "--virtual-time-budget=5000"]
    shot = tmp_path / "report.png"
    try:
        dom = subprocess.run(args + ["--dump-dom", test_page.as_uri()],
                             capture_output=True, text=True, timeout=120)
        subprocess.run(args + [f"--screenshot={shot}", test_page.as_uri()],
                       capture_output=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as err:
        pytest.skip(f"chromium did not run here: {err}")
    m = re.search(r"<title>W(\d+)/(\d+) bad(\d+)</title>", dom.stdout)
    if m is None:
        pytest.skip("chromium ran but executed no script: "
                    + dom.stderr.strip().splitlines()[-1:][0]
                    if dom.stderr.strip() else "no output")
    scroll, width, bad = map(int, m.groups())
    assert width >= 1200 and scroll <= width and bad == 0
    from PIL import Image
    with Image.open(shot) as im:
        assert im.size[0] == 1280


@pytest.mark.parametrize("ratio, text", [
    (7.345, "7.3"), (1.0, "1"), (123.0, "120"), (96.0, "96"),
    (4567.0, "4,600"), (math.inf, "inf")])
def test_a_ratio_in_a_sentence_has_no_exponent(ratio, text):
    from twomass_ctrl.run.requirements import _ratio
    assert _ratio(ratio) == text
