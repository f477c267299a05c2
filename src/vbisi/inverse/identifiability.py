"""Identifiability of the VBISI problem at a solution: the residual Jacobian's singular values.

Parameters are taken in logarithms, so a singular vector reads as "scale these parameters by
these powers together": a small singular value means the data barely change when the
parameters move that way, i.e. that combination is not determined by this crossing.

:func:`log_modal` and :func:`derived_log_gradients` give the quantities reported beside the
parameters (f1, zeta1, the vehicle's ratios) and their log-gradients, for the intervals
(:mod:`vbisi.inverse._intervals`) and a measured frequency's residual row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vbisi.inverse.objective import Objective
from vbisi.model.params import Known, unpack


def log_jacobian(objective: Objective, theta: np.ndarray, rel_step: float = 1e-5) -> np.ndarray:
    """Central-difference Jacobian of the residual with respect to ``log(theta)``.

    Parameters
    ----------
    objective : Objective
    theta : ndarray, shape (p,)
        A feasible parameter vector.
    rel_step : float
        Step in ``log(theta)``.

    Returns
    -------
    ndarray, shape (m, p)
        ``d residual / d log(theta_j)``.
    """
    theta = np.asarray(theta, dtype=float)
    r0 = objective.residual(theta)
    cols = []
    for j in range(theta.size):
        up, dn = theta.copy(), theta.copy()
        up[j] *= np.exp(rel_step)
        dn[j] *= np.exp(-rel_step)
        r_up, r_dn = objective.residual(up), objective.residual(dn)
        ok_up, ok_dn = bool(np.all(np.isfinite(r_up))), bool(np.all(np.isfinite(r_dn)))
        if ok_up and ok_dn:
            cols.append((r_up - r_dn) / (2 * rel_step))
        elif ok_up:  # at a feasibility bound (d1 -> D, masses -> M/2): one-sided
            cols.append((r_up - r0) / rel_step)
        elif ok_dn:
            cols.append((r0 - r_dn) / rel_step)
        else:
            cols.append(np.full(r0.shape, np.nan))
    return np.column_stack(cols)


@dataclass(frozen=True)
class Identifiability:
    """Singular value decomposition of the log-parameter Jacobian.

    Attributes
    ----------
    names : tuple of str
    singular_values : ndarray, shape (p,)
        Descending.
    directions : ndarray, shape (p, p)
        Row k is the k-th right singular vector (a direction in log-parameter space).
    residual_norm : float
        Norm of the residual at theta.
    """

    names: tuple[str, ...]
    singular_values: np.ndarray
    directions: np.ndarray
    residual_norm: float

    @property
    def condition_number(self) -> float:
        """Largest over smallest singular value."""
        return float(self.singular_values[0] / max(self.singular_values[-1], 1e-300))

    def describe(self, k: int, threshold: float = 0.25) -> str:
        """Direction k in words: the parameters that move together and how."""
        v = self.directions[k]
        order = np.argsort(-np.abs(v))
        parts = []
        for j in order:
            if abs(v[j]) < threshold * np.abs(v).max():
                break
            parts.append(f"{self.names[j]}^{v[j]:+.2f}")
        return " * ".join(parts)


def identifiability(objective: Objective, theta: np.ndarray) -> Identifiability:
    """Identifiability diagnostics of ``objective`` at ``theta``."""
    jac = log_jacobian(objective, theta)
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    res = objective.residual(theta)
    return Identifiability(tuple(objective.names), s, vt, float(np.linalg.norm(res)))


def diagnose_text(objective: Objective, theta: np.ndarray, n_weak: int = 5) -> str:
    """A plain-text identifiability report (``vbisi identify --diagnose``)."""
    d = identifiability(objective, theta)
    s = d.singular_values
    lines = [
        "Identifiability at the solution (Jacobian of the road residual w.r.t. log-parameters)",
        f"  residual norm {d.residual_norm:.3e}; condition number {d.condition_number:.3e}",
        "  singular values (relative to the largest):",
        "    " + "  ".join(f"{v / s[0]:.1e}" for v in s),
        f"  the {min(n_weak, s.size)} weakest combinations (scaling the parameters by these powers "
        "together changes the residual least):",
    ]
    for k in range(s.size - 1, max(-1, s.size - 1 - n_weak), -1):
        # A step of 1 % along this direction changes the residual norm by about s_k * 0.01.
        lines.append(f"    s = {s[k] / s[0]:.1e}: {d.describe(k)}")
    noise_floor = d.residual_norm
    lines.append(
        "  a combination whose singular value times a plausible relative error (e.g. 0.01) is "
        f"below the residual norm ({noise_floor:.1e}) is not determined by this crossing."
    )
    return "\n".join(lines)


def log_modal(theta: np.ndarray, known: Known) -> tuple[float, float]:
    """log f1 (Hz) and log zeta1 (first mode's damping ratio) of theta's bridge."""
    from vbisi.model.bridge import modal_basis

    modes = modal_basis(unpack(theta, known)[1])
    return float(np.log(modes.frequencies_hz[0])), float(np.log(modes.damping_ratios[0]))


def derived_log_gradients(theta: np.ndarray, known: Known) -> dict[str, tuple[float, np.ndarray]]:
    """Value and d log(q) / d log(theta) of the quantities reported beside the parameters."""
    n = theta.size
    out: dict[str, tuple[float, np.ndarray]] = {}
    lf, lz = log_modal(theta, known)
    gf, gz = np.zeros(n), np.zeros(n)
    h = 1e-5
    for j in range(9, n):  # only rhoA, alpha, beta and EI change the bridge's modes
        e = np.zeros(n)
        e[j] = h
        f, z = log_modal(theta * np.exp(e), known)
        gf[j], gz[j] = (f - lf) / h, (z - lz) / h
    out["f1_hz"] = (float(np.exp(lf)), gf)
    out["zeta1"] = (float(np.exp(lz)), gz)
    idx = {name: i for i, name in enumerate(("d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2"))}
    for axle in ("1", "2"):
        for num in ("cs", "mu"):
            g = np.zeros(n)
            g[idx[num + axle]], g[idx["ku" + axle]] = 1.0, -1.0
            out[f"{num}{axle}/ku{axle}"] = (float(theta[idx[num + axle]] / theta[idx["ku" + axle]]), g)
    if known.cu_identified:  # each tyre's lag tau = cu/ku, s: what the data fix (not cu itself)
        for a, axle in enumerate(("1", "2")):
            c = n - 2 + a  # (cu1, cu2 follow the element stiffnesses)
            g = np.zeros(n)
            g[c], g[idx["ku" + axle]] = 1.0, -1.0
            out[f"cu{axle}/ku{axle}"] = (float(theta[c] / theta[idx["ku" + axle]]), g)
    return out
