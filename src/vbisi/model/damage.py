"""Named damage of a beam: element stiffness factors and cracks (pure numerics).

Two kinds (docs/monitoring.md):

- ``{element = j, factor = f}``: EI_j multiplied by f (0 < f <= 1 for a loss; j is 1-based,
  from the bridge's entrance, x = 0).
- ``{crack = x, depth = a, zone = l}``: an open crack at position x (m) with depth ratio
  a = crack depth / section depth (0 <= a < 1), smeared over a zone of length l (m, default
  1.0) centred on x. Inside the zone the bending stiffness is that of the uncracked ligament
  of a rectangular section, EI (1 - a)^3; an element that the zone covers over a fraction c of
  its length gets the equivalent stiffness of the two parts in series under a uniform moment,
  ``1 / EI_eff = (1 - c) / EI + c / (EI (1 - a)^3)``.

Several entries multiply.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from vbisi.errors import InputError

__all__ = ["DEFAULT_CRACK_ZONE", "damage_factors"]

DEFAULT_CRACK_ZONE = 1.0
"""m, length over which a crack's stiffness loss is smeared (about a section depth)."""


def _number(entry: Mapping[str, Any], key: str, field: str) -> float:
    v = entry.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
        raise InputError(f"must be a number, got {v!r}", field=f"{field}.{key}")
    return float(v)


def damage_factors(damage: Sequence[Mapping[str, Any]], length: float, n_elements: int) -> np.ndarray:
    """The factor on each element's EI that a list of named damages gives.

    Parameters
    ----------
    damage : sequence of mappings
        ``{"element": j, "factor": f}`` or ``{"crack": x, "depth": a, "zone": l}`` (zone optional).
    length : float
        Span, m.
    n_elements : int

    Returns
    -------
    ndarray, shape (n_elements,)
        Factors in (0, 1] for losses (a factor above 1 is allowed: a repair).

    Examples
    --------
    >>> damage_factors([{"element": 2, "factor": 0.9}], 30.0, 3).tolist()
    [1.0, 0.9, 1.0]
    >>> f = damage_factors([{"crack": 5.0, "depth": 0.5, "zone": 2.0}], 30.0, 3)
    >>> round(float(f[0]), 4)  # 1 / (0.8 + 0.2 / 0.125)
    0.4167
    """
    factors = np.ones(n_elements)
    le = length / n_elements
    for i, entry in enumerate(damage):
        field = f"bridge.damage[{i}]"
        if not isinstance(entry, Mapping):
            raise InputError("must be a table such as {element = 4, factor = 0.9}", field=field)
        keys = set(entry)
        if keys == {"element", "factor"}:
            j = entry["element"]
            if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= n_elements:
                raise InputError(
                    f"must be a whole number 1..{n_elements}, got {j!r}", field=f"{field}.element"
                )
            f = _number(entry, "factor", field)
            if not 0 < f <= 10:
                raise InputError(f"must be in (0, 10], got {f}", field=f"{field}.factor")
            factors[j - 1] *= f
        elif keys in ({"crack", "depth"}, {"crack", "depth", "zone"}):
            x = _number(entry, "crack", field)
            a = _number(entry, "depth", field)
            zone = _number(entry, "zone", field) if "zone" in entry else DEFAULT_CRACK_ZONE
            if not 0 <= x <= length:
                raise InputError(f"must be within the span 0..{length:g} m, got {x}", field=f"{field}.crack")
            if not 0 <= a < 1:
                raise InputError(f"must be in [0, 1), got {a}", field=f"{field}.depth")
            if not 0 < zone <= length:
                raise InputError(f"must be in (0, {length:g}] m, got {zone}", field=f"{field}.zone")
            lo, hi = max(0.0, x - zone / 2), min(length, x + zone / 2)
            edges = np.arange(n_elements + 1) * le
            cover = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None) / le
            factors *= 1.0 / ((1.0 - cover) + cover / (1.0 - a) ** 3)
        else:
            raise InputError(
                "must be {element = j, factor = f} or {crack = x, depth = a, zone = l}; got keys "
                + ", ".join(sorted(map(str, keys))),
                field=field,
            )
    return factors
