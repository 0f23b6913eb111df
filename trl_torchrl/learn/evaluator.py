"""Greedy evaluation during and after training, logged as eval/... and eval/final/... (with a video of one episode
where asked), keeping the best network in best.pt."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.record.loggers import Logger

from trl_torchrl import checkpoint
from trl_torchrl.evaluation import run_episodes, split_episodes, summarize
from trl_torchrl.learn.video import EvalVideo
from trl_torchrl.runs import RunDir


class EvalEnvs:
    """The evaluation envs of a run, built on first use: those of the evaluations during training on `during`, the
    final one's on `final` (each "highway": the highway-env env, `highway` if given; "batched": one env of n scenes,
    all n episodes stepped together). Each evaluation reseeds its env, so members can share them. `make(n,
    backend)` returns a picklable function that builds such an env; a final evaluation in highway-env shares its
    scenes out over `final_workers` processes (`split_episodes`)."""

    def __init__(self, during: str, final: str, make: Callable[[int, str], Callable[[], EnvBase]],
                 highway: EnvBase | None = None, final_workers: int = 1) -> None:
        self.during, self.final, self._make, self.highway = during, final, make, highway
        self.final_workers = final_workers
        self._batched: dict[int, EnvBase] = {}

    def episodes(self, policy: TensorDictModuleBase, n: int, final: bool = False) -> list[dict]:
        """`n` greedy episodes of `policy` on the fixed evaluation scenes."""
        env = self(n, final)
        # a spawned worker first pays a fresh interpreter's imports: give each ten episodes at least
        workers = min(self.final_workers, n // 10)
        if final and self.final == "highway" and workers > 1:
            return split_episodes(env, self._make(1, "highway"), policy, n, workers)
        return run_episodes(env, policy, n)

    def __call__(self, n: int, final: bool = False) -> EnvBase:
        if (self.final if final else self.during) != "batched":
            if self.highway is None:
                self.highway = self._make(1, "highway")()
            return self.highway
        if n not in self._batched:
            self._batched[n] = self._make(n, "batched")()
        return self._batched[n]

    def close(self) -> None:
        for env in [*self._batched.values(), *([self.highway] if self.highway is not None else [])]:
            env.close()


class Evaluator:
    """`evaluator(n, counters)` plays `n` greedy episodes of `policy` on the fixed evaluation scenes
    (`envs.episodes`; `final=True`: the final evaluation's); logs `eval/...` (the final one `eval/final/...`) at
    `counters["frames"]`; and writes `best.pt` (`best_payload()` plus the metrics) when the (success, return) pair
    is at least the best so far, which it tracks in `counters`. With a `video`, every
    `video.every`-th evaluation during training (counted from this evaluator's start) and the final one also log
    a video of one greedy episode, never twice at one frame count."""

    def __init__(self, policy: TensorDictModuleBase, logger: Logger, run: RunDir, best_payload: Callable[[], dict],
                 envs: EvalEnvs, video: EvalVideo | None = None) -> None:
        self.policy, self.logger, self.run, self.best_payload, self.envs = policy, logger, run, best_payload, envs
        self.video, self.evaluations, self.video_frames = video, 0, None

    def __call__(self, n: int, counters: dict[str, Any], final: bool = False) -> dict[str, Any]:
        metrics = summarize(self.envs.episodes(self.policy, n, final))
        prefix = "eval/final/" if final else "eval/"  # other scenes, often another backend: a series of its own
        self.logger.log_metrics({prefix + k: v for k, v in metrics.items()}, step=counters["frames"])
        if not final:
            self.evaluations += 1
        due = self.video is not None and (final or self.evaluations % self.video.every == 0)
        if due and counters["frames"] != self.video_frames:  # a final right after an evaluation would repeat it
            self.video(self.policy, self.logger, counters["frames"])
            self.video_frames = counters["frames"]
        if (metrics["success_rate"], metrics["return"]) >= (counters["best_success"], counters["best_return"]):
            counters["best_success"], counters["best_return"] = metrics["success_rate"], metrics["return"]
            checkpoint.save(self.run.best, {**self.best_payload(), "eval": metrics, "counters": dict(counters)})
        return metrics
