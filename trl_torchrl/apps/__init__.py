"""Command-line tools on top of the library: they may import any layer; nothing in the library imports them. Here:
the argument types they share with the benchmark scripts."""

from __future__ import annotations

import argparse
import os


def seed_list(text: str) -> list[int]:
    """argparse type of --seeds: '0-9' (a range, both ends in) or '0,1,2' -> a list of seeds."""
    try:
        if "-" in text:
            lo, hi = map(int, text.split("-"))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(s) for s in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"{text!r} names no seeds: give a range such as 0-9 or a list such as 0,1,2")
    return seeds


def _int(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}: give a whole number >= {low}")
    return value


def positive_int(text: str) -> int:
    """argparse type of a count (episodes, steps, members, rounds): a whole number >= 1."""
    return _int(text, 1, "a count")


def non_negative_int(text: str) -> int:
    """argparse type of an offset, a seed or a count that may be 0 (0: none): a whole number >= 0."""
    return _int(text, 0, "a seed, an offset or a count")


def _unit(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}: give a number in [0, 1]")
    return value


def fraction(text: str) -> float:
    """argparse type of a rate such as a success threshold: a number in [0, 1]."""
    return _unit(text, "a rate")


def discount(text: str) -> float:
    """argparse type of a discount factor gamma: a number in [0, 1]."""
    return _unit(text, "a discount factor")


def device(text: str) -> str:
    """argparse type of --device: a torch device this machine has (cpu, cuda, cuda:1 where there are two, ...)."""
    import torch

    try:
        dev = torch.device(text)
    except RuntimeError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a torch device: give cpu or cuda[:index]") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise argparse.ArgumentTypeError(f"{text!r}: torch sees no CUDA device here: give cpu")
    if dev.type == "cuda" and (dev.index or 0) >= torch.cuda.device_count():
        raise argparse.ArgumentTypeError(f"{text!r}: torch sees {torch.cuda.device_count()} CUDA device(s) here: give "
                                         "cuda:0 up to the last")
    if dev.type not in ("cpu", "cuda"):
        raise argparse.ArgumentTypeError(f"{text!r}: give cpu or cuda[:index]")
    return text


def kernel_list(text: str) -> list[str]:
    """argparse type of comma-separated frame kernels of the batched backend."""
    from trl_torchrl.envs import KERNELS

    kernels = [k for k in text.split(",") if k]
    unknown = [k for k in kernels if k not in KERNELS]
    if unknown or not kernels:
        raise argparse.ArgumentTypeError(f"{text!r}: give some of {', '.join(KERNELS)}, comma-separated")
    return kernels


def existing_file(text: str) -> str:
    """argparse type of an input file that must be there (checked before any work starts)."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"no file {text}: check the path, or make it first")
    return text


def count_list(text: str) -> list[int]:
    """argparse type of comma-separated counts, e.g. batch sizes '1,64,1024' (each >= 1)."""
    return [positive_int(x) for x in text.split(",")]
