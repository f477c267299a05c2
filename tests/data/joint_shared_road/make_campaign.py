"""Make the crossings of tests/data/joint_shared_road (run once; the outputs are committed).

Three crossings of the 20 m / 6 Hz bridge by the stiff truck, made by vbisi's independent
full-FE generator (``vbisi.synth.independent``, not vbisi's simulator), over a stretch of the
Šorel–Šroubek measured road profile (``tests/data/sorel_iri_profile/profile_1.txt``, MIT), at
7.6, 9.1 and 8.4 m/s, with white sensor noise and each crossing's positions shifted by a GPS
bias of +0.30, -0.25 and +0.15 m. Writes ``runs/c0.csv`` .. ``runs/c2.csv``,
``identification.toml`` (``[known]`` exact, ``[prior]`` drawn 0-15 % off the truth, ``[joint] road =
"shared"``) and ``profiler.csv`` (the same measured profile in the runs' coordinates: x from the
bridge entrance, elevation as measured). Then run::

    vbisi batch runs/c0.csv runs/c1.csv runs/c2.csv --config identification.toml --joint --out batch
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vbisi.experiments import robustness as R
from vbisi.io.files import write_csv
from vbisi.io.profiles import read_profile_csv
from vbisi.io.templates import identification_template
from vbisi.model.params import pack
from vbisi.model.road import RoadProfile
from vbisi.synth.independent import simulate_crossing
from vbisi.synth.independent_raw import exact_run

HERE = Path(__file__).resolve().parent
ENTRANCE_STATION_M = 618.0  #: the station of the measured profile at the bridge entrance (x = 0)
LEAD_M = 46.0
BIASES = (0.30, -0.25, 0.15)
SPEEDS = (7.6, 9.1, 8.4)


def main() -> None:
    measured = read_profile_csv(HERE.parent / "sorel_iri_profile" / "profile_1.txt")
    x = measured.x - ENTRANCE_STATION_M
    keep = (x > -120.0) & (x < 140.0)
    xs, es = x[keep], measured.elevation[keep]
    trend = np.polyval(np.polyfit(xs, es, 1), xs)  # the grade is no road roughness
    road = RoadProfile(xs, es - trend, interpolation="cubic", name="sorel-profile-1")
    write_csv(HERE / "profiler.csv", {"x": x, "elevation": measured.elevation})
    veh, beam = R.VEHICLES["stiff"], R.BRIDGES["L20-6.0Hz"]
    (HERE / "runs").mkdir(exist_ok=True)
    for k, (b, v) in enumerate(zip(BIASES, SPEEDS, strict=True)):
        res = simulate_crossing(veh, beam, road, v, x_start=-LEAD_M - 14.0, x_after=LEAD_M + 2.0)
        cols = exact_run(res, beam.length, lead=LEAD_M, noise_rms=0.5 * np.array(R.NOISE),
                         rng=np.random.default_rng(60 + k))  # fmt: skip
        cols["x1"] = cols["x1"] + b
        cols["x2"] = cols["x2"] + b
        write_csv(HERE / "runs" / f"c{k}.csv", cols)
    prior = pack(veh, beam) * np.random.default_rng(7).uniform(0.85, 1.15, 19)  # a prior off the truth
    text = identification_template(veh, beam, prior=prior)
    (HERE / "identification.toml").write_text(text + '\n[joint]\nroad = "shared"\n')


if __name__ == "__main__":
    main()
