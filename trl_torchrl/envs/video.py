"""One episode written to a GIF (or MP4 where imageio has ffmpeg) with every simulation frame, to see the ego
yield and turn. The command line (a checkpoint's policy in the env it was trained on) is `trl_torchrl.apps.video`.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from trl_torchrl.envs import make_env


class _FrameSink:
    """Stands in for gymnasium's RecordVideo in highway-env's hook for intermediate frames."""

    def __init__(self, env) -> None:
        self.env, self.frames = env, []

    def _capture_frame(self) -> None:
        self.frames.append(self.env.render())


def record_episode(task: str, path: str | Path, policy: TensorDictModuleBase | None = None, seed: int = 0,
                   action: str = "accel", max_steps: int = 100, **overrides) -> dict:
    """Run one episode (greedy `policy`, or always the highest action) and write its frames to `path`."""
    env = make_env(task, seed=seed, action=action, render_mode="rgb_array", **overrides)
    gym_env = env.base_env.gym_env
    sink = _FrameSink(gym_env)
    n_actions = int(env.action_spec.space.n)
    if policy is None:
        def policy(td):
            return td.set("action", torch.tensor(n_actions - 1))
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.reset()
        gym_env.set_record_video_wrapper(sink)
        sink._capture_frame()
        for _ in range(max_steps):
            td = env.step(policy(td))
            sink._capture_frame()
            if td["next", "done"].item():
                break
            td = td["next"]
    fps = gym_env.config["simulation_frequency"]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, [np.asarray(f) for f in sink.frames], duration=1000 / fps, loop=0)
    env.close()
    nxt = td["next"]
    return {"frames": len(sink.frames), "crashed": bool(nxt["crashed"]), "arrived": bool(nxt["arrived"]),
            "path": str(path)}
