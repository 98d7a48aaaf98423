"""Figures 4-16 and the claims table come from the simulations."""

import json

import numpy as np
import pytest

from twomass_ctrl import reproduce as rp
from twomass_ctrl.metrics import max_abs_after, settling_time


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    return out, rp.reproduce(out, presets=("paper",), sign_horizon=0.3)


def test_every_figure_is_written_with_its_data(reproduction, paper_runs):
    out, rep = reproduction
    assert sorted(rep.figures) == list(range(4, 17))
    for number, (paths, data) in rep.figures.items():
        assert [p.name for p in paths] == [f"fig{number:02d}.png",
                                          f"fig{number:02d}.svg"]
        for p in paths:
            assert p.stat().st_size > 5000         # a drawn figure, not blank
        name = rp.FIGURES[number][0]
        run = paper_runs[name]
        # the plotted arrays are the simulated signals
        for label, y in data.items():
            if label in ("time",):
                np.testing.assert_array_equal(y, run.time)
            elif label.startswith("theta_l"):
                np.testing.assert_allclose(y, run.outputs["theta_l"])
            elif label.startswith("delta_l_hat"):
                np.testing.assert_allclose(y, run.outputs["delta_l_hat"])
            assert np.all(np.isfinite(y))
    assert set(rep.figures[9][1]) == {"time", "du_l/dt (numerical)",
                                      "u_l_dot_hat (SMD)"}
    assert "|e_l|" in rep.figures[10][1]        # the error panel of Fig. 10
    np.testing.assert_allclose(rep.figures[7][1]["e_l"],
                               paper_runs["ks22"].outputs["e_l"])


def test_claims_are_recomputed_from_the_runs(reproduction, paper_runs):
    out, rep = reproduction
    rows = {r["claim"]: r for r in rep.claims}
    for name in ("ks22", "ks26", "ks36", "piecewise"):
        r = paper_runs[name]
        e = r.outputs["e_l"]
        got = rows["|e_l| < 2e-4 after that"]["measured"]["paper"][name]
        assert got == max_abs_after(r.time, e, 0.3)
        got = rows["x1 follows x1d (Fig. 10)"]["measured"]["paper"][name]
        assert got == settling_time(r.time, e, 2e-4, 0.5)
    # what Table 3's gains give (NOTES.md): not the 0.3 s claim
    assert rows["|e_l| < 2e-4 after that"]["measured"]["paper"]["ks22"] > 0.1
    on_disk = json.loads((out / "claims.json").read_text())
    assert [r["claim"] for r in on_disk] == [r["claim"] for r in rep.claims]
    md = (out / "claims.md").read_text()
    assert "| claim | paper | unit |" in md and "not reached" in md


def test_smoothing_reduces_chattering(reproduction):
    _, rep = reproduction
    rows = [r for r in rep.claims if "total variation" in r["definition"]]
    atan = rows[0]["measured"]["paper"]["ks22"]
    sign = rows[1]["measured"]["paper"]["ks22"]
    # the bare sign switches the torque every solver step it crosses zero
    assert sign > 3 * atan


def test_unknown_figure_and_preset():
    with pytest.raises(ValueError, match="figure 3 is not one of"):
        rp.draw_figure(3, {})
    with pytest.raises(ValueError, match="unknown gain preset 'fast'"):
        rp.reproduce(None, presets=("fast",))


def test_cli_reproduce_exits_0(tmp_path):
    from twomass_ctrl.cli import main
    assert main(["reproduce", "--out", str(tmp_path), "--presets", "paper",
                 "--sign-horizon", "0.2"]) == 0
    assert len(list(tmp_path.glob("fig*.png"))) == 13
    assert (tmp_path / "claims.md").exists()
