"""twomass_ctrl: back-stepping sliding-mode control of a two-mass drive.

Blocks are python-control ``NonlinearIOSystem`` objects backed by compiled
kernels; loops are ``control.interconnect`` systems; :func:`simulate` runs
them on the paper's scenarios with python-control or a compiled engine.

The package is built in layers, each importing only those below it:

* :mod:`.paper`: every fact and preset of the paper;
* :mod:`.core`: domain-free blocks, sampled systems, the engine, the C and
  FMU emitters;
* :mod:`.model`: the plant, the signals and the drive;
* :mod:`.control`: the controllers and their loops;
* :mod:`.run`: scenarios, simulation, metrics, requirements;
* :mod:`.design`: rules, searches and analyses;
* :mod:`.studies`: the comparison report, sweeps, the paper's reproduction.

The names here are those a notebook needs; everything else is reached
through its layer (``tm.core.blocks.Kernel``, ``tm.model.plant.NOMINAL_PARAMS``).
"""

import importlib as _importlib

from . import _compat, control, core, design, model, paper, run, studies
from ._version import __version__ as __version__
from .control.baselines import pid_loop, rrc_loop
from .control.discrete_smc import smc_discrete_loop
from .control.estimators import smd, smpe
from .control.registry import CONTROLLERS, build_loop
from .control.smc import lower_smc, upper_smc
from .control.smc_loop import smc_gains, smc_loop
from .control.statefb import statefb_loop
from .core.engine.discrete import linearize
from .core.engine.integrate import SimulationError
from .core.export import export_c
from .core.fmu import export_fmu, fmu_loop
from .core.sampled import sampled
from .core.sil import sil_loop
from .design.for_drive import design_for_drive
from .model.drive import DriveSpec, actuator, encoder, speed_estimator
from .model.plant import (
    linear_plant,
    perturbation_block,
    plant,
    resonance_frequencies,
)
from .model.signals import (
    sine_load_torque,
    sine_reference,
    staircase_reference,
)
from .run.drivefile import load_drive_file
from .run.plotting import plot_response
from .run.scenarios import Scenario, scenario, scenario_names
from .run.simulate import precompile, simulate, simulate_batch
from .studies import reproduce as _reproduce  # noqa: F401  (tm.studies.*)
from .studies import study as _study  # noqa: F401
from .studies.drive_report import report_for_drive
from .studies.report import compare
from .studies.sweeps import SweepResult, sweep

__all__ = [
    # the layers
    "paper", "core", "model", "control", "run", "design", "studies",
    # blocks and loops
    "plant", "linear_plant", "perturbation_block", "resonance_frequencies",
    "sine_reference", "staircase_reference", "sine_load_torque",
    "upper_smc", "lower_smc", "smpe", "smd", "smc_gains", "smc_loop",
    "pid_loop", "rrc_loop", "statefb_loop", "smc_discrete_loop",
    "CONTROLLERS", "build_loop",
    # the drive
    "DriveSpec", "encoder", "actuator", "speed_estimator", "sampled",
    "load_drive_file",
    # running
    "Scenario", "scenario", "scenario_names", "simulate", "simulate_batch",
    "precompile", "SimulationError", "plot_response", "linearize",
    # designs and studies
    "design_for_drive", "compare", "report_for_drive", "sweep",
    "SweepResult",
    # implementation
    "export_c", "sil_loop", "export_fmu", "fmu_loop",
]

#: Names of the 0.2 front door that now live in a layer only (one release).
_MOVED_NAMES = {
    "BlockSystem": "core.blocks", "Kernel": "core.blocks",
    "ParamSpec": "core.blocks", "jit": "core.blocks",
    "CacheWarning": "core.engine", "EngineError": "core.engine",
    "FlatSystem": "core.engine", "LoopStructure": "core.engine",
    "close_loop": "core.engine", "flatten": "core.engine",
    "SampledSystem": "core.sampled",
    "NOMINAL_PARAMS": "model.plant", "PLANT_PARAMS": "model.plant",
    "ESTIMATOR_GAINS": "control.estimators", "SMC_GAINS": "control.smc",
    "SMOOTHING": "control.smc", "GAIN_PRESETS": "control.smc_loop",
    "LOOP_INPUTS": "control.smc_loop", "SMC_OUTPUTS": "control.smc_loop",
    "SCENARIOS": "run.scenarios",
}
_compat.install()


def __getattr__(name):
    # a 0.2 module or name, found in its layer with a FutureWarning
    if name in _MOVED_NAMES:
        where = _MOVED_NAMES[name]
        _compat.moved_warning(name, f"{where}.{name}")
        return getattr(_importlib.import_module(f"{__name__}.{where}"), name)
    if name in _compat.MOVED:
        return _compat.import_moved(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

