"""Synthetic field data: raw logger sessions and the independent full-FE generator.

- :mod:`vbisi.synth.raw`: a simulated crossing -> a raw session's logs, and its truth on a run's clock.
- :mod:`vbisi.synth.independent`: a monolithic full-FE vehicle-bridge simulation that is not the
  identification's model (the robustness grid's truth).
- :mod:`vbisi.synth.independent_raw`: its crossings as raw field sessions.
"""

from vbisi.synth.raw import synthesize_raw, truth_on_clock

__all__ = ["synthesize_raw", "truth_on_clock"]
