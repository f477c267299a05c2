"""Tests of the HTML report (vbisi.present.report) and the ``vbisi report`` command (vbisi.cli.report).

One real identification (the paper preset, noise-free, simulated and identified through the
same workflow functions as the CLI) is shared by the module; its report is checked for
structure, self-containment, the numbers it derives, and (where a browser is installed) that
a real browser renders it.
"""

from __future__ import annotations

import argparse
import base64
import json
import shutil
import subprocess
import tomllib
from html.parser import HTMLParser
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from vbisi.app.workflows import (
    identify_runs,
    read_measurement,
    simulate_scenario,
    write_crossing,
    write_identification,
)
from vbisi.errors import InputError
from vbisi.io.config import parse_identification, parse_scenario
from vbisi.io.files import read_csv_columns
from vbisi.io.templates import identification_template
from vbisi.model.road import iri
from vbisi.present.inputs import load_inputs
from vbisi.present.report import SECTIONS, build_report, write_report
from vbisi.present.report_road import true_front_road

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FULL_IMAGES = 5  # vehicle, bridge, roads, PSD, parameter ratios


class _Page(HTMLParser):
    """Collects what the tests look at: headings, images, links and every tag."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.h2: list[str] = []
        self.images: list[str] = []
        self.urls: list[tuple[str, str, str]] = []
        self.ids: list[str] = []
        self.td_classes: list[str] = []
        self._in_h2 = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if tag == "h2":
            self._in_h2 = True
            self.h2.append("")
        if tag == "img":
            self.images.append(a.get("src", ""))
        if tag == "td" and a.get("class"):
            self.td_classes.append(a["class"])
        if "id" in a:
            self.ids.append(a["id"])
        for key in ("src", "href", "action", "data", "poster"):
            if key in a:
                self.urls.append((tag, key, a[key] or ""))

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False

    def handle_data(self, data):
        if self._in_h2:
            self.h2[-1] += data


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    page.close()
    return page


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """A simulated paper-preset crossing and its identification, as the CLI would write them."""
    base = tmp_path_factory.mktemp("report")
    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    scenario = parse_scenario(tomllib.loads(text), "preset:paper")
    sim = base / "sim"
    sim.mkdir()
    write_crossing(sim, simulate_scenario(scenario))
    id_doc = tomllib.loads(identification_template(scenario.vehicle, scenario.beam))
    # 200 evaluations: about ten Gauss-Newton steps, every ratio within 1e-3 on noise-free data.
    id_doc["method"]["max_evaluations"] = 200
    config = parse_identification(id_doc, "test-identification")
    run_csv = sim / "run.csv"
    result = identify_runs(read_measurement(run_csv), config)
    out = base / "id"
    out.mkdir()
    write_identification(out, result, config, str(run_csv))
    return {"base": base, "run": run_csv, "truth": sim / "truth.json", "out": out}


@pytest.fixture(scope="module")
def full_report(identified):
    return build_report(identified["out"])


def _copy_result(src: Path, dst: Path, **changes) -> Path:
    dst.mkdir()
    for name in ("road.csv", "bridge.csv"):
        shutil.copy(src / name, dst / name)
    doc = json.loads((src / "result.json").read_text())
    doc.update(changes)
    (dst / "result.json").write_text(json.dumps(doc))
    return dst


# --------------------------------------------------------------------------------------------
# the round trip
# --------------------------------------------------------------------------------------------
def test_report_is_one_self_contained_page(full_report):
    page = _parse(full_report)
    assert full_report.startswith("<!DOCTYPE html>")
    assert page.h2 == [heading for _, heading in SECTIONS]
    assert len(page.images) == FULL_IMAGES
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG_MAGIC)
    # nothing to fetch: every link is an in-page anchor, every source a data: URI
    for tag, key, url in page.urls:
        if key == "href":
            assert url.startswith("#"), (tag, url)
            assert url[1:] in page.ids
        else:
            assert url.startswith("data:"), (tag, url)
    assert "http://" not in full_report and "https://" not in full_report
    assert not {"script", "link", "iframe", "object", "embed"} & set(page.tags)
    assert len(page.ids) == len(set(page.ids))
    assert "<style>" in full_report


def test_report_ratios_against_truth(identified, full_report):
    page = _parse(full_report)
    # The 19 unknowns (the derived ms and d2 have no interval): shaded by whether their 95 %
    # interval contains the truth, not by a fixed tolerance.
    ratio_cells = [c for c in page.td_classes if c.startswith("num ") and c != "num"]
    doc = json.loads((identified["out"] / "result.json").read_text())
    truth = json.loads(identified["truth"].read_text())["scenario"]
    true = {
        **truth["vehicle"],
        **{k: v for k, v in truth["bridge"].items() if k in ("rhoA", "alpha", "beta")},
    }
    ei = truth["bridge"]["EI"]
    true |= {f"EI_{j + 1}": (ei[j] if isinstance(ei, list) else ei) for j in range(7)}
    expected = []
    for name in doc["parameters"]:
        ci = doc["uncertainty"]["parameters"].get(name, {}).get("ci95")
        if ci:
            expected.append("num ok" if ci[0] <= true[name] <= ci[1] else "num off")
    assert ratio_cells == expected and len(expected) == 19
    assert "simulated run (truth available)" in full_report
    assert "95 % interval contains the truth" in full_report


def test_report_iri_matches_road_iri(identified, full_report):
    road = read_csv_columns(identified["out"] / "road.csv", ("x", "R1", "R2"))
    x = road["x"]
    seg = iri(x, road["R1"], 10.0, start=0.0)
    assert seg.iri.size == 3  # 0-10, 10-20, 20-30 m of a 36 m stretch
    for value in seg.iri:
        assert f">{value:.2f}<" in full_report
    whole = iri(x, road["R2"])
    assert f">{whole.iri[0]:.2f}<" in full_report
    assert "0.0 – 10.0" in full_report


def test_true_road_aligned_like_the_estimate(identified):
    """The truth drawn against the estimate has the estimate's trend removed (noise-free: equal)."""
    inp = load_inputs(identified["out"], None, None, None)
    xs, rt = true_front_road(inp)
    road = inp.road
    assert xs.size == road["x"].size
    assert np.max(np.abs(rt - road["R1"])) < 1e-6 * max(1.0, np.ptp(rt) / 1e-3)
    assert np.ptp(rt) > 1e-3  # a real road, not a trivially zero comparison


def test_true_road_as_the_validation_has_it(identified):
    """The report's truth and vbisi.experiments.validate's lose the estimate's trend through one
    function (vbisi.model.road.remove_trend): at constant speed, on the estimate's grid, equal."""
    from vbisi.app.workflows import make_objective
    from vbisi.experiments.validate import true_road_on_grid

    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    scenario = parse_scenario(tomllib.loads(text), "preset:paper")
    id_doc = tomllib.loads(identification_template(scenario.vehicle, scenario.beam))
    objective = make_objective(read_measurement(identified["run"]), parse_identification(id_doc, "t"))
    inp = load_inputs(identified["out"])
    xs, rt = true_front_road(inp)
    validated = true_road_on_grid(objective, inp.run["x1"], inp.run["r1"])
    assert xs.size == objective.grid.size
    np.testing.assert_allclose(xs, objective.grid, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rt, validated, rtol=0, atol=1e-9 * np.ptp(rt))


def test_write_report_without_run_or_truth(identified, tmp_path):
    out = _copy_result(identified["out"], tmp_path / "moved", run="no/such/run.csv")
    html_file = tmp_path / "r.html"
    assert write_report(out, html_file) == html_file
    text = html_file.read_text(encoding="utf-8")
    assert text.rstrip().endswith("</html>")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["moved", "r.html"]  # no temp files
    page = _parse(text)
    assert page.h2 == [heading for _, heading in SECTIONS]
    assert len(page.images) == 3  # bridge, roads, PSD
    assert "no/such/run.csv" in text
    assert "no truth available" in text
    assert "num ok" not in text  # no truth, no ratios
    # a failed report leaves the old file whole; a missing folder is bad input
    with pytest.raises(InputError):
        write_report(tmp_path / "nowhere", html_file)
    assert html_file.read_text(encoding="utf-8") == text
    with pytest.raises(InputError, match="does not exist"):
        write_report(out, tmp_path / "no" / "r.html")
    with pytest.raises(InputError, match="is a folder"):
        write_report(out, tmp_path)


def test_report_explicit_truth_uncertainty_and_profiler(identified, tmp_path):
    doc = json.loads((identified["out"] / "result.json").read_text())
    unc = {
        "method": "laplace",
        "parameters": {
            n: {"value": v, "rel_std": 0.01, "ci95": [0.98 * v, 1.02 * v]}
            for n, v in doc["parameters"].items()
        },
    }
    out = _copy_result(identified["out"], tmp_path / "unc", uncertainty=unc, run=None)
    profile = tmp_path / "profile.csv"
    xp = np.arange(-5.0, 40.0, 0.05)
    profile.write_text("x,elevation\n" + "".join(f"{a},{1e-3 * np.sin(a)}\n" for a in xp))
    text = build_report(out, run_csv=identified["run"], truth_json=identified["truth"], profiler=profile)
    page = _parse(text)
    assert len(page.images) == FULL_IMAGES
    assert "<th>Rel. std</th>" in text and "95 % interval" in text
    assert "profiler" in text and str(profile) in text


@pytest.mark.parametrize(
    ("breakage", "match"),
    [
        ("no_result", r"result\.json: file not found"),
        ("bad_json", r"result\.json: cannot read JSON"),
        ("no_parameters", r"result\.json: parameters: missing key"),
        ("text_parameter", r"result\.json: parameters\.d1: expected a number"),
        ("bad_uncertainty", r"result\.json: uncertainty\.parameters\.d1\.ci95"),
        ("no_road", r"road\.csv: file not found"),
        ("road_column", r"road\.csv: R2: missing column"),
        ("no_bridge", r"bridge\.csv: file not found"),
    ],
)
def test_report_bad_inputs_name_the_file(identified, tmp_path, breakage, match):
    out = _copy_result(identified["out"], tmp_path / "r")
    result = out / "result.json"
    doc = json.loads(result.read_text())
    if breakage == "no_result":
        result.unlink()
    elif breakage == "bad_json":
        result.write_text("{not json")
    elif breakage == "no_parameters":
        del doc["parameters"]
        result.write_text(json.dumps(doc))
    elif breakage == "text_parameter":
        doc["parameters"]["d1"] = "2.18 m"
        result.write_text(json.dumps(doc))
    elif breakage == "bad_uncertainty":
        doc["uncertainty"] = {"parameters": {"d1": {"rel_std": 0.1, "ci95": [1.0]}}}
        result.write_text(json.dumps(doc))
    elif breakage == "no_road":
        (out / "road.csv").unlink()
    elif breakage == "road_column":
        (out / "road.csv").write_text("x,R1\n0,0\n1,0\n")
    elif breakage == "no_bridge":
        (out / "bridge.csv").unlink()
    with pytest.raises(InputError, match=match):
        build_report(out)


def test_report_bad_optional_inputs(identified, tmp_path):
    with pytest.raises(InputError, match=r"missing\.csv: file not found"):
        build_report(identified["out"], run_csv=tmp_path / "missing.csv")
    bad_truth = tmp_path / "truth.json"
    bad_truth.write_text(json.dumps({"scenario": {"vehicle": {}}}))
    with pytest.raises(InputError, match=r"truth\.json: scenario\.bridge"):
        build_report(identified["out"], truth_json=bad_truth)
    bad_profile = tmp_path / "prof.csv"
    bad_profile.write_text("x,elevation\n0,0\n1,nan\n")
    with pytest.raises(InputError, match=r"prof\.csv"):
        build_report(identified["out"], profiler=bad_profile)
    with pytest.raises(InputError, match="not a folder"):
        build_report(tmp_path / "nowhere")


# --------------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    from vbisi.cli.report import add_commands

    parser = argparse.ArgumentParser(prog="vbisi")
    add_commands(parser.add_subparsers(dest="command"))
    return parser


def test_cli_report_parser_and_command(identified, tmp_path, capsys):
    args = _parser().parse_args(["report", "R", "--out", "a.html", "--truth", "t.json"])
    assert args.out == Path("a.html") and args.truth == Path("t.json")
    assert args.run is None and args.profiler is None and not args.quiet
    # default output RESULT_DIR/report.html; the summary line on stdout
    copy = _copy_result(identified["out"], tmp_path / "copy")
    args = _parser().parse_args(["report", str(copy), "--run", str(identified["run"])])
    assert args.func(args) == 0
    assert (copy / "report.html").is_file()
    assert "report.html" in capsys.readouterr().out
    args = _parser().parse_args(["report", str(tmp_path / "nowhere"), "--quiet"])
    with pytest.raises(InputError, match="nowhere: not a folder"):
        args.func(args)
    assert capsys.readouterr().err == ""


def _wired() -> bool:
    from vbisi.cli.commands import build_parser

    try:
        build_parser().parse_args(["report", "x"])
    except SystemExit:
        return False
    return True


def test_cli_main_report(identified, tmp_path, capsys):
    if not _wired():
        pytest.skip("`vbisi report` is not wired into vbisi.cli.commands.build_parser yet")
    from vbisi.cli.commands import main

    out = tmp_path / "m.html"
    assert main(["report", str(identified["out"]), "--out", str(out), "--quiet"]) == 0
    assert out.is_file()
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "nowhere: not a folder" in err and "Traceback" not in err


# --------------------------------------------------------------------------------------------
# a real browser
# --------------------------------------------------------------------------------------------
def _browser() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(_browser() is None, reason="no chromium on PATH")
def test_report_renders_in_headless_chromium(identified, full_report, tmp_path):
    from PIL import Image

    page = tmp_path / "report.html"
    page.write_text(full_report, encoding="utf-8")
    shot = tmp_path / "shot.png"
    cmd = [
        _browser(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--screenshot={shot}",
        "--window-size=1200,3000",
        page.as_uri(),
    ]
    subprocess.run(cmd, capture_output=True, timeout=90, check=False)
    assert shot.is_file(), "chromium wrote no screenshot"
    with Image.open(shot) as im:
        assert im.size == (1200, 3000)
        pixels = np.asarray(im.convert("L"), dtype=float)
    assert pixels.std() > 20.0  # not blank
    # the figures rendered: many mid-grey/colour pixels, not only text on white
    assert np.mean(pixels < 200) > 0.03


def test_report_states_the_fit_check_and_the_position_offset(identified, tmp_path):
    misfit = {"status": "misfit", "ratio": 6.26, "band": [1.0, 2.0], "band_ratio": 9.1,
              "intervals_widened_by": 2.5}  # fmt: skip
    offset = {"offset_m": {"value": -0.375, "std": 0.01, "ci95": [-0.3946, -0.3554]}}
    out = _copy_result(identified["out"], tmp_path / "misfit", fit_quality=misfit, nuisance=offset)
    text = build_report(out)
    assert "misfit</span> 6.26× what the noise explains, worst in 1–2 cycles/m" in text
    assert "intervals widened by 2.5" in text
    out = _copy_result(
        identified["out"], tmp_path / "misfit-p", fit_quality={**misfit, "band_p_value": 2.4e-6}
    )
    assert "worst in 1–2 cycles/m (p 2.4e-06); intervals widened" in build_report(out)
    conflict = {"group": "element", "factor": 2.0, "band": [1.0, 2.0], "band_ratio": 1.24, "refit": True}
    out = _copy_result(
        identified["out"], tmp_path / "misfit-prior", fit_quality={**misfit, "prior_conflict": [conflict]}
    )
    assert (
        "the prior disagrees with these data; refitted with the [method] prior_sigma <code>element</code> "
        "widths 2× as wide, the fit is consistent (1.24× there)"
    ) in build_report(out)
    assert "Position offset</th><td>-0.375 m &plusmn; 0.020" in text  # its 95 % half-width
    assert "GPS latency" not in text and "Speed scale" not in text  # not estimated: not listed
    nuis = {
        **offset,
        "latency_s": {"value": 0.042, "std": 0.005},
        "speed_scale": {"value": 1.01, "std": 0, "fixed": True},
    }
    text = build_report(_copy_result(identified["out"], tmp_path / "lat", fit_quality=misfit, nuisance=nuis))
    assert "GPS latency</th><td>+0.042 s &plusmn; 0.010 s" in text
    assert "Speed scale</th><td>1.01000 (fixed)" in text
    ok = build_report(_copy_result(identified["out"], tmp_path / "ok", fit_quality="consistent"))
    assert "consistent</span> the residual is what the noise explains" in ok and "Position offset" not in ok
    modes = [{"start": "screen", "map_cost_above_best": 0.56, "f1_hz": 3.006}]
    amb = build_report(
        _copy_result(identified["out"], tmp_path / "amb", fit_quality={"status": "ambiguous", "modes": modes})
    )
    assert "ambiguous</span> another optimum, as probable, at f1 3.006 Hz (MAP cost +0.56)" in amb
    both = build_report(
        _copy_result(identified["out"], tmp_path / "both", fit_quality={**misfit, "modes": modes})
    )
    assert "misfit</span> 6.26×" in both and "ambiguous</span>" in both
    none = build_report(_copy_result(identified["out"], tmp_path / "none", fit_quality=None))
    assert "not checked (no noise level)" in none


def test_true_road_aligned_like_the_estimate_when_braking(tmp_path):
    """At variable speed the estimate also loses powers of the axle's time t1(x), which are
    not polynomials in x: the truth drawn against it must lose the same span (else the two
    differ by that projection of the true road)."""
    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    doc = tomllib.loads(text)
    doc["run"]["speed"] = [12.0, 12.0, 8.0]
    doc["run"]["speed_at"] = [-20.0, 0.0, 30.0]
    scenario = parse_scenario(doc, "braking")
    sim = tmp_path / "sim"
    sim.mkdir()
    write_crossing(sim, simulate_scenario(scenario))
    id_doc = tomllib.loads(identification_template(scenario.vehicle, scenario.beam))
    id_doc["method"]["max_evaluations"] = 200
    config = parse_identification(id_doc, "test-identification")
    result = identify_runs(read_measurement(sim / "run.csv"), config)
    out = tmp_path / "id"
    out.mkdir()
    write_identification(out, result, config, str(sim / "run.csv"))
    inp = load_inputs(out, None, None, None)
    xs, rt = true_front_road(inp)
    scale = np.ptp(rt)
    assert scale > 1e-3
    assert np.max(np.abs(rt - inp.road["R1"])) < 1e-3 * scale
    # the polynomial-in-x trend alone leaves a visible difference on this run
    from vbisi.inverse.signals import detrend

    x1 = inp.run["x1"]
    order = np.argsort(x1)
    old = detrend(np.interp(xs, x1[order], inp.run["r1"][order]), 1)
    assert np.max(np.abs(old - inp.road["R1"])) > 10 * np.max(np.abs(rt - inp.road["R1"]))
