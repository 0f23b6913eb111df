"""The benchmark scripts' command lines: bad input stops with a one-line error before any work, and nothing that
exists is replaced without `--overwrite`. Each script's `main` runs in this process on tiny inputs."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def run_main(monkeypatch):
    """run_main(script, *argv): the script's main() with that command line; SystemExit's message, or None."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory

    def run(script: str, *argv: str) -> str | None:
        monkeypatch.setattr(sys, "argv", [f"{script}.py", *argv])
        try:
            importlib.import_module(script).main()
        except SystemExit as stop:
            return str(stop.code)
        return None

    return run


def test_transfer_variant_with_no_runs_writes_nothing(run_main, tmp_path):
    out = tmp_path / "out"
    message = run_main("transfer_variant", "--root", str(tmp_path / "runs"), "--out", str(out))
    assert message.startswith("error: no source -> target pair has finished dueling runs") and "--root" in message
    assert not out.exists()
