"""The trainer through its CLI: outputs, determinism, stop-and-resume, logging backends and bad input."""

from __future__ import annotations

import json

import pytest
import torch
from conftest import SCENES, TINY, cli, ctrl_c_train, rows, train, train_cli

from trl_torchrl.errors import python


def rows_of(csv_file) -> list[tuple[int, float]]:
    """A CSV logger scalar file's (step, value) rows."""
    return [(int(step), float(value)) for step, value in (r.split(",") for r in csv_file.read_text().splitlines())]


FILES = ["run.json", "config.yaml", "episodes.csv", "eval.json", "checkpoints/last.pt", "checkpoints/best.pt",
         ".hydra", "logs"]


def test_tiny_run_writes_every_documented_file(tmp_path):
    out = train_cli(tmp_path, "task=left", "algo=dueling")  # the command line, with Hydra's own files
    assert out.returncode == 0, out.stderr
    run = tmp_path / "left_dueling_scratch_seed0"
    for name in FILES:
        assert (run / name).exists(), name
    assert sorted(p.name for p in run.iterdir()) == sorted({name.split("/")[0] for name in FILES})  # nothing else
    (record,) = (run / ".hydra").iterdir()  # the command's own record: its composed config and overrides
    assert sorted(p.name for p in record.iterdir()) == ["config.yaml", "hydra.yaml", "overrides.yaml"]
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "finished" and meta["task"] == "left" and meta["algo"] == "dueling"
    assert meta["platform"]["packages"]["torch"] == torch.__version__  # what a bit-for-bit replay needs
    assert meta["platform"]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    ev = json.loads((run / "eval.json").read_text())
    episodes = rows(run / "episodes.csv")  # 4 scenes: the batch that reaches the budget may finish more than 4
    assert [int(r["episode"]) for r in episodes] == list(range(1, len(episodes) + 1)) and len(episodes) >= 4
    assert ev["episodes"] == 2 and 0.0 <= ev["success_rate"] <= 1.0 and ev["train_episodes"] == len(episodes)
    assert ev["eval_backend"] == "highway"  # the final evaluation, in the reference simulator
    assert {"return", "length", "distance", "speed", "crashed", "arrived", "success", "epsilon", "td_loss",
            "frac_expert", "frac_random", "frac_student"} <= set(episodes[0])
    assert any(float(r["td_loss"]) > 0 for r in episodes[1:])  # updates ran and were logged
    last = torch.load(run / "checkpoints/last.pt", weights_only=False)
    # the batched backend trains one seed as the one-member case of the stacked learner
    assert {"qnet", "learner", "replay", "exploration", "explore_rng", "counters", "config"} <= set(last)
    scalars = run / "logs" / run.name / "scalars"  # TorchRL CSVLogger's
    assert (scalars / "train").is_dir()
    during, final = (rows_of(scalars / "eval" / f) for f in ("success_rate.csv", "final/success_rate.csv"))
    assert len(during) >= 2 and final == [(int(last["counters"]["frames"]), ev["success_rate"])]  # its own series


def test_a_refused_command_keeps_the_record_of_the_one_that_trained(tmp_path):
    assert train_cli(tmp_path).returncode == 0
    out = train_cli(tmp_path, "train.episodes=200")  # refused: another budget without train.resume
    assert out.returncode == 2 and "pass train.resume=true to continue it to this budget" in out.stderr
    first, refused = sorted((tmp_path / "left_dueling_scratch_seed0" / ".hydra").iterdir())  # one per command
    assert "train.episodes=200" not in (first / "overrides.yaml").read_text()
    assert "train.episodes=200" in (refused / "overrides.yaml").read_text()


def test_a_k_member_job_directory_holds_hydra_s_files_only(tmp_path):
    out = train_cli(tmp_path, "train.seeds=[0,1]")
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "left_dueling_scratch_seed0", "left_dueling_scratch_seed1", "left_dueling_scratch_seeds0-1"]
    assert [p.name for p in (tmp_path / "left_dueling_scratch_seeds0-1").iterdir()] == [".hydra"]


@pytest.mark.parametrize("backend", [SCENES, ["env.backend=highway", "env.num_workers=2"]], ids=["batched", "workers"])
def test_ctrl_c_names_the_command_that_resumes(tmp_path, backend):
    # a process group, as a terminal's Ctrl-C signals it: the trainer and its env workers (which leave it to him)
    # an extra config dir (empty: it adds nothing) must come back in the line, as the overrides do
    (extra := tmp_path / "conf").mkdir()
    args = ["--config-dir", str(extra), f"runs_dir={tmp_path}", *TINY, *backend, "train.episodes=100000",
            "train.checkpoint_every=1"]
    status, err = ctrl_c_train(args, [tmp_path / "left_dueling_scratch_seed0" / "checkpoints" / "last.pt"])
    assert status == 130 and "Traceback" not in err, err[-3000:]
    assert err.strip().splitlines()[-1] == (f"interrupted: {python()} -m trl_torchrl.train {' '.join(args)} "
                                            "train.resume=true continues from the last checkpoint (every "
                                            "train.checkpoint_every episodes; before the first, from the start)")


@pytest.mark.parametrize("logger", ["csv", "tensorboard"])
def test_a_run_resumed_after_ctrl_c_logs_each_episode_once(tmp_path, logger):
    settings = [*TINY, *SCENES, f"logger={logger}", "train.checkpoint_every=20", "train.eval_every=100000"]

    def logged(run) -> list[float]:  # the train/episode values the logger holds, in step order
        if logger == "csv":
            return [float(r.split(",")[1]) for r in (run / "logs" / run.name / "scalars" / "train" /
                                                     "episode.csv").read_text().splitlines()]
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        events = EventAccumulator(str(run / "logs" / run.name), size_guidance={"scalars": 0})
        events.Reload()
        return [e.value for e in events.Scalars("train/episode")]

    for attempt in range(3):  # a stop just after a checkpoint leaves nothing to run again: stop once more
        runs = tmp_path / f"attempt{attempt}"
        run = runs / "left_dueling_scratch_seed0"
        status, err = ctrl_c_train([f"runs_dir={runs}", *settings, "train.episodes=100000"],
                                   [run / "checkpoints" / "last.pt"], settle_s=2)
        assert status == 130, err[-2000:]
        done = torch.load(run / "checkpoints" / "last.pt", weights_only=False)["counters"]["episodes"]
        if len(logged(run)) > done:  # episodes past the checkpoint were logged before the stop: they run again
            break
    else:
        pytest.fail("three stops left no episode past the checkpoint")
    out = train_cli(runs, *settings, f"train.episodes={done + 10}", "train.resume=true", tiny=False)
    assert out.returncode == 0, out.stderr[-2000:]
    episodes = len(rows(run / "episodes.csv"))
    assert sorted(logged(run)) == [float(e) for e in range(1, episodes + 1)]  # each episode once, none lost
    if logger == "csv":  # the rows are in the files, not in every checkpoint
        assert torch.load(run / "checkpoints" / "last.pt", weights_only=False)["logger"]["local"]["scalars"] == {}


def test_run_with_two_env_workers_finishes_cleanly(tmp_path):
    out = train(tmp_path, "task=right", "env.backend=highway", "env.num_workers=2")
    assert out.returncode == 0, out.stderr[-2000:]
    run = tmp_path / "right_dueling_scratch_seed0"
    assert json.loads((run / "run.json").read_text())["status"] == "finished"
    assert len(rows(run / "episodes.csv")) >= 4


def test_two_seeded_runs_are_identical_and_seeds_differ(tmp_path):
    for name in ("a", "b"):
        assert train(tmp_path, f"run_name={name}").returncode == 0
    assert train(tmp_path, "run_name=c", "seed=1").returncode == 0
    a, b, c = (rows(tmp_path / n / "episodes.csv") for n in "abc")
    assert a == b
    assert a != c


def test_stop_and_resume_equals_an_uninterrupted_run(tmp_path):
    # highway-env, one worker: the resumed run replays the scenes it would have had
    six = ["train.episodes=6", "env.backend=highway", "train.checkpoint_every=3", "train.eval_every=0"]
    assert train(tmp_path, "run_name=full", *six).returncode == 0
    assert train(tmp_path, "run_name=split", *six[1:], "train.episodes=3").returncode == 0
    out = train(tmp_path, "run_name=split", *six, "train.resume=true")
    assert out.returncode == 0, out.stderr
    assert rows(tmp_path / "split" / "episodes.csv") == rows(tmp_path / "full" / "episodes.csv")


def test_weight_average_evaluates_and_resumes_without_changing_training(tmp_path):
    """algo.average on highway-env: the episodes are those of the run without it, eval.json's `online` is that run's
    final evaluation, last.pt's qnet is the average (not the online weights), and a stopped run resumes it exactly."""
    from trl_torchrl import checkpoint

    six = ["train.episodes=6", "env.backend=highway", "train.checkpoint_every=3", "train.eval_every=0"]
    assert train(tmp_path, "run_name=plain", *six).returncode == 0
    assert train(tmp_path, "run_name=full", *six, "algo.average=0.9").returncode == 0
    assert train(tmp_path, "run_name=split", *six[1:], "train.episodes=3", "algo.average=0.9").returncode == 0
    assert train(tmp_path, "run_name=split", *six, "algo.average=0.9", "train.resume=true").returncode == 0
    plain = rows(tmp_path / "plain" / "episodes.csv")
    assert rows(tmp_path / "full" / "episodes.csv") == plain == rows(tmp_path / "split" / "episodes.csv")
    final, plain_final = (json.loads((tmp_path / d / "eval.json").read_text()) for d in ("full", "plain"))
    assert final["online"] == {k: plain_final[k] for k in final["online"]} and "online" not in plain_final
    full, split = (checkpoint.load(tmp_path / d / "checkpoints" / "last.pt") for d in ("full", "split"))
    averaged = {k.removeprefix("module."): v for k, v in full["average"].items() if k.startswith("module.")}
    assert averaged.keys() == full["qnet"].keys() and all(torch.equal(full["qnet"][k], v) for k, v in averaged.items())
    assert any(not torch.equal(full["qnet"][k], v) for k, v in checkpoint.load(
        tmp_path / "plain" / "checkpoints" / "last.pt")["qnet"].items())
    assert all(torch.equal(full["qnet"][k], split["qnet"][k]) for k in full["qnet"])
    plain_qnet = checkpoint.load(tmp_path / "plain" / "checkpoints" / "last.pt")["qnet"]
    assert all(torch.equal(full["qnet_online"][k], v) for k, v in plain_qnet.items())  # what evaluate --online plays


def test_wandb_offline_and_tensorboard(tmp_path):
    out = train(tmp_path, "logger=wandb", "run_name=wb")
    assert out.returncode == 0, out.stderr
    assert list((tmp_path / "wb" / "wandb").glob("offline-run-*")), "no offline W&B run"
    out = train(tmp_path, "logger=tensorboard", "run_name=tb")
    assert out.returncode == 0, out.stderr
    events = list((tmp_path / "tb" / "logs").rglob("events.out.tfevents.*"))
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logged = EventAccumulator(str(events[0].parent), size_guidance={"tensors": 0}).Reload()
    config = logged.Tensors("config/text_summary")[0].tensor_proto.string_val[0].decode()
    assert "    task:\n      name: left\n" in config and "run_name: tb" in config  # the run's config, as W&B keeps it
    out = train(tmp_path, "logger=csv", "run_name=tb", "train.episodes=8", "train.resume=true")  # another logger
    assert out.returncode == 0, out.stderr
    assert f"{tmp_path / 'tb'} finished at episode " in out.stdout and ": continuing it to this budget" in out.stdout
    assert f"note: {tmp_path / 'tb'} logged with logger=tensorboard up to episode " in out.stdout
    assert list((tmp_path / "tb" / "logs").rglob("*.csv"))


def test_wandb_online_without_credentials_is_one_line_and_starts_nothing(tmp_path, monkeypatch):
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc from `wandb login`, no W&B settings
    monkeypatch.setenv("NETRC", str(tmp_path / "netrc"))
    out = train(tmp_path, "logger=wandb", "logger.mode=online", "run_name=wb")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "`wandb login` or WANDB_API_KEY=<key>, or pass logger.mode=offline" in out.stderr, out.stderr[-2000:]
    run = tmp_path / "wb"
    assert not (run / "run.json").exists() and not (run / "episodes.csv").exists()  # so a rerun simply starts
    out = train(tmp_path, "logger=wandb", "logger.mode=online", "train.seeds=[0,1]")  # members: theirs removed too
    assert out.returncode == 2 and not list(tmp_path.glob("left_dueling_scratch_seed*")), list(tmp_path.iterdir())
    out = train(tmp_path, "logger=wandb", "logger.mode=offline", "logger.project=a/b", "run_name=wb")
    assert out.returncode == 2 and "W&B refused the run (Invalid project name 'a/b'" in out.stderr  # not a login


def test_bad_input_is_one_clear_line(tmp_path):
    # The config's errors themselves are checked in-process (tests/test_config.py); this is how the CLI shows one.
    out = train_cli(tmp_path, "algo.lr=-1")
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert errors == ["error: algo.lr must be > 0, got -1.0: e.g. algo.lr=0.0005 (the default)"], out.stderr[-2000:]
    assert not list(tmp_path.iterdir())  # the directory Hydra made for the refused command is gone
    out = train_cli(tmp_path, "algo.lrr=1")  # a typo, named before Hydra composes (its error suggests +algo.lrr)
    assert out.returncode == 2 and out.stderr.splitlines() == [
        "error: unknown config key algo.lrr: did you mean algo.lr? (python -m trl_torchrl.train --help lists them)"]


def test_existing_run_is_never_overwritten(tmp_path):
    assert train(tmp_path).returncode == 0
    run = tmp_path / "left_dueling_scratch_seed0"
    before = (run / "episodes.csv").read_bytes()
    out = train(tmp_path)  # finished: nothing to do (a rerun sweep skips it)
    assert out.returncode == 0 and "already finished (see its eval.json): skipping; use run_name=" in out.stdout
    evaluated = (run / "eval.json").read_bytes()
    out = train(tmp_path, "train.resume=true")  # asked to resume within the budget it has done: nothing to do either
    assert out.returncode == 0 and "already finished" in out.stdout
    assert (run / "eval.json").read_bytes() == evaluated and (run / "episodes.csv").read_bytes() == before
    meta = json.loads((run / "run.json").read_text())
    meta["status"] = "running"  # as if killed part-way
    (run / "run.json").write_text(json.dumps(meta))
    out = train(tmp_path)
    assert out.returncode == 2 and "already holds a run: pass train.resume=true" in out.stderr
    assert (run / "episodes.csv").read_bytes() == before


def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    assert train(tmp_path, "train.episodes=2").returncode == 0
    last = tmp_path / "left_dueling_scratch_seed0" / "checkpoints" / "last.pt"
    last.write_bytes(b"not a checkpoint")
    out = train(tmp_path, "train.resume=true", "train.episodes=200")  # continued to a larger budget: it must load
    assert out.returncode == 2 and "is corrupt or not a torch file" in out.stderr
    assert last.read_bytes() == b"not a checkpoint"


def test_help_lists_the_groups():
    out = cli("trl_torchrl.train", "--help")
    assert out.returncode == 0
    for group in ("task: left, right, straight", "algo: dqn, dueling", "logger: csv, tensorboard, wandb"):
        assert group in out.stdout, out.stdout


def test_terminal_timeouts_reach_the_replay_buffer(tmp_path):
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from trl_torchrl.learn.checkpointer import load_state

    def stored(name, *overrides):
        out = train(tmp_path, f"run_name={name}", "env.backend=highway", "env.duration=3", *overrides)
        assert out.returncode == 0, out.stderr[-2000:]
        buffer = ReplayBuffer(storage=LazyTensorStorage(15000))
        load_state(buffer, torch.load(tmp_path / name / "checkpoints/last.pt", weights_only=False)["buffer"])
        return buffer[:]

    default = stored("bootstrap", "recipe=paper")
    timed = stored("timed", "env.time_feature=true", "algo.bootstrap_timeouts=false")
    # 3 s scenes time out often: in the paper's recipe those transitions bootstrap (done, not terminated) ...
    assert (default["next", "done"] & ~default["next", "terminated"]).any()
    # ... and with bootstrap_timeouts=false every episode end is terminal; the clock is in the observation.
    assert (timed["next", "done"] == timed["next", "terminated"]).all() and timed["next", "done"].any()
    assert timed["observation"].shape[-2:] == (15, 6) and default["observation"].shape[-2:] == (15, 5)


def test_async_workers_act_on_the_learners_schedule(tmp_path):
    # the exploration schedule lives in the learner; the workers' policy copies only follow it through the weight
    # sync: with epsilon at 0 after 4 steps, workers that kept their own copy would act at random throughout
    out = train(tmp_path, "task=right", "env.backend=highway", "env.num_workers=2", "env.collector=async",
                "train.episodes=10", "train.eval_every=0", "algo.exploration.steps=4", "algo.exploration.eps_end=0.0")
    assert out.returncode == 0, out.stderr[-2000:]
    episodes = rows(tmp_path / "right_dueling_scratch_seed0" / "episodes.csv")
    assert len(episodes) == 10 and all(1 <= int(r["length"]) <= 5 for r in episodes)
    assert all(float(r["frac_random"]) == 0.0 for r in episodes[4:])


def test_a_network_that_saw_velocity_changes_is_evaluated_with_them(tmp_path):
    from trl_torchrl.evaluation import checkpoint_episodes

    out = train(tmp_path, "env.velocity_change=true", "run_name=dv", "train.episodes=2")
    assert out.returncode == 0, out.stderr[-2000:]
    last = tmp_path / "dv" / "checkpoints" / "last.pt"
    weights = torch.load(last, weights_only=False)["qnet"]
    assert {w.shape[-1] for k, w in weights.items() if k.endswith("embed.0.weight")} == {8}  # 5 + 2 + the clock
    # the checkpoint's env settings rebuild the env that gives the network its 8 features per row
    for backend in ("highway", "batched"):
        episodes, record = checkpoint_episodes(last, "left", 2, backend)
        assert len(episodes) == 2 and record["task"] == "left"


def test_video_of_a_checkpoint_plays_the_env_it_was_trained_on(tmp_path):
    assert train(tmp_path, "env.time_feature=true", "run_name=timed", "train.episodes=2").returncode == 0
    gif = tmp_path / "timed.gif"
    from trl_torchrl.apps import video

    # in this process: the command's GIF is what is tested, not its process start
    video.main(["--task", "left", "--checkpoint", str(tmp_path / "timed" / "checkpoints" / "best.pt"),
                "--out", str(gif)])
    assert gif.stat().st_size > 0


# -- the parts of the loop, in-process ----------------------------------------------------------------------------
def composed(tmp_path, *overrides: str):
    from hydra import compose, initialize_config_dir

    from trl_torchrl.train import CONFIG_PATH

    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        return compose("config", overrides=[f"runs_dir={tmp_path}", *TINY, "env.backend=highway", *overrides])


def collect(s, n: int) -> None:
    """n transitions of the run's collector (one highway-env worker) into its replay buffer."""
    for i, data in enumerate(s.collector, 1):
        s.learner.buffer.extend(data.reshape(-1).select("observation", "action", "next"))
        if i == n:
            return


def test_replay_batch_makes_time_outs_terminal_unless_they_bootstrap():
    from tensordict import TensorDict

    from trl_torchrl.learn.update import REPLAY_KEYS, replay_batch

    done, terminated = torch.tensor([[True], [True], [False]]), torch.tensor([[True], [False], [False]])
    data = TensorDict({"observation": torch.zeros(3, 2), "action": torch.zeros(3), "speed": torch.ones(3),
                       "next": {"observation": torch.ones(3, 2), "reward": torch.ones(3, 1), "done": done,
                                "terminated": terminated}}, [3])
    kept = replay_batch(data, bootstrap_timeouts=True)
    assert set(kept.keys(True, True)) == set(REPLAY_KEYS) and torch.equal(kept["next", "terminated"], terminated)
    timed = replay_batch(data, bootstrap_timeouts=False)
    assert torch.equal(timed["next", "terminated"], done)
    assert torch.equal(data["next", "terminated"], terminated)  # the collector's batch is left as it was


def test_learner_counts_its_updates_and_samples_max_q(tmp_path):
    from trl_torchrl.learn.update import MAX_Q_EVERY
    from trl_torchrl.train import build_single
    from trl_torchrl.runs import RunDir

    cfg = composed(tmp_path, "algo.lr_end=1e-4", "algo.lr_decay_updates=40")
    s = build_single(cfg, RunDir(tmp_path / "run"), None, torch.device("cpu"))
    collect(s, 4)
    before = {k: v.clone() for k, v in s.learner.qnet.state_dict().items()}
    counters = {"updates": 5}
    losses, max_q = s.learner.update(2 * MAX_Q_EVERY, counters)
    s.collector.shutdown()
    # the last update is number 21 of a linear decay from 5e-4 to 1e-4 over 40: halfway
    assert s.learner.optim.param_groups[0]["lr"] == pytest.approx(3e-4)
    assert counters["updates"] == 5 + 2 * MAX_Q_EVERY and len(losses) == 2 * MAX_Q_EVERY and len(max_q) == 2
    assert all(loss >= 0 for loss in losses) and all(torch.isfinite(torch.tensor(max_q)))
    assert any(not torch.equal(before[k], v) for k, v in s.learner.qnet.state_dict().items())


def test_build_single_restores_what_save_last_wrote(tmp_path):
    from trl_torchrl import checkpoint
    from trl_torchrl.train import build_single
    from trl_torchrl.runs import RunDir

    cfg, run, cpu = composed(tmp_path), RunDir(tmp_path / "run"), torch.device("cpu")
    s = build_single(cfg, run, None, cpu)
    assert s.c["frames"] == s.c["updates"] == s.c["episodes"] == 0 and len(s.learner.buffer) == 0
    collect(s, 4)
    s.learner.update(3, s.c)
    s.exploration.step(40)
    s.c.update(frames=4, episodes=2)
    s.save_last()
    s.collector.shutdown()
    ckpt = checkpoint.load(run.last)
    r = build_single(cfg, run, ckpt, cpu)
    r.collector.shutdown()
    assert r.c == s.c and len(r.learner.buffer) == 4 and r.learner.updater.counter == s.learner.updater.counter
    assert r.exploration.eps == s.exploration.eps < s.cfg.algo.exploration.eps_init
    for k, v in s.learner.qnet.state_dict().items():
        assert torch.equal(r.learner.qnet.state_dict()[k], v), k
    assert torch.equal(torch.get_rng_state(), ckpt["rng"]["torch"])  # the RNG goes on where the run stopped


def test_the_csv_rewind_keeps_the_rows_up_to_the_resume_step(tmp_path):
    from trl_torchrl.builders import rewind_csv_scalars

    (tmp_path / "train").mkdir()
    (tmp_path / "train" / "episode.csv").write_text("4,1.0\n8,2.0\n12,3.0\n1")  # the last row cut short by a stop
    (tmp_path / "eval.csv").write_text("8,0.5\n")
    rewind_csv_scalars(tmp_path, 8)
    assert (tmp_path / "train" / "episode.csv").read_text() == "4,1.0\n8,2.0\n"
    assert (tmp_path / "eval.csv").read_text() == "8,0.5\n"


def test_the_logged_speeds_leave_out_the_first_batch_the_first_update_and_evaluations(monkeypatch):
    from trl_torchrl.learn import episodes

    clock = iter([100.0, 210.0])  # the first batch in at t=100 (after a minute of compiling), then 30 s + 20 s + 60 s
    monkeypatch.setattr(episodes.time, "perf_counter", lambda: next(clock))
    logged = {}

    class Scalars:  # where the speeds go: the logger's part that is used
        def log_metrics(self, metrics, step):
            logged.update(metrics)

    speed = episodes.Speed()
    speed.collected(64)  # batch 1: the clock starts here
    assert speed.log(Scalars(), frames=64) == 0.0 and logged == {}  # an episode ending in it logs no rate yet
    speed.updated(30.0, 64)  # the first update call (tracing a compiled update): not counted, in either rate
    speed.updated(2.0, 64)
    speed.left_out(20.0)  # an evaluation (with its video): not training, in neither rate
    speed.collected(64 + 60 * 300)
    assert speed.log(Scalars(), frames=64 + 60 * 300) == 300.0
    assert logged == {"time/env_steps_per_s": 300.0, "time/updates_per_s": 32.0}


def test_several_members_write_one_line_per_evaluation_point():
    from trl_torchrl.learn.progress import EvalLines

    def m(success, collision, ret):
        return {"success_rate": success, "collision_rate": collision, "return": ret}

    lines = []
    one = EvalLines(lines.append, 1)
    one.add(3, 500, m(0.7, 0.2, 6.0))
    assert lines == ["seed 3 episode 500: eval success 0.70 collision 0.20 return 6.00"]
    lines.clear()
    three = EvalLines(lines.append, 3)
    three.add(0, 500, m(0.6, 0.3, 5.0))
    three.add(1, 500, m(0.8, 0.1, 7.0))
    three.add(0, 1000, m(0.9, 0.1, 8.0))  # member 0 is ahead: its next point waits for the others
    assert lines == []
    three.add(2, 500, m(0.7, 0.2, 6.0))
    assert lines == ["episode 500: eval success 0.70 (0.60-0.80) collision 0.20 (0.10-0.30) return 6.00 (5.00-7.00): "
                     "mean (range) of 3 seeds"]
    three.flush()  # the others ended before episode 1000 (a budget in env steps)
    assert lines[1:] == ["episode 1000: eval success 0.90 (0.90-0.90) collision 0.10 (0.10-0.10) return 8.00 "
                         "(8.00-8.00): mean (range) of 1 of the 3 seeds"]
