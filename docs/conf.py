"""Sphinx configuration of the twomass_ctrl documentation.

Build (from the repository root)::

    python -m sphinx -W -b html docs docs/_build/html

Warnings are errors, cross-references are checked (nitpicky), every
example script is executed by sphinx-gallery and every notebook by myst-nb,
so each figure on the site comes from the current code. The references to
python-control, numpy, scipy, matplotlib and Python resolve through
intersphinx where their inventories can be fetched; offline (as on the CI
machine) the build leaves those names as plain text instead of failing on
an unreachable inventory.
"""

import os
import socket
import sys
from pathlib import Path

# the repository (a test builds a copy of docs/ elsewhere and says where)
ROOT = Path(os.environ.get("TWOMASS_DOCS_ROOT",
                           Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

import twomass_ctrl  # noqa: E402

# the gallery and the plot directive draw in this process with Agg; the
# notebooks' kernels must not inherit MPLBACKEND=Agg: ipykernel picks its
# inline backend only where MPLBACKEND is unset, and with Agg every
# plt.show() of a notebook would leave no figure on its page
matplotlib.use("Agg")
os.environ.pop("MPLBACKEND", None)

project = "twomass_ctrl"
author = "the twomass_ctrl developers"
copyright = "2026, the twomass_ctrl developers"
release = version = twomass_ctrl.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    # MathJax shipped with the site: the equations render offline too
    "sphinx-mathjax-offline",
    "sphinx.ext.viewcode",
    "matplotlib.sphinxext.plot_directive",
    "numpydoc",
    "myst_nb",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb",
                 ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "auto_examples/*.py",
                    "auto_examples/*.ipynb", "auto_examples/*.zip",
                    "auto_examples/*.json", "auto_examples/*.md5",
                    "auto_examples/*.codeobj.json"]
templates_path = ["_templates"]
html_theme = "alabaster"
# wider than alabaster's 940 px, so that an 80-column literal block (the
# loop diagrams of the API pages) fits beside the sidebar; custom.css keeps
# wider ones scrolling inside their box instead of clipped
html_theme_options = {"page_width": "1160px", "body_max_width": "none"}
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_title = f"twomass_ctrl {release}"

autosummary_generate = True
autodoc_default_options = {}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

# broken cross-references inside the project fail the build; names of other
# projects' objects are left to intersphinx (plain text offline)
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|matplotlib|control|ct|pandas|dask|numba|"
               r"concurrent|pathlib|pyarrow)(\..*)?"),
    (r"py:.*", r"(ndarray|array_like|callable|optional|Path|float|int|str|"
               r"bool|dict|list|tuple|sequence|mapping|None|object|"
               r"Figure|Axes|TimeResponseData|StateSpace|"
               r"InputOutputSystem|InterconnectedSystem|NonlinearIOSystem|"
               r"NamedSignal|CFUNCTYPE|numba dispatcher|IO system)"),
]


def _online(host="docs.python.org", port=443, timeout=1.5):
    try:
        socket.create_connection((host, port), timeout=timeout).close()
        return True
    except OSError:
        return False


intersphinx_mapping = {
    "python": ("https://docs.python.org/3", None),
    "numpy": ("https://numpy.org/doc/stable", None),
    "scipy": ("https://docs.scipy.org/doc/scipy", None),
    "matplotlib": ("https://matplotlib.org/stable", None),
    "control": ("https://python-control.readthedocs.io/en/stable", None),
} if _online() else {}

# notebooks: executed at build time (they are committed without outputs)
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
# TWOMASS_DOCS_NOTEBOOKS=off (tests/test_docs.py): the notebooks rendered
# as committed, not executed, and of the gallery only sweep_robustness.py
# executed (its figures and arguments stand for the rest); the suite runs
# every notebook and example already (tests/test_examples.py), and twice
# would cost it minutes. The getting-started page is executed either way.
_FAST = os.environ.get("TWOMASS_DOCS_NOTEBOOKS") == "off"
if _FAST:
    nb_execution_excludepatterns = ["notebooks/*"]
myst_enable_extensions = ["dollarmath"]

# the example scripts: every one executed, its figures captured; each
# writes its files to a scratch folder, not into the source tree
# (_gallery.py, beside this file: a callable named by its import path, so
# that Sphinx can cache the configuration)
sys.path.insert(0, str(Path(__file__).resolve().parent))

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"sweep_robustness\.py$" if _FAST else r"\.py$",
    "reset_argv": "_gallery.reset_argv",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "show_memory": False,
}


def _numpydoc_template_compiled_once():
    """numpydoc's docstring template, compiled once per builder.

    numpydoc (1.11) builds a new jinja environment in every call of
    ``get_doc_object``, so it compiled ``numpydoc_docstring.rst`` anew for
    each of the site's ~1,750 docstrings: about 7 s of a 60 s build, in
    the suite's docs test (measured with cProfile). numpydoc's ``setup``
    takes a replacement ``get_doc_object`` for this; this one is numpydoc's
    own, given its template instead of compiling it, so each page is the
    same text.
    """
    import numpydoc.numpydoc as nd
    from numpydoc import docscrape_sphinx as ds

    compiled = {}
    original = ds.get_doc_object

    def get_doc_object(obj, what=None, doc=None, config=None, builder=None):
        config = {} if config is None else config
        if id(builder) not in compiled:
            dirs = [os.path.join(os.path.dirname(ds.__file__), "templates")]
            if builder is not None:
                loader = ds.BuiltinTemplateLoader()
                loader.init(builder, dirs=dirs)
            else:
                loader = ds.FileSystemLoader(dirs)
            compiled[id(builder)] = ds.SandboxedEnvironment(
                loader=loader).get_template("numpydoc_docstring.rst")
        config["template"] = compiled[id(builder)]
        return ds.get_doc_object_orig(
            obj, what=what, doc=doc, config=config,
            class_doc=ds.SphinxClassDoc, func_doc=ds.SphinxFunctionDoc,
            obj_doc=ds.SphinxObjDoc)

    get_doc_object.__doc__ = original.__doc__
    nd.get_doc_object = get_doc_object


def setup(app):
    """numba-compiled functions (the kernels and the equations) are
    documented as functions: they keep their Python signature and
    docstring; numpydoc's template is compiled once
    (:func:`_numpydoc_template_compiled_once`)."""
    _numpydoc_template_compiled_once()
    from sphinx.ext.autodoc import FunctionDocumenter

    plain = FunctionDocumenter.can_document_member.__func__

    def can_document_member(cls, member, membername, isattr, parent):
        return plain(cls, member, membername, isattr, parent) or (
            callable(member) and hasattr(member, "py_func"))
    FunctionDocumenter.can_document_member = classmethod(
        can_document_member)
