"""The comparison on a user's drive: every family designed for the drive
file, run on its duty and judged by its requirements, beside what the
ideal world would say."""

from __future__ import annotations

from ..control.registry import build_loop
from ..design.for_drive import (
    DRIVE_BUDGET,
    DRIVE_SEEDS,
    _presets_apply,
    design_for_drive,
    ideal_loops,
    report_scenarios,
)
from ..run.drivefile import DriveFile, load_drive_file
from .report import compare

__all__ = ["report_for_drive"]


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def report_for_drive(drive_file, *, design=None, extra=None,  # noqa: PLR0913
                     budget=DRIVE_BUDGET, seeds=DRIVE_SEEDS, workers=None,
                     client=None, progress=False, engine="auto", ideal=None):
    """The comparison on a drive: every family designed for it
    (:func:`~twomass_ctrl.design.for_drive.design_for_drive`, cached) run
    on the duty (held out from the design runs) and judged by the file's
    requirements; beside it, what the ideal world would say
    (:func:`~twomass_ctrl.design.for_drive.ideal_loops`: the same on the
    ideal drive).

    Parameters
    ----------
    drive_file : DriveFile or str or Path
    design : DriveDesign, optional
        A design already made (default: designed now, or read from the
        cache).
    extra : sequence of str, optional
        Registered controllers to run beside the designs, as shipped
        (designed for the paper's plant), built on the same drive.
    budget, seeds, workers, client, progress
        As :func:`~twomass_ctrl.design.for_drive.design_for_drive` takes them.
    engine : str, optional
        Simulation engine.
    ideal : bool, optional
        Add the ideal drive's column (``Comparison.ideal``). Default: on
        the paper's plant under a 100 N m limit, where the shipped designs
        are that column's (no design to wait for); True designs the
        families for another plant's (or limit's) ideal drive (continuous
        runs, several minutes).

    Returns
    -------
    twomass_ctrl.studies.report.Comparison
    """
    df = drive_file if isinstance(drive_file, DriveFile) else \
        load_drive_file(drive_file)
    if design is None:
        design = design_for_drive(df, budget=budget, seeds=seeds,
                                  workers=workers, client=client,
                                  progress=progress)
    controllers = design.loops()
    for name in extra or ():
        controllers[name] = build_loop(name, drive=df.drive,
                                       plant_block=df.plant_block())
    scenarios, stress = report_scenarios(df)
    judge = dict(robust_K_s=df.K_s_values(5), engine=engine,
                 progress=progress, sweep_n=0, frequency=False,
                 requirements=df.requirements, stress=stress,
                 robust_scenario=df.scenarios()["sine"])
    res = compare(controllers, scenarios, drive=df.drive, **judge)
    if ideal is None:
        ideal = _presets_apply(df)
    ideal_drive = df.ideal().drive if ideal else None
    if ideal and df.drive != ideal_drive:
        loops, how = ideal_loops(df, tuple(design.families), budget=budget,
                                 seeds=seeds, workers=workers, client=client,
                                 progress=progress)
        res.ideal = compare(loops, scenarios, drive=ideal_drive,
                            **judge)
        res.ideal.plant_params = dict(df.plant)
        res.settings["ideal designs"] = how
        res.settings["ideal drive"] = res.ideal.drive.describe()
    res.plant_params = dict(df.plant)
    res.title = df.name
    res.settings["drive file"] = {"path": df.path, "key": df.key,
                                  "name": df.name}
    res.settings["nominal"] = dict(df.nominal)
    res.settings["plant"] = dict(df.plant)
    res.settings["designs"] = {
        f: {"values": d.values, "objective": d.value, "seeds": d.seeds,
            "spread": d.spread, "rule objective": d.start_value}
        for f, d in design.families.items()}
    res.settings["design budget"] = {"budget": design.budget,
                                     "seeds": list(design.seeds)}
    return res
