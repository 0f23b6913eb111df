"""Write one episode to a GIF (or MP4 where imageio has ffmpeg), with every simulation frame, to see the ego
yield and turn.

    python -m trl_torchrl.apps.video --task left --out left.gif                      # always accelerate
    python -m trl_torchrl.apps.video --task left --checkpoint runs/<run>/checkpoints/best.pt --out left.gif
"""

from __future__ import annotations

import argparse

import torch

from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import make_env
from trl_torchrl.learn.video import record_episode
from trl_torchrl.transfer import load_expert


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m trl_torchrl.apps.video",
                                     description="Write one intersection episode to a GIF.")
    parser.add_argument("--task", default="left")
    parser.add_argument("--checkpoint", help="a trl-torchrl checkpoint (default: always accelerate)")
    parser.add_argument("--seed", type=int, default=0, help="scene stream seed (episode 0 of it is played)")
    parser.add_argument("--out", default="episode.gif")
    args = parser.parse_args(argv)
    policy, action, overrides = None, "accel", {}
    if args.checkpoint:
        env_cfg = checkpoint.load(args.checkpoint)["config"]["env"]
        action, overrides = env_cfg["action"], env_overrides_from(env_cfg)  # the scene the agent was trained on
        probe = make_env(args.task, action=action, **overrides)
        policy, _ = load_expert(args.checkpoint, probe, action, torch.device("cpu"))
        probe.close()
    print(record_episode(args.task, args.out, policy, seed=args.seed, action=action, **overrides))


if __name__ == "__main__":
    main()
