"""The VBI-2D runs of tests/data/vbi2d_runs: the run files' reader and VBI-2D's Rayleigh rule
(README there), with the tyre-damped truck and the beam of test_vbi2d_tyre.py and
test_vbi2d_road.py (test_vbi2d_supports.py has trucks and beams of its own)."""

from __future__ import annotations

import csv
import dataclasses
import gzip
from pathlib import Path

import numpy as np

from vbisi.model.bridge import modal_basis
from vbisi.model.params import Beam, HalfCar

DATA = Path(__file__).parent / "data" / "vbi2d_runs"
G = 9.81
SPEED = 12.0
# VBI-2D's Vehicle_2 of A01_VBI_input_and_run.m (README): dj = [-2, 2], so d1 = d2 = 2 m.
TRUCK = HalfCar(
    ms=10000.0, d1=2.0, d2=2.0, mu1=1000.0, mu2=1000.0, cs1=1e4, cs2=1e4, ks1=1e6, ks2=1e6,
    ku1=1e6, ku2=1e6, inertia=20000.0, cu1=1e4, cu2=1e4,
)  # fmt: skip


def rayleigh(plain: Beam, modes: tuple[int, int] = (0, 1)) -> Beam:
    """``plain`` with VBI-2D's Rayleigh damping: 2 % on its modes ``modes`` (0-based)."""
    w1, w2 = np.sqrt(modal_basis(plain).w2[list(modes)])
    return dataclasses.replace(plain, alpha=2 * 0.02 * w1 * w2 / (w1 + w2), beta=2 * 0.02 / (w1 + w2))


def beam() -> Beam:
    """The paper's beam, 40 elements, Rayleigh damping 2 % on modes 1 and 2 (VBI-2D's rule)."""
    return rayleigh(Beam(length=30.0, n_elements=40, EI=5.5e10, rhoA=1.8e4))


def load_run(name: str) -> dict[str, np.ndarray]:
    """A run file's columns by name."""
    with gzip.open(DATA / name, "rt") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {key: data[:, j] for j, key in enumerate(rows[0])}
