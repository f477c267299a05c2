"""The commented identification TOML vbisi writes for a user to edit (``vbisi scenario --identification``).

:func:`identification_template` states ``[known]`` exactly and a ``[prior]`` for a vehicle and
bridge; :mod:`vbisi.io.config` reads such a file back.
"""

from __future__ import annotations

import math

import numpy as np

from vbisi.model.params import Beam, HalfCar

__all__ = ["identification_template"]


def identification_template(
    vehicle: HalfCar, beam: Beam, *, prior_factor: float = 1.0, prior: np.ndarray | None = None
) -> str:
    """A commented identification TOML for a known vehicle and bridge.

    ``[known]`` is exact; ``[prior]`` is ``prior`` (theta, order of
    :func:`vbisi.model.params.parameter_names`) when given, else the values times ``prior_factor``.
    """
    from vbisi.inverse.prior import DEFAULT_PRIOR as w
    from vbisi.model.params import pack, parameter_names

    if prior is None:
        prior = pack(vehicle, beam) * prior_factor
    p = dict(zip(parameter_names(beam.n_elements), np.asarray(prior, dtype=float).tolist(), strict=True))
    ei = [p[f"EI_{j + 1}"] for j in range(beam.n_elements)]
    prior_text = "{ " + ", ".join(f"{k} = {v:g}" for k, v in w.to_dict().items()) + " }"
    ei_text = f"{ei[0]:.6g}" if len(set(ei)) == 1 else "[" + ", ".join(f"{v:.6g}" for v in ei) + "]"
    # Known tyre damping, written only for damped tyres (docs/interface.md): the scenario states
    # it exactly, as it states M and D; the [prior] names how to identify it instead.
    tyre = tyre_prior = ""
    if vehicle.cu1 or vehicle.cu2:
        tyre = f"cu1 = {vehicle.cu1:.6g}        # N s/m, tyre damping (known)\ncu2 = {vehicle.cu2:.6g}\n"
        tyre_prior = (
            f"# cu1 = {vehicle.cu1 * prior_factor:.6g}     # N s/m: to identify the tyre damping, give\n"
            f"# cu2 = {vehicle.cu2 * prior_factor:.6g}     # cu1, cu2 here (both > 0), not in [known]\n"
        )
    supports = ""  # written only for a bridge other than a simply supported span
    if not beam.simply_supported:
        supports = (
            f"supports = [{', '.join(f'{x:.10g}' for x in beam.support_positions)}]   # m from the entrance\n"
        )
    if beam.support_stiffness is not None:
        k = ", ".join("inf" if math.isinf(v) else f"{v:.6g}" for v in beam.support_stiffness)
        supports += f"support_stiffness = [{k}]   # N/m per support (inf: rigid)\n"
    return f"""# vbisi identification file (see `vbisi identify --help`). SI units.
[known]              # what identification takes as given (paper Sec. 4.5.2)
M = {vehicle.total_mass:.6g}          # kg, total vehicle mass ms + mu1 + mu2
D = {vehicle.wheelbase:.6g}            # m, wheelbase d1 + d2
length = {beam.length:.6g}       # m, bridge span
elements = {beam.n_elements}         # beam elements, one EI unknown each
{supports}{tyre}
[prior]              # the prior guess of every unknown
d1 = {p["d1"]:.6g}           # m
cs1 = {p["cs1"]:.6g}        # N s/m
cs2 = {p["cs2"]:.6g}
ks1 = {p["ks1"]:.6g}         # N/m
ks2 = {p["ks2"]:.6g}
mu1 = {p["mu1"]:.6g}          # kg
mu2 = {p["mu2"]:.6g}
ku1 = {p["ku1"]:.6g}        # N/m
ku2 = {p["ku2"]:.6g}
rhoA = {p["rhoA"]:.6g}       # kg/m
alpha = {p["alpha"]:.6g}      # 1/s, Rayleigh C = alpha M + beta K
beta = {p["beta"]:.6g}       # s
EI = {ei_text}         # N m^2: one value, or one per element
{tyre_prior}
[method]             # every key optional; these are the defaults (docs/identification.md)
input = "direct"             # or "kalman"
optimizer = "robust"  # or "least-squares", "nelder-mead" (paper), "multistart", "differential-evolution"
max_evaluations = 20000
start_spread = 0.2           # start drawn uniformly in prior * (1 +- spread), as in the paper
seed = 0
prior_sigma = {prior_text}
                             # log-normal prior around [prior], log-sd per group: each vehicle parameter,
                             # rhoA, alpha and beta each, the EIs' common factor and each EI about it,
                             # each tyre damping (only where [prior] identifies it)
                             # (the truck known roughly, the bridge poorly; docs/method.md "The prior");
                             # a number (e.g. 0.12 ~ +-20 %) for independent widths; "none" for plain
                             # least squares (the paper's estimator)
noise_rms = "auto"           # m/s^2 per channel (4 values), "auto" (from the spectrum) or "none"
highpass_hz = 2.0            # residual band: high-pass (Hz at the mean speed) ...
lowpass_per_m = 3.0          # ... and low-pass (cycles/m); "none" disables either
weighting = "none"           # or "prewhiten": AR-prewhitened residual (generalised least squares), or
                             # "residual": AR filter of the residual at the unweighted optimum (feasible GLS)
engine_lines = "auto"        # engine lines whose residue is fitted out of each crossing's residual: "auto"
                             # (those `vbisi preprocess` subtracted: run.json's engine_lines_hz), false, or Hz

[nuisance]           # every key optional (docs/identification.md)
offset = "auto"              # m, common along-track offset of both axles (GPS bias): "free" estimates it,
                             # "auto" estimates it for GPS positions (a preprocess run.json), else 0
# offset_sigma = 0.5         # m, its prior sd when free (default: run.json's position_sigma_m, else 0.5)
latency = 0.0                # s, GPS fixes stamped this late: a number (fixed), "free", or "auto" (free
                             # when run.json states latency_sigma_s, else 0)
# latency_sigma = 0.2        # s, its prior sd when free (default: run.json's latency_sigma_s, else 0.2)
speed_scale = 1.0            # distance-travelled scale about mid-span: a number (fixed) or "free"
# speed_scale_sigma = 0.02   # its prior sd when free (default: run.json's speed_scale_sigma, else 0.02)
"""
