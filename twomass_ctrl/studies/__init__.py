"""Studies built on runs and designs.

* :mod:`.report`: the comparison of controllers
  (:func:`~.report.compare`) and its HTML report;
* :mod:`.sweeps`: runs over a space of parameters, stored and resumable;
* :mod:`.reproduce`: the paper's figures and claims;
* :mod:`.study`: the implementation study (what a drive's sample period,
  delay and encoders cost each controller).
"""
