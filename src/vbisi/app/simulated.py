"""A simulated crossing's files: run.csv, truth.json and an identification.toml whose prior is
drawn around the truth (``vbisi simulate``, :func:`vbisi.api.simulate`, ``vbisi scenario
--identification``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PRIOR_SPREAD", "draw_prior", "identification_text", "write_simulation"]

#: Half-width of the prior drawn around the truth for simulated runs (uniform, relative).
PRIOR_SPREAD = 0.2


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


def identification_text(scenario, *, prior_seed: int = 0, prior_at_truth: bool = False) -> str:
    """The identification TOML for a scenario: ``[known]`` exact, the prior drawn ±20 %.

    Parameters
    ----------
    scenario : Scenario
    prior_seed : int
        Seed of the prior draw (:func:`draw_prior`).
    prior_at_truth : bool
        The prior at the truth instead (the paper's Table 4 setting; optimistic).
    """
    from vbisi.io.templates import identification_template
    from vbisi.model.params import pack

    truth = pack(scenario.vehicle, scenario.beam)
    if prior_at_truth:
        note = (
            "# The prior is the TRUTH (the paper's Table 4 setting): ratios near 1 overstate what\n"
            "# a real prior (a blueprint, an inspection certificate) gives.\n"
        )
        return note + identification_template(scenario.vehicle, scenario.beam)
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
