"""The results in the docs are data: every ``<!-- results:NAME -->`` block of a page is what
docs/results/render.py makes from the JSON files under docs/results/, and every file records how
its numbers were made (the command lines, run with today's CLI, the seeds, wall time, decisions,
machine and date).

    python docs/results/render.py           # after changing a results file: rewrite the blocks
"""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
import statistics
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
FILES = sorted(RESULTS.glob("*.json"))
PLACEHOLDER = re.compile(r"[A-Z][A-Z_]*")
"""A command line's stand-in for a value the user picks (algo=A seed=S checkpoint=RUN)."""


def renderer():
    spec = importlib.util.spec_from_file_location("results_render", RESULTS / "render.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["results_render"] = module
    spec.loader.exec_module(module)
    return module


render = renderer()


def test_every_results_block_of_the_pages_is_what_its_files_make():
    differ = render.check()
    assert not differ, ("results blocks differ from their JSON files (run python docs/results/render.py):\n"
                        + "\n".join(differ))


def test_the_pages_hold_every_block_and_every_file_is_read():
    found = set()
    for page in render.pages():
        found |= set(render.OPEN.findall(page.read_text()))
    assert found == set(render.BLOCKS), f"blocks on no page: {set(render.BLOCKS) - found}"
    read = {name for names in render.SOURCES.values() for name in names}
    assert set(render.SOURCES) == set(render.BLOCKS)
    assert read == {p.stem for p in FILES}, f"files no block reads: {({p.stem for p in FILES}) - read}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_results_file_records_how_its_numbers_were_made(path):
    record = json.loads(path.read_text())
    assert not render.missing_keys(record), f"{path.name} lacks {render.missing_keys(record)}"
    assert isinstance(record["command"], list) and isinstance(record["notes"], list)
    unexplained = [k for k in ("command", "seeds", "wall_time", "decisions", "machine", "date")
                   if record[k] in (None, [], {}) and not any(k in note for note in record["notes"])]
    assert not unexplained, f"{path.name}: {unexplained} null without a note saying why"
    for figure in record.get("figures", []):
        assert (ROOT / figure["path"]).is_file(), figure


def cli_spec(command: str):
    from quad_mj.cli import COMMANDS

    module, _, spec = COMMANDS[command]
    return getattr(importlib.import_module(module), spec)


def recorded_commands(record) -> list[str]:
    """The file's ``command`` lines and every ``command`` string inside its data (a cell's, a row's)."""
    found = list(record.get("command") or [])

    def walk(node):
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "command" and isinstance(value, str):
                    found.append(value)
                else:
                    walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)
    walk(record["data"])
    return found


def commands() -> list:
    out = []
    for path in FILES:
        for line in recorded_commands(json.loads(path.read_text())):
            words = shlex.split(line)
            while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):        # VAR=value command ...
                words = words[1:]
            out.append(pytest.param(words, id=f"{path.stem}: {line[:60]}"))
    return out


@pytest.mark.parametrize("words", commands())
def test_every_recorded_command_runs_with_todays_cli(words):
    """Each ``quad-mj`` line parses with the command's own declarations (``train``: its overrides
    compose into a valid config); each script it names exists. Values the user picks (seed=S,
    checkpoint=RUN) are not checked."""
    program, *args = words
    if program in ("bash", "python"):
        assert (ROOT / args[0]).is_file(), args[0]
        return
    if program == "cp":
        return
    assert program == "quad-mj", words
    command, *args = args
    given = [a for a in args if not a.startswith("-")]
    picked = [a for a in given if "=" in a and (PLACEHOLDER.fullmatch(a.split("=", 1)[1])
                                                or re.search(r"/[A-Z]|_s[A-Z]\b", a.split("=", 1)[1]))]
    if command == "train":
        from quad_mj.rl.config import load_config

        load_config([a for a in given if a not in picked and not a.startswith(("out=", "init_from="))])
    else:
        from quad_mj.cli.args import UsageError

        try:
            cli_spec(command).parse([a for a in args if a not in picked])
        except UsageError as err:
            pytest.fail(f"quad-mj {command} {' '.join(args)}: {err}")


def test_the_paper_column_is_the_packages_table_ii():
    from quad_mj.eval.metrics import PAPER_SAC_STAGE2

    for name, key in (("table2", "metrics"), ("baseline", None)):
        data = render.load(name)["data"]
        tables = [data] if key else [data["table2"]]
        for t in tables:
            paper = t["metrics"][t["columns"].index("paper, best SAC")]
            for k, v in paper.items():
                assert v == pytest.approx(PAPER_SAC_STAGE2[k]), (name, k)


def test_the_matrix_medians_are_those_of_its_seeds():
    for c in render.load("matrix")["data"]["cells"]:
        seeds = c.get("per_seed") or []
        times = [s["time_s"] for s in seeds if s["met"] and s.get("met_in_training")]
        if seeds and all(t is not None for t in times) and c["time_median_s"] is not None:
            assert c["time_median_s"] == pytest.approx(statistics.median(times)), (c["task"], c["algo"])
            met = sorted(s["seed"] for s in seeds if s["met"])
            assert met == c["seeds_met"], (c["task"], c["algo"])


def test_check_names_an_edited_block_and_writes_nothing(tmp_path):
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "page.md"
    good = "intro\n<!-- results:precision -->\n" + render.render("precision", page) + "<!-- /results:precision -->\n"
    page.write_text(good.replace("2.2 mm", "2.1 mm"))
    before = page.read_text()
    assert render.check(tmp_path) == ["docs/page.md: precision"]
    assert page.read_text() == before
    assert render.write(tmp_path) == ["docs/page.md: precision"]
    assert page.read_text() == good and render.check(tmp_path) == []


def test_an_unknown_block_or_a_marker_left_open_is_an_error(tmp_path):
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "page.md"
    page.write_text("<!-- results:no-such-block -->\n<!-- /results:no-such-block -->\n")
    with pytest.raises(ValueError, match="unknown results block"):
        render.check(tmp_path)
    page.write_text("<!-- results:precision -->\nno end\n")
    with pytest.raises(ValueError, match="without a closing"):
        render.check(tmp_path)
    assert render.main(["--check"]) == 0
