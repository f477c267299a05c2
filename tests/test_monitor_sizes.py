"""Change sizes with each crossing's prior removed, and the detectable change (closed forms, Monte Carlo).

The truth here is made by Bayes' rule in closed form, not by vbisi: a crossing's data-only
estimate y_d ~ N(truth, s_d^2) is combined with a Gaussian log prior N(m0, s0^2) into the
posterior (precision-weighted mean, precisions added), which is what a linearised MAP
identification reports; the check must recover the real change from such shrunk estimates.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from vbisi.cli.commands import main
from vbisi.monitor.change import (
    MAX_PRIOR_SHARE,
    Estimates,
    change_size,
    data_only,
    detect_change,
    detectable_change,
    t_isf,
)

LOG3 = float(np.log(3.0))


def _posterior(y_d, s_d, m0, s0):
    """Bayes' rule for a Gaussian prior and a Gaussian likelihood (log scale)."""
    p = 1.0 / s0**2 + 1.0 / s_d**2
    return (m0 / s0**2 + y_d / s_d**2) / p, 1.0 / np.sqrt(p)


def _crossings(rng, n, t0, days, *, truth, m0, s0, share, tau=0.01):
    """n crossings whose posterior has prior share ``share`` (array or (lo, hi) of a uniform)."""
    t = np.sort(rng.uniform(t0, t0 + days, n))
    h = rng.uniform(*share, n) if isinstance(share, tuple) else np.full(n, share)
    s_post = s0 * np.sqrt(h)  # h = s_post^2 / s0^2 ...
    s_d = s_post / np.sqrt(1.0 - h)  # ... for the data precision 1/s_post^2 - 1/s0^2
    y_d = truth + rng.normal(0, tau, n) + rng.normal(0, 1, n) * s_d
    y, s = _posterior(y_d, s_d, m0, s0)
    return t, y, s, y_d, s_d


@pytest.mark.parametrize("df", [5, 10, 38, 200])
@pytest.mark.parametrize("q", [0.025, 0.005, 0.001])
def test_t_quantile_against_scipy(q, df):
    assert t_isf(q, df) == pytest.approx(stats.t.isf(q, df), rel=4e-3 if df < 10 else 2e-4)


def test_data_only_inverts_bayes_rule_exactly():
    rng = np.random.default_rng(0)
    y_d = LOG3 + rng.normal(0, 0.05, 50)
    s_d = rng.uniform(0.01, 0.3, 50)
    m0, s0 = np.log(2.8), rng.uniform(0.08, 0.3, 50)  # any Gaussian log prior, per crossing
    y, s = _posterior(y_d, s_d, m0, s0)
    got, got_s, excluded = data_only(y, s, m0, s0)
    share = (s / s0) ** 2
    keep = share <= MAX_PRIOR_SHARE
    assert np.array_equal(excluded, ~keep) and keep.sum() > 30
    np.testing.assert_allclose(got[keep], y_d[keep], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got_s[keep], s_d[keep], rtol=1e-9)
    assert np.all(np.isnan(got[~keep]))


def test_data_only_excludes_prior_copies_and_unknown_priors():
    # an estimate that is its prior (share 1 to rounding) and one whose prior was not stored
    y, _, excluded = data_only(
        np.array([np.log(2.8), LOG3, LOG3]),
        np.array([0.12 * (1 - 1e-9), 0.05, 0.05]),
        np.array([np.log(2.8), np.nan, np.log(2.8)]),
        np.array([0.12, 0.12, 0.12]),
    )
    assert excluded.tolist() == [True, True, False]
    assert np.isnan(y[0]) and np.isnan(y[1]) and np.isfinite(y[2])


def test_sizes_of_shrunk_estimates_cover_the_real_change():
    # 400 lives: 40 baseline crossings, 20 after a -5 % change, each crossing's estimate shrunk
    # towards one fixed prior with a share of 0.3..0.9; the shrunk shift's interval misses the
    # truth (the bug of issue 24), the data-only size's covers it at its 95 %
    rng = np.random.default_rng(1)
    truth = np.log(0.95)
    m0, s0 = np.log(2.9), 0.12
    covered = shrunk_covered = determined = 0
    n = 400
    for _ in range(n):
        tb, yb, sb, *_ = _crossings(rng, 40, 0, 300, truth=LOG3, m0=m0, s0=s0, share=(0.3, 0.9))
        tr, yr, sr, *_ = _crossings(rng, 20, 300, 30, truth=LOG3 + truth, m0=m0, s0=s0, share=(0.3, 0.9))
        db = Estimates(tb, *data_only(yb, sb, m0, s0)[:2])
        dr = Estimates(tr, *data_only(yr, sr, m0, s0)[:2])
        z = change_size(db, dr)
        determined += z.determined
        covered += z.lo <= math.exp(truth) <= z.hi
        r = detect_change(Estimates(tb, yb, sb), Estimates(tr, yr, sr), windows_days=())
        shrunk_covered += r.lo <= math.exp(truth) <= r.hi
    assert determined == n
    lo, hi = stats.binom.ppf([0.0005, 0.9995], n, 0.95) / n
    assert lo <= covered / n <= hi
    assert shrunk_covered / n < 0.5


def test_size_not_determined_when_every_estimate_is_its_prior():
    rng = np.random.default_rng(2)
    m0, s0 = np.log(2.9), 0.12
    tb, yb, sb, *_ = _crossings(rng, 40, 0, 300, truth=LOG3, m0=m0, s0=s0, share=0.99)
    tr, yr, sr, *_ = _crossings(rng, 20, 300, 30, truth=LOG3 - 0.11, m0=m0, s0=s0, share=0.99)
    yb_d, sb_d, xb = data_only(yb, sb, m0, s0)
    yr_d, sr_d, xr = data_only(yr, sr, m0, s0)
    assert xb.all() and xr.all()
    z = change_size(Estimates(tb[~xb], yb_d[~xb], sb_d[~xb]), Estimates(tr[~xr], yr_d[~xr], sr_d[~xr]),
                    n_excluded=(40, 20))  # fmt: skip
    assert not z.determined and np.isnan(z.ratio) and (z.excluded_baseline, z.excluded_recent) == (40, 20)
    d = detectable_change(Estimates(tb[~xb], yb_d[~xb], sb_d[~xb]), Estimates(tr[~xr], yr_d[~xr], sr_d[~xr]))
    assert np.isnan(d)


@pytest.mark.parametrize("factor, expected", [(0.6, None), (1.0, 0.90), (1.5, None)])
def test_detectable_change_is_detected_at_its_power(factor, expected):
    # lives whose true change is 0.6x, 1x and 1.5x the detectable change the check states for
    # them; the test is made on the shrunk estimates as stored; at 1x the detection rate is the
    # stated 90 % (the Bonferroni critical value over one window: exact), below it less, above more
    rng = np.random.default_rng(3)
    m0, s0 = np.log(2.9), 0.12
    n, hits, predicted = 400, 0, []
    for _ in range(n):
        tb, yb, sb, *_ = _crossings(rng, 40, 0, 300, truth=LOG3, m0=m0, s0=s0, share=0.6)
        # the detectable change of these crossings' variances (known before the change is drawn)
        tr, _, sr0, *_ = _crossings(rng, 15, 300, 30, truth=LOG3, m0=m0, s0=s0, share=0.6)
        db = Estimates(tb, *data_only(yb, sb, m0, s0)[:2])
        d = detectable_change(db, Estimates(tr, np.full(15, LOG3), sr0 / np.sqrt(0.4)), windows_days=())
        # a recent window with the change: -factor x d in truth
        _, yr, sr, *_ = _crossings(rng, 15, 300, 30, truth=LOG3 - factor * d, m0=m0, s0=s0, share=0.6)
        r = detect_change(Estimates(tb, yb, sb), Estimates(tr, yr, sr), windows_days=())
        hits += r.changed
        predicted.append(factor)
    rate = hits / n
    if expected is not None:
        assert abs(rate - expected) < 0.06
    elif factor < 1:
        assert rate < 0.8
    else:
        assert rate > 0.97


# ---------------------------------------------------------------------------------------------
# through the command: result folders -> monitor add -> monitor check
# ---------------------------------------------------------------------------------------------

L, EI0, RHOA = 30.0, 5.5e10, 1.8e4


def _prior_f1() -> float:
    """The closed-form f1 of the uniform prior beam: (pi/L)^2 sqrt(EI/rhoA) / (2 pi)."""
    return (math.pi / L) ** 2 * math.sqrt(EI0 / RHOA) / (2 * math.pi)


def _write(folder: Path, *, f1, s_f1, s0_f1, when, seed, ei_share=0.8, ei=None):
    """A result folder with a prior ([prior], prior_std_log) and the posterior of a crossing."""
    folder.mkdir(parents=True, exist_ok=True)
    ei = [EI0] * 7 if ei is None else ei
    prior = {"d1": 2.2, "rhoA": RHOA, "alpha": 0.1, "beta": 1e-4, **{f"EI_{j + 1}": EI0 for j in range(7)}}
    params = {"d1": 2.2, "rhoA": RHOA, **{f"EI_{j + 1}": v for j, v in enumerate(ei)}}
    s_ei = 0.12 * math.sqrt(ei_share)

    def entry(v, s, s0):
        s, share = float(s), float(min(1.0, (s / s0) ** 2))
        return {"value": v, "std_log": s, "ci95": [v * math.exp(-1.96 * s), v * math.exp(1.96 * s)],
                "prior_std_log": s0, "prior_share": share, "determined": share <= 0.5}  # fmt: skip

    doc = {
        "parameters": params,
        "objective": 1e-6,
        "evaluations": 300,
        "converged": True,
        "bridge_frequencies_hz": [f1, 4 * f1],
        "config": {
            "known": {"M": 13700.0, "D": 4.85, "length": L, "elements": 7},
            "prior": prior,
            "method": {"prior_sigma": 0.12},
            "seed": seed,
        },
        "uncertainty": {
            "parameters": {
                k: entry(v, s_ei if k.startswith("EI_") else 0.05, 0.12) for k, v in params.items()
            },
            "derived": {"f1_hz": entry(f1, s_f1, s0_f1)},
        },
    }
    (folder / "run.csv").write_text(f"t,x1\n0,{seed}\n")
    doc["run"] = str(folder / "run.csv")
    (folder / "result.json").write_text(json.dumps(doc))
    (folder / "crossing.json").write_text(json.dumps({"time": when, "bridge": "B"}))


def _life(root: Path, *, share, change, n_base=40, n_recent=20, seed=0, s0=0.14):
    """Crossings of 2024 (baseline) and January 2025 (f1 x exp(change)), shrunk with ``share``."""
    rng = np.random.default_rng(seed)
    m0 = math.log(_prior_f1())
    truth = m0 + 0.06  # the bridge is 6 % stiffer in f1 than its prior says
    s_post = s0 * math.sqrt(share)
    s_d = s_post / math.sqrt(1.0 - share)
    for i in range(n_base + n_recent):
        recent = i >= n_base
        day = i * 360 / n_base if not recent else 366 + (i - n_base) * 1.4
        y_d = truth + (change if recent else 0.0) + rng.normal(0, 0.005) + rng.normal(0, s_d)
        y, s = _posterior(y_d, s_d, m0, s0)
        when = (dt.datetime(2024, 1, 1) + dt.timedelta(days=day)).isoformat() + "Z"
        ei = list(EI0 * np.exp(rng.normal(0, 0.01, 7)))
        _write(root / f"c{i:03d}", f1=math.exp(y), s_f1=s, s0_f1=s0, when=when, seed=seed * 1000 + i, ei=ei)
    return root


def _check(store, capsys, *extra):
    rc = main(["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31", *extra])
    return rc, capsys.readouterr().out


def test_check_reports_the_real_size_of_a_change(tmp_path, capsys):
    # f1 -8 %, each crossing's estimate shrunk with a prior share of 0.7: the stored estimates
    # move by ~-2.5 %; the check's size is the data's and its interval covers -8 %
    batch = _life(tmp_path / "b", share=0.7, change=math.log(0.92), s0=0.05)
    store = str(tmp_path / "m.sqlite")
    assert main(["monitor", "add", store, str(batch)]) == 0
    capsys.readouterr()
    rc, out = _check(store, capsys, "--json")
    doc = json.loads(out)
    assert rc == 4 and doc["changed"]
    size = doc["size"]
    assert size["determined"] and size["ci"][0] <= 0.92 <= size["ci"][1]
    assert not doc["ratio_ci95"][0] <= 0.92 <= doc["ratio_ci95"][1]  # the shrunk shift misses it
    assert (size["n_baseline"], size["n_recent"]) == (40, doc["n_window"])
    for e in doc["elements"]:
        assert e["size"] is not None
    rc, out = _check(store, capsys)
    assert rc == 4
    first = next(line for line in out.splitlines() if line.startswith("CHANGE"))
    lo, hi = (float(v.strip().rstrip("%").strip()) for v in first.split("[")[1].split("]")[0].split(","))
    assert lo <= -8.0 <= hi
    assert "(the estimates as stored, each shrunk towards its prior, moved -2." in out
    assert "most likely changed: element" in out


def test_check_says_when_the_crossings_cannot_see_a_change(tmp_path, capsys):
    # the small bridge of issue 24: f1 fell 11 %, but every crossing's estimate is its prior
    # (prior share 0.99): not "no change", but that no change is detectable and the size is not
    # determined; the prior supplied f1 in every crossing
    batch = _life(tmp_path / "b", share=0.99, change=math.log(0.89), seed=5)
    store = str(tmp_path / "m.sqlite")
    assert main(["monitor", "add", store, str(batch)]) == 0
    capsys.readouterr()
    rc, out = _check(store, capsys)
    assert rc == 0
    assert "no change of f1_hz is detectable with these 20 crossings" in out
    assert "f1_hz: size not determined (the estimates of 20 of 20 recent and 40 of 40 baseline" in out
    assert "prior-supplied: f1_hz not determined by the data in 20 of 20 recent and 40 of 40 baseline" in out
    rc, out = _check(store, capsys, "--json")
    doc = json.loads(out)
    assert doc["size"]["determined"] is False and doc["detectable_change"]["f1_hz"] is None
    assert doc["prior_supplied"]["f1_hz"] == {"baseline": 40, "recent": 20}


def test_check_states_the_detectable_change_without_a_change(tmp_path, capsys):
    batch = _life(tmp_path / "b", share=0.5, change=0.0, seed=2)
    store = str(tmp_path / "m.sqlite")
    assert main(["monitor", "add", store, str(batch)]) == 0
    capsys.readouterr()
    rc, out = _check(store, capsys, "--json")
    doc = json.loads(out)
    assert rc == 0 and not doc["changed"]
    d = doc["detectable_change"]["f1_hz"]
    # the data-only sd per crossing is s0 = 0.14 (share 0.5), plus 0.005 scatter: a 20-crossing
    # window against 40 has se ~ 0.14 sqrt(1/20 + 1/40) = 0.038; z for 1 % over 4 windows
    # (Bonferroni, two-sided) + z for 90 % power: 3.02 + 1.28 -> ~16 %, and the smallest window
    # (30 days: 20 crossings, all of them here) is the whole period
    se = math.hypot(0.14, 0.005) * math.sqrt(1 / 20 + 1 / 40)
    z = stats.norm.isf(0.01 / (2 * 2)) + stats.norm.isf(0.1)  # 2 distinct windows: 30 days = all
    assert d == pytest.approx(math.expm1(z * se), rel=0.25)
    rc, out = _check(store, capsys)
    assert f"no change of f1_hz larger than {d * 100:.2g} % detectable with these 20 crossings" in out


def test_old_store_is_migrated_and_its_crossings_give_no_size(tmp_path, capsys):
    # a store of schema version 3 (before priors were stored): reads work on it as it is, a
    # writer migrates it; its old crossings have no prior, so they are excluded and counted
    from vbisi.io.ingest import records_from_path
    from vbisi.monitor.store import SCHEMA_VERSION, Store

    batch = _life(tmp_path / "b", share=0.45, change=0.0, seed=3, n_recent=10)
    path = tmp_path / "m.sqlite"
    recs = records_from_path(batch)
    with Store(path, target_version=3) as old:
        old.add(recs[:45])
        assert old.version == 3
    _, out = _check(str(path), capsys, "--json")  # a read of the old store: no migration
    doc = json.loads(out)
    assert doc["size"]["determined"] is False and doc["size"]["excluded_baseline"] == 40
    with Store(path, target_version=3) as st:
        assert st.version == 3
    assert main(["monitor", "add", str(path), str(batch)]) == 0  # migrates, adds the other 5
    assert "5 crossings added, 45 already stored" in capsys.readouterr().out
    with Store(path) as st:
        assert st.version == SCHEMA_VERSION == 5
        cols = st.columns("B", ["f1_hz"])
    pv = cols["f1_hz"]["prior_value"]
    assert np.isnan(pv[:45]).all()
    np.testing.assert_allclose(pv[45:], _prior_f1(), rtol=1e-4)  # FE f1 of 7 elements vs closed form
    assert (cols["f1_hz"]["determined"][45:] == 1.0).all()  # share 0.45 <= 0.5


def test_trend_figure_has_title_units_and_the_onset(tmp_path, capsys):
    from vbisi.app.monitoring import check_bridge, parse_period, trend_rows
    from vbisi.monitor.store import Store
    from vbisi.present.monitor_page import change_onset, figure_trend

    batch = _life(tmp_path / "b", share=0.7, change=math.log(0.92), s0=0.05, seed=6)
    store = tmp_path / "m.sqlite"
    assert main(["monitor", "add", str(store), str(batch)]) == 0
    assert main(["monitor", "trend", str(store), "--bridge", "B"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].endswith("  by") and all(x.endswith("  prior") for x in lines[2:])  # share 0.7
    base = parse_period("2024-01-01..2024-12-31")
    with Store(store, create=False) as st:
        rows = trend_rows(st, "B", "f1_hz")
        chk, _ = check_bridge(st, "B", base)
    assert chk.changed
    onset = change_onset(chk, rows, base)
    t = np.array([r["time"].rstrip("Z") for r in rows], dtype="datetime64[us]")
    recent = t[t >= np.datetime64("2025-01-01")]
    # the deciding window ends at the last crossing and spans window_days, within the recent period
    assert recent.min() <= onset <= recent.max()
    assert onset == max(recent.max() - np.timedelta64(round(chk.window_days * 86400), "s"), recent.min())
    fig = figure_trend(rows, "f1_hz", baseline=base, check=chk, bridge="B", onset=onset)
    ax = fig.axes[0]
    assert ax.get_title() == "f1_hz of each crossing, bridge B — CHANGE"
    assert ax.get_ylabel() == "f1_hz (Hz)"
    marks = [ln for ln in ax.get_lines() if ln.get_label().startswith("change: deciding window")]
    assert len(marks) == 1
