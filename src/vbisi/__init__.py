"""vbisi: drive-by bridge monitoring by vehicle-bridge interaction system identification.

The method is that of Shin, Okada and Yamamoto, "Discussion on a Vehicle-Bridge Interaction
System Identification in a Field Test", Sensors 23(1), 539 (2023), doi:10.3390/s23010539;
the model and what vbisi changes: docs/method.md.

The public API (SI units throughout; time on axis 0 of every array):

- workflows with the command line's defaults (:mod:`vbisi.api`): :func:`simulate` (a scenario
  to a simulated crossing), :func:`identify` (a run and an identification file to a
  ``scipy.optimize.OptimizeResult``), :func:`write_report`, :func:`load_scenario`,
  :func:`load_identification`, :func:`read_measurement`
- parameters: :class:`HalfCar`, :class:`SprungMass`, :class:`QuarterCar`, :class:`Beam`,
  :class:`Known`, :func:`parameter_names`, :func:`pack`, :func:`unpack`
- vehicle: :func:`vehicle_matrices`, :func:`half_car`, :class:`VehicleMatrices`
- bridge: :func:`beam_matrices`, :func:`modal_basis`, :func:`natural_frequencies`
- road: :class:`RoadProfile`, :func:`iso8608_profile`, :func:`smooth_road`
- simulation core: :func:`constant_speed_path`, :class:`Path`, :class:`SimulationResult`
  (``vbisi.simulate.simulate`` is the core simulator on matrices; ``vbisi.simulate(...)``
  calls :func:`vbisi.api.simulate`)
- identification core: :class:`Measurement`, :class:`Objective`,
  :class:`IdentificationResult` (``vbisi.identify.identify`` is the core optimizer on an
  objective; ``vbisi.identify(...)`` calls :func:`vbisi.api.identify`)

Names are imported on first use, so ``import vbisi`` (and the ``vbisi`` command's parser)
loads neither NumPy's heavy users nor SciPy, numba or matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS: dict[str, str] = {
    # workflows (the CLI's defaults)
    "load_scenario": "vbisi.api",
    "load_identification": "vbisi.api",
    "read_measurement": "vbisi.api",
    "write_report": "vbisi.api",
    # errors
    "ConvergenceError": "vbisi.errors",
    "InputError": "vbisi.errors",
    # parameters
    "GRAVITY": "vbisi.params",
    "PAPER_BEAM": "vbisi.params",
    "PAPER_VEHICLE": "vbisi.params",
    "TRUCK_VEHICLE": "vbisi.params",
    "Beam": "vbisi.params",
    "HalfCar": "vbisi.params",
    "Known": "vbisi.params",
    "QuarterCar": "vbisi.params",
    "SprungMass": "vbisi.params",
    "pack": "vbisi.params",
    "parameter_names": "vbisi.params",
    "unpack": "vbisi.params",
    # vehicle
    "VehicleMatrices": "vbisi.vehicle",
    "half_car": "vbisi.vehicle",
    "vehicle_matrices": "vbisi.vehicle",
    # bridge
    "beam_matrices": "vbisi.bridge",
    "modal_basis": "vbisi.bridge",
    "natural_frequencies": "vbisi.bridge",
    # road
    "RoadProfile": "vbisi.road",
    "iso8608_profile": "vbisi.road",
    "smooth_road": "vbisi.road",
    # simulation core
    "Path": "vbisi.simulate",
    "SimulationResult": "vbisi.simulate",
    "constant_speed_path": "vbisi.simulate",
    # identification core
    "Measurement": "vbisi.objective",
    "Objective": "vbisi.objective",
    "IdentificationResult": "vbisi.identify",
}

# ``simulate`` and ``identify`` are also submodules: the submodules are callable (they forward
# to vbisi.api), so ``vbisi.simulate(scenario)`` and ``vbisi.simulate.simulate(...)`` both work
# whichever was touched first.
_CALLABLE_SUBMODULES = ("simulate", "identify")

__all__ = sorted([*_EXPORTS, *_CALLABLE_SUBMODULES, "__version__"])


def __getattr__(name: str) -> Any:
    if name in _CALLABLE_SUBMODULES:
        return importlib.import_module(f"vbisi.{name}")
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vbisi' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
