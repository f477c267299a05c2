"""``vbisi demo`` as a user runs it: sensor noise and a prior off the truth by default, ``--exact``
for the paper's noise-free setting, a table with the truth, the interval and whether it covers.

Checked against what the demo did not compute: the paper's Table 3 noise variances (typed from
the paper), the truth in truth.json and the intervals in result.json, counted here.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tomllib

import numpy as np
import pytest

from vbisi.cli.commands import main

#: The paper's Table 3 measurement noise variances of the four accelerations, (m/s^2)^2.
PAPER_R = (4.5e-3, 5.2e-3, 3.34e-3, 3.34e-3)
CHANNELS = ("acc_s1", "acc_s2", "acc_u1", "acc_u2")


def _truth(out) -> dict[str, float]:
    sc = json.loads((out / "truth.json").read_text())["scenario"]
    v, b = sc["vehicle"], sc["bridge"]
    t = {k: float(v[k]) for k in ("d1", "cs1", "cs2", "ks1", "ks2", "mu1", "mu2", "ku1", "ku2")}
    t |= {k: float(b[k]) for k in ("rhoA", "alpha", "beta")}
    ei = b["EI"]
    t |= {f"EI_{j + 1}": float(ei[j] if isinstance(ei, list) else ei) for j in range(7)}
    return t


def _prior(out) -> dict[str, float]:
    p = tomllib.loads((out / "identification.toml").read_text())["prior"]
    ei = p.pop("EI")
    p |= {f"EI_{j + 1}": (ei[j] if isinstance(ei, list) else ei) for j in range(7)}
    return {k: float(v) for k, v in p.items()}


def _run_csv(out) -> dict[str, np.ndarray]:
    lines = (out / "run.csv").read_text().splitlines()
    lines = [ln for ln in lines if not ln.startswith("#")]
    head = lines[0].split(",")
    data = np.loadtxt(lines[1:], delimiter=",")
    return {h: data[:, i] for i, h in enumerate(head)}


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    import contextlib
    import io

    out = {}
    for name, extra in (("default", []), ("exact", ["--exact"])):
        folder = tmp_path_factory.mktemp(name) / "demo"
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["demo", "--out", str(folder), *extra]) == 0
        out[name] = (folder, buf.getvalue())
    return out


def test_the_default_demo_has_the_paper_noise_and_a_prior_off_the_truth(demos):
    out, _ = demos["default"]
    run = json.loads((out / "truth.json").read_text())["scenario"]["run"]
    assert np.asarray(run["noise_rms"]) ** 2 == pytest.approx(PAPER_R, rel=1e-9)
    # the noise is in run.csv: its difference from the noise-free run has the paper's level
    noisy, exact = _run_csv(out), _run_csv(demos["exact"][0])
    for ch, r in zip(CHANNELS, PAPER_R, strict=True):
        assert np.std(noisy[ch] - exact[ch]) == pytest.approx(np.sqrt(r), rel=0.05)
    truth, prior = _truth(out), _prior(out)
    ratio = {k: prior[k] / truth[k] for k in truth}
    bridge = ("rhoA", "alpha", "beta", *(f"EI_{j + 1}" for j in range(7)))
    for k, r in ratio.items():
        if k in bridge:
            assert 0.2 - 1e-9 <= abs(r - 1) <= 0.3 + 1e-9, k
        else:
            assert abs(r - 1) <= 0.2 + 1e-9, k
    ei_sides = {np.sign(ratio[f"EI_{j + 1}"] - 1) for j in range(7)}
    assert len(ei_sides) == 1  # the element stiffnesses all off to one side


def _last_digit(text: str) -> float:
    """Half a unit of the last digit printed: how far the printed number may be from the value."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals) * (1 + 1e-9)


def test_the_demo_table_says_truth_interval_covered_and_counts_them(demos):
    out, text = demos["default"]
    doc = json.loads((out / "result.json").read_text())
    truth = _truth(out)
    header = next(ln for ln in text.splitlines() if ln.split()[:1] == ["parameter"])
    for column in ("true", "prior", "identified", "95 % interval", "covered", "prior share"):
        assert column in header
    covered = determined = 0
    for name, t in truth.items():
        entry = doc["uncertainty"]["parameters"][name]
        inside = entry["ci95"][0] <= t <= entry["ci95"][1]
        covered += inside
        determined += entry["determined"]
        row = next(ln for ln in text.splitlines() if ln.split()[:1] == [name])
        lo, hi = re.search(r"(\S+) \.\. (\S+)", row).groups()
        assert lo != hi and float(lo) == pytest.approx(entry["ci95"][0], abs=_last_digit(lo))
        assert (" yes " in row) == inside and (" NO " in row) == (not inside)
        assert ("(prior's)" in row) == (not entry["determined"])
    summary = next(ln for ln in text.splitlines() if "parameters determined by the data" in ln)
    assert summary.startswith(f"{determined} of 19 parameters determined by the data")
    assert f"the 95 % intervals of {covered} of 19 cover the truth" in summary
    f1 = doc["uncertainty"]["derived"]["f1_hz"]
    f1_true = json.loads((out / "truth.json").read_text())["bridge_frequencies_hz"][0]
    word = "covers" if f1["ci95"][0] <= f1_true <= f1["ci95"][1] else "MISSES"
    assert f"its interval {word} the truth" in summary
    assert "truck within +-20 %" in text and "bridge 20-30 % off" in text


def test_the_exact_demo_is_the_papers_setting_and_determines_everything(demos):
    out, text = demos["exact"]
    run = json.loads((out / "truth.json").read_text())["scenario"]["run"]
    assert run["noise_rms"] == [0.0, 0.0, 0.0, 0.0]
    truth, prior = _truth(out), _prior(out)
    for k, t in truth.items():
        assert prior[k] == pytest.approx(t, rel=1e-5), k  # the prior at the truth (6 digits in the file)
    assert "19 of 19 parameters determined by the data" in text
    assert "the 95 % intervals of 19 of 19 cover the truth" in text


def test_exact_and_noise_together_is_refused_and_noise_alone_is_accepted(tmp_path, capsys):
    assert main(["demo", "--exact", "--noise", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--noise" in err[0] and "--exact" in err[0]
    assert not (tmp_path / "d").exists()
    from vbisi.cli.commands import build_parser

    args = build_parser().parse_args(["demo", "--noise"])
    assert args.noise and not args.exact  # the old flag: the default's noise, accepted


def test_the_demo_report_has_covered_columns_and_intervals_whose_ends_differ(demos):
    out, _ = demos["default"]
    html = (out / "report.html").read_text()
    assert "<th>Covered</th>" in html and "<th>Prior share</th>" in html
    ends = re.findall(
        r'<td class="num">([^<>…]*(?:<sup>[^<]*</sup>)?) … ([^<>…]*(?:<sup>[^<]*</sup>)?)</td>', html
    )
    assert len(ends) >= 19 + 6  # the parameters and the derived quantities
    for lo, hi in ends:
        assert lo != hi
    doc = json.loads((out / "result.json").read_text())
    n_det = sum(e["determined"] for e in doc["uncertainty"]["parameters"].values())
    assert f"{n_det} of 19 parameters determined by the data" in html


_PROBE = """<script>
window.addEventListener('load', function () {
  var main = document.querySelector('main'), box = main.getBoundingClientRect();
  var right = box.right - parseFloat(getComputedStyle(main).paddingRight), worst = -1e9, scrolls = 0;
  document.querySelectorAll('table, img').forEach(function (el) {
    worst = Math.max(worst, el.getBoundingClientRect().right - right);
  });
  document.querySelectorAll('.table-wrap').forEach(function (w) {
    if (w.scrollWidth > w.clientWidth + 1) { scrolls += 1; }
  });
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = [worst, scrolls, document.documentElement.scrollWidth].join(' ');
  document.body.appendChild(pre);
});
</script>"""


@pytest.mark.skipif(shutil.which("chromium") is None, reason="no chromium on PATH")
def test_the_demo_report_fits_a_1280_px_window_in_a_real_browser(demos, tmp_path):
    """Every table and figure inside the page's card, no table scrolling sideways, no page-wide
    horizontal scroll bar: measured by the browser's own layout (a probe script in a copy)."""
    out, _ = demos["default"]
    page = tmp_path / "probe.html"
    page.write_text((out / "report.html").read_text().replace("</body>", _PROBE + "</body>"))
    cmd = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,1600", "--dump-dom",
           page.as_uri()]  # fmt: skip
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False).stdout
    found = re.search(r'<pre id="probe">([-\d.e]+) (\d+) (\d+)</pre>', dom)
    assert found, "the browser ran no layout probe"
    overhang, scrolling, page_width = float(found[1]), int(found[2]), int(found[3])
    assert overhang <= 0.5, f"a table or figure sticks out of the card by {overhang:.0f} px"
    assert scrolling == 0
    assert page_width <= 1280
