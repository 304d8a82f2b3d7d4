"""``quad-mj``: ``--help`` on every command (usage, options with defaults, an example; exit 0 and
nothing else done), close matches for a wrong command, option or value, and ``--version``."""

from __future__ import annotations

import os

import pytest

import quad_mj
from quad_mj.cli import COMMANDS, command_spec, main


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_prints_usage_options_and_an_example_and_does_nothing_else(command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for flag in ("--help", "-h"):
        assert main([command, flag]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: quad-mj {command}")
        assert "examples:" in out and f"  quad-mj {command}" in out.split("examples:")[1]
        assert "options" in out and "--help" in out
    assert os.listdir(tmp_path) == [], "--help wrote files"


def test_help_shows_each_option_with_its_default(capsys):
    spec = command_spec("eval")
    assert main(["eval", "--help"]) == 0
    out = capsys.readouterr().out
    for option in spec.options:
        assert f"  {option.name} " in out and f"(default: {option.shown_default()})" in out
    assert main(["train", "--help"]) == 0
    out = capsys.readouterr().out
    assert "env.num_envs = 8" in out and "optim.lr = 3.0e-4" in out and "[ddpg|td3|sac|ppo]" in out


def test_help_checks_the_other_arguments_against_the_same_declarations(capsys):
    assert main(["eval", "policy=pid", "task=pitch", "--help"]) == 0
    capsys.readouterr()
    assert main(["eval", "policy=pid", "tsak=pitch", "--help"]) == 2
    assert "did you mean 'task'" in capsys.readouterr().err


@pytest.mark.parametrize("argv, hint", [
    (["evl"], "did you mean 'eval'"),
    (["eval", "episdoes=3"], "did you mean 'episodes'"),
    (["eval", "policy=pid", "suite=robst"], "did you mean 'robust'"),
    (["demo", "task=hoover"], "did you mean 'hover'"),
    (["train", "optim.lrr=1e-3"], "did you mean 'optim.lr'"),
    (["train", "--quite"], "did you mean '--quiet'"),
    (["plot", "smooth=x", "runs"], "smooth: expected an integer"),
])
def test_a_wrong_command_option_or_value_names_the_close_matches(argv, hint, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert hint in err and "Traceback" not in err, err


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"quad-mj {quad_mj.__version__}"


def test_the_bare_command_lists_every_command(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert all(f"  {name} " in out for name in COMMANDS)
