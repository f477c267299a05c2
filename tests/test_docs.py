"""The documents a user reads (README.md, docs/*.md, examples/) work as written.

- every relative link resolves to a file of the repository (and a ``#anchor`` to a heading);
- every ``vbisi ...`` command shown, in a shell block or inline, names a real subcommand and
  only options that subcommand's parser has (argparse introspection, not the docs' own text);
- every ``vbisi.NAME`` a Python example uses exists, and the Python blocks compile;
- nothing points at files a user of a clone does not have (the developers' reference folder
  and its design notes).
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

import pytest

from vbisi.cli.commands import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"```(\w*)\n(.*?)```", re.S)


def _ids(paths):
    return [str(p.relative_to(ROOT)) for p in paths]


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, re.M)}


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_relative_links_resolve(doc):
    text = FENCE.sub("", doc.read_text(encoding="utf-8"))
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file, _, anchor = target.partition("#")
        path = (doc.parent / file).resolve() if file else doc
        if not path.exists():
            broken.append(target)
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(target)
    assert broken == []


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _options(parser: argparse.ArgumentParser) -> set[str]:
    found = {o for a in parser._actions for o in a.option_strings}
    for sub in _subparsers(parser).values():
        found |= _options(sub)
    return found


def _commands(doc: Path) -> list[str]:
    """The ``vbisi ...`` commands of a document: lines of shell blocks and inline code."""
    text = doc.read_text(encoding="utf-8")
    found = []
    for lang, body in FENCE.findall(text):
        if lang in ("", "bash", "sh", "shell", "console"):
            for line in body.splitlines():
                line = line.split(" #")[0].strip().removeprefix("$ ")
                found += [c.strip() for c in line.split("&&") if c.strip().startswith("vbisi ")]
    found += re.findall(r"`(vbisi [^`]+)`", FENCE.sub("", text))
    return found


def _is_placeholder(word: str) -> bool:
    return word.isupper() or word.endswith(":")  # COMMAND; a quoted message "vbisi batch: ..."


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_every_vbisi_command_shown_exists(doc):
    parser = build_parser()
    commands = _subparsers(parser)
    wrong = []
    for shown in _commands(doc):
        words = shown.replace("\\|", "|").split()
        for name in words[1].split("|"):
            if name.startswith("-"):
                if name not in _options(parser):
                    wrong.append(f"{shown!r}: no option {name}")
            elif not _is_placeholder(name) and name not in commands:
                wrong.append(f"{shown!r}: no command {name!r}")
        sub = commands.get(words[1].split("|")[0])
        if sub is None:
            continue
        known = _options(sub)
        for option in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", " ".join(words[2:])):
            if option not in known:
                wrong.append(f"{shown!r}: vbisi {words[1]} has no option {option}")
    assert wrong == []


def test_the_readme_quickstart_commands_are_shown():
    # the two commands of the quickstart, exactly; the first must exist as a subcommand
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "python -m pip install . && vbisi demo" in text
    assert "demo" in _subparsers(build_parser())


def _python_blocks(doc: Path) -> list[str]:
    return [body for lang, body in FENCE.findall(doc.read_text(encoding="utf-8")) if lang == "python"]


PY_DOCS = [d for d in DOCS if _python_blocks(d)]


@pytest.mark.parametrize("doc", PY_DOCS, ids=_ids(PY_DOCS))
def test_python_examples_compile_and_use_existing_names(doc):
    import vbisi

    missing = []
    for i, block in enumerate(_python_blocks(doc)):
        compile(block, f"{doc.name} block {i}", "exec")
        for dotted in re.findall(r"\bvbisi((?:\.[A-Za-z_]\w*)+)", block):
            obj, path = vbisi, "vbisi"
            for part in dotted.strip(".").split("."):
                path += "." + part
                if hasattr(obj, part):
                    obj = getattr(obj, part)
                    continue
                try:
                    obj = importlib.import_module(path)
                except ImportError:
                    missing.append(path)
                    break
        for module, names in re.findall(r"^from (vbisi[\w.]*) import ([\w, ]+(?: as \w+)?)", block, re.M):
            mod = importlib.import_module(module)
            names = [n.split(" as ")[0].strip() for n in names.split(",")]
            missing += [f"{module}.{n}" for n in names if not hasattr(mod, n)]
    assert missing == []


def test_the_readme_python_example_needs_no_file_the_user_lacks():
    # a clone has no scenario.toml: the README's example must make or name what it reads
    (block,) = _python_blocks(ROOT / "README.md")
    for path in re.findall(r"vbisi\.simulate\(\s*\"([^\"]+)\"", block):
        assert (ROOT / path).exists(), f"README reads {path}, which a clone does not have"


USER_FILES = [
    *DOCS,
    *sorted((ROOT / "examples").glob("*.py")),
    *sorted((ROOT / "src" / "vbisi").rglob("*.py")),
]
# the developers' reference folder and design notes (spelled in pieces so this file passes too)
FORBIDDEN = ["../" + "shared", "/work/" + "shared", "/" + "work/", "METHOD" + ".md", "INTERFACE" + ".md"]


@pytest.mark.parametrize("path", USER_FILES, ids=_ids(USER_FILES))
def test_no_reference_to_files_users_do_not_have(path):
    text = path.read_text(encoding="utf-8")
    assert [f for f in FORBIDDEN if f in text] == []


def test_every_cli_option_is_documented_in_the_interface():
    """The reverse of the check above: each subcommand's options (its --help) appear in the
    user contract, docs/interface.md, so an option added to the CLI is documented there."""
    text = (ROOT / "docs" / "interface.md").read_text(encoding="utf-8")
    missing = []

    def walk(parser, prefix):
        for name, sub in _subparsers(parser).items():
            for opt in sorted(o for a in sub._actions for o in a.option_strings):
                if opt not in ("-h", "--help") and opt not in text:
                    missing.append(f"{prefix}{name} {opt}")
            walk(sub, f"{prefix}{name} ")

    walk(build_parser(), "vbisi ")
    assert missing == []
