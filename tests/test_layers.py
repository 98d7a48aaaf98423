"""The package's layers, read from its imports.

Each module imports only its own layer and those below it, the import graph
of the package's modules has no circle, no module imports the package's
``__init__`` from inside, and ``core`` imports nothing of the package
outside itself (but the version string), so that it could ship on its own.
Imports inside functions are refused too: the package has no optional
dependency of its own (fmpy, pyarrow and dask are imported where needed,
by their own names, and are not the package's modules).
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "twomass_ctrl"

#: The floors, bottom first; a module may import its floor and those below.
FLOORS = [("_version", "_compat", "paper"), ("core",), ("model",),
          ("control",), ("run",), ("design",), ("studies",),
          ("cli", "__main__", "__init__")]


def _modules():
    """Dotted name (below the package) -> (path, is a package)."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts) or "__init__"] = (path, is_pkg)
    return out


MODULES = _modules()


def _floor(name: str) -> int:
    head = name.split(".")[0]
    return next(i for i, names in enumerate(FLOORS) if head in names)


def _imports(name):
    """(target module below the package, line, inside a function) of each
    import of the package's own modules in ``name``."""
    path, is_pkg = MODULES[name]
    tree = ast.parse(path.read_text())
    here = [] if name == "__init__" else name.split(".")
    package = here if is_pkg else here[:-1]
    inside = {id(n) for f in ast.walk(tree)
              if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
              for n in ast.walk(f)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = base + (node.module.split(".") if node.module else [])
            elif node.module.split(".")[0] == "twomass_ctrl":
                mod = node.module.split(".")[1:]
            else:
                continue
            targets = []
            for alias in node.names:
                sub = ".".join(mod + [alias.name])
                targets.append(sub if sub in MODULES else
                               ".".join(mod) or "__init__")
        elif isinstance(node, ast.Import):
            targets = [".".join(a.name.split(".")[1:]) or "__init__"
                       for a in node.names
                       if a.name.split(".")[0] == "twomass_ctrl"]
        else:
            continue
        found += [(t, node.lineno, id(node) in inside) for t in targets]
    return found


def test_the_floors_name_every_module():
    assert {m.split(".")[0] for m in MODULES} == {
        n for names in FLOORS for n in names}


@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_module_imports_only_its_floor_and_those_below(name):
    for target, line, in_function in _imports(name):
        where = f"twomass_ctrl.{name} line {line} imports {target}"
        assert target in MODULES, f"{where}: no such module"
        assert target != "__init__" or name == "__main__", \
            f"{where}: the package's __init__ from inside"
        assert _floor(target) <= _floor(name), f"{where}: a floor above"
        assert not in_function, f"{where} inside a function"
        if name.split(".")[0] == "core":
            assert target.split(".")[0] in ("core", "_version"), \
                f"{where}: core imports only core"


def test_the_package_import_makes_every_layer_module_an_attribute():
    # tm.control.baselines, tm.studies.study, ...: reachable after
    # ``import twomass_ctrl`` alone, as a notebook reaches them
    import subprocess
    import sys
    # (core.fmi2 holds the FMI headers, data for export_fmu, no code)
    names = sorted(n for n in MODULES if n not in ("__init__", "__main__",
                                                   "cli", "core.fmi2"))
    code = ("import sys, twomass_ctrl; print(' '.join(n for n in sys.argv[1:]"
            " if 'twomass_ctrl.' + n not in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code, *names],
                         capture_output=True, text=True, check=True)
    assert res.stdout.split() == []


def test_the_modules_import_no_circle():
    graph = graphlib.TopologicalSorter()
    for name in MODULES:
        # a package's __init__ is run by its submodules' imports: an edge
        # from a module to its own package is not a circle
        graph.add(name, *(t for t, _, _ in _imports(name)
                          if not name.startswith(t + ".") and t != name))
    graph.prepare()         # raises CycleError, naming the circle


# ------------------------------------------------------- the 0.2 paths
_OLD_PATH = """
import importlib, json, sys, warnings
import twomass_ctrl as tm
from twomass_ctrl._compat import MOVED
out = {}
for old, new in MOVED.items():
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        module = importlib.import_module("twomass_ctrl." + old)
    target = importlib.import_module("twomass_ctrl." + new)
    same = (module.flatten is target.flatten if old == "engine" else
            module.sil_loop is tm.core.sil.sil_loop and
            module.export_c is target.export_c if old == "export"
            else module is target)
    warned = [str(w.message) for w in seen
              if issubclass(w.category, FutureWarning)]
    out[old] = [same, warned[:1], module.__spec__.name]
out["plant is the function"] = callable(tm.plant)
from twomass_ctrl.engine import simulate, sampling
out["renamed submodules"] = [simulate is tm.core.engine.integrate,
                             sampling is tm.core.engine.schedule,
                             not hasattr(tm.core.engine, "simulate")]
print(json.dumps(out))
"""


def test_every_0_2_module_path_gives_its_module_with_a_warning():
    # in a fresh process, every old path imported once: the same module
    # object as the new path (the old engine package: a package whose
    # names are the new one's), one FutureWarning naming the new path;
    # first on sys.meta_path, so core/engine/cache.py is never run a
    # second time as twomass_ctrl.engine.cache
    import json
    import subprocess
    import sys

    from twomass_ctrl._compat import MOVED, SHADOWED
    res = subprocess.run([sys.executable, "-c", _OLD_PATH],
                         capture_output=True, text=True, check=True)
    out = json.loads(res.stdout)
    assert out.pop("plant is the function")
    assert out.pop("renamed submodules") == [True, True, True]
    for old, new in MOVED.items():
        same, warned, spec = out[old]
        assert same, old
        if old in SHADOWED:
            continue                  # registered at import, without one
        assert warned == [f"twomass_ctrl.{old} is now twomass_ctrl.{new}; "
                          "the old path goes in 0.4"], old
        assert spec == (f"twomass_ctrl.{old}" if old in ("engine", "export")
                        else f"twomass_ctrl.{new}")


def test_a_0_2_module_attribute_warns_at_the_users_line():
    import twomass_ctrl as tm
    with pytest.warns(FutureWarning, match="twomass_ctrl.baselines is now "
                      "twomass_ctrl.control.baselines") as seen:
        module = tm.baselines
    assert module is tm.control.baselines
    assert seen[0].filename == __file__


def test_the_old_plant_path_leaves_the_plant_function_in_place():
    import importlib

    import twomass_ctrl as tm
    from twomass_ctrl.model import plant as module
    old = importlib.import_module("twomass_ctrl.plant")
    assert old is module and old.NOMINAL_PARAMS is module.NOMINAL_PARAMS
    assert callable(tm.plant) and tm.plant is module.plant


def test_a_0_2_front_door_name_gives_the_object_with_a_warning():
    import twomass_ctrl as tm
    from twomass_ctrl.core.blocks import Kernel
    from twomass_ctrl.design.search import design_search
    with pytest.warns(FutureWarning, match="now twomass_ctrl.core.blocks"):
        assert tm.Kernel is Kernel
    with pytest.warns(FutureWarning, match="design.search.design_search"):
        from twomass_ctrl.design import design_search as old
    assert old is design_search
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        tm.nothing          # noqa: B018


def test_the_front_door_is_small_and_every_name_is_there():
    import twomass_ctrl as tm
    assert len(tm.__all__) <= 50
    missing = [n for n in tm.__all__ if not hasattr(tm, n)]
    assert not missing
    # every loop factory alike
    assert {"smc_loop", "pid_loop", "rrc_loop", "statefb_loop",
            "smc_discrete_loop", "build_loop"} <= set(tm.__all__)


def test_the_faces_keep_the_0_2_modules_names():
    # the names 0.2 code reached on the modules that were split; a face
    # module gathers them from its parts
    import twomass_ctrl as tm
    faces = {tm.control.baselines: ("ROBUST_PID", "ROBUST_RRC", "PID_SPECS",
                                    "FF_OUTPUTS", "pid_loop", "tune_rrc"),
             tm.studies.sweeps: ("MAX_RUNS", "Uniform", "SweepResult",
                                 "read_store", "sweep"),
             tm.studies.report: ("FREQUENCY_COLUMNS", "SUMMARY_METRICS",
                                 "Comparison", "compare")}
    for face, names in faces.items():
        assert [n for n in names if not hasattr(face, n)] == [], face


def test_an_old_package_alias_lists_and_warns_like_a_module():
    import importlib
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        engine = importlib.import_module("twomass_ctrl.engine")
        export = importlib.import_module("twomass_ctrl.export")
    assert {"flatten", "run", "closed_loop"} <= set(dir(engine))
    assert {"export_c", "sil_loop", "CController"} <= set(dir(export))
    with pytest.warns(FutureWarning, match="engine.sampling is now "
                      "twomass_ctrl.core.engine.schedule") as seen:
        from twomass_ctrl.engine import sampling
    assert sampling.__name__ == "twomass_ctrl.core.engine.schedule"
    assert seen[0].filename == __file__
