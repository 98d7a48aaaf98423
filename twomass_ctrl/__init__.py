"""twomass_ctrl: back-stepping sliding-mode control of a two-mass drive.

Blocks are python-control ``NonlinearIOSystem`` objects backed by compiled
kernels; loops are ``control.interconnect`` systems; :func:`simulate` runs
them on the paper's scenarios with python-control or a compiled engine.
"""

from . import (
                     analysis,
                     baselines,
                     controllers,
                     drive,
                     metrics,
                     paper,
                     plotting,
                     report,
                     reproduce,
                     tuning,
)
from ._blocks import BlockSystem, Kernel, ParamSpec, jit
from ._version import __version__ as __version__
from .baselines import pid_loop, rrc_loop
from .controllers import CONTROLLERS, build_loop
from .drive import DriveSpec, actuator, encoder, speed_estimator
from .engine import (
                     CacheWarning,
                     EngineError,
                     FlatSystem,
                     LoopStructure,
                     SimulationError,
                     close_loop,
                     flatten,
)
from .engine.discrete import linearize
from .estimators import ESTIMATOR_GAINS, smd, smpe
from .export import export_c, sil_loop
from .fmu import export_fmu, fmu_loop
from .loops import GAIN_PRESETS, LOOP_INPUTS, SMC_OUTPUTS, smc_gains, smc_loop
from .plant import (
                     NOMINAL_PARAMS,
                     PLANT_PARAMS,
                     linear_plant,
                     perturbation_block,
                     plant,
                     resonance_frequencies,
)
from .plotting import plot_response
from .report import compare
from .sampling import SampledSystem, sampled
from .scenarios import SCENARIOS, Scenario, scenario, scenario_names
from .signals import sine_load_torque, sine_reference, staircase_reference
from .simulation import precompile, simulate, simulate_batch
from .smc import SMC_GAINS, SMOOTHING, lower_smc, upper_smc
from .statefb import statefb_loop
from .sweeps import SweepResult, sweep

__all__ = [
    "BlockSystem", "Kernel", "ParamSpec", "jit", "CacheWarning",
    "EngineError", "FlatSystem", "LoopStructure", "SimulationError",
    "close_loop", "flatten", "precompile", "simulate", "simulate_batch",
    "ESTIMATOR_GAINS", "smd", "smpe", "GAIN_PRESETS", "LOOP_INPUTS",
    "SMC_OUTPUTS", "smc_gains", "smc_loop", "NOMINAL_PARAMS", "PLANT_PARAMS",
    "linear_plant", "perturbation_block", "plant", "resonance_frequencies",
    "SCENARIOS", "Scenario", "scenario", "scenario_names",
    "sine_load_torque", "sine_reference", "staircase_reference", "SMC_GAINS",
    "SMOOTHING", "lower_smc", "upper_smc", "analysis", "baselines",
    "controllers", "metrics", "paper", "report", "reproduce", "sweeps",
    "tuning",
    "pid_loop", "rrc_loop", "statefb_loop", "CONTROLLERS", "build_loop",
    "compare", "sweep", "SweepResult", "SampledSystem", "sampled", "DriveSpec",
    "actuator", "encoder", "speed_estimator", "drive", "export_c",
    "sil_loop", "plotting", "plot_response", "linearize",
    "export_fmu", "fmu_loop",
]
