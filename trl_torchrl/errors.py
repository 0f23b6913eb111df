"""What every command line (train, the apps, the benchmarks) tells its user: the one-line error for bad input, and
the interpreter to name in a command it prints for pasting."""

from __future__ import annotations

import os
import shutil
import sys
from typing import NoReturn


def fail(message: str) -> NoReturn:
    """Stop with `error: <what is wrong>: <the fix>` on stderr and exit status 2, no traceback. (A job that failed at
    run time exits 1, its error above.)"""
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)


def python() -> str:
    """`python` when that is the interpreter running now (an activated venv), else this interpreter's path, so that a
    printed command runs where this one did."""
    on_path = shutil.which("python")
    # not realpath: a venv's python is a link to its base interpreter, which runs without the venv's packages
    if on_path and os.path.abspath(on_path) == os.path.abspath(sys.executable):
        return "python"
    return sys.executable
