"""A simulated crossing's files: run.csv, truth.json and an identification.toml whose prior is
drawn around the truth (``vbisi simulate``, :func:`vbisi.api.simulate`, ``vbisi scenario
--identification``), and the prior ``vbisi demo`` draws: the truck roughly known, the bridge
poorly (:func:`draw_demo_prior`).
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "DEMO_BRIDGE_OFFSET",
    "PRIOR_SPREAD",
    "draw_demo_prior",
    "draw_prior",
    "identification_text",
    "write_simulation",
]

#: Half-width of the prior drawn around the truth for simulated runs (uniform, relative).
PRIOR_SPREAD = 0.2

#: How far ``vbisi demo``'s prior puts each bridge parameter from the truth (relative, the least
#: and the most): a bridge is known poorly (design drawings against the as-built structure).
DEMO_BRIDGE_OFFSET = (0.2, 0.3)


def draw_prior(truth, seed: int = 0, spread: float = PRIOR_SPREAD):
    """A prior drawn uniformly in ``truth * (1 +- spread)`` (seeded).

    Parameters
    ----------
    truth : ndarray, shape (12 + Ne,)
        The true theta (:func:`vbisi.model.params.pack`).
    seed : int
        Seed of the draw.
    spread : float
        Relative half-width, in [0, 1).

    Returns
    -------
    ndarray, shape (12 + Ne,)
    """
    import numpy as np

    truth = np.asarray(truth, dtype=float)
    rng = np.random.default_rng(seed)
    return truth * rng.uniform(1.0 - spread, 1.0 + spread, truth.size)


def draw_demo_prior(truth, names, seed: int = 0):
    """``vbisi demo``'s prior: the truck within ±20 % of the truth, the bridge 20-30 % off it.

    Every vehicle parameter is drawn uniformly in ``truth * (1 +- PRIOR_SPREAD)``. Every bridge
    parameter (``rhoA``, ``alpha``, ``beta``, each ``EI_j``) is off by a fraction drawn uniformly
    in :data:`DEMO_BRIDGE_OFFSET`: the element stiffnesses all to the same side (one draw: the
    as-built bridge stiffer or softer than its drawings), the mass and the two damping
    coefficients each to its own side.

    Parameters
    ----------
    truth : ndarray, shape (12 + Ne,)
        The true theta (:func:`vbisi.model.params.pack`).
    names : sequence of str
        Its names (:func:`vbisi.model.params.parameter_names`).
    seed : int
        Seed of the draw.

    Returns
    -------
    ndarray, shape (12 + Ne,)
    """
    import numpy as np

    truth = np.asarray(truth, dtype=float)
    rng = np.random.default_rng(seed)
    factor = rng.uniform(1.0 - PRIOR_SPREAD, 1.0 + PRIOR_SPREAD, truth.size)
    lo, hi = DEMO_BRIDGE_OFFSET
    ei_side = rng.choice((-1.0, 1.0))
    for i, name in enumerate(names):
        if name.startswith("EI_"):
            factor[i] = 1.0 + ei_side * rng.uniform(lo, hi)
        elif name in ("rhoA", "alpha", "beta"):
            factor[i] = 1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(lo, hi)
    return truth * factor


def identification_text(
    scenario, *, prior_seed: int = 0, prior_at_truth: bool = False, demo_prior: bool = False
) -> str:
    """The identification TOML for a scenario: ``[known]`` exact, the prior drawn ±20 %.

    Parameters
    ----------
    scenario : Scenario
    prior_seed : int
        Seed of the prior draw (:func:`draw_prior`).
    prior_at_truth : bool
        The prior at the truth instead (the paper's Table 4 setting; optimistic).
    demo_prior : bool
        ``vbisi demo``'s prior instead (:func:`draw_demo_prior`: the truck within ±20 %, the
        bridge 20-30 % off).
    """
    from vbisi.io.templates import identification_template
    from vbisi.model.params import pack, parameter_names

    truth = pack(scenario.vehicle, scenario.beam)
    if prior_at_truth:
        note = (
            "# The prior is the TRUTH (the paper's Table 4 setting): ratios near 1 overstate what\n"
            "# a real prior (a blueprint, an inspection certificate) gives.\n"
        )
        return note + identification_template(scenario.vehicle, scenario.beam)
    if demo_prior:
        prior = draw_demo_prior(truth, parameter_names(scenario.beam.n_elements), prior_seed)
        lo, hi = DEMO_BRIDGE_OFFSET
        note = (
            f"# The prior is vbisi demo's (seed {prior_seed}): the truck's parameters drawn within "
            f"+-{100 * PRIOR_SPREAD:.0f} % of the\n# truth, the bridge's {100 * lo:.0f}-{100 * hi:.0f} % off "
            "it (the element stiffnesses all to one side); [known] is exact.\n"
        )
        return note + identification_template(scenario.vehicle, scenario.beam, prior=prior)
    prior = draw_prior(truth, prior_seed)
    note = (
        f"# The prior is drawn uniformly within +-{100 * PRIOR_SPREAD:.0f} % of the scenario's true values\n"
        f"# (seed {prior_seed}; --prior-at-truth for the paper's Table 4 setting); [known] is exact.\n"
    )
    return note + identification_template(scenario.vehicle, scenario.beam, prior=prior)


def write_simulation(out: Path, crossing, *, prior_seed: int = 0, prior_at_truth: bool = False) -> list[Path]:
    """Write run.csv, truth.json and identification.toml into ``out`` (created if needed)."""
    from vbisi.app.workflows import write_crossing
    from vbisi.io.files import atomic_write_text, prepare_out_dir

    out = prepare_out_dir(out)
    files = write_crossing(out, crossing)
    id_path = out / "identification.toml"
    text = identification_text(crossing.scenario, prior_seed=prior_seed, prior_at_truth=prior_at_truth)
    atomic_write_text(id_path, text)
    return [*files, id_path]
