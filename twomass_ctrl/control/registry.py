"""The controllers known by name: one registry for the report, the CLI and
the sweeps.

Each name maps to a description and a factory of its closed loop; the
factories take the options a controller understands, and an option a
controller does not use is refused rather than ignored.
"""

from __future__ import annotations

from ..core.sil import sil_loop
from ..model.drive import DriveSpec
from .discrete_smc import smc_discrete_loop
from .pid import pid_fast_design, pid_loop, pid_searched_design
from .rrc import rrc_fast_design, rrc_loop, rrc_searched_design
from .smc_loop import smc_loop
from .statefb import statefb_loop

__all__ = ["CONTROLLERS", "DEFAULT_CONTROLLERS", "SAMPLED_ONLY", "SIL_TS",
           "build_loop"]

#: Sample period of ``'smc-tuned-c'`` when the drive gives none (s).
SIL_TS = 1e-4

#: Controllers known by name, with a one-line description.
CONTROLLERS = {
    "smc": "back-stepping SMC, Table 3 gains (the paper)",
    "smc-tuned": "back-stepping SMC, tuned preset (held-out design search)",
    "statefb": "full-state feedback (pole placement) with extended-state "
               "load and motor observers, dynamic load compensation and "
               "flatness feedforward (held-out design search)",
    "pid": "PID, robust design (largest worst-case stability degree), "
           "flatness feedforward",
    "pid-fast": "PID, bandwidth-maximising rule (largest worst-case "
                "sensitivity bandwidth with max |S| <= 2), flatness "
                "feedforward",
    "pid-searched": "PID, held-out design search (same budget as the SMC), "
                    "flatness feedforward",
    "rrc": "resonance-ratio control (Hori 1999), robust design (largest "
           "worst-case stability degree), flatness feedforward",
    "rrc-fast": "resonance-ratio control, bandwidth-maximising rule (as "
                "pid-fast), flatness feedforward",
    "rrc-searched": "resonance-ratio control, held-out design search (same "
                    "budget as the SMC), flatness feedforward",
    "smc-discrete": "back-stepping SMC with implicit (backward-Euler) "
                    "sliding-mode laws, designed for the drive's Ts, delay "
                    "and encoders by a stated rule (needs a sampled drive)",
    "smc-tuned-c": "the tuned SMC exported as C (double) and run in the "
                   "loop at the drive's Ts, default 1e-4 s (software in the "
                   "loop; needs a C compiler)",
}

#: Controllers designed for a sampled drive only (refused without ``Ts``;
#: the study gives them no continuous row).
SAMPLED_ONLY = ("smc-discrete",)

#: The controllers of a comparison unless told otherwise (the exported C
#: is opt-in: it needs a C compiler and compares the export with itself).
DEFAULT_CONTROLLERS = ("smc", "smc-tuned", "statefb", "pid", "pid-fast",
                       "pid-searched", "rrc", "rrc-fast", "rrc-searched")


def build_loop(controller, gains=None, feedforward=None, drive=None,
               plant_block=None):
    """The closed loop of a controller name (see :data:`CONTROLLERS`).

    Parameters
    ----------
    controller : str
        A key of :data:`CONTROLLERS`.
    gains : str or dict, optional
        The SMC's gain preset or gains (``'smc'`` only; default the paper's).
    feedforward : bool, optional
        The baselines' flatness feedforward (the PID and RRC designs only;
        default on).
    drive : DriveSpec, optional
        The implementation (:class:`twomass_ctrl.model.drive.DriveSpec`), the same for
        every controller. A finite actuator limit ``T_max`` is also given
        to every controller, which limits its command itself: the PID's
        and the RRC's anti-windup, the state feedback's and the SMC's
        saturation (the smaller of its preset's and the drive's).
    plant_block : IO system, optional
        Replacement plant (e.g. :func:`twomass_ctrl.model.plant.plant` with friction
        and backlash), the same for every controller.

    Returns
    -------
    control.InterconnectedSystem

    Raises
    ------
    ValueError
        For an unknown controller, or an option it does not take.
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: "
                         f"{', '.join(CONTROLLERS)}")
    if gains is not None and controller != "smc":
        raise ValueError(f"gains apply to controller 'smc' only, not "
                         f"{controller!r} (whose gains are its design's)")
    if feedforward is not None and controller not in _FF:
        raise ValueError(f"feedforward applies to the baselines "
                         f"{', '.join(_FF)} only, "
                         f"not {controller!r}")
    # each factory limits its controller to the drive's torque itself
    # (twomass_ctrl.model.drive.torque_limit)
    if controller == "smc-tuned-c":
        import dataclasses

        spec = drive if drive is not None else DriveSpec()
        if spec.Ts is None:
            spec = dataclasses.replace(spec, Ts=SIL_TS)
        return sil_loop(smc_loop("tuned", drive=spec,
                                 plant_block=plant_block),
                        name="smc_tuned_c")
    if controller in SAMPLED_ONLY and (drive is None or drive.Ts is None):
        raise ValueError(f"controller {controller!r} is designed for a "
                         "sampled drive: give a drive with Ts (e.g. "
                         "twomass_ctrl.model.drive.REFERENCE_DRIVE)")
    if controller == "smc-discrete":
        return smc_discrete_loop(drive, plant_block=plant_block)
    if controller in ("smc", "smc-tuned"):
        g = "tuned" if controller == "smc-tuned" else \
            "paper" if gains is None else gains
        return smc_loop(g, drive=drive, plant_block=plant_block)
    if controller == "statefb":
        return statefb_loop(drive=drive, plant_block=plant_block)
    ff = True if feedforward is None else bool(feedforward)
    name = controller.replace("-", "_") + "_loop"
    if controller.startswith("pid"):
        design = _DESIGNS[controller]()
        return pid_loop(design, feedforward=ff, drive=drive,
                        plant_block=plant_block, name=name)
    return rrc_loop(_DESIGNS[controller](), feedforward=ff, drive=drive,
                    plant_block=plant_block, name=name)


#: The baselines' designs by name (None: the robust rule's, the default).
_DESIGNS = {"pid": lambda: None, "pid-fast": pid_fast_design,
            "pid-searched": pid_searched_design, "rrc": lambda: None,
            "rrc-fast": rrc_fast_design, "rrc-searched": rrc_searched_design}
#: The controllers with a flatness feedforward that can be switched off.
_FF = tuple(_DESIGNS)
