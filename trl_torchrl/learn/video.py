"""Episodes rendered in highway-env with every simulation frame, to see the ego yield and turn: written to a GIF
(or MP4 where imageio has ffmpeg) by `record_episode` (the command line is `trl_torchrl.apps.video`), or logged to
the run's logger at evaluations by `EvalVideo` (W&B media, TensorBoard's video, a GIF under the CSV logger's
directory).

The videos are GIFs encoded here with imageio: TorchRL's `VideoRecorder` hands its frames to `Logger.log_video`,
which needs moviepy (W&B, TensorBoard) or torchcodec (CSV's MP4), and it records the frames a TorchRL env returns,
one per decision, while highway-env draws the frames between decisions through its own hook.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.record.loggers import Logger
from torchrl.record.loggers.csv import CSVLogger
from torchrl.record.loggers.tensorboard import TensorboardLogger
from torchrl.record.loggers.wandb import WandbLogger

from trl_torchrl.envs import highway_config, make_env

VIDEO_SIZE = 300  # pixels a side of the dashboards' frames: highway-env's view, scaled down (the app keeps 600)


class _FrameSink:
    """Stands in for gymnasium's RecordVideo in highway-env's hook for the frames between decisions."""

    def __init__(self, env) -> None:
        self.env, self.frames = env, []

    def _capture_frame(self) -> None:
        self.frames.append(np.asarray(self.env.render()))


def render_episode(env: EnvBase, policy: TensorDictModuleBase | None = None, max_steps: int = 100
                   ) -> tuple[list[np.ndarray], TensorDictBase]:
    """Play the next episode of `env` (highway backend, `render_mode="rgb_array"`) greedily with `policy` (default:
    always the highest action); returns every simulation frame (H x W x 3) and the last step's tensordict."""
    gym_env = env.base_env.gym_env
    if policy is None:
        n_actions = int(env.action_spec.space.n)

        def policy(td):
            return td.set("action", torch.tensor(n_actions - 1))
    device = next(policy.parameters()).device if isinstance(policy, torch.nn.Module) else env.device
    sink = _FrameSink(gym_env)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.reset()
        gym_env.set_record_video_wrapper(sink)  # the frames inside each step
        sink._capture_frame()
        for _ in range(max_steps):
            td = env.step(policy(td.to(device)).to(env.device))
            sink._capture_frame()  # each step's last frame, which highway-env leaves to render()
            if td["next", "done"].item():
                break
            td = td["next"]
    return sink.frames, td


def fps_of(env: EnvBase) -> int:
    """Real time: one video frame per simulation frame."""
    return int(env.base_env.gym_env.config["simulation_frequency"])


def encode_gif(frames: list[np.ndarray], fps: int) -> bytes:
    return imageio.mimwrite("<bytes>", frames, format="GIF", duration=1000 / fps, loop=0)


def record_episode(task: str, path: str | Path, policy: TensorDictModuleBase | None = None, seed: int = 0,
                   action: str = "accel", max_steps: int = 100, **overrides) -> dict:
    """Run one episode (episode 0 of the stream `seed`) and write its frames to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)  # before the episode: a folder that cannot be made fails at once
    env = make_env(task, seed=seed, action=action, render_mode="rgb_array", **overrides)
    frames, last = render_episode(env, policy, max_steps)
    imageio.mimsave(path, frames, duration=1000 / fps_of(env), loop=0)
    env.close()
    nxt = last["next"]
    return {"frames": len(frames), "crashed": bool(nxt["crashed"]), "arrived": bool(nxt["arrived"]),
            "path": str(path)}


def log_video(logger: Logger, name: str, gif: bytes, size: tuple[int, int], step: int) -> None:
    """Log an encoded GIF of frames of `size` (height, width) as `name` at `step`: W&B media, a TensorBoard image
    summary (what SummaryWriter.add_video writes), or `<log_dir>/videos/<name>_<step>.gif` (CSVExperiment's
    layout for its videos)."""
    if isinstance(logger, WandbLogger):
        import wandb

        logger.log_metrics({name: wandb.Video(io.BytesIO(gif), format="gif")}, step=step)
    elif isinstance(logger, TensorboardLogger):
        from tensorboard.compat.proto.summary_pb2 import Summary

        image = Summary.Image(height=size[0], width=size[1], colorspace=3, encoded_image_string=gif)
        logger.experiment.file_writer.add_summary(Summary(value=[Summary.Value(tag=name, image=image)]), step)
    elif isinstance(logger, CSVLogger):
        path = Path(logger.experiment.log_dir) / "videos" / f"{name}_{step}.gif"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(gif)
    else:
        raise TypeError(f"no video logging for {type(logger).__name__}: use the csv, tensorboard or wandb logger")


def video_env(task: str, seed: int, action: str = "accel", size: int = VIDEO_SIZE, **overrides) -> EnvBase:
    """The highway-env env of `task` that renders square frames of `size` pixels: highway-env's view, scaled."""
    view = highway_config(task, action)
    return make_env(task, seed=seed, action=action, render_mode="rgb_array",
                    **{**overrides, "screen_width": size, "screen_height": size,
                       "scaling": view["scaling"] * size / view["screen_width"]})


class EvalVideo:
    """`video(policy, logger, step)` logs one greedy episode of `policy`, every simulation frame, as `eval/video`
    at `step`. `make_env()` builds the rendering env, seeded with the evaluation stream: each video plays its first
    scene, so successive videos show the same scene as the agent learns. `every`: the evaluator records at every
    `every`-th evaluation during training, and at the final one."""

    def __init__(self, every: int, make_env: Callable[[], EnvBase]) -> None:
        self.every, self.make_env = every, make_env

    def __call__(self, policy: TensorDictModuleBase, logger: Logger, step: int) -> None:
        env = self.make_env()  # built per video: a pygame surface held between evaluations would only take memory
        frames, _ = render_episode(env, policy)
        fps = fps_of(env)
        env.close()
        log_video(logger, "eval/video", encode_gif(frames, fps), frames[0].shape[:2], step)
