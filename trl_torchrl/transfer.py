"""Loading and checking an expert (a network trained on a source task); `runs.find_expert` finds one.

The lookup rule for `transfer.source=<task>`: among the runs under `runs_dir` whose `run.json` says
`status: finished`, `task: <task>`, the same algo and no transfer of their own (trained from scratch), take the one
with the student's seed if there is one (so a sweep over seeds pairs expert and student seeds, whatever order the
jobs finished in), else the one that finished last, and use its `checkpoints/best.pt` (best greedy evaluation
success). `transfer.experts_dir` says where to search (default: `runs_dir`); `transfer.checkpoint=<path>` skips the
lookup.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictSequential
from torchrl.envs import EnvBase

from trl_torchrl import checkpoint
from trl_torchrl.modules import make_greedy_policy, make_qnet, net_config
from trl_torchrl.runs import ExpertError


def env_specs(env: EnvBase, action: str) -> dict[str, Any]:
    """What an expert must share with a target env: observation shape, number of actions, action space."""
    obs_shape = env.observation_spec["observation"].shape[len(env.batch_size):]
    return {"observation_shape": list(obs_shape), "n_actions": int(env.action_spec.space.n), "action": action}


def online_weights(ckpt: dict[str, Any], path: Path) -> dict[str, torch.Tensor]:
    """The online network of an `algo.average` run's last.pt, whose `qnet` is the weights' moving average: a single
    run saves it as `qnet_online`, a member of a stacked run holds it flat in its learner state."""
    if "qnet_online" in ckpt:
        return ckpt["qnet_online"]
    learner = ckpt.get("learner", {})
    if "average" not in learner:
        raise ExpertError(f"{path} holds no online network beside its qnet (only an algo.average run's last.pt does; "
                          "elsewhere the qnet is the online network): drop --online")
    sizes = [ckpt["qnet"][n].numel() for n in learner["names"]]
    return {n: t.view_as(ckpt["qnet"][n]) for n, t in zip(learner["names"], learner["params"].split(sizes))}


def load_expert(path: str | Path, env: EnvBase, action: str, device: torch.device, online: bool = False
                ) -> tuple[TensorDictSequential, dict[str, Any]]:
    """The expert's frozen greedy policy and its record (path, hash, algo, task, net config); `online`: the online
    network of an `algo.average` run instead of its saved average."""
    path = Path(path)
    ckpt = checkpoint.load(path, map_location=device)
    if "qnet" not in ckpt or "specs" not in ckpt:
        raise ExpertError(f"{path} holds no network: point transfer.checkpoint at a checkpoints/best.pt or last.pt")
    want, have = env_specs(env, action), ckpt["specs"]
    if want != have:
        diff = ", ".join(f"{k}: expert {have.get(k)} vs target {want[k]}" for k in want if have.get(k) != want[k])
        raise ExpertError(f"expert {path} does not fit the target env ({diff}): train the expert with the same "
                          "env settings (env.action, recipe, observation config) or pick a matching checkpoint")
    net = net_config(ckpt["config"]["algo"])  # older checkpoints: the defaults of the keys they predate
    qnet = make_qnet(obs_shape=have["observation_shape"], n_actions=have["n_actions"], **net)
    qnet.load_state_dict(online_weights(ckpt, path) if online else ckpt["qnet"])
    qnet.to(device)
    policy = make_greedy_policy(qnet, env.action_spec_unbatched.to(device))  # any batch of scenes
    policy.requires_grad_(False)
    policy.eval()
    record = {"path": str(path.resolve()), "sha256": checkpoint.sha256(path), **net,
              "task": ckpt["config"]["task"]["name"]}
    return policy, record
