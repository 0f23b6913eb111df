"""The command lines' parser: every error one line on stderr, exit status 2, no usage block."""

from __future__ import annotations

import sys

import pytest

from trl_torchrl.errors import ArgumentParser


def parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m tool")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--task", choices=("left", "right"), default="left")
    one = p.add_mutually_exclusive_group()
    one.add_argument("--zoo", action="store_true")
    one.add_argument("--matrix")
    return p


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "x"], "argument --episodes: invalid int value: 'x'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["extra"], "unrecognized arguments: extra"),
    (["--zoo", "--matrix", "runs"], "argument --matrix: not allowed with argument --zoo"),
    (["--task", "up"], "argument --task: invalid choice: 'up'"),
])
def test_its_own_errors_are_one_line_naming_help(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        parser().parse_args(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.startswith(f"error: {message}") and err.count("\n") == 1, err
    assert err.endswith("(python -m tool --help lists the options)\n")


def test_a_commands_own_check_names_its_fix_alone(capsys):
    p = parser()
    p.parse_args([])
    with pytest.raises(SystemExit) as exit_:
        p.error("--out x is a file: give a directory")
    assert exit_.value.code == 2 and capsys.readouterr().err == "error: --out x is a file: give a directory\n"


def test_a_script_is_named_as_it_is_run(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["benchmarks/oracle.py", "--bogus"])
    with pytest.raises(SystemExit):
        ArgumentParser().parse_args()
    assert capsys.readouterr().err.endswith("(python benchmarks/oracle.py --help lists the options)\n")
