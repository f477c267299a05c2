"""Long-term monitoring: a store of crossings per bridge, trends and change detection.

- :mod:`vbisi.monitor.store` -- the monitoring database (SQLite by default, any SQLAlchemy URL).
- :mod:`vbisi.monitor.change` -- change detection and localisation (pure numerics).
- :mod:`vbisi.app.life` -- simulated bridge lives (healthy period, then damage).
- :mod:`vbisi.present.monitor_page` -- the per-bridge HTML page and the trend figure (an edge).

See ``docs/monitoring.md``.
"""
