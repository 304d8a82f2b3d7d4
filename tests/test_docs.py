"""Docs that cannot drift from the code: every ``quad_mj.`` name a page cites imports, and every
``quad-mj ...`` line in a page's code blocks is accepted by the command (run with ``--help``, which
checks the other arguments against the same declarations the command parses with).

The history pages (CHANGELOG.md, docs/results-log.md) record what was, in the words of its
time, and are not checked.
"""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from quad_mj.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
HISTORY = {"CHANGELOG.md", "docs/results-log.md", "docs/changelog.md"}
PAGES = sorted(p for p in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]
               if str(p.relative_to(ROOT)) not in HISTORY)
NOT_MODULES = {"quad_mj.rotor"}
"""Names that look like modules but are not: the rotor plugin's name in MJCF files."""
NAME = re.compile(r"(?<![\w/.-])quad_mj(?:\.[A-Za-z_][A-Za-z0-9_]*)+")
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)


def cited_names(text: str) -> set[str]:
    return {m.group(0) for m in NAME.finditer(text)} - NOT_MODULES


def resolve(name: str):
    """The object ``name`` names: the longest importable module prefix, then attributes."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def command_lines(text: str) -> list[list[str]]:
    """Each ``quad-mj ...`` command in the page's fenced code blocks, as its arguments."""
    out = []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            for part in re.split(r"&&|;|\|", line):
                part = part.strip().removeprefix("$ ")
                words = shlex.split(part, comments=True) if part else []
                while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):     # VAR=value quad-mj ...
                    words = words[1:]
                if words and Path(words[0]).name == "quad-mj":
                    out.append([w for w in words[1:] if w != "..."])
    return out


def test_the_pages_are_found():
    names = {str(p.relative_to(ROOT)) for p in PAGES}
    assert "README.md" in names and len(names) >= 8, names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_cited_quad_mj_name_imports(page):
    from quad_mj._moved import message

    missing = []
    for name in sorted(cited_names(page.read_text())):
        try:
            resolve(name)
        except (ImportError, AttributeError) as err:
            if message(name) is None or message(name) not in str(err):    # an old path, cited as one, says so
                missing.append(f"{name}: {type(err).__name__}: {err}")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_quad_mj_command_in_a_code_block_is_accepted(page, capsys):
    refused = []
    for args in command_lines(page.read_text()):
        code = cli_main(args + ["--help"]) if args else cli_main([])
        if code != 0:
            refused.append(f"quad-mj {' '.join(args)}: {capsys.readouterr().err.strip()}")
    capsys.readouterr()
    assert not refused, "\n".join(refused)


def test_the_checks_catch_a_renamed_function_and_an_unknown_option():
    with pytest.raises(AttributeError):
        resolve("quad_mj.eval.rollouts.fly")                 # renamed fly_to_goal
    assert cli_main(["eval", "episdoes=3", "--help"]) == 2
    assert cli_main(["train", "optim.lrr=1", "--help"]) == 2
    assert command_lines("```bash\n$ quad-mj eval policy=pid \\\n  task=pitch && quad-mj plot runs/x\n```\n") == [
        ["eval", "policy=pid", "task=pitch"], ["plot", "runs/x"]]
