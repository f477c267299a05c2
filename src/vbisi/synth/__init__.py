"""Synthetic field data: raw logger sessions and the independent full-FE generator.

- :mod:`vbisi.synth.session`: the one raw-session synthesiser (run-up time line, tilted
  accelerometers with engine lines, bias and noise, GPS with its errors, the bridge's sensor).
- :mod:`vbisi.synth.raw`: vbisi's simulated crossings -> raw sessions, and their truth on a run's
  clock.
- :mod:`vbisi.synth.independent`: a monolithic full-FE vehicle-bridge simulation that is not the
  identification's model (the robustness grid's truth).
- :mod:`vbisi.synth.independent_raw`: its crossings as raw field sessions.
"""

from vbisi.synth.raw import bridge_midspan_acceleration, synthesize_raw, truth_on_clock

__all__ = ["bridge_midspan_acceleration", "synthesize_raw", "truth_on_clock"]
