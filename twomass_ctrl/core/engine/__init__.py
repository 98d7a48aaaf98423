"""The engine: a loop's structure, its generated compiled code, two solvers.

One job a module:

* :mod:`.structure`: :class:`~.structure.LoopStructure`, python-control's
  connection maps decoded once; :func:`~.structure.close_loop`;
* :mod:`.codegen`: the generated module's template and lines;
* :mod:`.cache`: the disk cache and what may be trusted in it;
* :mod:`.solvers`: CyRK's C API with named arguments;
* :mod:`.flat`: :class:`~.flat.FlatSystem` and :func:`~.flat.flatten`;
* :mod:`.integrate`: :func:`~.integrate.run` and
  :func:`~.integrate.run_batch` on both engines;
* :mod:`.schedule`: the samples of a sampled loop and what the python
  engine does at one;
* :mod:`.stepper`: the compiled engine's own integrators for sampled
  loops;
* :mod:`.discrete`: a sampled loop over one period as a discrete-time
  linear model (:func:`~.discrete.linearize`), and
  :class:`~.discrete.SampledLoop`.
* :mod:`.ctlapi`: the python-control entries the python engine calls
  (the private ones among them, in this one place, with why).

Nothing here imports the plant, the controllers or the scenarios: the
domain comes in through the arguments.
"""

from .cache import CacheWarning, cache_dir
from .flat import FlatSystem, flatten
from .integrate import (
                       DEFAULT_ATOL,
                       DEFAULT_METHOD,
                       DEFAULT_RTOL,
                       DIVERGENCE_LIMIT,
                       SimulationError,
                       closed_loop,
                       run,
                       run_batch,
)
from .structure import EngineError, LoopStructure, close_loop

__all__ = ["CacheWarning", "cache_dir", "FlatSystem", "flatten",
           "DEFAULT_ATOL", "DEFAULT_METHOD", "DEFAULT_RTOL",
           "DIVERGENCE_LIMIT", "SimulationError", "closed_loop", "run",
           "run_batch", "EngineError", "LoopStructure", "close_loop"]
