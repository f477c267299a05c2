"""The report's vehicle modes: named by their shape, and compared with the true mode of the same
shape, not the same order (through ``vbisi simulate``, ``identify`` and ``report``).

The result and the truth are edited to bodies whose heave and pitch are clearly apart (98 % of a
body mode's energy in one of them): the identified pitch inertia ``0.5 ms d1 d2`` puts its
bounce below its pitch, the truth's ``2 ms d1 d2`` its pitch below its bounce. Each identified
body mode must then be compared with the true mode of its own motion; the frequencies are the
edited models' own (their matrices' eigenvalues).
"""

from __future__ import annotations

import json
import re

import pytest

from vbisi.cli.commands import main
from vbisi.model.params import HalfCar
from vbisi.model.vehicle import half_car, vehicle_mode_labels


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    base = tmp_path_factory.mktemp("modes")
    sim, out = base / "sim", base / "id"
    assert main(["simulate", "--preset", "paper", "--out", str(sim), "--quiet"]) == 0
    assert main(["identify", str(sim / "run.csv"), "--config", str(sim / "identification.toml"),
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    return sim, out


def _vehicle_rows(html: str) -> list[list[str]]:
    section = html[html.index("<h3>Vehicle (from the identified half-car)</h3>") :]
    body = section[section.index("<tbody>") : section.index("</tbody>")]
    rows = re.findall(r"<tr>(.*?)</tr>", body)
    return [re.findall(r"<td[^>]*>(.*?)</td>", r) for r in rows]


def _edit(doc_path, vehicle: dict, inertia_factor: float, key: str) -> dict:
    doc = json.loads(doc_path.read_text())
    car = doc[key]["vehicle"] if key == "scenario" else doc[key]
    car = {**car, **{k: vehicle[k] for k in ("ms", "d1", "d2")}}
    car["inertia"] = inertia_factor * car["ms"] * car["d1"] * car["d2"]
    if key == "scenario":
        doc["scenario"]["vehicle"] = car
    else:
        doc["parameters"] = car
    fields = ("ms", "d1", "d2", "mu1", "mu2", "cs1", "cs2", "ks1", "ks2", "ku1", "ku2", "inertia")
    doc["vehicle_frequencies_hz"] = (
        half_car(HalfCar(**{k: car[k] for k in fields})).natural_frequencies().tolist()
    )
    doc_path.write_text(json.dumps(doc))
    return doc


def test_the_report_pairs_each_identified_mode_with_the_true_mode_of_its_shape(identified, tmp_path):
    sim, out = identified
    vehicle = json.loads((sim / "truth.json").read_text())["scenario"]["vehicle"]
    result = tmp_path / "id"
    result.mkdir()
    for name in ("result.json", "road.csv", "bridge.csv"):
        (result / name).write_bytes((out / name).read_bytes())
    truth_path = tmp_path / "truth.json"
    truth_path.write_bytes((sim / "truth.json").read_bytes())
    doc = _edit(result / "result.json", vehicle, 0.5, "parameters")
    doc["run"] = str(sim / "run.csv")
    (result / "result.json").write_text(json.dumps(doc))
    truth = _edit(truth_path, vehicle, 2.0, "scenario")
    names = vehicle_mode_labels(doc["parameters"])
    true_names = vehicle_mode_labels(truth["scenario"]["vehicle"])
    assert names[:2] == ["body bounce", "body pitch"]  # the edits did what they say
    assert true_names[:2] == ["body pitch", "body bounce"]

    page = tmp_path / "r.html"
    assert main(["report", str(result), "--truth", str(truth_path), "--out", str(page), "--quiet"]) == 0
    rows = _vehicle_rows(page.read_text())
    assert len(rows) == 4
    paired = []
    for k, row in enumerate(rows):
        mode, ident, true_mode, true_f, ratio = row[:5]
        assert mode == f"{k + 1} ({names[k]})"
        assert float(ident) == pytest.approx(doc["vehicle_frequencies_hz"][k], rel=1e-3)
        j = int(true_mode.split(" ")[0]) - 1
        paired.append(j)
        assert true_mode == f"{j + 1} ({true_names[j]})"
        assert float(true_f) == pytest.approx(truth["vehicle_frequencies_hz"][j], rel=1e-3)
        assert float(ratio) == pytest.approx(
            doc["vehicle_frequencies_hz"][k] / truth["vehicle_frequencies_hz"][j], abs=1e-4
        )
        if k < 2:  # a body mode: compared with the true mode of the same motion, not the same order
            assert true_names[j] == names[k]
    assert paired[:2] == [1, 0] and sorted(paired) == [0, 1, 2, 3]
    assert len({r[0].split(" (")[1] for r in rows}) == 4  # four modes, four names
