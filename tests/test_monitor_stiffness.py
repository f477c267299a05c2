"""The stiffness index and the exact window adjustment (synthetic truth: a linear-Gaussian MAP model).

Each crossing's bridge estimate is the MAP of a linear-Gaussian model: data information ``H_i``
(random, positive semi-definite, of low rank as at 5 % noise), a prior of width sigma around
``b0``: ``z_i = C_i (H_i b_i + P b0)`` with ``b_i ~ N(b, H_i^-1)`` (drawn through its square
root) and ``C_i = (H_i + P)^-1``. The truth is known in closed form: a uniform stiffness change
D moves the MAP by ``A D`` on average.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from vbisi.monitor.change import Estimates, detect_change, stiffness_projection, window_correlation

K, N_EL, SIGMA = 10, 7, 0.12
NAMES = ("rhoA", "alpha", "beta", *(f"EI_{j + 1}" for j in range(N_EL)))


def _model(rng):
    """Per-crossing factors of the data information: two strong directions and weak ones."""
    g = np.zeros(K)
    g[0], g[3:] = -0.5, -0.5 * np.array([0.02, 0.1, 0.2, 0.36, 0.2, 0.1, 0.02])  # log f1's gradient
    B = rng.normal(0, 1, (K, K)) * 0.3
    return g, B


def _crossings(rng, model, n, shift_ei=0.0, element=None):
    g, B = model
    b0 = np.zeros(K)
    b = np.zeros(K)
    if element is None:
        b[3:] += shift_ei
    else:
        b[2 + element] += shift_ei
    P = np.eye(K) / SIGMA**2
    Z, C = np.empty((n, K)), np.empty((n, K, K))
    for i in range(n):
        F = np.vstack([g * 300 * rng.uniform(0.8, 1.2), B * rng.uniform(0.5, 1.5)])  # rows: information
        H = F.T @ F
        Ci = np.linalg.inv(H + P)
        y = F @ b + rng.normal(0, 1, F.shape[0])  # whitened data of this crossing
        Z[i] = Ci @ (F.T @ y + P @ b0)
        C[i] = Ci
    return Z, C


def test_the_index_is_unbiased_for_a_uniform_change_and_beats_f1():
    rng = np.random.default_rng(0)
    model = _model(rng)
    Zb, Cb = _crossings(rng, model, 400)
    proj = stiffness_projection(Zb, Cb, SIGMA, NAMES)
    D = np.log(0.97)
    Zd, _ = _crossings(rng, model, 400, shift_ei=D)
    yb, yd = Zb @ proj.stiffness, Zd @ proj.stiffness
    se = np.sqrt(yb.var(ddof=1) / 400 + yd.var(ddof=1) / 400)
    assert abs((yd.mean() - yb.mean()) - D) < 4 * se  # unbiased in the linear model
    # the GLS combination has a larger signal-to-noise ratio than log f1 (any fixed combination)
    g = model[0]
    f1b, f1d = Zb @ g, Zd @ g
    snr_f1 = abs(f1d.mean() - f1b.mean()) / f1b.std(ddof=1)
    snr_index = abs(yd.mean() - yb.mean()) / yb.std(ddof=1)
    assert snr_index > snr_f1


def test_an_element_loss_ranks_that_element_first():
    rng = np.random.default_rng(1)
    model = _model(rng)
    Zb, Cb = _crossings(rng, model, 300)
    proj = stiffness_projection(Zb, Cb, SIGMA, NAMES)
    Zd, _ = _crossings(rng, model, 300, shift_ei=np.log(0.5), element=4)
    t = np.arange(600.0)
    nan = np.full(300, np.nan)
    eb = [Estimates(t[:300], Zb @ c, nan) for c in proj.elements]
    er = [Estimates(t[300:], Zd @ c, nan) for c in proj.elements]
    base = Estimates(t[:300], Zb @ proj.stiffness, nan)
    rec = Estimates(t[300:], Zd @ proj.stiffness, nan)
    res = detect_change(
        base, rec, elements_baseline=eb, elements_recent=er, variance_factor=proj.variance_factor
    )
    assert res.changed and res.elements[0].element == 4


def test_healthy_checks_on_the_index_keep_the_false_alarm_rate():
    # 600 healthy checks, each with its own baseline (the index refitted): alarms binomial at alpha
    rng = np.random.default_rng(2)
    model = _model(rng)
    alarms, n_checks = 0, 600
    for _ in range(n_checks):
        Zb, Cb = _crossings(rng, model, 60)
        Zr, _ = _crossings(rng, model, 20)
        proj = stiffness_projection(Zb, Cb, SIGMA, NAMES)
        tb, tr = np.sort(rng.uniform(0, 90, 60)), np.sort(rng.uniform(91, 121, 20))
        base = Estimates(tb, Zb @ proj.stiffness, np.full(60, np.nan))
        rec = Estimates(tr, Zr @ proj.stiffness, np.full(20, np.nan))
        alarms += detect_change(base, rec, variance_factor=proj.variance_factor).changed
    assert alarms <= stats.binom.ppf(0.999, n_checks, 0.01)


def test_window_correlation_of_nested_equal_weight_windows():
    # equal weights, a baseline of many crossings: corr(mean of a, mean of b) = sqrt(n_a / n_b)
    from vbisi.monitor.change import fit_baseline

    rng = np.random.default_rng(3)
    base = Estimates(np.arange(5000.0), rng.normal(0, 1, 5000), np.full(5000, np.nan))
    model = fit_baseline(base)
    rec = Estimates(np.arange(40.0), np.zeros(40), np.full(40, np.nan))
    masks = [np.arange(40) >= 30, np.arange(40) >= 0]
    corr = window_correlation(model, rec, masks)
    np.testing.assert_allclose(corr[0, 1], np.sqrt(10 / 40), rtol=0.01)


def test_exact_adjustment_is_between_the_single_and_the_bonferroni_p():
    rng = np.random.default_rng(4)
    base = Estimates(np.arange(200.0), rng.normal(0, 0.02, 200), np.full(200, np.nan))
    t = np.sort(rng.uniform(201, 291, 60))
    rec = Estimates(t, rng.normal(-0.006, 0.02, 60), np.full(60, np.nan))
    ex = detect_change(base, rec)
    bo = detect_change(base, rec, window_adjust="bonferroni")
    single = min(w[3] for w in ex.windows)
    assert single <= ex.p_value <= bo.p_value


def _write(folder, z, C, when, direction=1, seed=0):
    """A result folder whose bridge block is z (log) with covariance C, driven in ``direction``."""
    import json

    folder.mkdir(parents=True)
    v = np.exp(z) * np.array([1.8e4, 0.7, 0.005, *([5.5e10] * N_EL)])
    ei = list(v[3:]) if direction == 1 else list(v[3:][::-1])  # the crossing's own frame
    params = {
        "d1": 2.18,
        "rhoA": v[0],
        "alpha": v[1],
        "beta": v[2],
        **{f"EI_{j + 1}": e for j, e in enumerate(ei)},
    }
    full = np.eye(K + 1) * 0.01
    perm = np.r_[0:3, 3 + (np.arange(N_EL) if direction == 1 else np.arange(N_EL)[::-1])]
    full[1:, 1:] = C[np.ix_(perm, perm)]
    doc = {
        "parameters": params,
        "converged": True,
        "bridge_frequencies_hz": [3.0 * float(np.exp(0.5 * (z[3:].mean() - z[0])))],
        "config": {
            "known": {"M": 13700.0, "D": 4.85, "length": 30.0, "elements": N_EL},
            "seed": seed,
            "method": {"prior_sigma": SIGMA},
        },
        "uncertainty": {
            "parameters": {
                k: {"value": p, "std_log": 0.1, "ci95": [p * 0.8, p * 1.2]} for k, p in params.items()
            },
            "covariance_log": full.tolist(),
        },
    }
    (folder / "result.json").write_text(json.dumps(doc))
    (folder / "crossing.json").write_text(json.dumps({"time": when, "bridge": "B", "direction": direction}))


def _store_with_a_loss(tmp_path, seed, n_base, factor, *, both_directions=False, rho_swing=0.0) -> str:
    """A store of a healthy year of ``n_base`` crossings, then 20 daily ones with element 4's EI x
    ``factor``; driven both ways alternately, or all from x = 0; log rhoA swinging yearly by
    ``rho_swing``."""
    import datetime as dt

    from vbisi.cli.commands import main

    rng = np.random.default_rng(seed)
    model = _model(rng)
    Zb, Cb = _crossings(rng, model, n_base)
    Zd, Cd = _crossings(rng, model, 20, shift_ei=np.log(factor), element=4)
    t0 = dt.datetime(2024, 1, 1)
    for i, (z, c) in enumerate(zip(np.vstack([Zb, Zd]), np.concatenate([Cb, Cd]), strict=True)):
        day = i * 365 / n_base if i < n_base else 366 + (i - n_base)
        z = z.copy()
        z[0] += rho_swing * np.sin(2 * np.pi * day / 365.25)
        when = (t0 + dt.timedelta(days=day)).isoformat() + "Z"
        direction = (1 if i % 2 else -1) if both_directions else 1
        _write(tmp_path / "r" / f"c{i:03d}", z, c, when, direction=direction, seed=i)
    store = str(tmp_path / "s.sqlite")
    assert main(["monitor", "add", store, str(tmp_path / "r"), "--quiet"]) == 0
    return store


def test_check_uses_the_stored_covariances_in_both_directions(tmp_path, capsys):
    import json

    from vbisi.cli.commands import main

    store = _store_with_a_loss(tmp_path, 5, 120, 0.6, both_directions=True)
    rc = main(["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31", "--json"])
    chk = json.loads(capsys.readouterr().out)
    assert set(chk["tested"]) == {"f1_hz", "stiffness_index"} and chk["changed"]
    assert rc == (5 if chk["confounded"] else 4)  # CHANGE: the exit status a scheduled job acts on
    # f1 and the index adjusted jointly (the same crossings): between the smaller p-value and
    # its Bonferroni doubling (the union bound of the two tests)
    assert chk["combined"] == "joint"
    smaller = min(chk["tested"].values())
    assert smaller <= chk["p_value"] <= min(1.0, 2 * smaller) * (1 + 1e-9)
    assert chk["likely_elements"][0] == 4
    assert main(["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31",
                 "--quantity", "stiffness_index", "--json"]) in (0, 4)  # fmt: skip
    alone = json.loads(capsys.readouterr().out)
    assert alone["quantity"] == "stiffness_index"
    # f1 can still be asked for
    assert main(["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31",
                 "--quantity", "f1_hz", "--json"]) in (0, 4)  # fmt: skip
    f1 = json.loads(capsys.readouterr().out)
    assert f1["quantity"] == "f1_hz"
    # the default reads the store once for both tests: the same p-values as each test alone
    assert chk["tested"] == {"f1_hz": f1["p_value"], "stiffness_index": alone["p_value"]}


def test_the_covariance_is_stored_in_the_bridges_frame(tmp_path):
    import json

    from vbisi.io.ingest import records_from_path

    C = np.diag(np.arange(1.0, K + 1)) * 1e-4  # distinct variances: EI_j's is (3 + j) 1e-4
    _write(tmp_path / "fwd", np.zeros(K), C, "2024-01-01T00:00:00Z", direction=1)
    _write(tmp_path / "rev", np.zeros(K), C, "2024-01-02T00:00:00Z", direction=-1)
    fwd = json.loads(records_from_path(tmp_path / "fwd")[0].covariance)
    rev = json.loads(records_from_path(tmp_path / "rev")[0].covariance)
    assert fwd["names"] == rev["names"] == list(NAMES) and fwd["prior_sigma"] == SIGMA
    # _write stores the bridge's block in the crossing's own frame; the store maps it back
    np.testing.assert_allclose(np.diag(fwd["cov"]), np.diag(C))
    np.testing.assert_allclose(np.diag(rev["cov"]), np.diag(C))


def test_one_sided_checks_count_only_their_direction():
    rng = np.random.default_rng(6)
    base = Estimates(np.arange(200.0), rng.normal(0, 0.02, 200), np.full(200, np.nan))
    t = np.sort(rng.uniform(201, 231, 20))
    y = rng.normal(0, 0.02, 20)
    y += -0.012 - y.mean()  # a drop of 0.012 (z about 2.6)
    rec = Estimates(t, y, np.full(20, np.nan))
    two, loss, gain = (detect_change(base, rec, direction=d) for d in ("any", "loss", "gain"))
    assert loss.p_value == pytest.approx(two.p_value / 2, rel=0.05)  # one window: half the two-sided p
    assert gain.p_value > 0.9 and not gain.changed


def test_the_default_check_is_confounded_when_either_tests_baseline_shows_the_season(tmp_path, capsys):
    # A yearly swing of the mass per length alone (f1 swings by +-4 %), no temperature, then a
    # 10 % loss of element 4. The stiffness index, fitted to the baseline's scatter, does not see
    # the swing and decides; f1's baseline shows the season. The default check must still say
    # that the season confounds it (before, it took the deciding test's word alone).
    import json

    from vbisi.cli.commands import main

    store = _store_with_a_loss(tmp_path, 11, 160, 0.9, rho_swing=0.08)
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31", "--json"]
    docs = {}
    for q in ("f1_hz", "stiffness_index", "auto"):
        rc = main([*argv, "--quantity", q])
        docs[q] = json.loads(capsys.readouterr().out)
        # the exit status a scheduled job acts on: 5 confounded, 4 change, 0 none
        assert rc == (5 if docs[q]["confounded"] else 4 if docs[q]["changed"] else 0), q
    assert docs["f1_hz"]["confounded"] and not docs["stiffness_index"]["confounded"]
    auto = docs["auto"]
    assert auto["tested"]["stiffness_index"] < auto["tested"]["f1_hz"]  # the index decides
    assert auto["changed"] and auto["confounded"]


def test_stored_covariances_are_read_as_written_whatever_their_layout():
    # the check reads the store's compact documents in one vectorised pass; any other JSON
    # layout (spaces, key order) falls back to a full parse and gives the same arrays
    import json

    from vbisi.app.monitoring import _covariance_arrays

    rng = np.random.default_rng(3)
    mats = [rng.normal(0, 0.1, (K, K)) for _ in range(3)]
    mats = [m @ m.T for m in mats]
    compact = [
        json.dumps({"names": list(NAMES), "cov": m.tolist(), "prior_sigma": 0.12 + i}, separators=(",", ":"))
        for i, m in enumerate(mats)
    ]
    other = [
        json.dumps({"prior_sigma": 0.12 + i, "cov": m.tolist(), "names": list(NAMES)})
        for i, m in enumerate(mats)
    ]
    for texts in (compact, other, [compact[0], other[1], compact[2]]):
        cov, sig = _covariance_arrays(texts, K)
        np.testing.assert_array_equal(cov, np.array(mats))
        np.testing.assert_array_equal(sig, [0.12, 1.12, 2.12])


def test_the_projection_is_the_gls_combination_where_the_baseline_scatters():
    # full rank: c = S^-1 g / (g' S^-1 g) with S the baseline's covariance, g = A u (closed form)
    rng = np.random.default_rng(8)
    model = _model(rng)
    Z, C = _crossings(rng, model, 80)
    proj = stiffness_projection(Z, C, SIGMA, NAMES)
    S = np.cov(Z.T)
    g = (np.eye(K) - np.mean(C, axis=0) / SIGMA**2) @ np.r_[np.zeros(3), np.ones(N_EL)]
    w = np.linalg.solve(S, g)
    np.testing.assert_allclose(proj.stiffness, w / (g @ w), rtol=1e-7)
    # a baseline that scatters along one direction v only (one crossing's estimates scaled by
    # a common factor on every EI): the combination lies along v, so the index follows the
    # factor instead of the rounding in the other nine directions
    v = np.r_[np.zeros(3), np.ones(N_EL)]
    f = rng.normal(0, 0.02, 80)
    proj = stiffness_projection(Z[0] + f[:, None] * v, np.repeat(C[:1], 80, axis=0), SIGMA, NAMES)
    along = proj.stiffness @ v / (v @ v)
    np.testing.assert_allclose(proj.stiffness, along * v, atol=1e-9 * np.abs(along))
    index = (Z[0] + f[:, None] * v) @ proj.stiffness
    np.testing.assert_allclose(index - index.mean(), (f - f.mean()) * (proj.stiffness @ v), rtol=1e-6)


def _degenerate_store(tmp_path, n_base, n_recent, *, scatter, nudge=0.0) -> str:
    """One crossing's estimates for every crossing, its EI all scaled by a factor of log-sd
    ``scatter`` (rank-one scatter; 0: exact copies); the recent ones' rhoA times (1 + nudge)."""
    import datetime as dt

    from vbisi.cli.commands import main

    rng = np.random.default_rng(21)
    Z, C = _crossings(rng, _model(rng), 1)
    v = np.r_[np.zeros(3), np.ones(N_EL)]
    t0 = dt.datetime(2024, 1, 1)
    for i in range(n_base + n_recent):
        z = Z[0] + rng.normal(0, scatter) * v if scatter else Z[0].copy()
        if i >= n_base:
            z[0] += np.log1p(nudge)
        when = (t0 + dt.timedelta(days=i * 365 / n_base)).isoformat() + "Z"
        _write(tmp_path / "r" / f"c{i:03d}", z, C[0], when, seed=i)
    store = str(tmp_path / "s.sqlite")
    assert main(["monitor", "add", store, str(tmp_path / "r"), "--quiet"]) == 0
    return store


def test_a_baseline_scattering_in_one_direction_does_not_turn_rounding_into_a_change(tmp_path, capsys):
    # The recent crossings differ from the baseline by one part in 1e9 of the mass per length,
    # in a direction where no baseline crossing scatters. Before, the index weighed that
    # direction by the inverse of a 1e-12 ridge and called it a change with p ~ 1e-30.
    import json

    from vbisi.cli.commands import main

    store = _degenerate_store(tmp_path, 120, 30, scatter=0.02, nudge=1e-9)
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31", "--json"]
    for q in ("stiffness_index", "auto"):
        assert main([*argv, "--quantity", q]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert not doc["changed"], (q, doc["p_value"])
        assert doc["tested"]["stiffness_index"] > 0.01


def test_a_baseline_of_copies_is_refused(tmp_path, capsys):
    # every crossing the same result: no scatter to calibrate a test on (before: p = 0 or a
    # traceback, depending on the quantity)
    from vbisi.cli.commands import main

    store = _degenerate_store(tmp_path, 60, 20, scatter=0.0)
    argv = ["monitor", "check", store, "--bridge", "B", "--baseline", "2024-01-01..2024-12-31"]
    for q in ("auto", "f1_hz", "stiffness_index"):
        assert main([*argv, "--quantity", q]) == 2
        err = capsys.readouterr().err.strip()
        assert "--baseline" in err or "--quantity" in err, err
        assert "do not scatter" in err and len(err.splitlines()) == 1, err
