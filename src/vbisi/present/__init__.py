"""Presentation: figures, HTML reports, the batch and monitoring pages.

- :mod:`~vbisi.present.plots` -- the figures (matplotlib, no pyplot) and their style;
- :mod:`~vbisi.present.html` -- the pages' HTML building blocks (CSS, escaping, tables, figures);
- :mod:`~vbisi.present.inputs` -- a result folder read and checked for the report;
- :mod:`~vbisi.present.report` -- one identification's report (``vbisi report RESULT_DIR``), its
  road, PSD and IRI sections in :mod:`~vbisi.present.report_road`;
- :mod:`~vbisi.present.batch_page` -- a batch folder's page (``vbisi report BATCH_DIR``);
- :mod:`~vbisi.present.monitor_page` -- the monitoring edge: trend, change check, per-bridge page.
"""
