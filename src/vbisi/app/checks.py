"""Checks of a run against its identification file, before any numerical work.

Shared by ``vbisi identify``, ``vbisi batch`` and :func:`vbisi.api.identify`.
"""

from __future__ import annotations

from pathlib import Path

from vbisi.errors import InputError
from vbisi.io.sidecars import sidecar_span

__all__ = ["SPAN_TOL_REL", "WHEELBASE_TOL_M", "WHEELBASE_TOL_REL", "check_run", "check_run_fits_known"]

#: Tolerances of :func:`check_run_fits_known`: wheelbase in m and relative, span relative.
WHEELBASE_TOL_M = 0.01
WHEELBASE_TOL_REL = 0.005
SPAN_TOL_REL = 0.005


def check_run_fits_known(measurement, config, run_path: str | Path | None = None) -> None:
    """Stop (InputError) when a run does not fit the identification's ``[known]`` table.

    Checks the wheelbase (the median of ``x1 - x2`` against ``known.D``, within
    ``max(1 cm, 0.5 %)``) and, when a sidecar beside the run states it (``truth.json``'s
    ``known.length``, or a ``summary.json`` one folder up with ``bridge.length``), the span
    (within 0.5 %).

    Raises
    ------
    InputError
        Naming the identification file and the key (``known.D``, ``known.length``).
    """
    import numpy as np

    known = config.known
    source = getattr(config, "source", None) or None
    gap = float(np.median(measurement.x[:, 0] - measurement.x[:, 1]))
    if abs(gap - known.D) > max(WHEELBASE_TOL_M, WHEELBASE_TOL_REL * known.D):
        for factor, unit in ((1000.0, "mm"), (100.0, "cm")):
            if abs(gap / factor - known.D) <= max(WHEELBASE_TOL_M, WHEELBASE_TOL_REL * known.D):
                raise InputError(
                    f"the run's positions look like {unit}: its axles are {gap:.4g} apart (x1 - x2), "
                    f"{factor:g} times the wheelbase D = {known.D:.4g} m of {source or '[known]'} "
                    "(x1 and x2 must be in m)",
                    source=str(run_path) if run_path is not None else measurement.source or None,
                    field="x1",
                )
        raise InputError(
            f"the run's axles are {gap:.4g} m apart (x1 - x2) but the wheelbase D is {known.D:.4g} m",
            source=source,
            field="known.D",
        )
    if run_path is not None:
        stated = sidecar_span(Path(run_path))
        if stated is not None and abs(stated[0] - known.length) > SPAN_TOL_REL * stated[0]:
            raise InputError(
                f"the bridge span is {known.length:g} m but {stated[1]} says {stated[0]:g} m",
                source=source,
                field="known.length",
            )


def check_run(measurement, config, run_path: str | Path | None = None, *, check_known: bool = True) -> None:
    """Every check ``vbisi identify`` makes before the numerical work, in its order.

    The identification's values within the plausibility bounds
    (:func:`vbisi.io.config.check_identification_values`), :func:`check_run_fits_known` (unless
    ``check_known`` is false), then the run against the knowns and the ``[method]`` settings
    (:func:`vbisi.app.workflows.make_objective` builds the objective once and drops it; it
    refuses a run whose content cannot be a crossing, :func:`vbisi.model.plausibility.check_run_content`,
    and a band the run's sampling cannot carry, :func:`vbisi.model.plausibility.check_filter_band`).
    ``vbisi batch`` reaches the same run checks through ``make_objective``.

    Raises
    ------
    InputError
        Naming the file and the key.
    """
    from vbisi.app.workflows import make_objective
    from vbisi.io.config import check_identification_values

    check_identification_values(config)  # a config built in Python skips parse_identification
    if check_known:
        check_run_fits_known(measurement, config, run_path)
    make_objective(measurement, config)
