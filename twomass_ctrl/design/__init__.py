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

#: The public names of the 0.2 module ``twomass_ctrl.design``.
_OLD_NAMES = ("DESIGN_T_MAX", "DESIGN_K_S", "TV_BUDGET", "LIMIT_WINDOW",
              "SETTLE_FRACTION", "T_SKIP", "DEFAULT_BUDGET", "DESIGN_STEPS",
              "DESIGN_SCENARIOS", "run_score", "objective", "Family",
              "STATEFB_START", "SMC_START", "FAMILIES", "DesignResult",
              "design_search")


def __getattr__(name):
    # a name of the 0.2 module, now design.search's
    if name in _OLD_NAMES:
        moved_warning(f"design.{name}", f"design.search.{name}")
        return getattr(search, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
