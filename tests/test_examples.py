"""Every example script and notebook runs headless; notebooks are clean."""

import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
ENV = {**os.environ, "MPLBACKEND": "Agg"}


def test_there_is_something_to_run():
    assert len(EXAMPLES) >= 4 and len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path, tmp_path):
    res = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=ENV,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, tmp_path, monkeypatch):
    from nbclient import NotebookClient
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code"
              for o in c.outputs if o.output_type == "error"]
    assert not errors


def test_readme_code_runs(tmp_path):
    # every ```python block of the README, in order, as one script (a file,
    # so that numba can cache the kernels the README defines)
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 3
    script = tmp_path / "readme.py"
    script.write_text("\n\n".join(blocks))
    res = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=ENV,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]


# Imports a quick start must not need: the packages that only the extras
# bring (the README's install command is a plain ``pip install .``).
_ONLY_IN_EXTRAS = """
import importlib.abc, importlib.metadata as md, re, sys
def _names(req):
    return re.split(r"[ ;<>=!~\\[]", req, maxsplit=1)[0].lower().replace("-", "_")
reqs = md.requires("twomass_ctrl") or []
base = {_names(r) for r in reqs if "extra ==" not in r}
extra = {_names(r) for r in reqs if "extra ==" in r} - base
dists = md.packages_distributions()
blocked = {mod for mod, ds in dists.items()
           if {d.lower().replace("-", "_") for d in ds} <= extra}
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ImportError(f"{name} comes only with an extra")
sys.meta_path.insert(0, _Block())
"""


def test_readme_quick_start_needs_only_the_install_command(tmp_path):
    """The quick start runs with every package that only an extra
    installs made unimportable (pandas, for resp.to_pandas(), is a base
    dependency)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    assert "to_pandas" in block
    script = tmp_path / "quick.py"
    script.write_text(_ONLY_IN_EXTRAS + "\n" + block
                      + "\nassert len(df) == resp.time.size\n")
    res = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=ENV,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
