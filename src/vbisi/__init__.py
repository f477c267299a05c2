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
- simulation core: :func:`constant_speed_path`, :class:`Trajectory`, :class:`SimulationResult`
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
import importlib.abc
import importlib.util
import sys
import warnings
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
    "Trajectory": "vbisi.model.simulation",
    "SimulationResult": "vbisi.model.simulation",
    "constant_speed_path": "vbisi.model.simulation",
    # identification core
    "Measurement": "vbisi.inverse.objective",
    "Objective": "vbisi.inverse.objective",
    "IdentificationResult": "vbisi.inverse.identify",
}

#: module paths of release 0.1 -> where they live now (each forwards, with a DeprecationWarning,
#: for one release; docs/python-api.md, "Moved in 0.2")
MOVED_MODULES: dict[str, str] = {
    "vbisi.batch": "vbisi.app.batch",
    "vbisi.bench": "vbisi.experiments.bench",
    "vbisi.bridge": "vbisi.model.bridge",
    "vbisi.cli_batch": "vbisi.cli.batch",
    "vbisi.cli_field": "vbisi.cli.field",
    "vbisi.cli_monitor": "vbisi.cli.monitor",
    "vbisi.cli_report": "vbisi.cli.report",
    "vbisi.config": "vbisi.io.config",
    "vbisi.diagnose": "vbisi.inverse.identifiability",
    "vbisi.fast": "vbisi.inverse.compiled",
    "vbisi.field.incomplete": "vbisi.field.no_crossing",
    "vbisi.field.lines": "vbisi.field.engine_lines",
    "vbisi.field.synth": "vbisi.synth.raw",
    "vbisi.field_io": "vbisi.io.sessions",
    "vbisi.independent": "vbisi.synth.independent",
    "vbisi.independent_raw": "vbisi.synth.independent_raw",
    "vbisi.io_profiles": "vbisi.io.profiles",
    "vbisi.joint": "vbisi.inverse.joint",
    "vbisi.kalman": "vbisi.inverse.kalman",
    "vbisi.monitor.damage": "vbisi.model.damage",
    "vbisi.monitor.life": "vbisi.app.life",
    "vbisi.monitor.page": "vbisi.present.monitor_page",
    "vbisi.newmark": "vbisi.model.integration",
    "vbisi.noise": "vbisi.inverse.noise",
    "vbisi.objective": "vbisi.inverse.objective",
    "vbisi.params": "vbisi.model.params",
    "vbisi.plots": "vbisi.present.plots",
    "vbisi.projection": "vbisi.inverse.varpro",
    "vbisi.report": "vbisi.present.report",
    "vbisi.road": "vbisi.model.road",
    "vbisi.robustness": "vbisi.experiments.robustness",
    "vbisi.signals": "vbisi.inverse.signals",
    "vbisi.sweep": "vbisi.experiments.sweep",
    "vbisi.validate": "vbisi.experiments.validate",
    "vbisi.vehicle": "vbisi.model.vehicle",
    "vbisi.workflows": "vbisi.app.workflows",
}

#: public names of release 0.1 -> (their new name, the module that defines it)
_RENAMED: dict[str, tuple[str, str]] = {"Path": ("Trajectory", "vbisi.model.simulation")}

__all__ = sorted([*_EXPORTS, "__version__"])


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    if name in _RENAMED:
        new, module = _RENAMED[name]
        warnings.warn(f"vbisi.{name} is now vbisi.{new}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(module), new)
    old = f"vbisi.{name}"
    if old in MOVED_MODULES:
        return importlib.import_module(old)  # through the finder below, which warns
    raise AttributeError(f"module 'vbisi' has no attribute {name!r}")


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``import vbisi.objective`` (a 0.1 path) gives ``vbisi.inverse.objective``, with a warning."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        new = MOVED_MODULES[spec.name]
        warnings.warn(f"{spec.name} is now {new}", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        self._spec = module.__spec__  # the import system sets the alias's spec on it next
        return module

    def exec_module(self, module):
        module.__spec__ = self._spec  # already executed: only its own spec back


sys.meta_path.append(_MovedModuleFinder())


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
