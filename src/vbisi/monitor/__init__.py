"""Long-term monitoring: a store of crossings per bridge and change detection.

- :mod:`vbisi.monitor.store` -- the monitoring database (SQLite by default, any SQLAlchemy URL).
- :mod:`vbisi.monitor.change` -- change detection and localisation (pure numerics).

Reading result folders into the store is :mod:`vbisi.io.ingest`'s; the check over a bridge's
crossings is :mod:`vbisi.app.monitoring`'s, simulated lives :mod:`vbisi.app.life`'s and the page
:mod:`vbisi.present.monitor_page`'s. See ``docs/monitoring.md``.
"""
