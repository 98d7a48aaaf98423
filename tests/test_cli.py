"""The twomass-ctrl command: CSV output and user mistakes."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.cli import main
from twomass_ctrl.control.smc_loop import SMC_OUTPUTS

ROOT = Path(__file__).resolve().parent.parent


def test_simulate_writes_every_signal(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", "--scenario", "ks26", "--t-final", "0.2",
                 "--csv", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["time", *SMC_OUTPUTS]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (201, 1 + len(SMC_OUTPUTS))
    ref = tm.simulate(tm.smc_loop(), tm.scenario("ks26", t_final=0.2))
    # CSV keeps 10 significant digits
    np.testing.assert_allclose(data[:, header.index("theta_l")],
                               ref.outputs["theta_l"], rtol=1e-9, atol=1e-12)
    assert "ks26: 201 points" in capsys.readouterr().out


@pytest.mark.parametrize("controller, extra", [
    ("pid", ["T_m", "e_l", "T_sp"]), ("rrc", ["T_sp_hat"])])
def test_simulate_baselines(tmp_path, controller, extra):
    out = tmp_path / "b.csv"
    assert main(["simulate", "--controller", controller, "--scenario",
                 "piecewise", "--t-final", "0.6", "--K-s", "25",
                 "--feedforward", "off", "--csv", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[:2] == ["time", "theta_l"] and set(extra) <= set(header)


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "ks99"], "unknown scenario 'ks99'"),
    (["--K-s", "-3"], "argument --K-s: -3 must be a finite number > 0"),
    (["--K-s", "abc"], "argument --K-s: 'abc' is not a number"),
    (["--t-final", "0"], "argument --t-final: 0 must be"),
    (["--gains", "best"], "unknown gain preset 'best'"),
    (["--method", "Euler"], "method='Euler'"),
    (["--rtol", "5"], "rtol = 5.0 must lie in (0, 1)"),
])
def test_bad_options_exit_2_without_traceback(tmp_path, capsys, argv,
                                              message):
    out = tmp_path / "x.csv"
    assert _exit_code(["simulate", *argv, "--csv", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def _exit_code(argv):
    """main()'s status, whether argparse exits or main returns."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_unwritable_csv_and_existing_file_kept(tmp_path, capsys):
    assert main(["simulate", "--csv", str(tmp_path / "no" / "x.csv")]) == 2
    assert "folder" in capsys.readouterr().err
    assert main(["simulate", "--csv", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    keep = tmp_path / "keep.csv"
    keep.write_text("precious\n")
    assert main(["simulate", "--scenario", "nope", "--csv", str(keep)]) == 2
    assert keep.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.csv"]


def test_entry_point_help(capsys):
    # the module's entry point in a process of its own: its exit status is
    # main's (2 without a command), its usage lists the commands
    res = subprocess.run([sys.executable, "-m", "twomass_ctrl"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "simulate" in res.stdout
    # a command's help, in this process (the same parser)
    from twomass_ctrl.cli import main
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--scenario", "--K-s", "--t-final", "--gains", "--rtol",
                "--atol", "--engine", "--controller", "--csv"):
        assert opt in out


def test_report_takes_modified_scenarios(tmp_path, capsys):
    import json

    from twomass_ctrl.cli import main
    out = tmp_path / "rep"
    assert main(["report", "--out", str(out), "--controllers", "pid",
                 "--scenarios", "ks22:K_s=24:t_final=2", "--K-s", "none",
                 "--sweep-n", "0"]) == 0
    data = json.loads((out / "metrics.json").read_text())
    assert {r["scenario"] for r in data["records"]
            if r["table"] == "scenario"} == {"ks22 (K_s=24)"}
    capsys.readouterr()
    assert main(["report", "--out", str(tmp_path / "r2"), "--controllers",
                 "pid", "--scenarios", "ks22:K_s", "--K-s", "none",
                 "--sweep-n", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not KEY=NUMBER" in err[0]


@pytest.mark.parametrize("argv, message", [
    (["design"], "give --family (the paper's plant) or --drive FILE"),
    (["design", "--drive", "none.toml"], "drive file 'none.toml' does not "
     "exist"),
    (["design", "--drive", "x.toml", "--family", "pid"], "leave out "
     "--family and --T-max"),
    (["design", "--family", "pid", "--seeds", "1"], "--seeds goes with "
     "--drive"),
    (["design", "--drive", "conveyor_1khz", "--seeds",
      "a"], "--seeds 'a': give comma-separated whole numbers"),
    (["design", "--drive", "conveyor_1khz",
      "--families", "lqg"], "unknown family 'lqg'"),
    (["report", "--drive", "x.toml", "--Ts", "1e-3"], "the file: leave out "
     "--Ts"),
    (["report", "--drive", "x.toml", "--scenarios", "ks22"], "leave out "
     "--scenarios"),
    (["report", "--controllers", "pid", "--budget", "3"], "--budget goes "
     "with --drive"),
    (["report", "--drive", "ideal", "--ideal"], "--ideal goes with a drive "
     "file"),
    (["report", "--controllers", "pid", "--ideal"], "--ideal goes with "
     "--drive"),
    (["design", "--family", "pid", "--save", "."], "--save goes with "
     "--drive"),
    (["design", "--drive", "conveyor_1khz", "--save", "nowhere"],
     "--save 'nowhere': not a folder"),
    (["drive-file", "mine"], "no shipped drive file 'mine'"),
])
def test_drive_options_are_checked(tmp_path, capsys, monkeypatch, argv,
                                   message):
    # a user's mistake: one line, exit 2, nothing written
    monkeypatch.chdir(ROOT)
    if argv[0] == "report":
        argv = [*argv, "--out", str(tmp_path / "r")]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_a_bad_drive_file_names_its_line(tmp_path, capsys):
    f = tmp_path / "my.toml"
    f.write_text("[drive]\nTs = 1e-3\ndelay = 99\n")
    assert _exit_code(["design", "--drive", str(f)]) == 2
    err = capsys.readouterr().err
    assert "my.toml:3: drive.delay = 99 is out of range" in err


def test_drive_file_prints_a_shipped_file(capsys):
    from twomass_ctrl.cli import main
    from twomass_ctrl.run.drivefile import SHIPPED_DRIVES, shipped_drive
    assert main(["drive-file", "conveyor_1khz"]) == 0
    assert capsys.readouterr().out == shipped_drive(
        "conveyor_1khz").read_text()
    assert main(["drive-file"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [v.split(":")[0] for v in listed] == list(SHIPPED_DRIVES)


@pytest.mark.parametrize("argv, drive", [
    ([], "paper_reference"),                  # the default: a real drive
    (["--drive", "conveyor_1khz"], "conveyor_1khz"),
    (["--drive", "conveyor_1khz", "--controllers", "pid"], "conveyor_1khz"),
    (["--controllers", "pid"], None),         # registered, paper's plant
    (["--Ts", "1e-4"], None),
    (["--drive", "ideal"], None),
])
def test_which_report_runs(tmp_path, monkeypatch, argv, drive):
    from twomass_ctrl import cli

    class Ran(Exception):
        pass

    def on_drive(path, **kw):
        raise Ran(path)

    def registered(controllers, *a, **kw):
        raise Ran(None)
    monkeypatch.setattr(cli, "report_for_drive", on_drive)
    monkeypatch.setattr(cli, "compare", registered)
    with pytest.raises(Ran) as ran:
        cli.main(["report", "--out", str(tmp_path / "r"), *argv])
    assert ran.value.args[0] == drive
