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


def test_an_existing_output_stops_the_run_unless_overwrite(run_main, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("kept")
    argv = ("--root", str(tmp_path / "runs"), "--out", str(out))
    message = run_main("transfer_variant", *argv)
    assert message == f"error: {out / 'summary.md'} exists: pass --overwrite to replace, or pick another --out"
    # --overwrite passes the check: the run goes on (here to finding no runs, before it writes anything)
    assert run_main("transfer_variant", *argv, "--overwrite").startswith("error: no source -> target pair")
    assert (out / "summary.md").read_text() == "kept"
    # a script that refused before: the same check, before it loads a network
    (out / "left.json").write_text("kept")
    message = run_main("collisions", "--task", "left", "--out", str(out), str(tmp_path / "missing.pt"))
    assert "left.json exists: pass --overwrite" in message


def test_only_the_files_a_run_writes_are_checked(run_main, tmp_path):
    """ceiling.py writes variants.* and --summary's summary.json into one directory: either may exist beside the
    other's run."""
    (tmp_path / "runs" / "default").mkdir(parents=True)
    (tmp_path / "summary.json").write_text("kept")
    argv = ("--root", str(tmp_path / "runs"), "--out", str(tmp_path))
    assert run_main("ceiling", *argv).startswith("error: no finished runs under")
    (tmp_path / "variants.md").write_text("kept")
    assert "variants.md exists: pass --overwrite" in run_main("ceiling", *argv)
