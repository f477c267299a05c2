"""Monitoring a bridge from its store: periods, trend rows, the change check and its text.

Reads a bridge's crossings from the store (:mod:`vbisi.monitor.store`), puts them on a common
time axis and calls the change detection (:mod:`vbisi.monitor.change`); ``vbisi monitor trend``
and ``vbisi monitor check`` print what this returns, and ``vbisi monitor page``
(:mod:`vbisi.present.monitor_page`) draws it.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vbisi.errors import InputError
from vbisi.monitor.change import (
    MAX_PRIOR_SHARE,
    MIN_TEMPERATURE_SPREAD,
    POWER,
    ChangeResult,
    ChangeSize,
    DegenerateBaseline,
    Estimates,
    data_only,
    detect_change,
    scan_change,
    stiffness_projection,
)
from vbisi.monitor.store import Store, bridge_block, complete_rows, parse_time

__all__ = [
    "BY",
    "STIFFNESS",
    "Period",
    "check_bridge",
    "check_document",
    "check_text",
    "data_estimates_of",
    "days_since",
    "estimates_of",
    "parse_period",
    "stiffness_series",
    "trend_rows",
]


@dataclass(frozen=True)
class Period:
    """A time range [start, end) in naive UTC."""

    start: dt.datetime
    end: dt.datetime

    def __str__(self) -> str:
        return f"{self.start:%Y-%m-%d %H:%M}..{self.end:%Y-%m-%d %H:%M}"


def parse_period(text: str, field: str = "--baseline") -> Period:
    """``DATE..DATE`` (ISO 8601 dates or times); a plain end date includes that whole day."""
    if not isinstance(text, str) or ".." not in text:
        raise InputError(f"must be DATE..DATE (e.g. 2024-01-01..2024-12-31), got {text!r}", field=field)
    a, b = text.split("..", 1)
    start = parse_time(a, field=field)
    end = parse_time(b, field=field)
    if len(b.strip()) == 10:  # a date: the whole day
        end += dt.timedelta(days=1)
    if not start < end:
        raise InputError(f"the start must come before the end, got {text!r}", field=field)
    return Period(start, end)


def days_since(times, t0) -> np.ndarray:
    """Days since ``t0`` of each time (datetimes or datetime64)."""
    t = np.asarray(times, dtype="datetime64[us]")
    return (t - np.datetime64(t0, "us")) / np.timedelta64(86_400_000_000, "us")


def estimates_of(s: dict[str, Any], name: str, days: np.ndarray, mask: np.ndarray) -> Estimates:
    """The :class:`~vbisi.monitor.change.Estimates` of quantity ``name`` in a store series ``s``.

    Log values and their log standard deviations (and the temperatures) of the crossings
    selected by ``mask``, at ``days`` since the series' first crossing.
    """
    q = s[name]
    return Estimates(days[mask], np.log(q["value"][mask]), q["std_log"][mask], s["temperature"][mask])


def data_estimates_of(s: dict[str, Any], name: str, days: np.ndarray, mask: np.ndarray) -> Estimates:
    """:func:`estimates_of` with each crossing's prior removed (:func:`~vbisi.monitor.change.data_only`).

    NaN where a crossing's estimate carries no data information beyond its prior (prior share
    above :data:`~vbisi.monitor.change.MAX_PRIOR_SHARE`) or its prior was not stored.
    """
    q = s[name]
    with np.errstate(invalid="ignore", divide="ignore"):
        prior_y = np.log(q["prior_value"][mask])
    y, sd, _ = data_only(np.log(q["value"][mask]), q["std_log"][mask], prior_y, q["prior_std_log"][mask])
    return Estimates(days[mask], y, sd, s["temperature"][mask])


def _not_determined(s: dict[str, Any], name: str, mask: np.ndarray) -> int:
    """Crossings of ``mask`` whose result says the quantity was not determined by the data."""
    return int(np.sum(s[name]["determined"][mask] == 0.0))


def trend_rows(store: Store, bridge: str, quantity: str) -> list[dict[str, Any]]:
    """One row per crossing: time, value, 95 % interval, temperature, ``determined``, ``estimate``.

    ``determined``: the result's verdict that the data (not the prior) determined the quantity;
    None where the result did not say (or was stored before schema version 4). ``estimate``:
    ``"crossing"``, or ``"campaign"`` for a joint estimate, with its ``time_start`` and
    ``members`` (``time`` is its last crossing's).
    """
    store.bridge(bridge)
    if quantity not in store.quantities(bridge):
        known = ", ".join(store.quantities(bridge))
        raise InputError(
            f"no quantity {quantity!r} for bridge {bridge!r} (stored: {known})", field="--quantity"
        )
    s = store.series(bridge, [quantity])
    q = s[quantity]
    joint = store.columns(bridge, [], fields=(), kind="joint")
    spans = {
        int(c): {"time_start": str(t0) + "Z", "members": int(m)}
        for c, t0, m in zip(joint["crossing"], joint["time_start64"], joint["members"], strict=True)
    }
    return [
        {
            "time": t.isoformat() + "Z",
            "value": float(q["value"][i]),
            "lo": _none(q["lo"][i]),
            "hi": _none(q["hi"][i]),
            "std_log": _none(q["std_log"][i]),
            "temperature": _none(s["temperature"][i]),
            "determined": None if not math.isfinite(q["determined"][i]) else bool(q["determined"][i]),
            **(
                {"estimate": "campaign", **spans[int(s["crossing"][i])]}
                if int(s["crossing"][i]) in spans
                else {"estimate": "crossing"}
            ),
        }
        for i, t in enumerate(s["time"])
    ]


def _none(v: float) -> float | None:
    return None if not math.isfinite(float(v)) else float(v)


_CHECK_FIELDS = ("value", "std_log")
"""What the change test reads of each quantity (the interval bounds are for trends and pages)."""

_SIZE_FIELDS = ("prior_value", "prior_std_log", "determined")
"""What the sizes read besides, of f1 and the element stiffnesses only (a faster read)."""


def _size_fields(names) -> dict[str, tuple[str, ...]]:
    return {q: _SIZE_FIELDS for q in names if q == "f1_hz" or q.startswith("EI_")}


STIFFNESS = "stiffness_index"
"""The check's default quantity where the store allows it (:func:`stiffness_projection`)."""

BY = ("auto", "crossing", "campaign")
"""What a check's estimates are (``--by``): each crossing's own identification (kind "single"),
each campaign's joint one (kind "joint": several crossings identified together, one estimate
covering their time span), or ``auto``: the campaigns where the baseline holds at least
:data:`MIN_BASELINE` of them and the recent period one, else the crossings. The two kinds are
never mixed: a campaign's estimate and its crossings' own are the same data twice."""

MIN_BASELINE = 4
"""Estimates a baseline needs at the least (crossings or campaigns)."""


def _kind(by: str) -> str:
    return "joint" if by == "campaign" else "single"


def _in_period(s: dict[str, Any], period: Period) -> np.ndarray:
    """The estimates inside ``period``: a crossing by its time, a campaign by its whole span
    (``time_start64`` .. ``time64``; one that straddles the period's ends is in neither)."""
    t = np.asarray(s["time64"], dtype="datetime64[us]")
    t0 = np.asarray(s.get("time_start64", t), dtype="datetime64[us]")
    return (t0 >= np.datetime64(period.start)) & (t < np.datetime64(period.end))


def choose_by(store: Store, bridge: str, baseline: Period, recent: Period | None, by: str = "auto") -> str:
    """``"crossing"`` or ``"campaign"``: what ``by`` (:data:`BY`) comes to for this bridge and periods."""
    if by not in BY:
        raise InputError(f"must be one of {', '.join(BY)}, got {by!r}", field="--by")
    if by != "auto":
        return by
    cols = store.columns(bridge, [], fields=(), kind="joint")
    if not len(cols["time"]):
        return "crossing"
    in_base = _in_period(cols, baseline)
    if recent is None:
        last = cols["time64"].max().item()
        recent = Period(baseline.end, max(last, baseline.end) + dt.timedelta(seconds=1))
    in_recent = _in_period(cols, recent)
    return "campaign" if in_base.sum() >= MIN_BASELINE and in_recent.any() else "crossing"


def check_bridge(
    store: Store,
    bridge: str,
    baseline: Period,
    *,
    recent: Period | None = None,
    alpha: float = 0.01,
    quantity: str = "auto",
    direction: str = "any",
    by: str = "auto",
    _columns: dict[str, Any] | None = None,
    _series: dict[str, Any] | None = None,
    _locate: bool = True,
    _n_tests: int = 1,
) -> tuple[ChangeResult, dict[str, Any]]:
    """Run the change test on a bridge's stored crossings.

    ``quantity``: a stored quantity (e.g. ``f1_hz``), ``"stiffness_index"`` (the GLS
    combination of every crossing's bridge estimates that tracks a stiffness loss, with the
    element combinations for location; needs each crossing's ``covariance`` and at least
    4 x (elements + 3) baseline crossings), or ``"auto"``: where the stiffness index can be
    made, both f1 and the index are tested (each sees losses the other misses) and the most
    extreme of their window statistics is adjusted for all of them by their joint normal
    distribution (:func:`~vbisi.monitor.change.scan_change`; the smaller p-value doubled where
    the two tests' crossings differ), else f1 alone. ``direction``: ``"any"`` (two-sided),
    ``"loss"`` or ``"gain"`` (one-sided). ``by`` (:data:`BY`): the crossings' own estimates,
    the campaigns' joint estimates, or ``"auto"`` (:func:`choose_by`).

    Returns
    -------
    result : ChangeResult
    info : dict
        ``quantity`` (the one tested; with ``"auto"`` and both, the deciding one), ``tested``
        (``{quantity: its own p-value}``), ``n_elements``, the periods, estimate counts, ``by``
        (``"crossing"`` or ``"campaign"``) and, by campaign, ``members`` (the crossings the
        baseline's and the recent period's campaigns were fitted to).
    """
    if not 0 < alpha < 0.5:
        raise InputError(f"must be in (0, 0.5), got {alpha}", field="--alpha")
    if direction not in ("any", "loss", "gain"):
        raise InputError(f"must be any, loss or gain, got {direction!r}", field="--direction")
    row = store.bridge(bridge)
    by = choose_by(store, bridge, baseline, recent, by)
    kind = _kind(by)
    n_el = int(row["elements"] or 0)
    stored = set(store.quantities(bridge))
    block = bridge_block(n_el)
    not_tested: dict[str, str] = {}  # with "auto": why the stiffness index was not tested
    if quantity in ("auto", STIFFNESS):
        why = None
        if not n_el or any(q not in stored for q in block):
            why = "the crossings lack the bridge's parameters " + ", ".join(block)
        else:
            # one read of the store serves the index and (with "auto") the f1 test
            names = [*block, "f1_hz"] if quantity == "auto" and "f1_hz" in stored else block
            _columns = store.columns(
                bridge, names, covariance=True, fields=_CHECK_FIELDS, more_fields=_size_fields(names),
                kind=kind,
            )  # fmt: skip
            series: dict[str, Any] = {}  # each test's series, for the joint adjustment
            try:
                r_i, info_i = _check_stiffness(
                    store, bridge, baseline, recent, alpha, block, n_el, direction, columns=_columns,
                    series=series, n_tests=1 if quantity == STIFFNESS else 2, kind=kind,
                )  # fmt: skip
            except _NoIndex as e:
                why = str(e)
            else:
                if quantity == STIFFNESS:
                    return r_i, {
                        **info_i,
                        "tested": {STIFFNESS: r_i.p_value},
                        "sizes": {STIFFNESS: r_i.size},
                        "detectable": {STIFFNESS: r_i.detectable},
                    }
                r_f, info_f = check_bridge(
                    store,
                    bridge,
                    baseline,
                    recent=recent,
                    alpha=alpha,
                    quantity="f1_hz",
                    direction=direction,
                    by=by,
                    _columns=_columns,
                    _series=series,
                    _locate=False,  # the index's check locates (below)
                    _n_tests=2,
                )
                p, combined = _joint_p(series, r_f, r_i, alpha, direction)
                r, info = (r_f, info_f) if r_f.p_value <= r_i.p_value else (r_i, info_i)
                tested = {"f1_hz": r_f.p_value, STIFFNESS: r_i.p_value}
                sizes = {"f1_hz": r_f.size, STIFFNESS: r_i.size}
                detectable = {"f1_hz": r_f.detectable, STIFFNESS: r_i.detectable}
                prior_supplied = {**info_f.get("prior_supplied", {}), **info_i.get("prior_supplied", {})}
                # location from the index's check (its sign says loss or gain for every element)
                # the season confounds the check when either test's baseline shows it
                r = dataclasses.replace(
                    r,
                    p_value=p,
                    changed=p < alpha,
                    elements=r_i.elements,
                    confounded=r_f.confounded or r_i.confounded,
                    extrapolated=r_f.extrapolated or r_i.extrapolated,
                )
                return r, {
                    **info,
                    "tested": tested,
                    "combined": combined,
                    "sizes": sizes,
                    "detectable": detectable,
                    "prior_supplied": prior_supplied,
                }
        if quantity == STIFFNESS:
            raise InputError(f"no stiffness index for bridge {bridge!r}: {why}", field="--quantity")
        quantity, not_tested = "f1_hz", {STIFFNESS: str(why)}
    if quantity not in stored:
        known = ", ".join(sorted(stored))
        raise InputError(
            f"no quantity {quantity!r} for bridge {bridge!r} (stored: {known})", field="--quantity"
        )
    elements = [f"EI_{j + 1}" for j in range(n_el) if f"EI_{j + 1}" in stored]
    if len(elements) != n_el or not _locate:
        elements = []
    names = [quantity, *elements]
    if _columns is None or not all(q in _columns for q in names):
        _columns = store.columns(
            bridge, names, fields=_CHECK_FIELDS, more_fields={q: _SIZE_FIELDS for q in names}, kind=kind
        )
    s = complete_rows(_columns, names)
    in_base, in_recent, recent = _periods(s, bridge, baseline, recent)
    t = days_since(s["time64"], s["time"][0])
    base = estimates_of(s, quantity, t, in_base)
    rec = estimates_of(s, quantity, t, in_recent)
    eb = [estimates_of(s, e, t, in_base) for e in elements] or None
    er = [estimates_of(s, e, t, in_recent) for e in elements] or None
    sizes = (data_estimates_of(s, quantity, t, in_base), data_estimates_of(s, quantity, t, in_recent))
    el_sizes = [
        (data_estimates_of(s, e, t, in_base), data_estimates_of(s, e, t, in_recent)) for e in elements
    ]
    try:
        result = detect_change(
            base, rec, alpha=alpha, elements_baseline=eb, elements_recent=er, direction=direction,
            sizes=sizes, element_sizes=el_sizes or None, n_tests=_n_tests,
        )  # fmt: skip
    except DegenerateBaseline as e:
        raise InputError(f"{quantity} of bridge {bridge!r}: {e}", field="--baseline") from None
    if _series is not None:
        _series[quantity] = (base, rec, 1.0)
    info = _info(bridge, quantity, baseline, recent, n_el, in_base, in_recent, base, rec, s)
    supplied = {quantity: {"baseline": _not_determined(s, quantity, in_base),
                           "recent": _not_determined(s, quantity, in_recent)}}  # fmt: skip
    return result, {
        **info,
        "tested": {quantity: result.p_value},
        "sizes": {quantity: result.size},
        "detectable": {quantity: result.detectable},
        "prior_supplied": supplied,
        **({"not_tested": not_tested} if not_tested else {}),
    }


class _NoIndex(Exception):
    pass


def _joint_p(series, r_f, r_i, alpha, direction) -> tuple[float, str]:
    """The default check's p-value from its f1 and index tests, and how it was combined.

    ``"joint"``: every window of both series, the most extreme adjusted by their joint normal
    distribution (:func:`scan_change`: the two are correlated crossing by crossing, so
    Bonferroni's doubling is conservative); ``"bonferroni"``: the smaller p-value doubled, where
    the two tests' crossings or temperature models differ.
    """
    (bf, rf, ff), (bi, ri, fi) = series.get("f1_hz", (None,) * 3), series.get(STIFFNESS, (None,) * 3)
    same = (
        bf is not None
        and bi is not None
        and np.array_equal(bf.t, bi.t)
        and np.array_equal(rf.t, ri.t)
        and r_f.baseline.uses_temperature == r_i.baseline.uses_temperature
    )
    if not same:
        return min(1.0, 2.0 * min(r_f.p_value, r_i.p_value)), "bonferroni"
    sc = scan_change(
        [bf, bi],
        [rf, ri],
        names=("f1_hz", STIFFNESS),
        alpha=alpha,
        use_temperature=r_f.baseline.uses_temperature,
        direction=direction,
        variance_factors=(ff, fi),
    )
    return sc.p_value, "joint"


def _info(bridge, quantity, baseline, recent, n_el, in_base, in_recent, base, rec, s) -> dict[str, Any]:
    by = {"by": "crossing"}
    if "members" in s:
        m = np.asarray(s["members"])
        members = {"baseline": int(m[in_base].sum()), "recent": int(m[in_recent].sum())}
        by = {"by": "campaign", "members": members}
    return {
        **by,
        "bridge": bridge,
        "quantity": quantity,
        "baseline": str(baseline),
        "recent": str(recent),
        "n_elements": n_el,
        "n_baseline": int(in_base.sum()),
        "n_recent_total": int(in_recent.sum()),
        "with_temperature": bool(base.has_temperature and rec.has_temperature),
    }


def _cov_names(text: str) -> list[str] | None:
    """The ``names`` of a stored covariance document, without parsing its matrix."""
    i = text.find('"names"')
    j = text.find("[", i)
    k = text.find("]", j)
    if min(i, j, k) < 0:
        return None
    try:
        return json.loads(text[j : k + 1])
    except ValueError:
        return None


def _covariance_arrays(texts: list[str], k: int) -> tuple[np.ndarray, np.ndarray]:
    """``cov`` (n, k, k) and ``prior_sigma`` (n,) of stored covariance documents, or the
    priors' covariances (n, k, k) where a document holds ``prior_cov`` (a prior that is not one
    width: the structured default; single widths then become ``sigma^2 I``).

    The store writes them compactly (``{"names":[...],"cov":[[...]],"prior_sigma":s}``): their
    numbers are read in one vectorised pass, ~5x faster than a JSON parse of each (thousands of
    baseline crossings); any other layout is parsed as JSON.
    """
    try:
        nums, sig = [], []
        for t in texts:
            i = t.index('"cov":')
            j = t.index(',"prior_sigma":', i)
            nums.append(t[i + 6 : j])
            sig.append(t[j + 15 : t.rindex("}")])
        flat = np.array(",".join(nums).replace("[", "").replace("]", "").split(","), dtype=float)
        return flat.reshape(len(texts), k, k), np.array(sig, dtype=float)
    except ValueError:  # not the store's compact layout (or no document)
        docs = [json.loads(t) for t in texts]
        cov = np.array([d["cov"] for d in docs], float).reshape(len(texts), k, k)
        if not any("prior_cov" in d for d in docs):
            return cov, np.array([d["prior_sigma"] for d in docs], float)
        prior = [
            np.array(d["prior_cov"], float) if "prior_cov" in d else float(d["prior_sigma"]) ** 2 * np.eye(k)
            for d in docs
        ]
        return cov, np.array(prior, float).reshape(len(texts), k, k)


def stiffness_series(
    store: Store, bridge: str, baseline: Period, block: list[str], *, columns=None, kind: str = "single"
):
    """The stiffness index and element combinations of every crossing that has a covariance.

    ``columns``: :meth:`Store.columns` of ``block`` with ``covariance`` (read here when None, of
    the estimates of ``kind``: ``"single"`` crossings or ``"joint"`` campaigns).
    Only the baseline crossings' covariances are parsed: the projection needs no other.

    Returns
    -------
    s : dict
        The store's series (crossings with a covariance), plus ``index`` (n,) and
        ``element_index`` (n, n_el): the combinations' values (log scale).
    proj : StiffnessProjection
    in_base : ndarray of bool
    use_temperature : bool
    """
    if columns is None or "covariance" not in columns or not all(q in columns for q in block):
        columns = store.columns(bridge, block, covariance=True, kind=kind)
    s = complete_rows(columns, block)
    prefix = '{"names":' + json.dumps(block, separators=(",", ":"))  # how the store writes them
    have = np.array(
        [bool(c) and (c.startswith(prefix) or _cov_names(c) == block) for c in s["covariance"]], bool
    )
    if not have.any():
        raise _NoIndex("no crossing has a stored covariance (added before vbisi stored them?)")
    tarr = s["time64"]
    in_base_all = _in_period(s, baseline)
    if np.any(in_base_all & ~have):
        raise _NoIndex(f"{int(np.sum(in_base_all & ~have))} baseline crossings have no stored covariance")
    keep = np.flatnonzero(have)
    cov, sig = _covariance_arrays([s["covariance"][i] for i in np.flatnonzero(in_base_all)], len(block))
    s = {
        "time": [s["time"][i] for i in keep],
        "time64": tarr[keep],
        **{k: s[k][keep] for k in ("time_start64", "members") if k in s},
        "temperature": s["temperature"][keep],
        **{q: {k: v[keep] for k, v in s[q].items()} for q in block},
    }
    Z = np.log(np.column_stack([s[q]["value"] for q in block]))
    in_base = in_base_all[keep]
    temp = s["temperature"][in_base]
    # (an empty baseline has no spread: the index then reports too few crossings)
    spread = np.ptp(temp) if temp.size else 0.0
    use_t = bool(np.all(np.isfinite(s["temperature"])) and spread >= MIN_TEMPERATURE_SPREAD)
    try:
        proj = stiffness_projection(Z[in_base], cov, sig, tuple(block), temperature=temp if use_t else None)
    except ValueError as e:
        raise _NoIndex(str(e)) from None
    s["index"] = Z @ proj.stiffness
    s["element_index"] = Z @ proj.elements.T
    return s, proj, in_base, use_t


def _check_stiffness(
    store, bridge, baseline, recent, alpha, block, n_el, direction="any", *, columns=None, series=None,
    n_tests=2, kind="single",
):  # fmt: skip
    s, proj, _, use_t = stiffness_series(store, bridge, baseline, block, columns=columns, kind=kind)
    in_base, in_recent, recent = _periods(s, bridge, baseline, recent)
    t = days_since(s["time64"], s["time"][0])
    nan = np.full(t.size, np.nan)

    def est(y, m):
        return Estimates(t[m], y[m], nan[m], s["temperature"][m])

    base, rec = est(s["index"], in_base), est(s["index"], in_recent)
    # location by each element's own log EI (on the identified crossings of the benchmark it
    # ranks the damaged element better than the element combinations of the projection)
    eb = [estimates_of(s, f"EI_{j + 1}", t, in_base) for j in range(n_el)]
    er = [estimates_of(s, f"EI_{j + 1}", t, in_recent) for j in range(n_el)]
    el_sizes = [
        (data_estimates_of(s, f"EI_{j + 1}", t, in_base), data_estimates_of(s, f"EI_{j + 1}", t, in_recent))
        for j in range(n_el)
    ]
    try:
        # the index is a combination made unbiased for a uniform change of the EI (the
        # projection's gain): its own offset is the change's size
        result = detect_change(
            base,
            rec,
            alpha=alpha,
            elements_baseline=eb,
            elements_recent=er,
            use_temperature=use_t and rec.has_temperature,
            variance_factor=proj.variance_factor,
            direction=direction,
            sizes=(base, rec),
            element_sizes=el_sizes,
            n_tests=n_tests,
        )
    except DegenerateBaseline as e:
        raise _NoIndex(str(e)) from None
    if series is not None:
        series[STIFFNESS] = (base, rec, proj.variance_factor)
    info = _info(bridge, STIFFNESS, baseline, recent, n_el, in_base, in_recent, base, rec, s)
    return result, info


def _periods(s, bridge, baseline, recent):
    """The baseline's and the recent period's masks (and the recent period).

    ``s``: the store's series (``time64``; for campaigns also ``time_start64``, and a campaign
    is in a period when its whole span is, :func:`_in_period`).
    """
    tarr = np.asarray(s["time64"], dtype="datetime64[us]")
    what = "campaign estimates" if "time_start64" in s else "crossings"
    if not tarr.size:
        raise InputError(f"bridge {bridge!r} has no converged {what}", field="--bridge")
    in_base = _in_period(s, baseline)
    if recent is None:
        last = tarr.max().item()
        if last < baseline.end:
            raise InputError(
                f"the baseline {baseline} reaches past the last {what[:-1]} of {bridge!r} "
                f"({last:%Y-%m-%d %H:%M}): no {what} after it to compare; end the baseline earlier "
                "or give --recent",
                field="--baseline",
            )
        recent = Period(baseline.end, last + dt.timedelta(seconds=1))
    elif recent.start < baseline.end and baseline.start < recent.end:
        raise InputError(
            f"{recent} overlaps the baseline {baseline}: a crossing cannot be both", field="--recent"
        )
    in_recent = _in_period(s, recent)  # disjoint
    if in_base.sum() < MIN_BASELINE:
        raise InputError(
            f"the baseline {baseline} holds {int(in_base.sum())} {what} of {bridge!r} "
            f"(at least {MIN_BASELINE} needed)",
            field="--baseline",
        )
    if not in_recent.any():
        raise InputError(
            f"no {what} of {bridge!r} in {recent} to compare with the baseline", field="--recent"
        )
    return in_base, in_recent, recent


def _size_doc(z: ChangeSize | None) -> dict[str, Any] | None:
    if z is None:
        return None
    return {
        "determined": z.determined,
        "ratio": _none(z.ratio),
        "ci": [_none(z.lo), _none(z.hi)],
        "level": z.level,
        "std_log": _none(z.std_log),
        "n_baseline": z.n_baseline,
        "n_recent": z.n_recent,
        "excluded_baseline": z.excluded_baseline,
        "excluded_recent": z.excluded_recent,
    }


def _relative(log_change: float) -> float | None:
    """A detectable change of a log quantity as a fraction of the quantity (0.034: 3.4 %)."""
    return _none(math.expm1(log_change)) if math.isfinite(log_change) else None


def check_document(result: ChangeResult, info: dict[str, Any]) -> dict[str, Any]:
    """The check as plain values (``--json``).

    Besides the test: ``size`` (the deciding quantity's change from the crossings' data, each
    crossing's prior removed: ``determined``, ``ratio``, ``ci``, the crossings used and
    excluded), ``sizes`` (each tested quantity's), ``detectable_change`` (per tested quantity:
    the relative change found with 90 % power at ``alpha``; null where the crossings carry no
    data), ``prior_supplied`` (per quantity: crossings whose result marks it not determined),
    and per element its ``size``.
    """
    m = result.baseline
    extra = {k: v for k, v in info.items() if k not in ("sizes", "detectable")}
    return {
        **extra,
        "changed": result.changed,
        "p_value": result.p_value,
        "alpha": result.alpha,
        "ratio": result.ratio,
        "ratio_ci95": [result.lo, result.hi],
        "size": _size_doc(result.size),
        "sizes": {k: _size_doc(v) for k, v in (info.get("sizes") or {}).items()},
        "detectable_change": {k: _relative(v) for k, v in (info.get("detectable") or {}).items()},
        "detectable_power": POWER,
        "window_days": result.window_days,
        "n_window": result.n_recent,
        "temperature_model": m.uses_temperature,
        "temperature_slope_per_degC": float(m.beta[1]) if m.uses_temperature else None,
        "scatter_tau": math.sqrt(m.tau2),
        "interval_scale_kappa": m.kappa,
        "seasonal_p": _none(result.seasonal_p),
        "confounded": result.confounded,
        "temperature_extrapolated": result.extrapolated,
        "baseline_temperature_range": (
            None if result.temperature_range is None else list(result.temperature_range)
        ),
        "window_temperature": _none(result.recent_temperature),
        "likely_elements": list(result.likely_elements),
        "elements": [
            {
                "element": e.element,
                "ratio": e.ratio,
                "ci95_joint": [e.lo, e.hi],
                "z": e.z,
                "size": _size_doc(e.size),
            }
            for e in result.elements
        ],
        "windows": [{"days": d, "delta_log": a, "se": b, "p": p} for d, a, b, p in result.windows],
    }


def _pct(r: float) -> str:
    return f"{(r - 1) * 100:+.2f} %"


def _label(q: str) -> str:
    return "stiffness (every EI alike)" if q == STIFFNESS else q


def _why_not(z: ChangeSize) -> str:
    """Why a size is not determined, in words."""
    gone = z.excluded_baseline + z.excluded_recent
    total = z.n_baseline + z.n_recent + gone
    if z.n_recent == 0 or not math.isfinite(z.std_log):
        if gone:
            return (
                f"the estimates of {z.excluded_recent} of {z.n_recent + z.excluded_recent} recent and "
                f"{z.excluded_baseline} of {z.n_baseline + z.excluded_baseline} baseline crossings are "
                f"their priors' (prior share > {MAX_PRIOR_SHARE:g}, or no prior stored)"
            )
        return "too few crossings"
    return (
        f"interval {_pct(z.lo)} .. {_pct(z.hi)}, too wide: {total - gone} of {total} crossings carry "
        "data information"
    )


def _size_text(q: str, z: ChangeSize | None) -> str | None:
    if z is None:
        return None
    if not z.determined:
        return f"{_label(q)}: size not determined ({_why_not(z)})"
    gone = z.excluded_baseline + z.excluded_recent
    note = f"; {gone} left out: their estimates are their priors'" if gone else ""
    return (
        f"{_label(q)} {_pct(z.ratio)} [{_pct(z.lo)}, {_pct(z.hi)}] "
        f"({z.n_recent} recent vs {z.n_baseline} baseline crossings{note})"
    )


def _detectable_text(q: str, d: float, n: int, alpha: float) -> str:
    if not math.isfinite(d):
        return (
            f"no change of {_label(q)} is detectable with these {n} crossings: "
            "their estimates are their priors'"
        )
    return (
        f"no change of {_label(q)} larger than {math.expm1(d) * 100:.2g} % detectable with these {n} "
        f"crossings ({POWER:.0%} power at false-alarm rate {alpha:g})"
    )


def _element_text(e) -> str:
    z = e.size
    if z is None:
        return f"element {e.element} (EI x {e.ratio:.4f} [{e.lo:.4f}, {e.hi:.4f}], z {e.z:+.1f})"
    if not z.determined:
        return f"element {e.element} (EI size not determined: {_why_not(z)}; z {e.z:+.1f})"
    return f"element {e.element} (EI {_pct(z.ratio)} [{_pct(z.lo)}, {_pct(z.hi)}], z {e.z:+.1f})"


def check_text(result: ChangeResult, info: dict[str, Any]) -> list[str]:
    """Human-readable lines of a check.

    The change's size is the data's (each crossing's prior removed); "size not determined"
    where the crossings do not carry it. Without a change, the smallest change the crossings
    would have shown (at 90 % power) is stated, not a bare "no change".
    """
    q = _label(info["quantity"])
    m = info.get("members")
    if info.get("by") == "campaign" and m is not None:
        unit = "campaigns"
        lines = [
            f"bridge {info['bridge']}, by campaign (each a joint estimate of its crossings): baseline "
            f"{info['baseline']} ({info['n_baseline']} campaigns of {m['baseline']} crossings), recent "
            f"{info['recent']} ({info['n_recent_total']} campaigns of {m['recent']} crossings)"
        ]
    else:
        unit = "crossings"
        lines = [
            f"bridge {info['bridge']}: baseline {info['baseline']} ({info['n_baseline']} crossings), "
            f"recent {info['recent']} ({info['n_recent_total']} crossings)"
        ]
    shift = f"{q} estimates {_pct(result.ratio)} [{_pct(result.lo)}, {_pct(result.hi)}]"
    window = f"over the last {result.window_days:.0f} days ({result.n_recent} {unit})"
    sizes = info.get("sizes") or {}
    detectable = info.get("detectable") or {}
    z = result.size
    if result.changed:
        if z is not None and z.determined:
            head = f"CHANGE: {q} {_pct(z.ratio)} [{_pct(z.lo)}, {_pct(z.hi)}] {window}"
        elif z is not None:
            head = f"CHANGE in {q} {window}, size not determined"
        else:
            head = f"CHANGE: {q} {_pct(result.ratio)} [{_pct(result.lo)}, {_pct(result.hi)}] {window}"
        lines.append(f"{head}; p = {result.p_value:.2g} < alpha {result.alpha:g}")
        if result.elements:
            lines.append("most likely changed: " + ", ".join(_element_text(e) for e in result.elements[:2]))
    else:
        lines.append(f"no change: {shift} {window}; p = {result.p_value:.2g} >= alpha {result.alpha:g}")
        for name, d in detectable.items():
            lines.append(_detectable_text(name, d, info["n_recent_total"], result.alpha))
    for name, zz in sizes.items():
        if result.changed and name == info["quantity"] and zz is not None and zz.determined:
            continue  # the CHANGE line is this size
        t = _size_text(name, zz)
        if t is not None:
            lines.append("size (each crossing's prior removed): " + t)
    if z is not None and info["quantity"] != STIFFNESS:  # the index is made unbiased for the change
        lines.append(
            f"(the estimates as stored, each shrunk towards its prior, moved {_pct(result.ratio)} "
            f"[{_pct(result.lo)}, {_pct(result.hi)}])"
            if result.changed
            else "(the estimates as stored are shrunk towards their priors; the size removes them)"
        )
    for name, c in (info.get("prior_supplied") or {}).items():
        if c["baseline"] or c["recent"]:
            lines.append(
                f"prior-supplied: {_label(name)} not determined by the data in {c['recent']} of "
                f"{info['n_recent_total']} recent and {c['baseline']} of {info['n_baseline']} baseline "
                "crossings (their results' 'determined': false)"
            )
    tested = info.get("tested") or {}
    if len(tested) > 1:
        parts = ", ".join(f"{k} p = {v:.2g}" for k, v in tested.items())
        how = (
            "adjusted jointly over both tests' windows"
            if info.get("combined") == "joint"
            else "the smaller doubled: Bonferroni over the two"
        )
        lines.append(f"tested: {parts} ({how})")
    for name, why in (info.get("not_tested") or {}).items():
        lines.append(f"not tested: {name.replace('_', ' ')} ({why})")
    m = result.baseline
    if m.uses_temperature:
        lines.append(
            f"temperature: {q} regressed on temperature over the baseline ({m.beta[1] * 100:+.3f} %/degC)"
        )
        if result.extrapolated:
            lo, hi = result.temperature_range
            lines.append(
                "CONFOUNDED: the deciding window's crossings "
                f"(mean {result.recent_temperature:.1f} degC) lie outside the baseline's temperatures "
                f"({lo:.1f} to {hi:.1f} degC): the temperature model extrapolates, "
                "and a change cannot be told apart from the season (a baseline over a year's "
                "temperatures avoids it)"
            )
    elif result.confounded:
        lines.append(
            f"CONFOUNDED: no temperature recorded and the baseline shows a seasonal swing "
            f"(p = {result.seasonal_p:.2g}); a change cannot be told apart from the season"
        )
    else:
        lines.append("temperature: none recorded (no seasonal swing seen in the baseline)")
    return lines
