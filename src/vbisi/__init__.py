"""vbisi: drive-by bridge monitoring by vehicle-bridge interaction system identification.

The public API, by physical subsystem (SI units throughout; time on axis 0 of every array):

- parameters: :class:`HalfCar`, :class:`SprungMass`, :class:`QuarterCar`, :class:`Beam`,
  :class:`Known`, :func:`parameter_names`, :func:`pack`, :func:`unpack`
- vehicle: :func:`vehicle_matrices`, :func:`half_car`, :class:`VehicleMatrices`
- bridge: :func:`beam_matrices`, :func:`modal_basis`, :func:`natural_frequencies`
- road: :class:`RoadProfile`, :func:`iso8608_profile`, :func:`smooth_road`
- simulation (module :mod:`vbisi.simulate`): ``vbisi.simulate.simulate``,
  :func:`constant_speed_path`, :class:`SimulationResult`
"""

from vbisi.bridge import beam_matrices, modal_basis, natural_frequencies
from vbisi.errors import ConvergenceError, InputError
from vbisi.params import (
    GRAVITY,
    PAPER_BEAM,
    PAPER_VEHICLE,
    TRUCK_VEHICLE,
    Beam,
    HalfCar,
    Known,
    QuarterCar,
    SprungMass,
    pack,
    parameter_names,
    unpack,
)
from vbisi.simulate import Path, SimulationResult, constant_speed_path
from vbisi.vehicle import VehicleMatrices, half_car, vehicle_matrices

__version__ = "0.1.0"

__all__ = [
    "GRAVITY",
    "PAPER_BEAM",
    "PAPER_VEHICLE",
    "TRUCK_VEHICLE",
    "Beam",
    "ConvergenceError",
    "HalfCar",
    "InputError",
    "Known",
    "Path",
    "QuarterCar",
    "SimulationResult",
    "SprungMass",
    "VehicleMatrices",
    "__version__",
    "beam_matrices",
    "constant_speed_path",
    "half_car",
    "modal_basis",
    "natural_frequencies",
    "pack",
    "parameter_names",
    "unpack",
    "vehicle_matrices",
]
