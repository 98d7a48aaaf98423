"""What every loop factory takes besides its controller: one options
object, and the decorator that gives the factories its keywords.

Every factory (:func:`~twomass_ctrl.control.smc_loop.smc_loop`,
:func:`~twomass_ctrl.control.pid.pid_loop`,
:func:`~twomass_ctrl.control.rrc.rrc_loop`,
:func:`~twomass_ctrl.control.statefb.statefb_loop`) closes a controller
around a plant, on a drive, for a nominal model, under a name. Those four
keywords are written here once, with their checks and their documentation
(:data:`LOOP_KEYWORDS_DOC`); :func:`loop_factory` adds them to a
factory's signature and docstring and hands the factory a
:class:`LoopOptions`.

The drive is the one home of the implementation: its sample period, its
delay, its sensors and its actuator's torque limit
(:class:`~twomass_ctrl.model.drive.DriveSpec`). The 0.2 keywords that said
part of it a second time (``Ts=``, ``delay=`` on every factory, ``T_max=``
on the PID's and the state feedback's) still work until 0.4, with a
FutureWarning that shows the ``drive=`` that says the same.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..core.blocks import check_params
from ..model.drive import DriveSpec, resolve_drive, torque_limit
from ..model.plant import NOMINAL_SPECS, plant

__all__ = ["LoopOptions", "loop_factory", "LOOP_KEYWORDS_DOC"]

#: The factories' shared keywords, documented once (inserted in each
#: factory's Parameters section by :func:`loop_factory`).
LOOP_KEYWORDS_DOC = """\
    drive : DriveSpec, optional
        The implementation (:class:`twomass_ctrl.model.drive.DriveSpec`):
        sample period and delay, sensors, actuator. Default None: the
        continuous loop with exact sensors and no torque limit. Every
        controller limits its command to the drive's ``T_max`` itself
        (:func:`twomass_ctrl.model.drive.torque_limit`), and the PID's and
        the RRC's integrals wind back against it (back-calculation).
    nominal : dict, optional
        The controller's nominal model (``*_n`` keys, default Table 2): its
        design, observers and feedforward.
    plant_block : IO system, optional
        Replacement of the plant (default
        :func:`twomass_ctrl.model.plant.plant`), with the same signal names;
        e.g. one with friction and backlash.
    name : str, optional
        System name.
"""

# the 0.2 keywords, accepted with a FutureWarning until 0.4
_OLD_DRIVE_KEYWORDS = ("Ts", "delay")


@dataclass(frozen=True)
class LoopOptions:
    """The drive, nominal model, plant and name of one loop.

    Parameters
    ----------
    drive : DriveSpec, optional
        The implementation; None for the continuous ideal loop.
    nominal : dict, optional
        Nominal-model overrides (``*_n`` keys), checked here.
    plant_block : IO system, optional
        Replacement plant; None for :func:`~twomass_ctrl.model.plant.plant`.
    name : str, optional
        The loop's system name.

    Raises
    ------
    ValueError
        For a drive that is not a
        :class:`~twomass_ctrl.model.drive.DriveSpec`, a nominal key or
        value out of range, or a name that is not a string.
    """

    drive: DriveSpec | None = None
    nominal: Mapping | None = None
    plant_block: Any = None
    name: str = "loop"

    def __post_init__(self):
        if self.drive is not None and not isinstance(self.drive, DriveSpec):
            raise ValueError(f"drive = {self.drive!r} must be a "
                             "twomass_ctrl.DriveSpec (or None)")
        if self.nominal is not None:
            # kept as checked (numbers as floats), frozen or not
            object.__setattr__(self, "nominal", check_params(
                self.nominal, NOMINAL_SPECS, where="nominal model"))
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name = {self.name!r} must be a non-empty "
                             "string")

    def plant(self):
        """The plant block: the replacement, or a new
        :func:`~twomass_ctrl.model.plant.plant`."""
        return self.plant_block if self.plant_block is not None else plant()

    def torque_limit(self, T_max=math.inf):
        """A controller's own limit bounded by the drive's actuator
        (:func:`twomass_ctrl.model.drive.torque_limit`)."""
        return torque_limit(T_max, self.drive)


def _old_keywords(factory_name, drive, old):
    """The drive the 0.2 keywords ``Ts``, ``delay`` and ``T_max`` meant,
    said with one FutureWarning that shows the ``drive=`` to write."""
    spec = resolve_drive(old.get("Ts"), old.get("delay", 0), drive)
    T_max = old.get("T_max")
    if T_max is not None:
        # the old keyword was the controller's own limit, bounded by the
        # drive's actuator (torque_limit): the smaller one is the drive's now
        base = spec if spec is not None else DriveSpec()
        spec = dataclasses.replace(base, T_max=torque_limit(T_max, base))
    said = ", ".join(f"{k}={v!r}" for k, v in old.items())
    warnings.warn(
        f"{factory_name}({said}) is now {factory_name}(drive=twomass_ctrl."
        f"DriveSpec({said}{', ...' if drive is not None else ''})): the "
        "drive is the one home of the sample period, the delay and the "
        "torque limit; the old keywords go in 0.4", FutureWarning,
        stacklevel=3)
    return spec


def loop_factory(default_name, *, old_T_max=False):
    """Give a loop builder the shared keywords.

    The decorated function takes its controller's own arguments and a
    keyword ``options`` (:class:`LoopOptions`). The factory it becomes takes
    those arguments and ``drive``, ``nominal``, ``plant_block`` and
    ``name`` (default ``default_name``) instead of ``options``; its
    signature and docstring say so (:data:`LOOP_KEYWORDS_DOC`, inserted
    before the Returns section). ``old_T_max`` accepts the 0.2 ``T_max=``
    keyword of the PID's and state feedback's factories.
    """

    def wrap(build):
        sig = inspect.signature(build)
        own = [p for p in sig.parameters.values() if p.name != "options"]
        kw = inspect.Parameter.KEYWORD_ONLY
        common = [inspect.Parameter("drive", kw, default=None,
                                    annotation="DriveSpec | None"),
                  inspect.Parameter("nominal", kw, default=None,
                                    annotation="Mapping | None"),
                  inspect.Parameter("plant_block", kw, default=None),
                  inspect.Parameter("name", kw, default=default_name,
                                    annotation="str")]
        var = [p for p in own if p.kind is inspect.Parameter.VAR_KEYWORD]
        fixed = [p for p in own if p.kind is not inspect.Parameter.VAR_KEYWORD]
        old_names = _OLD_DRIVE_KEYWORDS + (("T_max",) if old_T_max else ())

        @functools.wraps(build)
        def factory(*args, drive=None, nominal=None, plant_block=None,
                    name=default_name, **kwargs):
            old = {k: kwargs.pop(k) for k in old_names if k in kwargs}
            if old:
                drive = _old_keywords(build.__name__, drive, old)
            options = LoopOptions(drive=drive, nominal=nominal,
                                  plant_block=plant_block, name=name)
            return build(*args, options=options, **kwargs)

        factory.__signature__ = sig.replace(parameters=fixed + common + var)
        doc = inspect.cleandoc(build.__doc__ or "")
        # numpydoc sections at the docstring's own indentation
        head, sep, tail = doc.partition("\nReturns\n-------")
        shared = inspect.cleandoc(LOOP_KEYWORDS_DOC)
        factory.__doc__ = (head.rstrip() + "\n" + shared + "\n" + sep + tail
                           if sep else doc + "\n\n" + shared)
        return factory

    return wrap
