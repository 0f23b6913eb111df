"""Scene-level checks of the batched backend that `fidelity.py` does not make.

    python benchmarks/scenes.py [--task left] [--highway-scenes 2000] [--batched-scenes 20000] [--tie-episodes 150]
        [--out scenes.json]

Initial scenes: after reset (initial vehicles, 3 s warm-up, challenger, ego, 20 m clearance), the number of other
vehicles and every vehicle's x, y and speed, highway-env (scenes of stream 0) against the batched backend (scenes
0..n-1 of stream 0): means and two-sample Kolmogorov-Smirnov p-values (values rounded to 1 cm first: float32 and
float64 copies of the same lane coordinate are not ties otherwise).

Yielding ties: highway-env's `RegulatedRoad.respect_priorities` on equal priorities makes the vehicle "behind"
yield, by comparing the two front distances. Over `--tie-episodes` random-action episodes, the share of those
conflicts where the two distances are equal or within 1e-12 m, and who yields then (the second of the pair in the
road's list, on an exact tie): the reason the batched state is float64 with the numba kernel.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from _common import add_overwrite, refuse_overwrite
from highway_env.road.regulation import RegulatedRoad
from scipy import stats

from trl_torchrl.apps import positive_int
from trl_torchrl.envs import TASKS, episode_seed
from trl_torchrl.envs.batched.env import BatchedIntersectionEnv
from trl_torchrl.envs.highway import TaskIntersectionEnv
from trl_torchrl.envs.intersection import highway_config
from trl_torchrl.errors import ArgumentParser


def highway_scenes(task: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Other-vehicle counts [n] and the other vehicles' (x, y, speed) rows."""
    env = TaskIntersectionEnv(config=highway_config(task))
    counts, rows = [], []
    for k in range(n):
        env.reset(seed=episode_seed(0, k))
        others = [v for v in env.road.vehicles if v is not env.vehicle]
        counts.append(len(others))
        rows += [(v.position[0], v.position[1], v.speed) for v in others]
    return np.asarray(counts), np.asarray(rows)


def batched_scenes(task: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    env = BatchedIntersectionEnv(task, batch_size=n, seed=0)
    sim = env.sim
    scenes = torch.arange(n)
    sim.reset(scenes, env.scene_keys(scenes))
    st = sim.state
    alive = st.alive.clone()
    alive[:, 0] = False  # the ego
    b, m = alive.nonzero(as_tuple=True)
    rows = torch.stack([st.x[b, m], st.y[b, m], st.speed[b, m]], 1).double().numpy()
    return alive.sum(1).numpy(), rows


def compare_scenes(task: str, n_hw: int, n_bt: int) -> dict:
    (c_hw, r_hw), (c_bt, r_bt) = highway_scenes(task, n_hw), batched_scenes(task, n_bt)
    out = {"highway_scenes": n_hw, "batched_scenes": n_bt,
           "vehicles": {"highway": float(c_hw.mean()), "batched": float(c_bt.mean()),
                        "ks_p": float(stats.ks_2samp(c_hw, c_bt).pvalue)}}
    for k, name in enumerate(("x", "y", "speed")):
        a, b = np.round(r_hw[:, k], 2), np.round(r_bt[:, k], 2)
        out[name] = {"highway": float(a.mean()), "batched": float(b.mean()), "ks_p": float(stats.ks_2samp(a, b).pvalue)}
    return out


def yielding_ties(task: str, episodes: int) -> dict:
    calls: list[tuple[float, float, bool]] = []
    respect = RegulatedRoad.respect_priorities

    def recording(v1, v2):
        loser = respect(v1, v2)
        if v1.lane.priority == v2.lane.priority:
            calls.append((v1.front_distance_to(v2), v2.front_distance_to(v1), loser is v1))
        return loser

    RegulatedRoad.respect_priorities = staticmethod(recording)
    try:
        env = TaskIntersectionEnv(config=highway_config(task))
        rng = np.random.default_rng(5)
        for k in range(episodes):
            env.reset(seed=episode_seed(11, k))
            for _ in range(int(env.config["duration"])):
                _, _, terminated, truncated, _ = env.step(int(rng.integers(3)))
                if terminated or truncated:
                    break
    finally:
        RegulatedRoad.respect_priorities = staticmethod(respect)
    a = np.asarray(calls, dtype=float)
    gap = np.abs(a[:, 0] - a[:, 1])
    exact, near = gap == 0, gap <= 1e-12
    return {"episodes": episodes, "equal_priority_conflicts": len(a), "exact_tie_share": float(exact.mean()),
            "within_1e-12_share": float(near.mean()), "within_0.1_share": float((gap <= 0.1).mean()),
            "first_yields_on_exact_ties": float(a[exact, 2].mean()) if exact.any() else None,
            "first_yields_on_other_near_ties": float(a[near & ~exact, 2].mean()) if (near & ~exact).any() else None,
            "first_yields_otherwise": float(a[~near, 2].mean())}


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--highway-scenes", type=positive_int, default=2000)
    parser.add_argument("--batched-scenes", type=positive_int, default=20000)
    parser.add_argument("--tie-episodes", type=positive_int, default=150)
    parser.add_argument("--out", default="", help="write the numbers as JSON here")
    add_overwrite(parser)
    args = parser.parse_args()
    refuse_overwrite([args.out] if args.out else [], args.overwrite)
    torch.set_num_threads(1)
    report = {"settings": vars(args), "initial_scenes": compare_scenes(args.task, args.highway_scenes,
                                                                      args.batched_scenes)}
    for name, m in report["initial_scenes"].items():
        if isinstance(m, dict):
            print(f"initial {name:8s}: highway {m['highway']:8.3f}  batched {m['batched']:8.3f}  KS p {m['ks_p']:.3f}")
    report["yielding_ties"] = ties = yielding_ties(args.task, args.tie_episodes)
    print(f"yielding ties over {ties['equal_priority_conflicts']} equal-priority conflicts: exact "
          f"{ties['exact_tie_share']:.1%}, within 1e-12 m {ties['within_1e-12_share']:.1%} (0.1 m: "
          f"{ties['within_0.1_share']:.1%}); the first of the pair yields on exact ties "
          f"{ties['first_yields_on_exact_ties']}, on the other near-ties {ties['first_yields_on_other_near_ties']}, "
          f"otherwise {ties['first_yields_otherwise']:.2f}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
