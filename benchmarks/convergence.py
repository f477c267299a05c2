"""Global convergence from ±25 % priors: ``python benchmarks/convergence.py [--seeds N] [--optimizer O]``.

Four vehicle classes × three bridges, exact data simulated by vbisi (constant speed, ISO 8608
class A road), the identification file's defaults (residual band 2 Hz .. 3 cycles/m, MAP with
prior_sigma 0.12, noise "auto"). Per seed the prior is truth × U(0.75, 1.25) in every parameter
and the start is drawn around it as ``vbisi identify`` does. Prints per cell the success rate
(f1 within 0.5 % and the median |identified/true − 1| over the 19 parameters within 1 %) and
the wall time per identification (one core). ``--generator independent`` takes the data from
:mod:`vbisi.synth.independent` (fine mesh, monolithic HHT-alpha, sine road) instead; f1 is then the
fine mesh's and EI's truth the uniform input value.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vbisi.inverse.identify import identify
from vbisi.inverse.objective import Measurement, Objective
from vbisi.model.params import PAPER_BEAM, PAPER_VEHICLE, Beam, HalfCar, Known, pack
from vbisi.model.road import iso8608_profile
from vbisi.model.simulation import constant_speed_path, simulate
from vbisi.model.vehicle import half_car

VEHICLES = {
    "paper-soft": PAPER_VEHICLE,
    "stiff-truck": HalfCar(
        ms=13060.0, d1=2.18, d2=2.67, mu1=320.0, mu2=320.0, cs1=3.0e4, cs2=3.0e4,
        ks1=4.0e5, ks2=4.0e5, ku1=1.75e6, ku2=1.75e6,
    ),
    "light-van": HalfCar(
        ms=2500.0, d1=1.4, d2=1.9, mu1=110.0, mu2=130.0, cs1=3.5e3, cs2=4.0e3,
        ks1=5.0e4, ks2=6.5e4, ku1=2.8e5, ku2=3.2e5,
    ),
    "heavy-truck": HalfCar(
        ms=26000.0, d1=3.2, d2=1.8, mu1=900.0, mu2=1300.0, cs1=4.0e4, cs2=6.0e4,
        ks1=9.0e5, ks2=1.4e6, ku1=3.5e6, ku2=5.0e6,
    ),
}  # fmt: skip

BRIDGES = {
    "30m-3Hz": PAPER_BEAM,
    "20m-6Hz": Beam(length=20.0, n_elements=7, EI=2.8e10, rhoA=1.2e4, alpha=0.75, beta=0.0010),
    "15m-18.6Hz": Beam(length=15.0, n_elements=7, EI=1.065e11, rhoA=1.5e4, alpha=2.3, beta=1.7e-4),
}


def crossing(vehicle: HalfCar, beam: Beam, speed: float = 8.1, dt: float = 1e-3, seed: int = 1):
    """Exact accelerations and axle positions of one crossing: (Objective inputs, truth)."""
    from vbisi.model.road import RoadProfile  # noqa: F401  (documented type of iso8608_profile)

    D = vehicle.wheelbase
    path = constant_speed_path(speed, dt, -3.0, beam.length + 3.0, D)
    road = iso8608_profile("A", path.x[0] - D - 1.0, float(path.x[-1]) + 1.0, rng=np.random.default_rng(seed))
    res = simulate(half_car(vehicle), beam, road, path, tol=1e-10)
    return Measurement(res.t, res.x_axles, res.zdd), pack(vehicle, beam)


def independent_crossing(vehicle: HalfCar, beam: Beam, speed: float = 8.1, dt: float = 1e-3):
    """The same crossing from :mod:`vbisi.synth.independent` (monolithic fine-mesh HHT, sine road)."""
    from vbisi.synth import independent as ind

    road = ind.SineRoad((0.003, 0.0015, 0.0008), (7.3, 2.9, 1.1), (0.3, 1.2, 2.0))
    x0 = -3.0
    path = ind.SpeedProfile(x0=x0, v0=speed, x_end=beam.length + vehicle.wheelbase + 10)
    n = int((beam.length + 3.0 + vehicle.wheelbase - x0) / (speed * dt)) + 1
    res = ind.simulate_coupled(ind.half_car_model(vehicle), beam, road, path, n, dt)
    return Measurement(res.t, res.x_axles, res.zdd), pack(vehicle, beam), float(res.bridge_frequencies_hz[0])


def objective_for(measurement: Measurement, vehicle: HalfCar, beam: Beam) -> Objective:
    """The identification file's default objective (direct input, 2 Hz .. 3 cycles/m)."""
    return Objective(measurement, Known.from_truth(vehicle, beam), highpass_hz=2.0, lowpass_per_m=3.0)


def score(theta: np.ndarray, truth: np.ndarray, f1: float, f1_true: float) -> tuple[float, float, bool]:
    med = float(np.median(np.abs(theta / truth - 1)))
    ef = abs(f1 / f1_true - 1)
    return ef, med, bool(ef <= 0.005 and med <= 0.01)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--optimizer", default=None)
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--bridges", default=",".join(BRIDGES))
    parser.add_argument("--spread", type=float, default=0.25)
    parser.add_argument("--verbose", action="store_true")
    parser.add_argument(
        "--generator",
        choices=("vbisi", "independent"),
        default="vbisi",
        help="who simulates the exact data (independent: vbisi.synth.independent, fine mesh)",
    )
    args = parser.parse_args()
    kw = {} if args.optimizer is None else {"optimizer": args.optimizer}
    print(
        f"{'vehicle':<12} {'bridge':<11} {'success':>8} {'f1 err max':>10} {'median max':>10} "
        f"{'s/crossing':>10}"
    )
    for vname in args.vehicles.split(","):
        for bname in args.bridges.split(","):
            vehicle, beam = VEHICLES[vname], BRIDGES[bname]
            if args.generator == "independent":
                meas, truth, f1_true = independent_crossing(vehicle, beam)
            else:
                from vbisi.model.bridge import natural_frequencies

                meas, truth = crossing(vehicle, beam)
                f1_true = natural_frequencies(beam, 1)[0]
            obj = objective_for(meas, vehicle, beam)
            ok, efs, meds, walls = 0, [], [], []
            for seed in range(args.seeds):
                rng = np.random.default_rng(1000 + seed)
                prior = truth * rng.uniform(1 - args.spread, 1 + args.spread, truth.size)
                prior[0] = min(prior[0], 0.95 * vehicle.wheelbase)
                t0 = time.perf_counter()
                r = identify(obj, prior, rng=seed, prior_sigma=0.12, **kw)
                walls.append(time.perf_counter() - t0)
                ef, med, good = score(r.x, truth, r.frequencies_hz[0], f1_true)
                ok += good
                efs.append(ef)
                meds.append(med)
                if args.verbose:
                    print(
                        f"   seed {seed}: f1 err {ef:.2e} median {med:.2e} nfev {r.nfev} "
                        f"{walls[-1]:.2f} s {r.message[:60]}"
                    )
            print(f"{vname:<12} {bname:<11} {ok:>4}/{args.seeds:<3} {max(efs):>10.2e} {max(meds):>10.2e} "
                  f"{np.median(walls):>10.2f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
