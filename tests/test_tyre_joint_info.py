"""The joint's tyre-damping information against the singles' and against the prior (issue 27).

Over a campaign of VBI-2D's truck (``cu = 1e4 N s/m`` per axle) the joint fit's ``cu`` interval
stays at ~13 % from 4 to 12 crossings (docs/robustness.md, "Tyre damping over a campaign").
These tests hold the two facts that explain it, at the truth, on crossings of the independent
generator (:mod:`vbisi.synth.independent`: a monolithic full-FE model, not vbisi's simulator):

- the joint's ``cu`` columns are the singles': the Gauss-Newton information of the crossings'
  own rows in ``cu1, cu2`` is the sum of each crossing's alone, each over its own propagated
  noise (the joint's weights ``w_i = s2 / s2_i``), and the shared road's rows only add to it;
- the data do not see a common scale of one axle's ``mu_i, cs_i, ks_i, ku_i, cu_i``: the direct
  input solves ``u_i + tau_i u'_i = s_i`` with ``tau_i = cu_i / ku_i`` and ``s_i`` the axle's
  row divided by ``ku_i`` (docs/method.md, "Tyre damping"), both unchanged by that scale; only
  the axle mass's share of the contact force (Eq. 25) moves with it. Along that direction
  ``g`` the posterior is the prior's, and by Cauchy-Schwarz ``var(log cu_i) >= (e'g)^2 / (g'(F
  + P) g) = 1 / (g'Fg + g'Pg)``, ``g'Pg = 4 / 0.25^2 + 1 / 0.7^2`` under the default widths
  (vehicle 0.25, tyre damping 0.7): ``sd(log cu) >= 0.123`` whatever ``cu``'s own information.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from _tyre_config import shared_road_config
from vbisi.experiments.robustness import BRIDGES, LEAD, NOISE
from vbisi.inverse.objective import Measurement
from vbisi.inverse.prior import DEFAULT_PRIOR, LogPrior
from vbisi.model.params import HalfCar, pack

pytestmark = pytest.mark.slow

CU = 1.0e4
"""Tyre damping per axle, N s/m."""
VBI2D = HalfCar(
    10000.0, 2.0, 2.0, 1000.0, 1000.0, 1e4, 1e4, 1e6, 1e6, 1e6, 1e6, inertia=20000.0, cu1=CU, cu2=CU
)
"""VBI-2D's shipped two-axle truck (``benchmarks/bench_tyre.py``'s ``vbi2d``)."""
BRIDGE = "L30-3.05Hz"
SPEEDS = (7.5, 8.6, 9.7)
"""The crossings' speeds 40 m before the bridge, m/s."""
CHANGES = ((-35.0, -15.0, 0.1), (0.0, 30.0, -0.2))
"""Each crossing speeds up by 0.1 m/s 35-15 m before the bridge and brakes by 0.2 m/s on it, the
campaigns' kind of speed profile (``benchmarks/joint_acceptance.py``)."""
AXLE = ("mu", "cs", "ks", "ku", "cu")
"""One axle's parameters that scale together without changing its direct input."""


@functools.cache
def campaign() -> list[Measurement]:
    """Three crossings of one ISO 8608 class A road (speeds :data:`SPEEDS`, :data:`CHANGES`), white
    noise ``NOISE``, exact positions."""
    from vbisi.model.road import iso8608_profile
    from vbisi.synth.independent import simulate_crossing
    from vbisi.synth.independent_raw import exact_run

    beam = BRIDGES[BRIDGE]
    road = iso8608_profile("A", -60.0, beam.length + 60.0, np.random.default_rng(2713), band=(0.01, 4.0))
    out = []
    for k, v in enumerate(SPEEDS):
        res = simulate_crossing(VBI2D, beam, road, v, changes=CHANGES, x_start=-40.0, x_after=LEAD + 15.0)
        cols = exact_run(res, beam.length, lead=LEAD, noise_rms=NOISE, rng=np.random.default_rng(2714 + k))
        x = np.column_stack([cols["x1"], cols["x2"]])
        acc = np.column_stack([cols[c] for c in ("acc_s1", "acc_s2", "acc_u1", "acc_u2")])
        out.append(Measurement(cols["t"], x, acc, source=f"crossing-{k}"))
    return out


def truth() -> np.ndarray:
    return pack(VBI2D, BRIDGES[BRIDGE], tyre_damping=True)


def config():
    """The identification file of the campaigns (cu in ``[prior]``, the shared road), the prior
    at the truth (the information does not depend on the prior's means)."""
    source = "<test_tyre_joint_info>"
    return shared_road_config(VBI2D, BRIDGES[BRIDGE], truth(), identified=True, source=source)


@functools.cache
def information() -> dict:
    """At the truth: the joint's Gauss-Newton information ``J'J / s2`` (log-parameters) of its
    crossings' rows and of its shared-road rows, each crossing's own ``J_i'J_i / s2_i``, and the
    default prior's precision."""
    from vbisi.app.workflows import make_objective
    from vbisi.inverse.identifiability import log_jacobian
    from vbisi.inverse.joint import JointObjective, noise_weighted

    cfg = config()
    objs = [make_objective(m, cfg) for m in campaign()]
    joint = JointObjective(objs, share_vehicle=True, road="shared")
    theta = truth()
    weighted, s2, runs = noise_weighted(joint, theta, NOISE, np.random.default_rng(27), 64)
    jac = log_jacobian(weighted, joint.combine(theta))
    slices = weighted.run_slices()
    own = np.concatenate([np.arange(jac.shape[0])[s] for s in slices])
    road = np.setdiff1d(np.arange(jac.shape[0]), own)
    singles = []
    for o, r in zip(objs, runs, strict=True):
        j1 = log_jacobian(o, theta)
        singles.append(j1.T @ j1 / r["s2"])
    names = joint.names
    return {
        "names": names,
        "runs": jac[own].T @ jac[own] / s2,
        "road": jac[road].T @ jac[road] / s2,
        "singles": singles,
        "prior": LogPrior.structured(names, DEFAULT_PRIOR).precision,
        "road_rows": road.size,
        "joint": weighted,
        "s2": s2,
    }


def _index(names, keys) -> list[int]:
    return [list(names).index(k) for k in keys]


def test_the_joint_cu_columns_are_the_singles_and_the_shared_road_adds():
    info = information()
    cu = _index(info["names"], ("cu1", "cu2"))
    runs = info["runs"][np.ix_(cu, cu)]
    summed = sum(s[np.ix_(cu, cu)] for s in info["singles"])
    print("cu block: joint crossings' rows", runs.tolist(), "singles summed", summed.tolist())
    print("shared road rows", info["road_rows"], "their cu block", info["road"][np.ix_(cu, cu)].tolist())
    assert info["road_rows"] > 0
    np.testing.assert_allclose(runs, summed, rtol=1e-8)
    assert np.all(np.diag(summed) > 0)
    # the shared road's rows see cu too (each crossing's road follows its own lag): more, not less
    assert np.all(np.diag(info["road"][np.ix_(cu, cu)]) > 0)
    assert np.all(np.linalg.eigvalsh(info["road"][np.ix_(cu, cu)]) > -1e-9 * np.trace(runs))


def test_the_data_do_not_see_an_axles_common_scale_and_cu_is_held_by_the_vehicle_prior():
    info = information()
    names = info["names"]
    F = info["runs"] + info["road"]
    P = info["prior"]
    cov = np.linalg.inv(F + P)
    # the prior's information along one axle's common scale, from the widths alone
    floor_info = 4 / DEFAULT_PRIOR.vehicle**2 + 1 / DEFAULT_PRIOR.tyre_damping**2
    for axle in (1, 2):
        g = np.zeros(len(names))
        g[_index(names, [f"{b}{axle}" for b in AXLE])] = 1.0
        (c,) = _index(names, [f"cu{axle}"])
        along, own = g @ F @ g, F[c, c]
        sd = float(np.sqrt(cov[c, c]))
        np.testing.assert_allclose(g @ P @ g, floor_info, rtol=1e-12)
        # the direct input is blind to the scale: its data information is a trace of cu's own
        assert along < 1e-2 * own
        # so cu's interval is the prior's scale: near 1 / sqrt(g'Pg), however well the ratios are known
        assert 1 / np.sqrt(floor_info + along) <= sd < 1.1 / np.sqrt(floor_info)
        # with the axle masses weighed (mu known to 2 %) the same data fix cu to a few percent
        P_mu = P.copy()
        (m,) = _index(names, [f"mu{axle}"])
        P_mu[m, m] = 1 / 0.02**2
        assert np.sqrt(np.linalg.inv(F + P_mu)[c, c]) < 0.5 * sd


def test_prior_part_is_the_variance_ratio_alone_and_one_where_priors_hold_a_difference():
    from vbisi.inverse._intervals import prior_part, prior_share

    f, p = 30.0, 4.0  # one parameter: the data's and the prior's information
    cov = np.array([[1 / (f + p)]])
    assert prior_part(cov, np.array([[f]]), np.ones(1)) == pytest.approx(
        prior_share(np.sqrt(cov[0, 0]), 1 / np.sqrt(p)), rel=1e-12
    )
    # data that fix x - y alone (information lam along (1, -1)); x's prior wide, y's narrow:
    # x's posterior is y's prior (variance sx^2 sy^2 / (sx^2 + sy^2)), small against x's own prior
    sx, sy, lam = 0.7, 0.25, 1e8
    F = lam * np.array([[1.0, -1.0], [-1.0, 1.0]])
    cov = np.linalg.inv(F + np.diag([1 / sx**2, 1 / sy**2]))
    var_x = sx**2 * sy**2 / (sx**2 + sy**2)
    assert cov[0, 0] == pytest.approx(var_x, rel=1e-6)
    assert prior_share(np.sqrt(cov[0, 0]), sx) == pytest.approx(sy**2 / (sx**2 + sy**2), rel=1e-6)
    assert prior_part(cov, F, np.array([1.0, 0.0])) > 1 - 1e-6
    assert prior_part(cov, F, np.array([1.0, -1.0])) < 1e-6  # the difference is the data's
    assert prior_part(cov, F, np.zeros(2)) == 0.0


def test_cu_held_by_the_axle_priors_is_not_determined_while_f1_is():
    from vbisi.inverse._intervals import laplace_uncertainty
    from vbisi.inverse.noise import NoiseModel

    info = information()
    joint, s2 = info["joint"], info["s2"]
    model = NoiseModel(np.full(4, np.nan), s2 * 1e4, 1e4, 0)  # no fit check: s2 as given
    theta = joint.combine(truth())
    unc, _ = laplace_uncertainty(joint, theta, theta, LogPrior.structured(joint.names, DEFAULT_PRIOR), model)
    for key in ("cu1", "cu2"):
        e = unc["parameters"][key]
        assert (e["std_log"] / e["prior_std_log"]) ** 2 < 0.25  # determined by its own width alone
        assert e["prior_part"] > 0.5 and not e["determined"]
    f1 = unc["f1_hz"]
    print("f1", f1["std_log"], f1["prior_part"], f1["prior_share"], f1["determined"])
    assert f1["prior_part"] < 0.25 and f1["determined"]
    for axle in ("1", "2"):  # what the data fix instead: each tyre's lag cu/ku (s)
        tau = unc["derived"][f"cu{axle}/ku{axle}"]
        assert tau["value"] == pytest.approx(CU / 1e6, rel=1e-12)
        assert tau["determined"] and tau["std_log"] < 0.25 * unc["parameters"][f"cu{axle}"]["std_log"]


def test_a_vanished_rear_lag_mode_is_not_fitted_out():
    from vbisi.inverse.signals import lag_basis, project_lag_modes

    t = np.arange(400) * 1e-3
    front = np.exp(-t / 0.01)
    # the rear tyre's lag on the same grid: decayed by e^-40 before it, nearly the front's shape
    rear = np.exp(-40.0) * np.exp(-t / 0.01003)
    r = np.sin(t * 50.0) + 0.3 * np.cos(t * 7.0)
    q = front / np.linalg.norm(front)
    # only the front's mode is fitted out (before: a unit column of the rounding-level
    # difference between the two as well, which took its own part of the residual away)
    np.testing.assert_allclose(
        project_lag_modes(r, np.column_stack([front, rear])), r - (r @ q) * q, atol=1e-12
    )
    Q = lag_basis(np.column_stack([front, rear]))
    assert Q.shape == (400, 1)
    # both there (two tau far apart): the plane of both, whatever their order
    other = np.exp(-t / 0.03)
    for modes in (np.column_stack([front, other]), np.column_stack([other, front])):
        P = lag_basis(modes)
        assert P.shape == (400, 2)
        np.testing.assert_allclose(P @ (P.T @ modes), modes, atol=1e-12)
    np.testing.assert_allclose(project_lag_modes(r, np.zeros((400, 2))), r)
