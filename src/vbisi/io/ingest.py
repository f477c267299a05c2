"""Result folders into monitoring records: what ``vbisi monitor add`` and ``vbisi batch --store``
read before they write to the store (:mod:`vbisi.monitor.store`).

A result folder's ``result.json`` (and ``joint.json`` for a joint one), its ``crossing.json``
sidecar (:func:`vbisi.io.sidecars.read_crossing_sidecar`) and its run file (content hash, a
``temperature`` column) become one :class:`vbisi.monitor.store.CrossingRecord`.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from vbisi.base.text import printable
from vbisi.errors import InputError
from vbisi.io.files import celsius, read_csv_columns, read_json
from vbisi.io.sidecars import SIDECAR, SIDECAR_KEYS, read_crossing_sidecar
from vbisi.monitor.store import (
    BRIDGE_BLOCK,
    CrossingRecord,
    Quantity,
    bridge_block,
    check_name,
    check_time,
    check_value,
    parse_time,
)

__all__ = ["SIDECAR", "SIDECAR_KEYS", "check_store_metadata", "records_from_document", "records_from_path"]


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sha256_json(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


RUN_SEARCH_DEPTH = 8
"""Folders above a batch folder searched for a run recorded by a relative path (the folder the
batch ran in: ``vbisi batch data/r1.csv --out results/b1`` records ``data/r1.csv``)."""


def _find_run(doc: dict[str, Any], folder: Path) -> Path | None:
    """The run file a result names: as recorded (absolute, or relative to the working folder),
    relative to the result or batch folder, else relative to a folder above the batch folder
    (:data:`RUN_SEARCH_DEPTH`; where the result records the run's hash, only a file with it)."""
    run = doc.get("run")
    if not isinstance(run, str) or not run or ";" in run:
        return None
    p = Path(run)
    for cand in [p] if p.is_absolute() else [p, folder / p, folder.parent / p]:
        if cand.is_file():
            return cand
    if p.is_absolute():
        return None
    h = doc.get("hashes") if isinstance(doc.get("hashes"), dict) else {}
    want = h.get("run") or h.get("run_sha256")
    for above in list(folder.absolute().parent.parents)[:RUN_SEARCH_DEPTH]:
        cand = above / p
        if cand.is_file() and (not isinstance(want, str) or _sha256_file(cand) == want):
            return cand
    return None


def _hashes(doc: dict[str, Any], folder: Path, run_path: Path | None, joint: dict | None) -> tuple[str, str]:
    h = doc.get("hashes") if isinstance(doc.get("hashes"), dict) else {}
    run_hash = h.get("run") or h.get("run_sha256")
    config_hash = h.get("config") or h.get("config_sha256")
    if not run_hash:
        if joint is not None:
            members = []
            for entry in joint.get("runs", []):
                p = _find_run({"run": entry.get("run", "")}, folder)
                members.append(_sha256_file(p) if p is not None else _sha256_json(entry.get("parameters")))
            run_hash = _sha256_json(sorted(members))
        elif run_path is not None:
            run_hash = _sha256_file(run_path)
        else:  # the run file is gone: the estimate itself identifies the crossing
            run_hash = _sha256_json({k: doc.get(k) for k in ("parameters", "objective", "run")})
    if not config_hash:
        config_hash = _sha256_json(doc.get("config"))
    return str(run_hash), str(config_hash)


def _run_temperature(run_path: Path | None) -> float | None:
    """Mean of a ``temperature`` column of the run file, when it has one (header read first)."""
    if run_path is None:
        return None
    with open(run_path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    if "temperature" not in header:
        return None
    import numpy as np

    col = read_csv_columns(run_path, ("temperature",))["temperature"]
    return celsius(float(np.mean(col)), source=str(run_path))


QUANTITY_NAME_MAX = 40
"""Characters of a quantity's name (``results.quantity``)."""


def _number(value: Any, source: str, field: str) -> float:
    """A number of result.json (InputError naming its key for a string, a list, a bool...)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        shown = printable(repr(value))
        raise InputError(f"must be a number, got {shown[:40]}", source=source, field=field)
    return float(value)


def _interval(u: Any, name: str, source: str, key: str) -> tuple[float, float, float]:
    """``ci95`` (lo, hi) and ``std_log`` of one uncertainty entry (NaN where absent), checked."""
    if u is None:
        return math.nan, math.nan, math.nan
    if not isinstance(u, dict):
        raise InputError("must be an object (value, std_log, ci95)", source=source, field=key)
    ci = u.get("ci95")
    lo = hi = math.nan
    if ci is not None:
        if not isinstance(ci, list | tuple) or len(ci) != 2:
            raise InputError("must be a list [lo, hi]", source=source, field=f"{key}.ci95")
        lo, hi = (_number(v, source, f"{key}.ci95") for v in ci)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InputError(
                f"must be finite with lo <= hi, got [{lo:g}, {hi:g}]", source=source, field=f"{key}.ci95"
            )
    s = u.get("std_log")
    std = math.nan
    if s is not None:
        std = _number(s, source, f"{key}.std_log")
        if not (math.isfinite(std) and std >= 0):
            raise InputError(f"must be finite and >= 0, got {std:g}", source=source, field=f"{key}.std_log")
    return lo, hi, std


def _quantities(
    doc: dict[str, Any], n_el: int, direction: int, source: str = "result.json"
) -> tuple[Quantity, ...]:
    params = doc.get("parameters") or {}
    unc = doc.get("uncertainty") or {}
    if not isinstance(params, dict):
        raise InputError("must be an object of parameter values", source=source, field="parameters")
    if not isinstance(unc, dict):
        raise InputError("must be an object", source=source, field="uncertainty")
    up = unc.get("parameters") or {}
    ud = unc.get("derived") or {}
    for key, block in (("uncertainty.parameters", up), ("uncertainty.derived", ud)):
        if not isinstance(block, dict):
            raise InputError("must be an object", source=source, field=key)

    def frame(name: str) -> str:
        if direction == -1 and name.startswith("EI_") and n_el:
            return f"EI_{n_el + 1 - int(name[3:])}"
        return name

    for name in [*params, *ud]:  # stored as the results' quantity names, printed by trend and check
        check_name(name, source=source, field="parameters" if name in params else "uncertainty.derived")
        if len(name) > QUANTITY_NAME_MAX:
            raise InputError(
                f"a quantity name longer than {QUANTITY_NAME_MAX} characters", source=source, field=name[:40]
            )
    prior = _prior_values(doc, n_el)
    out: list[Quantity] = []
    for name, value in params.items():
        v = check_value(
            name, _number(value, source, f"parameters.{name}"), kind="parameter", source=source,
            field=f"parameters.{name}",
        )  # fmt: skip
        lo, hi, std = _interval(up.get(name), name, source, f"uncertainty.parameters.{name}")
        u = up.get(name)
        p_std, det = _prior_std(u), _determined(u)
        out.append(Quantity(frame(name), "parameter", v, lo, hi, std, prior.get(name, math.nan), p_std, det))
    derived = dict(ud)
    freqs = doc.get("bridge_frequencies_hz")
    if "f1_hz" not in derived and freqs:
        if not isinstance(freqs, list):
            raise InputError(
                "must be a list of frequencies (Hz)", source=source, field="bridge_frequencies_hz"
            )
        derived["f1_hz"] = {"value": freqs[0], "_key": "bridge_frequencies_hz[0]"}
    for name, u in derived.items():
        if not isinstance(u, dict) or "value" not in u:
            continue
        key = u.get("_key", f"uncertainty.derived.{name}.value")
        v = check_value(name, _number(u["value"], source, key), kind="derived", source=source, field=key)
        lo, hi, std = _interval(
            {k: x for k, x in u.items() if k != "_key"}, name, source, f"uncertainty.derived.{name}"
        )
        p_std, det = _prior_std(u), _determined(u)
        out.append(Quantity(name, "derived", v, lo, hi, std, prior.get(name, math.nan), p_std, det))
    return tuple(out)


def _positive(value: Any) -> float:
    """A finite positive number, else NaN (the prior's entries are optional information)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    v = float(value)
    return v if math.isfinite(v) and v > 0 else math.nan


def _prior_std(u: Any) -> float:
    """An uncertainty entry's ``prior_std_log`` (finite, >= 0), else NaN."""
    v = u.get("prior_std_log") if isinstance(u, dict) else None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        return math.nan
    return float(v)


def _determined(u: Any) -> bool | None:
    """An uncertainty entry's ``determined`` verdict (None when absent or not a boolean)."""
    v = u.get("determined") if isinstance(u, dict) else None
    return v if isinstance(v, bool) else None


def _prior_values(doc: dict[str, Any], n_el: int) -> dict[str, float]:
    """The prior's value of every parameter (``config.prior``) and derived quantity.

    The derived ones at the prior's parameters: ``f1_hz`` and ``zeta1`` from the prior bridge's
    modal analysis, the ratios ``cs1/ku1`` ... from the prior's entries. These are the centres
    of the linearised log-normal prior that ``uncertainty.*.prior_std_log`` is the width of.
    Entries that are missing or not positive are left out (the check then gives no size).
    """
    config = doc.get("config")
    raw = config.get("prior") if isinstance(config, dict) else None
    if not isinstance(raw, dict):
        return {}
    out = {k: v for k, v in ((str(k), _positive(v)) for k, v in raw.items()) if math.isfinite(v)}
    for axle in ("1", "2"):
        for num in ("cs", "mu"):
            a, b = out.get(num + axle), out.get("ku" + axle)
            if a is not None and b is not None:
                out[f"{num}{axle}/ku{axle}"] = a / b
    known = config.get("known") if isinstance(config.get("known"), dict) else {}
    length = _positive(known.get("length"))
    ei = [out.get(f"EI_{j + 1}") for j in range(n_el)]
    block = [out.get(k) for k in ("rhoA", "alpha", "beta")]
    if n_el and math.isfinite(length) and None not in ei and block[0] is not None:
        import numpy as np

        from vbisi.model.bridge import modal_basis
        from vbisi.model.params import Beam

        try:
            supports = {k: known[k] for k in ("supports", "support_stiffness") if known.get(k) is not None}
            beam = Beam(length, n_el, tuple(ei), block[0], block[1] or 0.0, block[2] or 0.0, **supports)
            modes = modal_basis(beam)
            f1, z1 = float(modes.frequencies_hz[0]), float(modes.damping_ratios[0])
        except (InputError, ValueError, np.linalg.LinAlgError):
            return out
        if math.isfinite(f1) and f1 > 0:
            out["f1_hz"] = f1
        if math.isfinite(z1) and z1 > 0:
            out["zeta1"] = z1
    return out


def _covariance(doc: dict[str, Any], n_el: int, direction: int) -> str | None:
    """The ``covariance`` document: the bridge block of the result's posterior covariance.

    ``{"names": [rhoA, alpha, beta, EI_1..EI_n] (the bridge's frame), "cov": matrix (log scale),
    "prior_sigma": the identification's prior width}``, or with ``"prior_cov"`` (the prior's
    covariance of the same block, log scale) in place of ``prior_sigma`` when the prior is not
    one width (the structured default, ``uncertainty.prior``); None without a covariance, a
    prior or an element stiffness.
    """
    unc = doc.get("uncertainty") or {}
    cov = unc.get("covariance_log")
    order = list((unc.get("parameters") or {}).keys())
    sigma = ((doc.get("config") or {}).get("method") or {}).get("prior_sigma")
    one_width = not isinstance(sigma, bool) and isinstance(sigma, int | float) and sigma > 0
    prior = unc.get("prior") if isinstance(unc.get("prior"), dict) else None
    if cov is None or not n_el or not (one_width or prior is not None):
        return None
    ei = [f"EI_{j + 1}" for j in range(n_el)]
    if direction == -1:
        ei = ei[::-1]  # the crossing's EI_j is the bridge's EI_(n+1-j)
    names = [*BRIDGE_BLOCK, *ei]
    if any(q not in order for q in names):
        return None
    idx = [order.index(q) for q in names]
    try:
        m = [[float(cov[i][j]) for j in idx] for i in idx]
    except (TypeError, IndexError, ValueError):
        return None
    if not all(math.isfinite(v) for row in m for v in row):
        return None
    doc_out: dict[str, Any] = {
        "names": bridge_block(n_el),
        "cov": [[float(f"{v:.6g}") for v in row] for row in m],
    }
    if one_width:
        doc_out["prior_sigma"] = float(sigma)
    else:
        try:
            full = prior.get("covariance_log")
            if full is None:
                sd = prior["std_log"]
                full = [[float(sd[a]) ** 2 if a == b else 0.0 for b in order] for a in order]
            pm = [[float(full[i][j]) for j in idx] for i in idx]
        except (TypeError, IndexError, ValueError, KeyError, AttributeError):
            return None
        if not all(math.isfinite(v) for row in pm for v in row):
            return None
        doc_out["prior_cov"] = [[float(f"{v:.6g}") for v in row] for row in pm]
    return json.dumps(doc_out, separators=(",", ":"))


def _names(meta: dict[str, Any], meta_src: str, **given: str | None) -> dict[str, str | None]:
    """The bridge, vehicle and session names: an option's (``--bridge``...), else crossing.json's;
    each checked (:func:`vbisi.monitor.store.check_name`); None where neither gives one."""
    out: dict[str, str | None] = {}
    for key, value in given.items():
        if value is not None:
            out[key] = check_name(value, source=None, field=f"--{key}")
        elif meta.get(key) is not None:
            out[key] = check_name(meta[key], source=meta_src, field=key)
        else:
            out[key] = None
    return out


def _knowns(doc: dict[str, Any], source: str) -> tuple[dict[str, float], int]:
    """The result's ``config.known`` (M, D, length; checked against their bounds) and element count."""
    config = doc.get("config") or {}
    known = (config.get("known") if isinstance(config, dict) else None) or {}
    if not isinstance(known, dict):
        raise InputError("must be an object", source=source, field="config.known")
    out: dict[str, float] = {}
    for key in ("M", "D", "length"):
        if known.get(key) is not None:
            field = f"config.known.{key}"
            out[key] = check_value(
                key, _number(known[key], source, field), kind="known", source=source, field=field
            )
    n_ei = sum(1 for k in (doc.get("parameters") or {}) if isinstance(k, str) and k.startswith("EI_"))
    elements = known.get("elements")
    if elements is not None:
        if isinstance(elements, bool) or not isinstance(elements, int) or not 1 <= elements <= 10_000:
            raise InputError(
                f"must be a whole number >= 1, got {printable(repr(elements))[:40]}",
                source=source,
                field="config.known.elements",
            )
    return out, int(elements or n_ei)


def records_from_document(
    doc: dict[str, Any],
    folder: Path,
    *,
    bridge: str | None = None,
    vehicle: str | None = None,
    session: str | None = None,
    time: dt.datetime | None = None,
    temperature: float | None = None,
    joint: dict[str, Any] | None = None,
) -> CrossingRecord:
    """The store's record of one ``result.json`` document found in ``folder``.

    Metadata comes from the options given, else the ``crossing.json`` sidecar (in the result
    folder or beside its run file), else the run file (a ``temperature`` column); a crossing
    without a time or a bridge name is an :class:`InputError`.
    """
    from vbisi import __version__

    source = str(folder / "result.json")
    members = _member_runs(doc, joint)
    run_path = None if members is not None else _find_run(doc, folder)
    meta = read_crossing_sidecar(folder, run_path)
    time_start = None
    if members is not None and not (meta.get("time") is not None or time is not None):
        fitted = _fitted_directions(doc.get("joint") or joint)
        meta, time_start = _campaign_meta(members, folder, source, fitted)
    meta_src = meta.get("_source", source)
    if time is None:
        if "time" not in meta:
            if "_source" in meta:  # a crossing.json without a time (preprocess without an epoch)
                raise InputError(
                    "has no 'time': give `vbisi monitor add --time ISO`, or for `vbisi preprocess` runs "
                    "[session] clock_epoch in session.toml and preprocess again",
                    source=meta_src,
                    field="time",
                )
            raise InputError(
                "the crossing has no time: a crossing.json with 'time' (ISO 8601) beside the result or "
                "its run file, or `vbisi monitor add --time`",
                source=source,
                field="time",
            )
        time = check_time(parse_time(meta["time"], source=meta_src), source=meta_src)
    else:
        time = check_time(time, source=None, field="--time")
    if members is not None and time_start is None:
        time_start = time  # one time given for the campaign (--time, or its own crossing.json)
    names = _names(meta, meta_src, bridge=bridge, vehicle=vehicle, session=session)
    bridge, vehicle, session = names["bridge"], names["vehicle"], names["session"]
    if bridge is None:
        raise InputError(
            "no bridge name: give --bridge NAME or 'bridge' in crossing.json", source=source, field="--bridge"
        )
    if temperature is None:
        t = meta.get("temperature")
        if t is not None:
            if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                raise InputError(f"must be a number, got {t!r}", source=meta_src, field="temperature")
            temperature = celsius(float(t), source=meta_src, field="temperature")
        else:
            temperature = _run_temperature(run_path)
    direction = meta.get("direction", 1)
    if isinstance(direction, bool) or direction not in (1, -1):  # JSON true == 1 is not a direction
        raise InputError(f"must be 1 or -1, got {direction!r}", source=meta_src, field="direction")
    known, n_el = _knowns(doc, source)
    M, D = known.get("M", math.nan), known.get("D", math.nan)
    vehicle = vehicle or (f"M={M:g} kg, D={D:g} m" if known else "unknown")
    run_hash, config_hash = _hashes(doc, folder, run_path, joint)
    fq = doc.get("fit_quality")
    return CrossingRecord(
        bridge=str(bridge),
        time=time,
        run_hash=run_hash,
        config_hash=config_hash,
        quantities=_quantities(doc, n_el, int(direction), source),
        vehicle=str(vehicle),
        vehicle_M=float(M),
        vehicle_D=float(D),
        bridge_length=float(known.get("length", math.nan)),
        bridge_elements=n_el,
        session=session
        or check_name(
            folder.parent.name or folder.name, source=str(folder), field="session (the folder's name)"
        ),
        temperature=temperature,
        direction=int(direction),
        kind="joint" if members is not None else "single",
        vbisi_version=str(doc.get("vbisi_version") or __version__),
        source=str(folder),
        converged=bool(doc.get("converged", False)),
        objective=float(doc["objective"]) if isinstance(doc.get("objective"), int | float) else math.nan,
        evaluations=int(doc.get("evaluations") or 0),
        fit_quality=None if fq is None else json.dumps(fq, sort_keys=True),
        covariance=_covariance(doc, n_el, int(direction)),
        time_start=time_start,
        members=1 if members is None else len(members),
    )


def _member_runs(doc: dict[str, Any], joint: dict[str, Any] | None) -> list[str] | None:
    """The run files a joint estimate was fitted to (``joint.json``'s runs, else result.json's
    ``run`` list); None for a single crossing's result."""
    if joint is not None and isinstance(joint.get("runs"), list):
        runs = [r.get("run") for r in joint["runs"] if isinstance(r, dict)]
        return [r for r in runs if isinstance(r, str)]
    if isinstance(doc.get("run"), list):
        return [r for r in doc["run"] if isinstance(r, str)]
    return None


def _fitted_directions(joint) -> list[int] | None:
    """The runs' directions a joint fit was made with (result.json's ``joint.runs[i].direction``,
    written where a run was driven the other way), else None."""
    runs = (joint or {}).get("runs") if isinstance(joint, dict) else None
    if not isinstance(runs, list) or not runs:
        return None
    dirs = [r.get("direction") if isinstance(r, dict) else None for r in runs]
    return [int(d) for d in dirs] if all(d in (1, -1) and not isinstance(d, bool) for d in dirs) else None


def _campaign_meta(
    members: list[str], folder: Path, source: str, fitted: list[int] | None = None
) -> tuple[dict[str, Any], dt.datetime]:
    """One campaign's metadata from its crossings' ``crossing.json`` files: ``time`` the last
    crossing's (when the joint estimate exists), the first's returned beside it; the bridge,
    vehicle, session and direction where every crossing that names one names the same;
    ``temperature`` the crossings' mean where each has one.

    ``fitted``: the directions the joint fit was made with (:func:`_fitted_directions`); then
    crossings in both directions are one campaign in the first run's frame, whose direction it
    is, provided the sidecars say what the fit was told.

    Raises
    ------
    InputError
        A crossing without a sidecar or a time (naming it), or crossings that disagree on the
        bridge, or on the direction when the fit was not told the directions (a joint estimate
        has one frame of the bridge).
    """
    metas = []
    for run in members:
        path = _find_run({"run": run}, folder)
        meta = read_crossing_sidecar(path.parent, path) if path is not None else {}
        if "time" not in meta:
            where = meta.get("_source") or f"no crossing.json beside {printable(run)}"
            raise InputError(
                f"a campaign's time span is its crossings' times: {where} has no 'time' "
                "(or give `vbisi monitor add --time ISO` for the whole campaign)",
                source=source,
                field="time",
            )
        metas.append(meta)
    times = [check_time(parse_time(m["time"], source=m["_source"]), source=m["_source"]) for m in metas]
    last = times.index(max(times))
    out: dict[str, Any] = {"time": times[last].isoformat(), "_source": metas[last]["_source"]}
    told = fitted is not None and len(fitted) == len(metas)
    if told and any(m.get("direction", 1) != d for m, d in zip(metas, fitted, strict=True)):
        raise InputError(
            "the crossings' crossing.json directions are not those the joint fit was made with "
            "(result.json joint.runs[i].direction): identify the campaign again",
            source=source,
            field="direction",
        )
    for key in ("bridge", "vehicle", "session", "direction"):
        named = {str(m[key]) if key != "direction" else m[key] for m in metas if m.get(key) is not None}
        if key == "direction" and told:
            out[key] = fitted[0]  # the estimate is in the first run's frame
            continue
        if len(named) > 1 and key in ("bridge", "direction"):
            shown = ", ".join(sorted(printable(str(v)) for v in named))
            raise InputError(
                f"the campaign's crossings name different values ({shown}): a joint estimate "
                "is of one bridge in one frame",
                source=source,
                field=key,
            )
        if len(named) == 1:
            out[key] = next(iter(named))
    temps = [m.get("temperature") for m in metas]
    if all(isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in temps):
        out["temperature"] = sum(temps) / len(temps)
    return out, min(times)


def _result_folders(path: Path) -> list[Path]:
    if (path / "result.json").is_file():
        return [path]
    if path.is_dir():
        found = sorted(p.parent for p in path.glob("*/result.json"))
        if found:
            return found
    if not path.exists():
        raise InputError("no such folder", source=str(path))
    raise InputError(
        "no result.json here or in its subfolders (give a result, batch or joint folder)", source=str(path)
    )


def records_from_path(path: str | Path, **options: Any) -> list[CrossingRecord]:
    """Records of a result folder, a batch folder (each ``*/result.json``) or a joint folder.

    ``options`` are those of :func:`records_from_document` (bridge, vehicle, session, time,
    temperature); in a batch folder the session defaults to the batch folder's name.
    """
    path = Path(path)
    out = []
    for folder in _result_folders(path):
        doc = read_json(folder / "result.json")
        if not isinstance(doc, dict) or "parameters" not in doc:
            raise InputError("not a vbisi result (no 'parameters')", source=str(folder / "result.json"))
        joint = read_json(folder / "joint.json") if (folder / "joint.json").is_file() else None
        opts = dict(options)
        if folder != path and not opts.get("session"):
            opts["session"] = path.absolute().name  # "." names the folder it is
        out.append(records_from_document(doc, folder, joint=joint, **opts))
    return out


def check_store_metadata(runs, bridge: str | None) -> None:
    """Before any work: every run that exists has the time (and, without ``--bridge``, the
    bridge) a monitoring store needs, from the ``crossing.json`` beside it (``vbisi batch --store``).

    A run file that does not exist is passed over (the batch reports it as that run's failure).

    Raises
    ------
    InputError
        Naming the run and what is missing.
    """
    for run in map(Path, runs):
        if not run.is_file():
            continue  # reported as that run's failure
        meta = read_crossing_sidecar(run.parent, run)
        where = meta.get("_source", str(run.parent / SIDECAR))
        if "time" not in meta:
            missing = f"{where} has no 'time'" if "_source" in meta else f"no {where} beside the run"
            raise InputError(
                f"--store needs each crossing's time (ISO 8601): {missing}; for `vbisi preprocess` "
                "runs give [session] clock_epoch (the UTC date-time of the GPS clock's t = 0) in "
                "session.toml and preprocess again, else add 'time' to crossing.json, or batch "
                "without --store and use `vbisi monitor add --time`",
                source=str(run),
            )
        check_time(parse_time(meta["time"], source=where), source=where)
        _names(meta, where, bridge=bridge)
        if not (bridge or meta.get("bridge")):
            raise InputError(
                f"--store needs the bridge's name: give --bridge NAME or 'bridge' in {where}", source=str(run)
            )
