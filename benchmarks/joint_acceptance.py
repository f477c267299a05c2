"""Issue 25's acceptance over many campaigns: field-like sessions, a shared road, the joint f1.

Campaigns from the independent generator (:mod:`vbisi.synth.independent`, a monolithic full-FE
model that is not vbisi's simulator; raw logs by :mod:`vbisi.synth.independent_raw`): on a
bridge of :mod:`vbisi.experiments.robustness` (``L30-3.05Hz``, ``L20-6.0Hz``, ``L30.9-18.6Hz``),
``--crossings`` crossings (default 12) by the stiff truck over one ISO 8608 class A road per
campaign, of one of two kinds (as ``benchmarks/track_speed.py``): ``short-wave`` (0.01-4
cycles/m) or ``smooth`` (0.01-1 cycles/m). Each crossing is a raw session (tilted tri-axial
sensors, engine lines, 10 Hz GPS with its own along-track bias ``b``, ``|b|`` ~ U(0.2, 0.6) m with
a random sign, a random walk and a latency), at its own speed (U(7, 10) m/s, speeding up before
the bridge and braking on it), put through :func:`vbisi.field.preprocess` (``axle_delay`` on, the
default) and identified the way ``vbisi batch --joint`` runs a campaign with ``[joint] road =
"shared"`` (:func:`vbisi.app.workflows.identify_runs`, the default ``[method]`` and
``[nuisance]``; prior the truth x U(0.8, 1.2) per parameter, seeded per campaign).

Per campaign:

- relative offsets: RMS of (estimate - mean) - (truth - mean), from the registration alone and
  after the joint fit; a crossing's true offset is the mean over its run of the true front-axle
  position less the preprocessed one (the GPS bias, walk and latency as preprocessing left them);
- the absolute offset (the runs' mean offset): its error, and whether ``mean +- 1.96 s`` holds the
  truth, ``s`` the median run's offset std (the runs are registered to millimetres, so a run's
  std is the common offset's);
- the shared road's RMS error over the true road's RMS in 0.15-2 cycles/m, where the estimated
  offsets put it (``benchmarks/joint_shared_road.py``'s ``road_error``), and at the true absolute
  position (its shape);
- f1's error and whether its 95 % interval holds the truth;
- where the fit freed them (``[joint] speed_scale = "auto"``: crossings whose preprocessing kept
  no axle delay), each crossing's speed scale and drift against the linear and quadratic parts
  of its true position error (``--drift-shape`` tabulates those parts alone).

Per session: the preprocessed track speed's RMS error against the generator's speed on the run's
clock (m/s), ``axle_delay`` on and off; on ``smooth`` sessions of the first ``--singles``
crossings of a campaign (default 12) whose run differs with and without it, single-crossing f1
(``vbisi identify``'s ``identify_runs``) with ``axle_delay`` on and off.

    nice -n 5 python benchmarks/joint_acceptance.py --out /tmp/jacc \\
        --bridges L30-3.05Hz L20-6.0Hz --roads short-wave smooth --campaigns 3

Sessions are cached under OUT/sessions (a crossing depends on its bridge, road kind, campaign and
index only, so a campaign's first N crossings are the same for every N), fits under OUT/fits
keyed by bridge, road kind, campaign, N and variant; a rerun only computes what is missing.
Prints a Markdown table per campaign and a summary against each target (fractions with a
Clopper-Pearson 95 % interval); writes OUT/joint_acceptance.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

import joint_shared_road as S
from vbisi.experiments import robustness as R
from vbisi.inverse import identify as identify_mod

ROADS = {"short-wave": 4.0, "smooth": 1.0}
"""Road kinds: the profile's top wavenumber, cycles/m (``benchmarks/track_speed.py``'s)."""
BRIDGES = ("L30-3.05Hz", "L20-6.0Hz", "L30.9-18.6Hz")
F1_BRIDGES = ("L30-3.05Hz", "L20-6.0Hz")
"""The bridges whose joint f1 target is 1 %."""
VEHICLE = "stiff"
"""The campaigns' vehicle (a key of :data:`VEHICLES`)."""
VEHICLES = dict(R.VEHICLES)
"""The vehicles a campaign can be driven by: the robustness grid's; a caller may add its own
(``benchmarks/tyre_campaigns.py``: tyre-damped trucks). A crossing's road, speed and GPS depend on
its bridge, road kind, campaign and index only, so every vehicle meets the same ones."""
SEED = 8_100_000
"""Offset of this benchmark's seeds."""
SUFFIX = ""
"""The fits' cache variant beyond the profile's (``-trimcore``: :func:`trim_registration_core`;
``-nodrift``, ``-scalefixed``: ``--no-drift``, ``--scale-fixed``)."""
SCALE = "auto"
"""``[joint] speed_scale`` of the shared-road fits (``--scale-fixed``: "fixed")."""


def _seed(bridge: str, road: str, campaign: int) -> list[int]:
    return [SEED, list(R.BRIDGES).index(bridge), list(ROADS).index(road), campaign]


def road_profile(bridge: str, road: str, campaign: int):
    """The campaign's road (one ISO 8608 class A profile under every crossing)."""
    from vbisi.model.road import iso8608_profile

    beam = R.BRIDGES[bridge]
    rng = np.random.default_rng([*_seed(bridge, road, campaign), 0])
    return iso8608_profile("A", -60.0, beam.length + 80.0, rng, band=(0.01, ROADS[road]))


def _track(run, truth: dict) -> dict[str, float]:
    """A preprocessed run's speed error (RMS, largest; m/s) and its true offset (m)."""
    from vbisi.synth.independent import SpeedProfile

    path = truth["path"]
    prof = SpeedProfile(
        path["x0"], path["v0"], tuple(tuple(c) for c in path["changes"]), x_end=path["x0"] + 500
    )
    x, v, _ = prof.kinematics(run.t_start + run.t - truth["timeline"]["t_move"])
    ev, ex = run.speed - v, x - run.x[:, 0]
    return {
        "speed_rms": float(np.sqrt(np.mean(ev**2))),
        "speed_max": float(np.max(np.abs(ev))),
        "offset_m": float(np.mean(ex)),
        "offset_sd_m": float(np.std(ex)),
    }


def session(root: Path, bridge: str, road: str, campaign: int, k: int) -> dict[str, Any]:
    """Crossing ``k`` of a campaign (cached): its folder, truth and track errors."""
    from vbisi.field import preprocess
    from vbisi.io.files import write_json
    from vbisi.io.sessions import read_session, write_preprocess, write_session
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import synthesize_session

    folder = root / "sessions" / f"{bridge}-{road}-c{campaign}-k{k}"
    done = folder / "metrics.json"
    if done.exists():
        return json.loads(done.read_text())
    folder.mkdir(parents=True, exist_ok=True)
    veh, beam = VEHICLES[VEHICLE], R.BRIDGES[bridge]
    rng = np.random.default_rng([*_seed(bridge, road, campaign), k + 1])
    v0 = float(rng.uniform(7.0, 10.0))
    bias = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.6))
    changes = (
        (-35.0, -15.0, float(rng.uniform(0.05, 0.15))),
        (0.0, beam.length, -float(rng.uniform(0.1, 0.25))),
    )
    t0 = time.perf_counter()
    res = simulate_crossing(
        veh,
        beam,
        road_profile(bridge, road, campaign),
        v0,
        changes=changes,
        x_start=-40.0,
        x_after=R.LEAD + 15.0,
    )
    raw, truth = synthesize_session(res, veh, beam, rng, engine=True, gps_bias=bias)
    write_session(folder, raw)
    raw = read_session(folder / "session.toml")
    out: dict[str, Any] = {"folder": str(folder), "v0": v0, "gps_bias": bias, "changes": changes}
    out["f1_true"] = float(truth["bridge_frequencies_hz"][0])
    for tag, flag in (("on", True), ("off", False)):
        pre = preprocess(raw, dataclasses.replace(raw.options, axle_delay=flag))
        write_preprocess(folder / f"pre-{tag}", pre, raw)
        out[tag] = {**_track(pre.runs[0], truth), "delays": int(pre.gps.get("axle_delays", 0))}
        out[f"run_{tag}"] = str(folder / f"pre-{tag}" / "crossing_01" / "run.csv")
    out["generate_s"] = time.perf_counter() - t0
    write_json(folder / "truth.json", truth)
    write_json(done, out)  # last: marks a complete session
    return out


def _prior(bridge: str, road: str, campaign: int) -> np.ndarray:
    from vbisi.model.params import pack

    theta = pack(VEHICLES[VEHICLE], R.BRIDGES[bridge])
    return theta * np.random.default_rng([*_seed(bridge, road, campaign), 99]).uniform(0.8, 1.2, theta.size)


def config(bridge: str, road: str, campaign: int, shared: bool):
    """The identification file a user would write for the campaign (``[joint] road``)."""
    veh, beam = VEHICLES[VEHICLE], R.BRIDGES[bridge]
    cfg = R._config(veh, beam, _prior(bridge, road, campaign), None)
    joint = {**cfg.joint, "road": "shared", "speed_scale": SCALE}
    return dataclasses.replace(cfg, joint=joint) if shared else cfg


def _f1_scores(doc: dict, f1_true: float) -> dict[str, Any]:
    f1 = float(doc["bridge_frequencies_hz"][0])
    unc = (doc.get("uncertainty") or {}).get("f1_hz") or {}
    ci = unc.get("ci95")
    return {
        "f1": f1,
        "f1_err_pct": 100 * (f1 / f1_true - 1),
        "f1_std_pct": None if unc.get("rel_std") is None else 100 * unc["rel_std"] * f1 / f1_true,
        "f1_covered": None if ci is None else bool(ci[0] <= f1_true <= ci[1]),
    }


def _cached(path: Path, make) -> dict[str, Any]:
    if path.exists():
        return json.loads(path.read_text())
    row = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row, indent=1, default=float))
    return row


def single_fit(root: Path, bridge: str, road: str, campaign: int, k: int, tag: str, s: dict) -> dict:
    """Crossing ``k`` identified alone from its ``axle_delay`` on/off preprocessing (cached)."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    if Path(s["run_off"]).read_bytes() == Path(s["run_on"]).read_bytes():
        return {"same_run": True}  # preprocessing kept no axle delay: the same run, the same fit

    def make():
        t0 = time.perf_counter()
        res = identify_runs(read_measurement(s[f"run_{tag}"]), config(bridge, road, campaign, False))
        doc = result_document(res)
        det = ((doc.get("uncertainty") or {}).get("f1_hz") or {}).get("determined")
        return {**_f1_scores(doc, s["f1_true"]), "determined": det, "wall_s": time.perf_counter() - t0}

    return _cached(root / "fits" / f"{bridge}-{road}-c{campaign}-k{k}-single-{tag}.json", make)


def _offsets(doc: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    runs = doc["joint"]["runs"]
    est = np.array([r["nuisance"]["offset_m"]["value"] for r in runs], dtype=float)
    std = np.array([r["nuisance"]["offset_m"].get("std") or np.nan for r in runs], dtype=float)
    return est, std


def joint_fit(root: Path, bridge: str, road: str, campaign: int, n: int, sessions: list[dict]) -> dict:
    """The campaign's shared-road joint fit (cached by every key), scored against the truth."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    stem = root / "fits" / f"{bridge}-{road}-c{campaign}-n{n}-{_variant()}"

    def make():
        raw = Path(f"{stem}.pkl")  # the fit itself, apart from its scores
        if not raw.exists() and Path(f"{stem}.json").exists():  # scored before fits were kept
            return json.loads(Path(f"{stem}.json").read_text())
        if raw.exists():
            res, wall = pickle.loads(raw.read_bytes())
        else:
            if SUFFIX.endswith("-driftfree"):
                measurements = [drift_free(s) for s in sessions]
            else:
                measurements = [read_measurement(s["run_on"]) for s in sessions]
            t0 = time.perf_counter()
            res = identify_runs(measurements, config(bridge, road, campaign, True))
            wall = time.perf_counter() - t0
            raw.parent.mkdir(parents=True, exist_ok=True)
            try:
                raw.write_bytes(pickle.dumps((res, wall)))
            except (pickle.PicklingError, TypeError, AttributeError) as e:  # scores only
                print(f"{raw.name}: not cached ({e})", file=sys.stderr)
        doc = result_document(res, source=[s["run_on"] for s in sessions])
        true = np.array([s["on"]["offset_m"] for s in sessions])
        est, std = _offsets(doc, n)
        scales = scale_scores(doc, sessions, bridge)
        if "drift_mean_m" in scales:  # offset_m is then at mid-span: the run's mean correction
            est = est + np.array(scales["drift_mean_m"])
        row: dict[str, Any] = {**_f1_scores(doc, sessions[0]["f1_true"]), "wall_s": wall, **scales}
        row["message"] = res.message
        co = res.extra.get("common_offset")
        if co is not None:  # the identify pipeline's common-offset profile (its f1 before it)
            row["common_offset"] = co
            row["f1_err_pct_before_profile"] = 100 * (co["f1_hz"][0] / sessions[0]["f1_true"] - 1)
        fq = doc.get("fit_quality")
        row["fit_quality"] = fq if fq is None or isinstance(fq, str) else f"misfit {fq['ratio']:.3g}x"
        row["true_offsets_m"] = true.tolist()
        row["offsets_m"] = est.tolist()
        row["rel_rms_m"] = float(np.sqrt(np.mean(((est - est.mean()) - (true - true.mean())) ** 2)))
        s_abs = float(np.nanmedian(std))
        row["abs_err_m"] = float(est.mean() - true.mean())
        row["abs_std_m"] = s_abs
        row["abs_covered"] = bool(abs(row["abs_err_m"]) <= 1.96 * s_abs)
        reg = res.extra["registration"]
        rel = np.array([np.nan if v is None else v for v in reg["relative_m"]], dtype=float)
        row["reg_registered"] = int(sum(reg["registered"]))
        row["reg_rel_rms_m"] = float(np.sqrt(np.nanmean((rel - (true - true.mean())) ** 2)))
        a = reg["absolute_m"]
        row["reg_abs_err_m"] = float(a["value"] - true.mean())
        row["reg_abs_covered"] = bool(a["ci95"][0] <= true.mean() <= a["ci95"][1])
        sr = res.extra["shared_road"]
        rp = road_profile(bridge, road, campaign)
        row["road_err"] = S.road_error(sr.x, sr.r, rp)
        row["road_err_shape"] = S.road_error(sr.x - row["abs_err_m"], sr.r, rp)
        return row

    row = make()  # (the scores from the cached fit each time)
    Path(f"{stem}.json").write_text(json.dumps(row, indent=1, default=float))
    return row


def drift_free(s: dict):
    """A session's preprocessed run with its positions replaced by the true ones less the run's
    mean position error: the same offset, no drift within the run (``--drift-free``)."""
    from vbisi.app.workflows import read_measurement
    from vbisi.field import preprocess
    from vbisi.io.sessions import read_session
    from vbisi.synth.independent import SpeedProfile

    folder = Path(s["folder"])
    truth = json.loads((folder / "truth.json").read_text())
    raw = read_session(folder / "session.toml")
    run = preprocess(raw, dataclasses.replace(raw.options, axle_delay=True)).runs[0]
    m = read_measurement(s["run_on"])
    path = truth["path"]
    prof = SpeedProfile(
        path["x0"], path["v0"], tuple(tuple(c) for c in path["changes"]), x_end=path["x0"] + 500
    )
    x, _, _ = prof.kinematics(run.t_start + np.asarray(m.t) - truth["timeline"]["t_move"])
    gap = float(np.mean(m.x[:, 0] - m.x[:, 1]))  # the wheelbase as the run has it
    true = np.column_stack([x, x - gap]) - s["on"]["offset_m"]
    return dataclasses.replace(m, x=true)


ERRORS: Path | None = None
"""Where :func:`position_error` caches its arrays (OUT/position_errors; None: not cached)."""


def position_error(s: dict) -> tuple[np.ndarray, np.ndarray]:
    """A session's preprocessed front-axle positions and their error (true less preprocessed), m,
    over the run (``axle_delay`` on, as the joint fits use it; cached under :data:`ERRORS`)."""
    cache = None if ERRORS is None else ERRORS / f"{Path(s['folder']).name}.npz"
    if cache is not None and cache.exists():
        with np.load(cache) as z:
            return z["x"], z["e"]
    x, e = _position_error(s)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, x=x, e=e)
    return x, e


def _position_error(s: dict) -> tuple[np.ndarray, np.ndarray]:
    from vbisi.field import preprocess
    from vbisi.io.sessions import read_session
    from vbisi.synth.independent import SpeedProfile

    folder = Path(s["folder"])
    truth = json.loads((folder / "truth.json").read_text())
    raw = read_session(folder / "session.toml")
    run = preprocess(raw, dataclasses.replace(raw.options, axle_delay=True)).runs[0]
    path = truth["path"]
    prof = SpeedProfile(
        path["x0"], path["v0"], tuple(tuple(c) for c in path["changes"]), x_end=path["x0"] + 500
    )
    x, _, _ = prof.kinematics(run.t_start + run.t - truth["timeline"]["t_move"])
    return run.x[:, 0], x - run.x[:, 0]


def scale_scores(doc: dict, sessions: list[dict], bridge: str) -> dict[str, Any]:
    """The fit's speed scales and drifts (where it freed them) against the linear and quadratic
    parts of each run's true position error on the bridge +- 10 m: ``e = d + (s - 1) u + q (u /
    h)^2``, ``u = x - L/2``, ``h = L/2``. Empty where no scale was freed. With drifts also
    ``drift_mean_m``: each run's drift times the mean of ``(u / h)^2`` over its run, what its
    ``offset_m`` (the offset at mid-span) lacks of the run's mean correction (the true offset's
    definition, :func:`_track`)."""
    nus = [r.get("nuisance") or {} for r in doc["joint"]["runs"]]
    if not any("speed_scale" in n for n in nus):
        return {}
    L = R.BRIDGES[bridge].length
    h = L / 2
    est, std, true, cov, q_est, q_true, q_mean = [], [], [], [], [], [], []
    for n, s in zip(nus, sessions, strict=True):
        if "speed_scale" not in n:
            continue
        xm, e = position_error(s)
        keep = (xm >= -10.0) & (xm <= L + 10.0)
        u = xm[keep] - h
        c2, c1, _ = np.polyfit(u / h, e[keep], 2) if "drift_m" in n else (0.0, *np.polyfit(u / h, e[keep], 1))
        sc = n["speed_scale"]
        est.append(sc["value"])
        std.append(sc.get("std") or np.nan)
        true.append(1.0 + c1 / h)
        ci = sc.get("ci95")
        cov.append(None if ci is None else bool(ci[0] <= true[-1] <= ci[1]))
        if "drift_m" in n:
            q_est.append(n["drift_m"]["value"])
            q_true.append(c2)
            q_mean.append(q_est[-1] * float(np.mean(((xm - h) / h) ** 2)))
    est_a, true_a = np.array(est), np.array(true)
    out: dict[str, Any] = {
        "scales": est,
        "scale_std": std,
        "true_scales": true,
        "scale_err_rms": float(np.sqrt(np.mean((est_a - true_a) ** 2))),
        "scale_true_rms": float(np.sqrt(np.mean((true_a - 1) ** 2))),
        "scale_covered": [c for c in cov if c is not None],
    }
    if q_est:
        qe, qt = np.array(q_est), np.array(q_true)
        out.update(
            drifts_m=q_est,
            true_drifts_m=q_true,
            drift_err_rms_m=float(np.sqrt(np.mean((qe - qt) ** 2))),
            drift_true_rms_m=float(np.sqrt(np.mean(qt**2))),
        )
        if len(q_mean) == len(nus):
            out["drift_mean_m"] = q_mean
    return out


def drift_shape(root: Path, jobs, n: int) -> str:
    """``--drift-shape``: how much of each run's position error within the run (on the bridge
    +- 10 m, about its mean) a per-run linear term about mid-span (a speed scale) and a quadratic
    remove; a Markdown table per (bridge, road), medians over the sessions."""
    lines = [
        "| bridges, road | sessions | error sd about the mean | after linear (variance removed) "
        "| after quadratic | after cubic | slope: median abs, RMS, largest | run.json speed_scale_sigma "
        "(median) |\n" + "|---" * 8 + "|\n"
    ]
    groups: dict[tuple, list] = {}
    for b, r, c in jobs:
        L = R.BRIDGES[b].length
        for k in range(n):
            s = session(root, b, r, c, k)
            xm, e = position_error(s)
            keep = (xm >= -10.0) & (xm <= L + 10.0)
            u, e = xm[keep] - L / 2, e[keep]
            sd = [float(np.std(e - np.polyval(np.polyfit(u, e, deg), u))) for deg in (0, 1, 2, 3)]
            slope = float(np.polyfit(u, e, 1)[0])
            side = json.loads((Path(s["run_on"]).parent / "run.json").read_text())
            groups.setdefault((b, r), []).append((*sd, slope, side.get("speed_scale_sigma", np.nan)))
    for (b, r), rows in groups.items():
        a = np.array(rows, dtype=float)
        v = a[:, :4] ** 2
        kept = [
            f"{1000 * np.median(a[:, j]):.1f} mm ({100 * np.median(1 - v[:, j] / v[:, 0]):.0f} %)"
            for j in (1, 2, 3)
        ]
        lines.append(
            f"| {b} {r} | {len(a)} | {1000 * np.median(a[:, 0]):.1f} mm (largest {1000 * a[:, 0].max():.1f}) "
            f"| {' | '.join(kept)} | {1e3 * np.median(np.abs(a[:, 4])):.2f}e-3, "
            f"{1e3 * np.sqrt(np.mean(a[:, 4] ** 2)):.2f}e-3, {1e3 * np.abs(a[:, 4]).max():.2f}e-3 "
            f"| {1e3 * np.nanmedian(a[:, 5]):.2f}e-3 |\n"
        )
    return "".join(lines)


def own_fit(root: Path, bridge: str, road: str, campaign: int, n: int, sessions: list[dict]) -> dict:
    """The same campaign with ``[joint] road = "own"`` (each crossing its own road; cached)."""
    from vbisi.app.workflows import identify_runs, read_measurement, result_document

    def make():
        measurements = [read_measurement(s["run_on"]) for s in sessions]
        t0 = time.perf_counter()
        res = identify_runs(measurements, config(bridge, road, campaign, False))
        wall = time.perf_counter() - t0
        doc = result_document(res, source=[s["run_on"] for s in sessions])
        true = np.array([s["on"]["offset_m"] for s in sessions])
        est, std = _offsets(doc, n)
        row: dict[str, Any] = {**_f1_scores(doc, sessions[0]["f1_true"]), "wall_s": wall}
        fq = doc.get("fit_quality")
        row["fit_quality"] = fq if fq is None or isinstance(fq, str) else f"misfit {fq['ratio']:.3g}x"
        row["rel_rms_m"] = float(np.sqrt(np.mean(((est - est.mean()) - (true - true.mean())) ** 2)))
        row["abs_err_m"] = float(est.mean() - true.mean())
        row["abs_std_m"] = float(np.nanmedian(std))
        return row

    return _cached(root / "fits" / f"{bridge}-{road}-c{campaign}-n{n}-joint-own.json", make)


def trim_registration_core() -> None:
    """Work around an index overrun in :mod:`vbisi.inverse.registration` (``--trim-registration-core``).

    A pair's core ends at ``min(xb[-1], xa[-1] - max_offset)`` while its lags reach
    ``K = ceil(max_offset / step)`` samples on a grid of ``floor((hi - lo) / step) + 1`` points:
    the core's last sample plus ``K`` can be one past the grid's end (``IndexError`` in
    ``blocks_peak``; at the start the same rounding reads ``a[-1]`` silently). Here the core is
    trimmed to the samples whose every lag is on the grid.
    """
    from vbisi.inverse import registration as reg

    init = reg._Pair.__init__

    def trimmed(self, *args, **kwargs):
        init(self, *args, **kwargs)
        i = np.arange(self.a.size)
        self.core &= (i >= self.K) & (i < self.a.size - self.K)
        self.idx = np.flatnonzero(self.core)

    reg._Pair.__init__ = trimmed
    global SUFFIX
    SUFFIX = "-trimcore"


def _variant() -> str:
    base = "joint-shared" if identify_mod.COMMON_OFFSET_PROFILE else "joint-shared-noprofile"
    return base + SUFFIX


def campaign(root: Path, bridge: str, road: str, c: int, n: int, singles: int) -> dict[str, Any]:
    """One campaign: its sessions, its joint fit and its single fits (each cached)."""
    sessions = [session(root, bridge, road, c, k) for k in range(n)]
    out: dict[str, Any] = {"bridge": bridge, "road": road, "campaign": c, "n": n}
    out["sessions"] = [{k: s[k] for k in ("v0", "gps_bias", "on", "off", "generate_s")} for s in sessions]
    if road == "smooth":
        out["singles"] = [
            {tag: single_fit(root, bridge, road, c, k, tag, sessions[k]) for tag in ("on", "off")}
            for k in range(min(singles, n))
        ]
    failed = root / "fits" / f"{bridge}-{road}-c{c}-n{n}-{_variant()}.error"
    try:
        if failed.exists():
            raise RuntimeError(failed.read_text().strip())
        out["joint"] = joint_fit(root, bridge, road, c, n, sessions)
    except Exception as e:  # a failed fit is a result (the table says why)
        msg = str(e) if failed.exists() else f"{type(e).__name__}: {e}"
        out["joint"] = {"error": msg}
        failed.write_text(msg)
        print(f"{bridge} {road} c{c}: {msg}", file=sys.stderr, flush=True)
    out["variant"] = _variant()
    return out


def _mm(v: float) -> str:
    return f"{1000 * v:.2f} mm" if abs(v) < 0.1 else f"{v:.3f} m"


def campaign_table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| campaign | f1 error (in 95 %) | f1 sd | relative offsets: joint (registration) "
        "| absolute offset error / sd (in 95 %) | road error (shape) | speed RMS on, max / off, max "
        "| single f1 on / off (smooth) | joint s | fit_quality | speed scale error RMS / truth's (in 95 %) "
        "| drift error RMS / truth's |\n" + "|---" * 12 + "|\n"
    )
    lines = [head]
    for r in rows:
        j = r["joint"]
        if "error" in j:
            lines.append(
                f"| {r['bridge']} {r['road']} c{r['campaign']} | failed: {j['error']} |" + " |" * 10 + "\n"
            )
            continue
        sp_on = max(s["on"]["speed_rms"] for s in r["sessions"])
        sp_off = max(s["off"]["speed_rms"] for s in r["sessions"])
        sing = "–"
        if r.get("singles"):
            fitted = [p for p in r["singles"] if not p["on"].get("same_run")]
            pairs = [f"{p['on']['f1_err_pct']:+.2f}/{p['off']['f1_err_pct']:+.2f}" for p in fitted]
            same = len(r["singles"]) - len(fitted)
            sing = ", ".join(pairs + ([f"{same} same run{'s' * (same > 1)}"] if same else []))
        cov = {True: "yes", False: "no", None: "–"}[j["f1_covered"]]
        sd = "–" if j["f1_std_pct"] is None else f"{j['f1_std_pct']:.2f} %"
        lines.append(
            f"| {r['bridge']} {r['road']} c{r['campaign']} | {j['f1_err_pct']:+.2f} % ({cov}) | {sd} "
            f"| {_mm(j['rel_rms_m'])} ({_mm(j['reg_rel_rms_m'])}, {j['reg_registered']}/{r['n']}) "
            f"| {j['abs_err_m']:+.3f} / {j['abs_std_m']:.3f} m ({'yes' if j['abs_covered'] else 'no'}) "
            f"| {j['road_err']:.2f} ({j['road_err_shape']:.2f}) | {sp_on:.3f} / {sp_off:.3f} "
            f"| {sing} | {j['wall_s']:.0f} | {j['fit_quality']} | {_scales(j)} |\n"
        )
    return "".join(lines)


def _scales(j: dict) -> str:
    """The table's speed-scale and drift cells ("–" where none was freed)."""
    if "scale_err_rms" not in j:
        return "– | –"
    c = j["scale_covered"]
    out = f"{1e3 * j['scale_err_rms']:.2f}e-3 / {1e3 * j['scale_true_rms']:.2f}e-3 ({sum(c)}/{len(c)})"
    if "drift_err_rms_m" not in j:
        return out + " | –"
    return out + f" | {_mm(j['drift_err_rms_m'])} / {_mm(j['drift_true_rms_m'])}"


def binomial(k: int, n: int) -> str:
    """``k/n (fraction, Clopper-Pearson 95 % interval)``."""
    if n == 0:
        return "0/0"
    lo = 0.0 if k == 0 else float(scipy.stats.beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(scipy.stats.beta.ppf(0.975, k + 1, n - k))
    return f"{k}/{n} ({100 * k / n:.0f} %, {100 * lo:.0f}–{100 * hi:.0f} %)"


def _f1_errors(joints: list[dict]) -> tuple[np.ndarray, list[bool]]:
    """The joint fits' f1 errors (%) and whether each interval held the truth (where it has one)."""
    e = np.array([j["f1_err_pct"] for j in joints])
    return e, [j["f1_covered"] for j in joints if j["f1_covered"] is not None]


def summary(rows: list[dict[str, Any]]) -> str:
    """Each acceptance target: what it asks, what the campaigns measured."""
    failed = [r for r in rows if "error" in r["joint"]]
    js = [r["joint"] for r in rows if "error" not in r["joint"]]
    f1r = [r["joint"] for r in rows if r["bridge"] in F1_BRIDGES and "error" not in r["joint"]]
    sess = [s for r in rows for s in r["sessions"]]
    pairs = [p for r in rows for p in r.get("singles", []) if not p["on"].get("same_run")]
    same = sum(bool(p["on"].get("same_run")) for r in rows for p in r.get("singles", []))
    rel = [j["rel_rms_m"] for j in js]
    lines = ["| target | measured |\n|---|---|\n"]
    if js:
        lines.append(
            f"| relative offsets <= 3 cm RMS | {binomial(sum(v <= 0.03 for v in rel), len(rel))}; "
            f"largest {_mm(max(rel))} (registration alone: largest "
            f"{_mm(max(j['reg_rel_rms_m'] for j in js))}) |\n"
        )
        lines.append(
            f"| absolute offset's interval covers at 90–99 % | "
            f"{binomial(sum(j['abs_covered'] for j in js), len(js))} (registration's σ/√n interval: "
            f"{binomial(sum(j['reg_abs_covered'] for j in js), len(js))}) |\n"
        )
        re_ = [j["road_err"] for j in js]
        lines.append(
            "| shared road RMS error <= 0.3 (0.15–2 cycles/m) | "
            f"{binomial(sum(v <= 0.3 for v in re_), len(re_))}; "
            f"median {np.median(re_):.2f}, largest {max(re_):.2f} (shape: largest "
            f"{max(j['road_err_shape'] for j in js):.2f}) |\n"
        )
    if f1r:
        e, cov = _f1_errors(f1r)
        lines.append(
            f"| joint f1 within 1 % on L30/L20 in >= 90 % | {binomial(int(np.sum(np.abs(e) <= 1)), e.size)}; "
            f"RMS {np.sqrt(np.mean(e**2)):.2f} %, largest {np.max(np.abs(e)):.2f} % |\n"
        )
        for kind in ROADS:
            by = [r["joint"] for r in rows if r["road"] == kind and r["joint"] in f1r]
            if by and len(by) < len(f1r):
                e_k, _ = _f1_errors(by)
                lines.append(
                    f"| (of them on {kind} roads) | {binomial(int(np.sum(np.abs(e_k) <= 1)), e_k.size)}; "
                    f"errors {', '.join(f'{v:+.2f}' for v in e_k)} % |\n"
                )
        lines.append(f"| joint f1 interval covers at 90–99 % (L30/L20) | {binomial(sum(cov), len(cov))} |\n")
    others = [r["joint"] for r in rows if r["bridge"] not in F1_BRIDGES and "error" not in r["joint"]]
    if others:
        e, cov = _f1_errors(others)
        lines.append(
            f"| (18.6 Hz bridge: joint f1, no target) | errors {', '.join(f'{v:+.2f}' for v in e)} %, "
            f"interval covers {binomial(sum(cov), len(cov))} |\n"
        )
    if sess:
        on = [s["on"]["speed_rms"] for s in sess]
        off = [s["off"]["speed_rms"] for s in sess]
        lines.append(
            f"| track speed RMS error <= 0.05 m/s on every session | axle_delay on: "
            f"{binomial(sum(v <= 0.05 for v in on), len(on))}, largest {max(on):.3f} m/s; off: "
            f"largest {max(off):.3f} m/s |\n"
        )
    if pairs:
        a_on = np.abs([p["on"]["f1_err_pct"] for p in pairs])
        a_off = np.abs([p["off"]["f1_err_pct"] for p in pairs])
        lines.append(
            "| single f1 on smooth roads no worse with axle_delay on | "
            f"RMS {np.sqrt(np.mean(a_on**2)):.2f} % on, "
            f"{np.sqrt(np.mean(a_off**2)):.2f} % off; median |err| {np.median(a_on):.2f} / "
            f"{np.median(a_off):.2f} %; on within 0.1 % of off or better in "
            f"{binomial(int(np.sum(a_on <= a_off + 0.1)), a_on.size)} |\n"
        )
    if failed:
        names = ", ".join(f"{r['bridge']} {r['road']} c{r['campaign']}" for r in failed)
        lines.append(f"| (joint fits that failed, not counted above) | {len(failed)}: {names} |\n")
    if same:
        lines.append(
            f"| (smooth roads: sessions whose preprocessing kept no axle delay, on = off exactly) "
            f"| {same} of {same + len(pairs)} |\n"
        )
    return "".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("/tmp/joint-acceptance"))
    p.add_argument("--bridges", nargs="+", default=list(F1_BRIDGES), choices=list(BRIDGES))
    p.add_argument("--roads", nargs="+", default=list(ROADS), choices=list(ROADS))
    p.add_argument("--campaigns", type=int, default=1, help="campaigns per (bridge, road)")
    p.add_argument("--first", type=int, default=0, help="the first campaign's number")
    p.add_argument("--crossings", type=int, default=12)
    p.add_argument("--singles", type=int, default=12, help="smooth roads: crossings also fitted alone")
    p.add_argument("--workers", type=int, default=1, help="campaigns fitted at once (processes)")
    p.add_argument("--report", action="store_true", help="only tabulate the cached fits")
    p.add_argument(
        "--no-profile", action="store_true", help="joint fits without the common-offset profile (identify's)"
    )
    p.add_argument(
        "--trim-registration-core", action="store_true", help="work around registration's index overrun"
    )
    p.add_argument("--own", action="store_true", help="only the joint fits with each crossing's own road")
    p.add_argument(
        "--drift-free", action="store_true", help="true positions less each run's mean error (a diagnosis)"
    )
    p.add_argument("--sessions-only", action="store_true", help="only generate the sessions (cached)")
    p.add_argument(
        "--no-drift",
        action="store_true",
        help="free speed scales without the quadratic drift (joint.DRIFT_FREE)",
    )
    p.add_argument(
        "--scale-fixed",
        action="store_true",
        help='[joint] speed_scale = "fixed": no speed scale freed (the fit before issue 25\'s drift work)',
    )
    p.add_argument(
        "--drift-shape",
        action="store_true",
        help="only tabulate the sessions' position error within each run (linear / quadratic parts)",
    )
    a = p.parse_args(argv)
    global ERRORS
    ERRORS = a.out / "position_errors"
    identify_mod.COMMON_OFFSET_PROFILE = not a.no_profile
    if a.trim_registration_core:
        trim_registration_core()
    global SUFFIX
    if a.drift_free:
        SUFFIX += "-driftfree"
    if a.no_drift:
        from vbisi.inverse import joint as joint_mod

        joint_mod.DRIFT_FREE = False
        SUFFIX += "-nodrift"
    if a.scale_fixed:
        global SCALE
        SCALE = "fixed"
        SUFFIX += "-scalefixed"
    jobs = [
        (b, r, c)
        for c in range(a.first, a.first + a.campaigns)
        for b in a.bridges
        for r in a.roads
    ]  # fmt: skip
    rows = []
    if a.sessions_only:
        for b, r, c in jobs:
            for k in range(a.crossings):
                session(a.out, b, r, c, k)
        return 0
    if a.drift_shape:
        print(drift_shape(a.out, jobs, a.crossings))
        return 0
    if a.own:
        for b, r, c in jobs:
            own = own_fit(
                a.out, b, r, c, a.crossings, [session(a.out, b, r, c, k) for k in range(a.crossings)]
            )
            print(f"| {b} {r} c{c} | own road | " + " | ".join(f"{k} {v}" for k, v in own.items()) + " |")
        return 0
    if a.report:
        for b, r, c in jobs:
            f = a.out / "fits" / f"{b}-{r}-c{c}-n{a.crossings}-{_variant()}"
            if any(Path(f"{f}.{e}").exists() for e in ("pkl", "json", "error")):
                rows.append(campaign(a.out, b, r, c, a.crossings, a.singles))
    elif a.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(a.workers) as ex:
            futs = [ex.submit(campaign, a.out, b, r, c, a.crossings, a.singles) for b, r, c in jobs]
            rows = [f.result() for f in futs]
    else:
        for b, r, c in jobs:
            t0 = time.perf_counter()
            rows.append(campaign(a.out, b, r, c, a.crossings, a.singles))
            j = rows[-1]["joint"]
            if "error" in j:
                continue
            print(
                f"{b} {r} c{c}: f1 {j['f1_err_pct']:+.2f} % ({j['f1_covered']}), "
                f"abs {j['abs_err_m']:+.3f} m, "
                f"road {j['road_err']:.2f}, {time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    text = campaign_table(rows) + "\n" + summary(rows)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "joint_acceptance.json").write_text(
        json.dumps({"commit": R._commit(), "rows": rows, "markdown": text}, indent=1, default=float)
    )
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
