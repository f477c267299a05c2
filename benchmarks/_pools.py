"""Pools of identified crossings shared by ``monitor_lives.py`` and ``monitor_sizes.py``.

Crossings of the paper's 30 m, 7-element bridge (preset ``paper``) planned as a life
(:func:`vbisi.app.life.plan_life`), simulated (vbisi's simulator, ``fast``, or the independent
generator) and identified for real by vbisi's default MAP estimator, its prior the blueprint
with a fixed error (:func:`prior_error`: a fleet's one prior). Each benchmark keeps its own
row of each identified crossing; the pools are cached as JSON, one file per key.
"""

from __future__ import annotations

import dataclasses
import json
import time
import tomllib
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

import numpy as np

from vbisi.app.life import LifeSpec, identification_text, plan_life, simulate_life_crossing
from vbisi.io.config import parse_identification, parse_scenario


def base_scenario():
    """The paper's scenario (preset ``paper``), every life's base."""
    text = resources.files("vbisi").joinpath("presets", "paper.toml").read_text("utf-8")
    return parse_scenario(tomllib.loads(text), "preset:paper")


def prior_error(n: int) -> np.ndarray:
    """The prior's fixed error factors on ``theta`` (``n`` values): vehicle x U(0.8, 1.2),
    bridge (rhoA, alpha, beta, EI_j) x U(0.9, 1.1), drawn once (seed 2024)."""
    rng = np.random.default_rng(2024)
    f = np.ones(n)
    f[:9] = rng.uniform(0.8, 1.2, 9)  # vehicle
    f[9:] = rng.uniform(0.9, 1.1, n - 9)  # bridge: rhoA, alpha, beta, EI_j
    return f


def identified_crossings(
    base, spec: LifeSpec, generator: str = "fast", first_day: float | None = None
) -> Iterator[tuple]:
    """``(crossing, config, result)`` of each crossing of ``spec``'s life, in order.

    Parameters
    ----------
    base : Scenario
        The life's base scenario (:func:`base_scenario`).
    spec : LifeSpec
    generator : {"fast", "independent"}
        vbisi's simulator or the independent generator.
    first_day : float, optional
        Only the crossings on or after this day (all where None).

    Yields
    ------
    crossing : LifeCrossing
    config : IdentificationConfig
        The crossing's identification file, its prior times :func:`prior_error`.
    result : IdentificationResult
    """
    from vbisi.app.workflows import identify_runs
    from vbisi.inverse.objective import Measurement

    err = None
    for c in plan_life(base, spec):
        if first_day is not None and c.day < first_day:
            continue
        cr = simulate_life_crossing(c, generator)
        t = cr.result.t if generator == "fast" else cr.t
        x = cr.result.x_axles if generator == "fast" else cr.x_axles
        cfg = parse_identification(tomllib.loads(identification_text(base, c)))
        err = prior_error(cfg.prior.size) if err is None else err
        cfg = dataclasses.replace(cfg, prior=cfg.prior * err)
        yield c, cfg, identify_runs(Measurement(t, x, cr.acc), cfg)


def build_pools(
    cache: Path,
    specs: list[tuple[str, dict]],
    identify_pool: Callable[..., list[dict]],
    only: set[str] | None = None,
) -> None:
    """Identify and cache (``cache/KEY.json``) every pool of ``specs`` not cached yet.

    ``identify_pool(base, **kwargs)`` makes a pool's rows from its ``(key, kwargs)`` of
    ``specs``; ``only``: just these keys.
    """
    base = base_scenario()
    cache.mkdir(parents=True, exist_ok=True)
    for key, kw in specs:
        path = cache / f"{key}.json"
        if path.is_file() or (only is not None and key not in only):
            continue
        t0 = time.process_time()
        rows = identify_pool(base, **kw)
        path.write_text(json.dumps(rows))
        print(
            f"  pool {key}: {len(rows)} crossings identified in {time.process_time() - t0:.0f} CPU s",
            flush=True,
        )
