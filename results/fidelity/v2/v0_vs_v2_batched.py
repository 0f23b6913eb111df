"""intersection-v0 against -v2 on the batched backend: the first episode of scenes 0..1999 of stream 0 per cell.

    python results/fidelity/v2/v0_vs_v2_batched.py > results/fidelity/v2/v0_vs_v2_batched.txt   # from the repo root
"""
import sys

import torch

sys.path.insert(0, "benchmarks")
from fidelity import batched_episodes  # noqa: E402

torch.set_num_threads(1)
for task in ("left", "straight", "right"):
    for policy in ("accelerate", "random"):
        r = {v: batched_episodes(task, policy, 2000, version=v) for v in ("v0", "v2")}
        print(f"{task:8s} {policy:10s} " + " | ".join(
            f"{v}: crashed {r[v]['crashed'].mean():.3f} arrived {r[v]['arrived'].mean():.3f} "
            f"length {r[v]['length'].mean():.2f}" for v in r), flush=True)
