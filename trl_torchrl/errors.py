"""What every command line (train, the apps, the benchmarks) tells its user: the one-line error for bad input, the
line a Ctrl-C leaves, and the interpreter to name in a command it prints for pasting."""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import sys
from typing import NoReturn


def fail(message: str) -> NoReturn:
    """Stop with `error: <what is wrong>: <the fix>` on stderr and exit status 2, no traceback. (A job that failed at
    run time exits 1, its error above.)"""
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with its errors in `fail`'s one line, no usage block before it: its own (an unknown
    option, a bad value, a missing argument) name `--help`; a command's own checks (`parser.error`) name their fix."""

    _parsing = False

    def __init__(self, *args, **kwargs) -> None:
        if not args and "prog" not in kwargs and sys.argv[0].endswith(".py"):  # a script: name it as it is run
            kwargs["prog"] = f"python {sys.argv[0]}"
        super().__init__(*args, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        was, self._parsing = self._parsing, True
        try:
            return super().parse_known_args(args, namespace)
        finally:
            self._parsing = was

    def parse_args(self, args=None, namespace=None):  # its "unrecognized arguments" comes after parse_known_args
        was, self._parsing = self._parsing, True
        try:
            return super().parse_args(args, namespace)
        finally:
            self._parsing = was

    def error(self, message: str) -> NoReturn:
        fail(message + (f" ({self.prog} --help lists the options)" if self._parsing else ""))


def python() -> str:
    """`python` when that is the interpreter running now (an activated venv), else this interpreter's path, so that a
    printed command runs where this one did."""
    on_path = shutil.which("python")
    # not realpath: a venv's python is a link to its base interpreter, which runs without the venv's packages
    if on_path and os.path.abspath(on_path) == os.path.abspath(sys.executable):
        return "python"
    return sys.executable


def interrupted(module: str, args: list[str], what_it_does: str) -> NoReturn:
    """Ctrl-C: one line naming the command that goes on, `python -m <module> <args>`, and what it does; no
    traceback, and the shell's exit status for Ctrl-C."""
    command = shlex.join([python(), "-m", module, *args])
    print(f"\ninterrupted: {command} {what_it_does}", file=sys.stderr, flush=True)
    raise SystemExit(130) from None
