"""Designing controllers: rules, searches, analyses.

* :mod:`.search`: the held-out design search of every family, on equal
  terms (:func:`~.search.design_search`);
* :mod:`.smc_tuning`: the SMC's own robust evaluation and search, and its
  reaching check;
* :mod:`.for_drive`: every family designed for a drive file
  (:func:`~.for_drive.design_for_drive`);
* :mod:`.analysis`: frequency-domain analysis of the baselines' loops.

In 0.2 this package was one module, ``twomass_ctrl.design``: its names are
still found here, with a ``FutureWarning`` naming
``twomass_ctrl.design.search``, until 0.4.
"""

from .._compat import moved_warning
from . import search


def __getattr__(name):
    # every public name of the 0.2 module, now design.search's
    if not name.startswith("_") and hasattr(search, name):
        moved_warning(f"design.{name}", f"design.search.{name}")
        return getattr(search, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
