"""The module paths of 0.2, kept for one release.

0.3 put the modules in layers (``core``, ``model``, ``control``, ``run``,
``design``, ``studies``). An import of an old path, such as
``twomass_ctrl.baselines`` or ``twomass_ctrl.engine.simulate``, still
gives the module, now at its new path, with a ``FutureWarning`` naming
that path. The old paths go in 0.4. ``FutureWarning``, not
``DeprecationWarning``: the warning is for a notebook's user, and Python
hides a ``DeprecationWarning`` raised inside the import machinery.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

#: Old module path (below ``twomass_ctrl.``) -> new one.
MOVED = {
    "_blocks": "core.blocks",
    "_cachedir": "core.cachedir",
    "files": "core.files",
    "sampling": "core.sampled",
    "ctranslate": "core.ctranslate",
    "export": "core.export",
    "fmu": "core.fmu",
    "engine": "core.engine",
    "engine.cache": "core.engine.cache",
    "engine.codegen": "core.engine.codegen",
    "engine.ctlapi": "core.engine.ctlapi",
    "engine.discrete": "core.engine.discrete",
    "engine.flat": "core.engine.flat",
    "engine.lti": "core.lti",
    "engine.sampling": "core.engine.schedule",
    "engine.simulate": "core.engine.integrate",
    "engine.solvers": "core.engine.solvers",
    "engine.stepper": "core.engine.stepper",
    "engine.structure": "core.engine.structure",
    "plant": "model.plant",
    "signals": "model.signals",
    "drive": "model.drive",
    "frequency": "model.frequency",
    "smc": "control.smc",
    "estimators": "control.estimators",
    "discrete_smc": "control.discrete_smc",
    "baselines": "control.baselines",
    "statefb": "control.statefb",
    "loops": "control.smc_loop",
    "controllers": "control.registry",
    "scenarios": "run.scenarios",
    "simulation": "run.simulate",
    "metrics": "run.metrics",
    "requirements": "run.requirements",
    "drivefile": "run.drivefile",
    "plotting": "run.plotting",
    "tuning": "design.smc_tuning",
    "analysis": "design.analysis",
    "drive_design": "design.for_drive",
    "report": "studies.report",
    "sweeps": "studies.sweeps",
    "reproduce": "studies.reproduce",
    "study": "studies.study",
}
_PACKAGE = __name__.rpartition(".")[0]


def moved_warning(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn that ``old`` (a path below the package) is now ``new``, at the
    line of the caller's caller (importlib's frames are skipped)."""
    warnings.warn(f"{_PACKAGE}.{old} is now {_PACKAGE}.{new}; the old path "
                  "goes in 0.4", FutureWarning, stacklevel=stacklevel)


def import_moved(old: str):
    """The module at the old path ``old``, reached as an attribute (a
    module ``__getattr__``): warned once, at the line of the code that
    reached for it, not again inside the import machinery."""
    moved_warning(old, MOVED[old], stacklevel=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return importlib.import_module(f"{_PACKAGE}.{old}")


#: Old packages whose submodules were renamed on the way: the old path is
#: a package of its own, whose attributes are the new package's, but for
#: the renamed submodules, found under their old names.
_PACKAGES = {old for old in MOVED if any(k.startswith(old + ".")
                                         for k in MOVED)}
#: Old modules split in two: the old path is a module of its own, whose
#: attributes are found in the new module, then in the others named here.
SPLIT = {"export": ("core.sil",)}


def _proxy(old: str) -> types.ModuleType:
    """The module at an old path that is a renamed package (``engine``) or
    a split module (``export``)."""
    homes = [importlib.import_module(f"{_PACKAGE}.{m}")
             for m in (MOVED[old], *SPLIT.get(old, ()))]
    module = types.ModuleType(f"{_PACKAGE}.{old}", homes[0].__doc__)
    if old in _PACKAGES:
        module.__path__ = []                 # a package: its submodules
    module.__all__ = [n for h in homes for n in getattr(h, "__all__", ())]

    def __getattr__(name):
        if f"{old}.{name}" in MOVED:
            return import_moved(f"{old}.{name}")
        for home in homes:
            if hasattr(home, name):
                return getattr(home, name)
        raise AttributeError(f"module {module.__name__!r} has no attribute "
                             f"{name!r}")

    def __dir__():
        return sorted({*module.__dict__, *(n for h in homes for n in dir(h))})
    module.__getattr__, module.__dir__ = __getattr__, __dir__
    return module


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old path and loads it as the module at its new one.

    First on ``sys.meta_path``: an old path such as ``engine.cache`` is
    also a file below the new package (``core/engine/cache.py``), which the
    path finder would otherwise load a second time under the old name.
    """

    def find_spec(self, fullname, path=None, target=None):
        old = fullname[len(_PACKAGE) + 1:] \
            if fullname.startswith(_PACKAGE + ".") else None
        if old not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self,
                                              is_package=old in _PACKAGES)

    def create_module(self, spec):
        old = spec.name[len(_PACKAGE) + 1:]
        moved_warning(old, MOVED[old])
        if old in _PACKAGES or old in SPLIT:
            return _proxy(old)
        module = importlib.import_module(f"{_PACKAGE}.{MOVED[old]}")
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module):
        # the import machinery gave the module the old path's spec: a moved
        # module keeps its own (its name, file and reloads are the new
        # path's)
        if module.__spec__.loader_state is not None:
            module.__spec__ = module.__spec__.loader_state


#: Old module paths whose name is also a function of the front door
#: (``tm.plant``): imported as a module, the old path would replace the
#: function on the package, so it is registered at its new module, without
#: a warning (in 0.2 the function already hid the module there).
SHADOWED = ("plant",)


def install() -> None:
    """Put the finder of old paths first on ``sys.meta_path`` (once)."""
    for old in SHADOWED:
        sys.modules.setdefault(f"{_PACKAGE}.{old}", importlib.import_module(
            f"{_PACKAGE}.{MOVED[old]}"))
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())
