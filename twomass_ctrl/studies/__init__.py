"""Studies built on runs and designs.

* :mod:`.report`: the comparison of controllers
  (:func:`~.report.compare`); :mod:`.report_html` and
  :mod:`.report_figures`: its HTML report and figures;
  :mod:`.drive_report`: the comparison on a drive file's drive;
* :mod:`.sweeps`: runs over a space of parameters, stored and resumable
  (:mod:`.sweep_space`, :mod:`.sweep_store`, :mod:`.sweep_result`);
* :mod:`.reproduce`: the paper's figures and claims;
* :mod:`.study`: the implementation study (what a drive's sample period,
  delay and encoders cost each controller).
"""
