"""The loop factories' shared keywords: one options object, one
docstring, the drive as the one home of the implementation."""

import inspect
import math

import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.options import LOOP_KEYWORDS_DOC, LoopOptions

FACTORIES = (tm.smc_loop, tm.pid_loop, tm.rrc_loop, tm.statefb_loop)
SHARED = ("drive", "nominal", "plant_block", "name")


@pytest.mark.parametrize("make", FACTORIES, ids=lambda f: f.__name__)
def test_every_factory_takes_the_shared_keywords_alike(make):
    params = inspect.signature(make).parameters
    for key in SHARED:
        assert params[key].kind is inspect.Parameter.KEYWORD_ONLY
    assert params["name"].default == make.__name__
    # the implementation has one home: no Ts, delay, T_max or options
    assert not {"Ts", "delay", "T_max", "options"} & set(params)
    # documented once, in the Parameters section, before Returns
    doc = make.__doc__
    shared = inspect.cleandoc(LOOP_KEYWORDS_DOC)
    assert doc.count(shared) == 1
    assert doc.index(shared) < doc.index("Returns\n-------")
    assert doc.count("drive : DriveSpec") == 1


@pytest.mark.parametrize("make", FACTORIES, ids=lambda f: f.__name__)
def test_the_old_drive_keywords_say_the_drive_with_a_warning(make):
    with pytest.warns(FutureWarning, match=(
            rf"{make.__name__}\(Ts=0.001, delay=1\) is now "
            rf"{make.__name__}\(drive=twomass_ctrl.DriveSpec\(Ts=0.001, "
            r"delay=1\)\).*go in 0.4")):
        old = make(Ts=1e-3, delay=1)
    new = make(drive=tm.DriveSpec(Ts=1e-3, delay=1))
    assert old.drive == new.drive
    assert old.params == new.params
    assert [s.name for s in old.syslist] == [s.name for s in new.syslist]


def test_a_drive_limit_and_the_old_T_max_keyword_agree():
    with pytest.warns(FutureWarning, match=r"statefb_loop\(T_max=20.0\)"):
        old = tm.statefb_loop(T_max=20.0)
    assert old.params["T_max"] == 20.0 and old.drive.T_max == 20.0
    # the old keyword is only on the factories that had it
    with pytest.raises(TypeError, match="T_max"):
        tm.rrc_loop(T_max=20.0)


def test_options_refuse_bad_input_naming_it():
    with pytest.raises(ValueError, match="drive = 0.001 must be a "
                       "twomass_ctrl.DriveSpec"):
        tm.pid_loop(drive=1e-3)
    with pytest.raises(ValueError, match="unknown parameter 'K_s' for "
                       "nominal model; known parameters: "):
        tm.smc_loop(nominal={"K_s": 30.0})
    with pytest.raises(ValueError, match="'J_m_n'"):
        tm.rrc_loop(nominal={"J_m_n": -1.0})
    with pytest.raises(ValueError, match="name = '' must be a non-empty"):
        tm.statefb_loop(name="")


def test_options_resolve_the_plant_and_the_limit():
    opts = LoopOptions(drive=tm.DriveSpec(T_max=40.0),
                       nominal={"K_s_n": 31})
    assert opts.nominal == {"K_s_n": 31.0}
    assert opts.torque_limit() == 40.0 and opts.torque_limit(25.0) == 25.0
    assert LoopOptions().torque_limit() == math.inf
    assert opts.plant().name == tm.plant().name
    mine = tm.plant(friction={"F_c_m": 0.05})
    assert LoopOptions(plant_block=mine).plant() is mine
