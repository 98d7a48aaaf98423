"""Command-line arguments of the gallery's example scripts (docs/conf.py).

Each example writes its files (a report folder, a CSV, a store) to a
scratch folder of the build, never into the source tree.
"""

import tempfile
from pathlib import Path

_SCRATCH = Path(tempfile.mkdtemp(prefix="twomass_ctrl-gallery-"))
_ARGV = {
    "compare_controllers.py": [str(_SCRATCH / "compare_report")],
    "export_csv.py": ["piecewise-smooth", str(_SCRATCH / "run.csv")],
    "simulate_and_plot.py": ["ks22", str(_SCRATCH / "simulate.png")],
    "sweep_stiffness.py": ["10"],
    "implementation_study.py": [str(_SCRATCH / "study.png")],
    "fmu_cosimulation.py": [str(_SCRATCH / "fmu_cosimulation.png")],
    "sweep_robustness.py": ["60", str(_SCRATCH / "sweep_store"),
                            str(_SCRATCH / "sweep_robustness.png")],
}


def reset_argv(gallery_conf, script_vars):
    """sphinx-gallery's ``reset_argv``: the arguments of one example."""
    return _ARGV.get(Path(script_vars["src_file"]).name, [])
