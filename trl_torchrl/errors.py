"""The project's one-line error for bad input, shared by every command line (train, the apps, the benchmarks)."""

from __future__ import annotations

import sys
from typing import NoReturn


def fail(message: str) -> NoReturn:
    """Stop with `error: <what is wrong>: <the fix>` on stderr and exit status 2, no traceback. (A job that failed at
    run time exits 1, its error above.)"""
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)
