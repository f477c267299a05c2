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
  (``vbisi.model.simulation.simulate`` is the core simulator on matrices; ``vbisi.simulate(...)``
  calls :func:`vbisi.api.simulate`)
- identification core: :class:`Measurement`, :class:`Objective`,
  :class:`IdentificationResult` (``vbisi.inverse.identify.identify`` is the core optimizer on an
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
    "simulate": "vbisi.api",
    "identify": "vbisi.api",
    "load_scenario": "vbisi.api",
    "load_identification": "vbisi.api",
    "read_measurement": "vbisi.api",
    "write_report": "vbisi.api",
    # errors
    "ConvergenceError": "vbisi.errors",
    "InputError": "vbisi.errors",
    # parameters
    "GRAVITY": "vbisi.model.params",
    "PAPER_BEAM": "vbisi.model.params",
    "PAPER_VEHICLE": "vbisi.model.params",
    "TRUCK_VEHICLE": "vbisi.model.params",
    "Beam": "vbisi.model.params",
    "HalfCar": "vbisi.model.params",
    "Known": "vbisi.model.params",
    "QuarterCar": "vbisi.model.params",
    "SprungMass": "vbisi.model.params",
    "pack": "vbisi.model.params",
    "parameter_names": "vbisi.model.params",
    "unpack": "vbisi.model.params",
    # vehicle
    "VehicleMatrices": "vbisi.model.vehicle",
    "half_car": "vbisi.model.vehicle",
    "vehicle_matrices": "vbisi.model.vehicle",
    # bridge
    "beam_matrices": "vbisi.model.bridge",
    "modal_basis": "vbisi.model.bridge",
    "natural_frequencies": "vbisi.model.bridge",
    # road
    "RoadProfile": "vbisi.model.road",
    "iso8608_profile": "vbisi.model.road",
    "smooth_road": "vbisi.model.road",
    # simulation core
    "Path": "vbisi.model.simulation",
    "SimulationResult": "vbisi.model.simulation",
    "constant_speed_path": "vbisi.model.simulation",
    # identification core
    "Measurement": "vbisi.inverse.objective",
    "Objective": "vbisi.inverse.objective",
    "IdentificationResult": "vbisi.inverse.identify",
}

# ``simulate`` and ``identify`` are also submodules: the submodules are callable (they forward
# to vbisi.api), so ``vbisi.simulate(scenario)`` and ``vbisi.model.simulation.simulate(...)`` both work
# whichever was touched first.
_CALLABLE_SUBMODULES = ("simulate", "identify")

__all__ = sorted([*_EXPORTS, *_CALLABLE_SUBMODULES, "__version__"])


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vbisi' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
