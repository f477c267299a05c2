"""What is left of an engine line in a crossing is fitted out of the residual (``lines_hz``).

``vbisi preprocess`` measures the engine lines where the vehicle stands and subtracts them,
extrapolated, from the whole record; their frequency error grows into a phase error by the
crossing, so some of each line is left in every channel. A sinusoid of frequency ``f`` in the
accelerations goes through the vehicle's inverse (linear, time-invariant) as a sinusoid of the
same frequency in each axle's time: whatever its amplitude and phase in each channel, its
residue in ``R1 - R2`` lies in the span of ``cos, sin(2 pi f t_i(x))`` of both axles, which the
residual filter fits out after its band-pass. The data are the independent full-FE generator's
(:mod:`vbisi.synth.independent`), not vbisi's simulator.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from _tyre_cases import (
    BEAM,
    DAMPED,
    assert_compiled_equals_plain,
    assert_noise_equals_plain,
    exact_measurement,
    identification,
)
from vbisi.errors import InputError
from vbisi.inverse.objective import Objective
from vbisi.io.config import parse_identification
from vbisi.model.params import Known, pack

LINES_HZ = (13.0, 9.3)
"""Two lines: the generator's engine line and one near this truck's axle hop (9-12 Hz)."""


@pytest.fixture(scope="module")
def crossing():
    """The tyre-damped truck over the 20 m bridge (exact data), its truth, and a residue of both
    lines in every channel (amplitudes 0.005-0.03 m/s^2, phases of their own)."""
    meas = exact_measurement()
    acc = meas.acc
    rng = np.random.default_rng(7)
    t = meas.t + 2031.4  # the record's own clock: a line's phase there is arbitrary
    residue = np.zeros_like(acc)
    for f in LINES_HZ:
        amp = rng.uniform(0.005, 0.03, 4)
        phase = rng.uniform(0, 2 * np.pi, 4)
        residue += amp * np.cos(2 * np.pi * f * t[:, None] + phase)
    return meas, residue, Known.from_truth(DAMPED, BEAM), pack(DAMPED, BEAM)


def test_a_line_left_in_every_channel_is_fitted_out(crossing):
    """At the truth the residue moves the residual by ``d``; with its frequencies given, the
    input profiles' part of it goes exactly, and what is left is the bridge's response to the
    residue's contact forces (a moving load, not a sinusoid in time): 1-9 % here, most of it
    from the body channels (their residue times the sprung mass is the largest force)."""
    meas, residue, known, truth = crossing
    with_residue = dataclasses.replace(meas, acc=meas.acc + residue)

    def moved(lines, k=known):
        a = Objective(meas, k, lines_hz=lines)
        b = Objective(with_residue, k, lines_hz=lines)
        d = b.residual(truth) - a.residual(truth)
        bridge = b.fast.bridge_part(truth) - a.fast.bridge_part(truth)
        return d, bridge, np.linalg.norm(a.residual(truth))

    d_plain, _, floor = moved(())
    d_lines, bridge, floor_lines = moved(LINES_HZ)
    size = np.linalg.norm(d_plain)
    assert size > 10 * floor  # the residue is what the residual holds
    assert np.linalg.norm(d_lines) < 0.15 * size  # measured 0.092
    # residual = F(U1 - U2) - bridge part: the input profiles' share of the residue is gone
    # (to the lags' free responses, which the residual also fits out of the bridge part)
    assert np.linalg.norm(d_lines + bridge) < 1e-2 * size  # measured 1.6e-3
    springs = dataclasses.replace(known, cu1=0.0, cu2=0.0)  # no lag: exactly
    d0, bridge0, _ = moved(LINES_HZ, springs)
    assert np.linalg.norm(d0 + bridge0) < 1e-8 * np.linalg.norm(moved((), springs)[0])
    # the exact data lose next to nothing to the 8 columns (the road has no line in it)
    assert floor_lines <= floor * (1 + 1e-9)
    # one line named: only its own residue goes
    d_one, bridge_one, _ = moved(LINES_HZ[:1])
    assert 0.2 * size < np.linalg.norm(d_one + bridge_one) < 0.95 * size


def test_line_columns_are_fitted_out_after_the_band_pass(crossing):
    """Fitted out before the band-pass, a sinusoid's least-squares fit to the unfiltered
    residual takes its amplitude from the drift below the high-pass: the filter's output is
    then orthogonal to the filtered columns only when they are fitted out last."""
    meas, residue, known, truth = crossing
    obj = Objective(dataclasses.replace(meas, acc=meas.acc + residue), known, lines_hz=LINES_HZ)
    q = obj.filter.line_basis
    # at constant speed the rear axle's sinusoids are the front's shifted: 2 columns a line
    assert q.shape == (obj.grid.size, 2 * len(LINES_HZ))
    np.testing.assert_allclose(q.T @ q, np.eye(q.shape[1]), atol=1e-10)
    r = obj.residual(truth)
    assert np.abs(q.T @ r).max() < 1e-10 * np.linalg.norm(r)


@pytest.mark.parametrize("cu_identified", [False, True])
def test_compiled_and_plain_paths_agree_with_lines(crossing, cu_identified):
    """The compiled residual, batch, Jacobian and noise propagation equal the plain path's with
    lines (tyre damping known or identified: the lags' free responses and the lines both fitted
    out, as the projection on their union's complement)."""
    from vbisi.inverse.identifiability import log_jacobian

    meas, residue, _, _ = crossing
    meas = dataclasses.replace(meas, acc=meas.acc + residue)
    known = Known.from_truth(DAMPED, BEAM, cu_identified=cu_identified)
    truth = pack(DAMPED, BEAM, tyre_damping=cu_identified)
    plain = Objective(meas, known, backend="numpy", lines_hz=LINES_HZ)
    fast = Objective(meas, known, lines_hz=LINES_HZ)
    rng = np.random.default_rng(3)
    thetas = np.stack([truth, truth * rng.uniform(0.9, 1.1, truth.size)])
    assert_compiled_equals_plain(plain, fast, thetas)
    jac_fast = fast.fast.jacobian(thetas[1])
    jac_plain = log_jacobian(plain, thetas[1])
    np.testing.assert_allclose(jac_fast, jac_plain, atol=1e-4 * np.abs(jac_plain).max())  # forward vs central
    assert_noise_equals_plain(plain, fast, thetas[1], rng.normal(size=(2, *meas.acc.shape)) * 0.05)


@pytest.mark.parametrize("bad", [(-13.0,), (0.0,), (float("nan"),), (600.0,), ("13 Hz",)])
def test_a_line_that_cannot_be_in_the_record_is_refused(crossing, bad):
    meas, _, known, _ = crossing
    with pytest.raises(InputError) as err:
        Objective(meas, known, lines_hz=bad)
    assert err.value.field == "method.engine_lines"


@pytest.mark.parametrize(
    ("line", "want"),
    [("", "auto"), ('engine_lines = "auto"', "auto"), ("engine_lines = false", False),
     ("engine_lines = []", False), ("engine_lines = [13.0, 11.8]", [13.0, 11.8]),
     ("engine_lines = 13", [13.0])],
)  # fmt: skip
def test_method_engine_lines_reads(line, want):
    cfg = parse_identification({**identification(), "method": tomllib.loads(line)})
    assert cfg.method["engine_lines"] == want
    assert cfg.to_dict()["method"]["engine_lines"] == want  # written beside the results


@pytest.mark.parametrize("value", ['"yes"', "true", "[13, -1]", "[0]", '["13"]'])
def test_method_engine_lines_bad_value_names_the_key(value):
    with pytest.raises(InputError) as err:
        parse_identification({**identification(), "method": tomllib.loads(f"engine_lines = {value}")})
    assert err.value.field == "method.engine_lines"
