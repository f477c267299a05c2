"""The slow, straightforward reference of the direct-input objective (paper Eq. 46).

The implementation lives in :mod:`vbisi.inverse.reference` (so that ``vbisi bench`` can use it); this
script evaluates it once on the paper's case beside :class:`vbisi.inverse.objective.Objective` and
:class:`vbisi.inverse.compiled.FastResidual` and prints the time and the agreement:
``python benchmarks/reference_objective.py``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from vbisi.experiments.bench import _objective, paper_case
from vbisi.inverse.compiled import FastResidual
from vbisi.inverse.reference import ReferenceObjective

__all__ = ["ReferenceObjective", "main"]


def main() -> int:
    case = paper_case()
    theta = case.truth * np.random.default_rng(0).uniform(0.9, 1.1, case.truth.size)
    obj = _objective(case)
    plain = obj.residual(theta)
    fast = FastResidual(obj).residual(theta)
    for interp in ("linear", "lagrange6"):
        ref = ReferenceObjective(case.measurement, case.known, interpolation=interp)
        t0 = time.perf_counter()
        r = ref.residual(theta)
        wall = time.perf_counter() - t0
        print(
            f"reference ({interp:>9}): {wall * 1e3:6.0f} ms;  max|ref - plain| / max|plain| = "
            f"{np.abs(r - plain).max() / np.abs(plain).max():.1e};  vs fast "
            f"{np.abs(r - fast).max() / np.abs(fast).max():.1e}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
