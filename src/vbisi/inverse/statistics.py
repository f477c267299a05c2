"""Statistics across separately identified runs (``vbisi batch``'s summary).

Not an identification: a summary of finished ones (mean, spread and a t-based 95 % interval
of every parameter), kept beside them in the inverse layer so that the batch and the reports
read it from one place (:func:`vbisi.inverse.joint.run_statistics` forwards here).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.stats

from vbisi.errors import InputError
from vbisi.inverse.result import IdentificationResult

__all__ = ["run_statistics"]


def run_statistics(
    results: Sequence[IdentificationResult | Mapping[str, float]], confidence: float = 0.95
) -> dict[str, dict[str, Any]]:
    """Mean, spread and a t-based interval of every parameter across separately identified runs.

    Parameters
    ----------
    results : sequence of IdentificationResult or mapping
        Per-run results, or per-run ``{name: value}`` mappings (e.g. ``result.json``'s
        ``parameters``). A result contributes :attr:`~IdentificationResult.params` and
        ``f1_hz``, its first bridge frequency (Hz).
    confidence : float
        Coverage of the interval, in (0, 1).

    Returns
    -------
    dict
        ``{name: {"n", "mean", "median", "std", "ci_low", "ci_high"}}`` for every name (in
        first-seen order), over the runs with a finite value. ``std`` has ``n - 1`` degrees of
        freedom; ``[ci_low, ci_high]`` is the interval for the mean,
        ``mean -+ t_{(1 + confidence) / 2, n - 1} std / sqrt(n)``. With ``n < 2``, ``std`` and
        the interval are NaN.

    Notes
    -----
    The interval assumes independent, roughly normal per-run estimates. Single-run estimates of
    what one crossing does not determine (the end elements' EI, the per-axle scale, docs/method.md)
    scatter by orders of magnitude; compare ``median`` with ``mean`` before trusting either.

    Examples
    --------
    >>> s = run_statistics([{"EI_1": 1.0}, {"EI_1": 3.0}])
    >>> s["EI_1"]["mean"], s["EI_1"]["n"]
    (2.0, 2)
    """
    if not 0 < confidence < 1:
        raise InputError(f"must be in (0, 1), got {confidence!r}", field="confidence")
    rows: list[Mapping[str, float]] = []
    for r in results:
        if isinstance(r, IdentificationResult):
            row = dict(r.params)
            row["f1_hz"] = float(np.asarray(r.frequencies_hz)[0])
            rows.append(row)
        else:
            rows.append(r)
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        v = np.array([row[name] for row in rows if name in row], dtype=float)
        v = v[np.isfinite(v)]
        n = int(v.size)
        stats: dict[str, Any] = {"n": n, "mean": math.nan, "median": math.nan, "std": math.nan}
        stats |= {"ci_low": math.nan, "ci_high": math.nan}
        if n >= 1:
            stats["mean"] = float(v.mean())
            stats["median"] = float(np.median(v))
        if n >= 2:
            std = float(v.std(ddof=1))
            half = float(scipy.stats.t.ppf(0.5 + confidence / 2, n - 1)) * std / math.sqrt(n)
            stats |= {"std": std, "ci_low": stats["mean"] - half, "ci_high": stats["mean"] + half}
        out[name] = stats
    return out
