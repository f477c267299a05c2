"""The campaign's shared road on the batch page (issue 25), through ``vbisi report BATCH_DIR``.

The fixture (tests/data/joint_shared_road, its README) is a real ``vbisi batch --joint`` with
``[joint] road = "shared"`` over three crossings from the independent generator on the Šorel–Šroubek
measured road; its ``profiler.csv`` is that road, so the page's profiler column can be held
against the authors' own IRI values and the estimate against the profiler:

- the error draws behind the intervals have the standard error at every point and nothing above
  the low-pass (their definition);
- ISO 8608's class limits are the standard's table;
- the page: the shared road's figure, PSD, class and IRI per 100 m, the profiler's IRI on the
  100 m segment that is the authors' second (2.4421 m/km), the estimate's near it, and the page
  fits a 1280 px window in a real browser;
- the joint estimate's own page (``vbisi report DIR/joint``) shows the same section;
- a missing profiler file is refused naming ``--profiler``; a profiler for a batch without a
  shared road gets a note saying why nothing is compared.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from vbisi.present.report_road import SharedRoad, iso8608_bounds, road_errors

DATA = Path(__file__).parent / "data"
CAMPAIGN = DATA / "joint_shared_road"
AUTHORS_100M = DATA / "sorel_iri_profile" / "reference_iri_profile1_sayers_100m.txt"
ENTRANCE_STATION_M = 618.0  # the fixture's README: x = station - 618 m


def _vbisi(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vbisi", *args], capture_output=True, text=True, timeout=600)


def test_error_draws_have_the_standard_error_at_every_point_and_nothing_above_the_cutoff():
    x = np.arange(0.0, 40.0, 0.05)
    std = 1e-3 * (1.0 + x / 40.0)
    road = SharedRoad(x, np.zeros_like(x), std)
    for slope in (0.0, 2.0):
        e = road_errors(road, 2.0, 4000, np.random.default_rng(1), slope=slope)
        ratio = e.var(axis=0) / std**2
        # 4000 draws: the variance of each point is known to sqrt(2 / 4000) = 2.2 % (sd)
        assert abs(ratio.mean() - 1.0) < 0.01
        assert np.all(np.abs(ratio - 1.0) < 0.12)
        spec = np.abs(np.fft.rfft(e / std, axis=1))
        freq = np.fft.rfftfreq(x.size, 0.05)
        assert spec[:, freq > 2.0].max() < 1e-9 * spec.max()
        assert spec[:, 0].max() < 1e-9 * spec.max()  # no mean: the estimate has none


def test_iso8608_class_limits_are_the_standards_table():
    # ISO 8608:1995 Table 1, Gd(n0) in 10^-6 m^3: A < 32, B 32-128, C 128-512, D 512-2048,
    # E 2048-8192, F 8192-32768, G 32768-131072, H > 131072
    edges = [0, 32, 128, 512, 2048, 8192, 32768, 131072, np.inf]
    for k, letter in enumerate("ABCDEFGH"):
        lo, hi = iso8608_bounds(letter)
        assert lo == pytest.approx(1e-6 * edges[k])
        assert hi == pytest.approx(1e-6 * edges[k + 1])


@pytest.fixture(scope="module")
def page():
    with tempfile.TemporaryDirectory() as tmp:
        batch = Path(tmp) / "batch"
        shutil.copytree(CAMPAIGN / "batch", batch)
        out = _vbisi("report", str(batch), "--profiler", str(CAMPAIGN / "profiler.csv"))
        assert out.returncode == 0, out.stderr
        path = batch / "report.html"
        text = path.read_text("utf-8")
        copy = Path(tmp) / "page.html"
        copy.write_text(text, "utf-8")
        yield text, copy


def _road_section(text: str) -> str:
    i = text.index('<section id="road">')
    return text[i : text.index("</section>", i)]


def _iri_rows(section: str) -> dict[str, list[str]]:
    rows = {}
    for tr in re.findall(r"<tr>(.*?)</tr>", section):
        cells = [re.sub(r"<[^>]+>", "", c) for c in re.findall(r"<td[^>]*>(.*?)</td>", tr)]
        if cells:
            rows[cells[0]] = cells[1:]
    return rows


def test_the_batch_page_shows_the_shared_road_against_the_profiler(page):
    text, _ = page
    road = _road_section(text)
    assert "<h2>Shared road</h2>" in road
    assert road.count("<img") == 2  # the road with its band, its PSD
    assert "95 % band (± 1.96 standard errors" in road
    assert "ISO 8608 class of the shared road: <strong>A</strong>" in road
    assert "class A spans 0–3.2e-05 m³" in road
    assert "The profiler over the same stretch: class <strong>A</strong>" in road
    rows = _iri_rows(road)
    assert "−40.0 – 60.0" in rows or "-40.0 – 60.0" in rows, rows
    est, interval, growth, profiler = rows.get("-40.0 – 60.0") or rows["−40.0 – 60.0"]
    # the authors' IRI of their segment 578-678 m, computed by their code (README of the data)
    ref = np.loadtxt(AUTHORS_100M)
    authors = float(ref[np.isclose(ref[:, 0], ENTRANCE_STATION_M - 40.0), 2][0])
    # the profiler is read onto the shared road's 5 cm grid (linear between its 0.25 m points),
    # its linear trend removed (the IRI does not see a constant slope): within 2 %
    assert float(profiler) == pytest.approx(authors, rel=0.02)
    # the road the crossings gave (no profile used): its IRI within 5 % of the measured road's
    assert float(est) == pytest.approx(authors, rel=0.05)
    lo, hi = (float(v) for v in interval.split(" … "))
    assert lo < float(est) < hi
    assert float(growth) >= 0.0
    assert any(k.endswith("(whole road)") for k in rows)


def _browser() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_browser() is None, reason="no chromium on PATH")
def test_the_batch_page_fits_a_1280_px_window(page, tmp_path):
    _, copy = page
    script = (
        '<script>window.addEventListener("load",function(){var d=document.createElement("pre");'
        'd.textContent="WIDTHS "+document.documentElement.scrollWidth+" "+'
        "document.documentElement.clientWidth;document.body.appendChild(d);});</script>"
    )
    probe = tmp_path / "probe.html"
    probe.write_text(copy.read_text("utf-8").replace("</body>", script + "</body>"), "utf-8")
    cmd = [
        _browser(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=1280,1600", "--virtual-time-budget=3000", "--dump-dom", probe.as_uri(),
    ]  # fmt: skip
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    m = re.search(r"WIDTHS (\d+) (\d+)", dom)
    assert m is not None, "the browser wrote no widths"
    assert int(m.group(1)) <= int(m.group(2))


def test_a_missing_profiler_is_refused_naming_it(tmp_path):
    batch = tmp_path / "batch"
    shutil.copytree(CAMPAIGN / "batch", batch)
    out = _vbisi("report", str(batch), "--profiler", str(tmp_path / "nope.csv"))
    assert out.returncode == 2
    assert "--profiler" in out.stderr and "nope.csv" in out.stderr


def test_the_joint_estimates_page_shows_the_same_shared_road(page, tmp_path):
    text, _ = page
    batch = tmp_path / "batch"
    shutil.copytree(CAMPAIGN / "batch", batch)
    out = _vbisi("report", str(batch / "joint"), "--profiler", str(CAMPAIGN / "profiler.csv"))
    assert out.returncode == 0, out.stderr
    joint = (batch / "joint" / "report.html").read_text("utf-8")
    assert "<h3>Shared road of the crossings</h3>" in joint
    # one implementation: the IRI table and the class line are those of the batch page
    i = joint.index("Shared road of the crossings")
    assert _iri_rows(_road_section(text)) == _iri_rows(joint[i : joint.index("</section>", i)])
    line = re.search(r"ISO 8608 class of the shared road:.*?</p>", _road_section(text)).group(0)
    assert line in joint


def test_a_profiler_for_a_batch_without_a_shared_road_says_why_nothing_is_compared(tmp_path):
    batch = tmp_path / "batch"
    shutil.copytree(CAMPAIGN / "batch", batch)
    (batch / "joint" / "shared_road.csv").unlink()
    out = _vbisi("report", str(batch), "--profiler", str(CAMPAIGN / "profiler.csv"))
    assert out.returncode == 0, out.stderr
    road = _road_section((batch / "report.html").read_text("utf-8"))
    assert "No shared road: the joint fit has no shared road (set [joint] road = &quot;shared&quot;)" in road
    assert "<img" not in road
