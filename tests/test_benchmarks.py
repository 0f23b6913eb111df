"""The benchmark scripts' command lines: bad input stops with a one-line error and exit status 2 before any work (a
job that failed at run time: status 1), and nothing that exists is replaced without `--overwrite`. Each script's
`main` runs in this process on tiny inputs."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def run_main(monkeypatch, capsys):
    """run_main(script, *argv): the script's main() with that command line; where it stops, its exit status and
    what it wrote to stderr (Python's own for a message as the exit code), else None."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # scripts, imported as the script imports its directory

    def run(script: str, *argv: str) -> tuple[int, str] | None:
        monkeypatch.setattr(sys, "argv", [f"{script}.py", *argv])
        capsys.readouterr()
        try:
            importlib.import_module(script).main()
        except SystemExit as stop:
            if isinstance(stop.code, str):
                return 1, stop.code
            return stop.code, capsys.readouterr().err.strip()
        return None

    return run


def test_transfer_variant_with_no_runs_writes_nothing(run_main, tmp_path):
    out = tmp_path / "out"
    status, message = run_main("transfer_variant", "--root", str(tmp_path / "runs"), "--out", str(out))
    assert status == 2 and message.startswith("error: no source -> target pair has finished dueling runs")
    assert "--root" in message
    assert not out.exists()


def test_an_existing_output_stops_the_run_unless_overwrite(run_main, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("kept")
    argv = ("--root", str(tmp_path / "runs"), "--out", str(out))
    status, message = run_main("transfer_variant", *argv)
    assert status == 2
    assert message == f"error: {out / 'summary.md'} exists: pass --overwrite to replace, or pick another --out"
    # --overwrite passes the check: the run goes on (here to finding no runs, before it writes anything)
    assert run_main("transfer_variant", *argv, "--overwrite")[1].startswith("error: no source -> target pair")
    assert (out / "summary.md").read_text() == "kept"
    # a script that refused before: the same check, before it loads a network
    (out / "left.json").write_text("kept")
    status, message = run_main("collisions", "--task", "left", "--out", str(out), str(tmp_path / "missing.pt"))
    assert status == 2 and "left.json exists: pass --overwrite" in message


def test_an_out_that_is_a_file_stops_the_run_before_any_work(run_main, tmp_path):
    (tmp_path / "afile").write_text("kept")
    status, message = run_main("oracle", "--tasks", "left", "--episodes", "1", "--out", str(tmp_path / "afile"))
    assert status == 2 and message == f"error: {tmp_path / 'afile'} is a file, not a directory: pick another --out"
    assert (tmp_path / "afile").read_text() == "kept"


def test_only_the_files_a_run_writes_are_checked(run_main, tmp_path):
    """ceiling.py writes variants.* and --summary's summary.json into one directory: either may exist beside the
    other's run."""
    (tmp_path / "runs" / "default").mkdir(parents=True)
    (tmp_path / "summary.json").write_text("kept")
    argv = ("--root", str(tmp_path / "runs"), "--out", str(tmp_path))
    assert run_main("ceiling", *argv)[1].startswith("error: no finished runs under")
    (tmp_path / "variants.md").write_text("kept")
    assert "variants.md exists: pass --overwrite" in run_main("ceiling", *argv)[1]


@pytest.mark.parametrize("script, argv", [("oracle", ["--tasks", "left,lft", "--out", "{out}"]),
                                          ("collisions", ["--task", "lft", "--out", "{out}", "x.pt"]),
                                          ("ensemble", ["--task", "lft", "--out", "{out}", "x.pt"]),
                                          ("imitation", ["--task", "lft", "--out", "{out}"]),
                                          ("env_throughput", ["--task", "lft"])])
def test_an_unknown_task_is_a_usage_error(run_main, tmp_path, script, argv):
    status, last = run_main(script, *(a.format(out=tmp_path) for a in argv))
    assert status == 2 and "\n" not in last
    assert "error: argument --task" in last and "lft" in last and "left" in last
    assert not any(tmp_path.iterdir())


def test_missing_inputs_are_one_line_errors(run_main, tmp_path):
    missing = tmp_path / "missing.pt"
    stop = run_main("collisions", "--task", "left", "--out", str(tmp_path / "out"), str(missing))
    assert stop == (2, f"error: no checkpoint at {missing}: check the path, or train one first")
    status, message = run_main("ceiling", "--root", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out"))
    assert status == 2 and message.startswith(f"error: no directory {tmp_path / 'nowhere'}: pass --root")
    status, message = run_main("crosseval_bias", "--nets", "left_dueling")
    assert status == 2 and "give task_algo:seed" in message
    status, message = run_main("crosseval_bias", "--runs", str(tmp_path), "--nets", "left_dueling:0")
    assert status == 2 and message.startswith("error: no checkpoint at") and "left_dueling_scratch_seed0" in message


@pytest.mark.parametrize("script, argv, message", [
    ("gym_vector", ["--num-envs", "-1"], "argument --num-envs: '-1' is not a count: give a whole number >= 1"),
    ("oracle", ["--episodes", "0", "--out", "{out}"], "argument --episodes: '0' is not a count"),
    ("learner", ["--members", "-2"], "argument --members: '-2' is not a count"),
    ("env_throughput", ["--batched", "1,x"], "argument --batched: 'x' is not a count"),
    ("fidelity", ["--highway-episodes", "1", "--out", "{out}/f.json"], "a difference's interval needs two episodes"),
    ("crosseval", ["--batched", "{out}/no.csv", "--highway", "{out}/no.csv"],
     "argument --batched: no file {out}/no.csv: check the path"),
    ("fidelity", ["--merge", "{out}/no.json", "--out", "{out}/f.json"], "argument --merge: no file "),
    ("planner_information", ["--base", "{out}/none", "--out", "{out}/pi"], "give an oracle.py output directory"),
    ("timeout_values", ["--task", "left", "--clock", "1,2", "--out", "{out}/t.json", "x.pt"],
     "--clock values must lie in [0, 1]"),
    ("timeout_values", ["--task", "left", "--out", "{out}/t.json", "{out}/nope.pt"],
     "no file {out}/nope.pt: give checkpoints"),
    ("env_throughput", ["--batched-kernels", "numba,foo"], "argument --batched-kernels: 'numba,foo': give some of "
                                                          "auto, numba, torch"),
    ("env_throughput", ["--device", "gpu0"], "argument --device: 'gpu0' is not a torch device: give cpu or cuda"),
    ("learner", ["--device", "foo"], "argument --device: 'foo' is not a torch device"),
    ("gym_vector", ["--kernel", "foo"], "argument --kernel: invalid choice: 'foo'"),
    ("fidelity", ["--kernel", "foo", "--out", "{out}/f.json"], "argument --kernel: invalid choice: 'foo'"),
    ("fidelity", ["--policies", "agent", "--agent", "{out}/nope_{{task}}.pt", "--out", "{out}/f.json"],
     "--agent: no checkpoint at {out}/nope_left.pt: check the path"),
])
def test_bad_counts_and_missing_inputs_are_usage_errors(run_main, tmp_path, script, argv, message):
    status, last = run_main(script, *(a.format(out=tmp_path) for a in argv))
    assert status == 2 and "\n" not in last, last
    assert last.startswith("error: ") and message.format(out=tmp_path) in last, last
    assert not any(tmp_path.iterdir())


def test_learning_names_the_cells_whose_jobs_left_no_result(run_main, tmp_path):
    run = tmp_path / "runs" / "left_dueling_scratch_seed0"  # finished by its run.json, its eval.json missing
    run.mkdir(parents=True)
    (run / "run.json").write_text('{"status": "finished"}')
    status, message = run_main("learning", "--runs-dir", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
                               "--grid", "left:dueling:0")
    assert status == 1 and message.startswith(f"error: no result in {run / 'eval.json'}: those jobs failed")
    assert not (tmp_path / "out").exists()


def test_members_vs_single_names_the_runs_that_left_no_result(run_main, tmp_path):
    for arm in ("single", "members"):  # both finished by their run.json, their eval.json missing: no job to run
        run = tmp_path / "runs" / arm / "left_dueling_scratch_seed0"
        run.mkdir(parents=True)
        (run / "run.json").write_text('{"status": "finished"}')
    status, message = run_main("members_vs_single", "--seeds", "0", "--runs-dir", str(tmp_path / "runs"),
                               "--out", str(tmp_path / "out"))
    single = tmp_path / "runs" / "single" / "left_dueling_scratch_seed0" / "eval.json"
    assert status == 1 and message.startswith(f"error: no result in {single}, ") and "those jobs failed" in message
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("script", sorted(p.stem for p in (REPO / "benchmarks").glob("*.py") if p.stem != "_common"))
def test_every_benchmark_imports(script, monkeypatch, capsys):
    """A script whose import breaks (a helper renamed in another module) fails here, not when someone runs it."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    try:
        importlib.import_module(script)
    except SystemExit:
        said = capsys.readouterr().err.strip()
        if "stable-baselines3" not in said:  # sb3_dqn.py needs the [bench] extra, and says so
            raise
        pytest.skip(said)
    assert callable(importlib.import_module(script).main)


def test_crosseval_writes_into_a_new_directory(run_main, tmp_path):
    committed = REPO / "results" / "fidelity" / "crosseval_attention"
    out = tmp_path / "new" / "crosseval.json"
    assert run_main("crosseval", "--batched", str(committed / "batched_summary.csv"), "--highway",
                    str(committed / "summary.csv"), "--task", "left", "--out", str(out)) is None
    assert out.read_text() == (committed / "crosseval.json").read_text()  # the committed result, rebuilt
