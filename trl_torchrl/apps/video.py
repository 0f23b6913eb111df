"""Write one episode to a GIF (or MP4 where imageio has ffmpeg), with every simulation frame, to see the ego
yield and turn.

    python -m trl_torchrl.apps.video --task left --out left.gif                      # always accelerate
    python -m trl_torchrl.apps.video --checkpoint runs/<run>/checkpoints/best.pt --out left.gif   # on its own task
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch

from trl_torchrl import checkpoint
from trl_torchrl.checkpoint import CheckpointError
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.learn.video import record_episode
from trl_torchrl.runs import ExpertError
from trl_torchrl.transfer import load_expert


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(prog="python -m trl_torchrl.apps.video",
                            description="Write one intersection episode to a GIF.")
    parser.add_argument("--task", default=None, choices=tuple(TASKS),
                        help="driving task (default: the checkpoint's own; without one, left)")
    parser.add_argument("--checkpoint", help="a trl-torchrl checkpoint (default: always accelerate)")
    parser.add_argument("--seed", type=int, default=0, help="scene stream seed (episode 0 of it is played)")
    parser.add_argument("--out", default="episode.gif", help="where to write (.gif; .mp4 where imageio has ffmpeg)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    args = parser.parse_args(argv)
    suffix = Path(args.out).suffix.lower()
    if suffix not in (".gif", ".mp4"):  # before the episode is played, not after
        parser.error(f"--out {args.out}: give a .gif (or .mp4) file name")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        parser.error(f"--out {args.out}: an .mp4 needs imageio's ffmpeg (pip install imageio-ffmpeg), or write a .gif")
    if Path(args.out).exists() and not args.overwrite:
        parser.error(f"{args.out} exists: pass --overwrite to replace it, or pick another --out")
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: give a scene stream seed >= 0")
    try:
        result = record(args.task, args.out, args.checkpoint, args.seed)
        if result["trained_on"] not in (None, result["task"]):
            print(f"note: the agent was trained on {result['trained_on']}, played here on {result['task']}")
        ending = "collided" if result["crashed"] else "reached the exit" if result["arrived"] else "timed out"
        print(f"{result['path']}: {result['task']}, {result['frames']} frames, the ego {ending}")
    except (CheckpointError, ExpertError, ValueError) as err:  # these name their own fix: one line, no traceback
        fail(str(err))
    except OSError as err:  # --out's folder could not be made (before the episode is played)
        if err.filename is None or not Path(args.out).absolute().is_relative_to(Path(err.filename).absolute()):
            raise
        fail(f"--out {args.out}: cannot make its folder ({err.strerror}: {err.filename}): pick another --out")


def record(task: str | None, out: str, path: str | None, seed: int) -> dict:
    """`record_episode` of the network in checkpoint `path` (None: always accelerate), in the env settings it was
    trained with, on `task` (None: the checkpoint's, or left); also returns `task` and the task it `trained_on`."""
    policy, action, overrides, trained_on = None, "accel", {}, None
    if path:
        config = checkpoint.load(path)["config"]
        env_cfg, trained_on = config["env"], config.get("task", {}).get("name")
        action, overrides = env_cfg["action"], env_overrides_from(env_cfg)  # the scene the agent was trained on
    task = task or trained_on or "left"
    if path:
        probe = make_env(task, action=action, **overrides)
        policy, _ = load_expert(path, probe, action, torch.device("cpu"))
        probe.close()
    return {**record_episode(task, out, policy, seed=seed, action=action, **overrides), "task": task,
            "trained_on": trained_on}


if __name__ == "__main__":
    main()
