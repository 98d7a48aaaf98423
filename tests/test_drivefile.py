"""Drive files: the shipped examples, defaults, and every refusal naming
the file's line, the field and its range."""

import math
from pathlib import Path

import pytest

import twomass_ctrl as tm
from twomass_ctrl.model.drive import REFERENCE_DRIVE, REPORT_DRIVE, DriveSpec
from twomass_ctrl.paper import K_S_RANGE, TABLE2, TRACKING_BAND
from twomass_ctrl.run import drivefile as dfm

SHIPPED = Path(tm.__file__).parent / "drives"


def test_an_empty_file_is_the_paper_plant_on_the_report_drive():
    d = dfm.drive_file_text("")
    assert d.plant == TABLE2
    assert d.nominal == {k + "_n": v for k, v in TABLE2.items()}
    assert d.K_s_range == K_S_RANGE
    assert d.drive == REPORT_DRIVE
    assert d.requirements.band == TRACKING_BAND
    assert not d.nonlinear and d.plant_block() is None


def test_the_paper_reference_file_is_the_reference_drive():
    d = dfm.load_drive_file("paper_reference")
    assert d.drive == REFERENCE_DRIVE
    assert d.plant == TABLE2
    assert d.K_s_values() == (21.0, 30.0, 39.0)


def test_the_second_example_is_another_drive():
    d = dfm.load_drive_file(SHIPPED / "conveyor_1khz.toml")
    assert d.drive == DriveSpec(Ts=1e-3, delay=1, encoder_counts=4096,
                                T_max=50.0, tau_torque=5e-4)
    assert d.plant["J_m"] == 0.01 and d.nominal["J_m_n"] == 0.01
    # half the torque on the rigid inertia, the duty's trajectory limit
    assert d.trajectory_limits()["a_max"] == pytest.approx(
        0.5 * 50.0 / (0.01 + 0.165))
    sc = d.scenarios()
    assert set(sc) == {"sine", "steps", "steps-ideal"}
    assert sc["sine"].t_final == 4.0 and sc["sine"].params["J_m"] == 0.01
    # the generated steps have their blends as breakpoints
    assert len(sc["steps"].reference().kernel.breakpoints) == 4


def test_shipped_drives_by_name_and_the_ideal_world():
    assert dfm.shipped_drive("paper_reference").parent == SHIPPED
    ref = dfm.load_drive_file("paper_reference")
    assert ref.key == dfm.load_drive_file(
        SHIPPED / "paper_reference.toml").key
    assert ref.paper_plant
    ideal = ref.ideal()
    # the same file but its [drive]: continuous, exact, the same limit
    assert ideal.drive == DriveSpec(T_max=REFERENCE_DRIVE.T_max)
    assert ideal.duty == ref.duty and ideal.plant == ref.plant
    assert ideal.requirements == ref.requirements and ideal.paper_plant
    assert ideal.key != ref.key and ideal.ideal().key == ideal.key
    conveyor = dfm.load_drive_file("conveyor_1khz")
    assert not conveyor.paper_plant
    assert conveyor.ideal().drive == DriveSpec(T_max=50.0)
    assert not dfm.drive_file_text("[nominal]\nK_s = 28\n").paper_plant
    with pytest.raises(ValueError, match="no shipped drive file 'mine'.*"
                       "paper_reference"):
        dfm.shipped_drive("mine")


def test_the_key_is_the_content():
    a = dfm.drive_file_text("[drive]\nTs = 1e-3\n")
    b = dfm.drive_file_text("[drive]\nTs = 1e-3\n", "elsewhere.toml")
    c = dfm.drive_file_text("[drive]\nTs = 2e-3\n")
    assert a.key == b.key != c.key


def test_nominal_defaults_to_the_plant_and_may_differ():
    d = dfm.drive_file_text("[plant]\nJ_m = 0.03\n[nominal]\nK_s = 28.0\n")
    assert d.nominal["J_m_n"] == 0.03 and d.nominal["K_s_n"] == 28.0
    assert d.plant["K_s"] == 30.0


def test_friction_and_backlash_give_the_nonlinear_plant():
    d = dfm.drive_file_text("[plant]\nF_c_l = 0.2\nbacklash = 1e-3\n")
    assert d.nonlinear
    blk = d.plant_block()
    assert blk.params["F_c_l"] == 0.2 and blk.params["b_bl"] == 1e-3


def test_separate_motor_encoder():
    d = dfm.drive_file_text("[drive]\nTs = 1e-3\nencoder_counts = 4096\n"
                            "motor_encoder_counts = 1024\n")
    assert d.drive.counts("theta_l") == 4096
    assert d.drive.counts("theta_m") == 1024
    assert "1024-count motor" in d.drive.describe()


@pytest.mark.parametrize("text, match", [
    ("[plant]\n\nJ_m = -1\n", r"my\.toml:3: plant\.J_m = -1 is out of "
     r"range: must be > 0"),
    ("[plant]\nK_s = 50\n", r"my\.toml:2: plant\.K_s = 50 N m/rad must lie "
     r"in K_s_range \[21, 39\]"),
    ("[plant]\nK_s_range = [39, 21]\n", "low must not exceed high"),
    ("[drive]\nfoo = 1\n", r"my\.toml:2: drive\.foo: unknown field; known "
     r"in \[drive\]: Ts, delay"),
    ("speed = 1\n", r"my\.toml:1: speed: unknown section or field"),
    ("[drive]\ndelay = 1\n", r"drive\.delay = 1 needs a sample period"),
    ("[drive]\nTs = 1e-3\ndelay = 99\n", r"drive\.delay = 99 is out of "
     r"range: must be >= 0 and <= 16"),
    ("[drive]\nTs = 'fast'\n", r"drive\.Ts = 'fast' must be a number "
     r"\(s, >= 0 and <= 0\.1\)"),
    ("[drive]\nTs = 1e-3\nencoder_counts = 1.5\n", r"my\.toml:3: "
     r"drive\.encoder_counts = 1\.5 must be a whole number"),
    ("[drive]\nT_max = nan\n", r"drive\.T_max = nan must be a number"),
    ("[drive]\nslew_rate = 1e4\n", r"slew_rate needs drive\.tau_torque"),
    ("[drive]\nTs = 1e-3\nmotor_encoder_counts = 10\n",
     r"motor_encoder_counts needs drive\.encoder_counts"),
    ("[requirements]\nband = 0\n", r"requirements\.band = 0 is out of range"),
    ("[requirements]\nsettling_time = 9\n", "shorter than duty.duration"),
    ("[duty]\nstep_levels = [0, 1]\n", r"2 levels for 4 step times"),
    ("[duty]\nstep_times = [1.0, 0.5]\nstep_levels = [0, 1, 2]\n",
     "must increase"),
    ("[duty]\nstep_times = [1.0, 1.01]\nstep_levels = [0, 1, 0]\n"
     "a_max = 10\n", r"duty\.step_times: trajectory: the step at t = 1 s "
     "needs"),
    ("plant = 3\n", r"plant must be a table \[plant\]"),
    ("name = 3\n", r"name = 3 must be text"),
    ("[drive\n", r"my\.toml: not valid TOML"),
])
def test_refusals_name_the_line_the_field_and_the_range(text, match):
    with pytest.raises(ValueError, match=match):
        dfm.drive_file_text(text, "my.toml")


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        dfm.load_drive_file(tmp_path / "none.toml")


def test_every_field_has_a_unit_a_default_and_a_range():
    for section, fields in dfm.FIELDS.items():
        for key, f in fields.items():
            assert f.doc, (section, key)
            if f.kind in ("float", "int", "pair", "list"):
                assert f.unit, (section, key)
                assert f.low < f.high, (section, key)
            d = f.default
            if d is not None and f.kind == "float" and math.isfinite(d):
                assert f.low <= d <= f.high, (section, key)


def test_an_ideal_world_needs_the_drive_in_its_section():
    d = dfm.drive_file_text('drive.Ts = 1e-3\n', "dotted.toml")
    assert d.drive.Ts == 1e-3
    with pytest.raises(ValueError, match="dotted.toml: the drive is not in "
                       r"a \[drive\] section"):
        d.ideal()
