"""The designs that ship with the drive files (twomass_ctrl/drives/) are
the designs of those files as they are now: filed under the current
file's content key, budget, seeds, families and objective version, read
when the cache has none, and reproduced by re-running one of their
searches."""

import json

import pytest

from twomass_ctrl.design import for_drive as dd
from twomass_ctrl.run.drivefile import SHIPPED_DRIVES, load_drive_file


@pytest.mark.parametrize("name", SHIPPED_DRIVES)
def test_each_shipped_drive_has_its_current_design(name, tmp_path,
                                                   monkeypatch):
    df = load_drive_file(name)
    path = dd.SHIPPED_DESIGNS / dd.design_file_name(df)
    assert path.exists(), (
        f"no shipped design for {name} as it is now: make it with "
        f"twomass-ctrl design --drive {name} --no-cache --save "
        "twomass_ctrl/drives (and remove the old one)")
    data = json.loads(path.read_text())
    assert data["key"] == df.key and data["budget"] == dd.DRIVE_BUDGET
    # read from the shipped file, with an empty cache and no search run
    monkeypatch.setattr(dd, "cache_dir", lambda: tmp_path)
    monkeypatch.setattr(dd, "_run_jobs", lambda *a: pytest.fail("searched"))
    d = dd.design_for_drive(df)
    assert d.cached and set(d.families) == set(dd.DRIVE_FAMILIES)
    assert sorted(len(f.seeds) for f in d.families.values()) == \
        [len(dd.DRIVE_SEEDS)] * len(dd.DRIVE_FAMILIES)
    # nothing else ships: every design file in the folder is a current one
    current = {dd.design_file_name(load_drive_file(n))
               for n in SHIPPED_DRIVES}
    assert {p.name for p in dd.SHIPPED_DESIGNS.glob("*.json")} == current


@pytest.mark.slow
def test_a_shipped_search_is_reproduced():
    # the reference drive's PID search, seed 0, run again: the same values
    # and the same objective history as shipped
    df = load_drive_file("paper_reference")
    shipped = json.loads((dd.SHIPPED_DESIGNS / dd.design_file_name(df))
                         .read_text())
    want = next(r for r in shipped["runs"] if r["family"] == "pid"
                and r["seed"] == 0)
    got = dd._search(df.text, df.path, "pid", 0, shipped["budget"])
    assert got["values"] == pytest.approx(want["values"], rel=1e-9)
    assert got["history"] == pytest.approx(want["history"], rel=1e-9)
