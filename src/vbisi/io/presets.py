"""The built-in scenarios (``--preset NAME``): the TOML files of the package's ``presets`` folder.

One loader for every caller: :func:`vbisi.api.load_scenario`, ``vbisi scenario`` and
``vbisi simulate --preset``, ``vbisi monitor simulate-life --preset`` and ``vbisi validate``.
"""

from __future__ import annotations

from importlib import resources

__all__ = ["PRESETS", "is_preset", "preset_scenario", "preset_text"]

#: The built-in scenarios, one ``presets/<name>.toml`` each.
PRESETS = ("paper", "truck")


def _folder():
    return resources.files("vbisi").joinpath("presets")


def is_preset(name: str) -> bool:
    """Whether ``presets/<name>.toml`` exists."""
    return _folder().joinpath(f"{name}.toml").is_file()


def preset_text(name: str) -> str:
    """The commented TOML text of the preset ``name`` (what ``vbisi scenario --preset`` prints)."""
    return _folder().joinpath(f"{name}.toml").read_text("utf-8")


def preset_scenario(name: str):
    """The preset ``name`` parsed (:class:`vbisi.io.config.Scenario`, source ``preset:NAME``)."""
    import tomllib

    from vbisi.io.config import parse_scenario

    return parse_scenario(tomllib.loads(preset_text(name)), f"preset:{name}")
