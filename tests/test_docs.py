"""The documentation builds: warnings are errors, cross-references inside
the project are checked (nitpicky), the getting-started page and one
gallery example run. The notebooks are rendered as committed here and the
other examples rendered unexecuted (``TWOMASS_DOCS_NOTEBOOKS=off``,
docs/conf.py): each already runs in tests/test_examples.py, and running
them twice cost the suite minutes."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_the_site_builds_without_a_warning(tmp_path):
    pytest.importorskip("sphinx", reason="sphinx is in the test and docs "
                        "extras")
    for mod in ("numpydoc", "myst_nb", "sphinx_gallery"):
        pytest.importorskip(mod, reason=f"{mod} is in the docs extra")
    # a copy of docs/, so that the build's generated pages never land in
    # the source tree of a test run
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs, symlinks=True,
                    ignore=shutil.ignore_patterns("_build", "generated",
                                                  "auto_examples",
                                                  "jupyter_execute"))
    (docs / "notebooks").unlink()
    (docs / "notebooks").symlink_to(ROOT / "notebooks")
    env = {**os.environ, "MPLBACKEND": "Agg",
           "TWOMASS_DOCS_ROOT": str(ROOT), "TWOMASS_DOCS_NOTEBOOKS": "off"}
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W",
                          "--keep-going", "-q", "-b", "html", str(docs),
                          str(tmp_path / "html")], env=env,
                         capture_output=True, text=True, timeout=600)
    warnings = [ln for ln in res.stderr.splitlines()
                if "WARNING" in ln or "ERROR" in ln]
    warnings = [w for w in warnings if "IPKernelApp" not in w]
    assert res.returncode == 0 and not warnings, \
        "\n".join(warnings) or res.stderr[-3000:]
    html = tmp_path / "html"
    assert (html / "index.html").exists()
    # the gallery ran the examples and kept their figures
    assert list((html / "_images").glob("sphx_glr_sweep_robustness_*.png"))
    assert (html / "generated" / "twomass_ctrl.studies.sweeps.sweep.html").exists()
