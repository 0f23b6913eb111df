"""Command-line tools on top of the library: they may import any layer; nothing in the library imports them. Here:
the argument types they share with the benchmark scripts."""

from __future__ import annotations

import argparse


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
