"""Statistics for claims over seeds: bootstrap intervals, the interquartile mean, bands around learning curves, the
transfer metrics of Taylor & Stone (2009): jumpstart, asymptotic performance, area ratio, time to threshold, and the
aggregates rliable recommends (Agarwal et al. 2021): IQM over tasks, probability of improvement and performance
profiles, each with a stratified bootstrap CI, and the minimum detectable difference of a comparison.

Every interval is a percentile bootstrap over seeds (runs), the unit that is actually independent; with one seed
there is no interval (NaN), and claims built on it are reported as inconclusive. Aggregates over tasks use the
stratified bootstrap: seeds are resampled within each task (each arm of each task independently), as rliable does.
They are computed with `scipy.stats.bootstrap` (one sample per task and arm, `method="percentile"`), not rliable:
rliable 1.2.0 imports only with `arch<8` and `pandas<3`, and the pinned stack has pandas 3.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats as scipy_stats

N_BOOT = 5000
LEVEL = 0.95
# `seed` of the intervals below: an int starts a fresh generator per interval (the same interval every call); a
# numpy Generator is drawn from in turn, so many intervals in a row continue one stream.
Seed = int | np.random.Generator


def _bounds(boot: np.ndarray, level: float, axis: int | None = None) -> np.ndarray:
    """The percentile interval of the bootstrap draws `boot`; 50 -+ 50 * level is exact at 0.95 (2.5, 97.5), where
    50 * (1 -+ level) is not."""
    return np.percentile(boot, [50 - 50 * level, 50 + 50 * level], axis=axis)


def iqm(x: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50% (robust to one bad seed, less noisy than the median)."""
    x = np.asarray(x, dtype=float)
    return float(scipy_stats.trim_mean(x, 0.25)) if x.size else float("nan")


def bootstrap_ci(x: Sequence[float], n_boot: int = N_BOOT, level: float = LEVEL, seed: Seed = 0
                 ) -> tuple[float, float, float]:
    """(mean, low, high): the mean of `x` and its percentile-bootstrap interval (NaN bounds below 2 values)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    if x.size < 2:
        return float(x.mean()), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boot = x[rng.integers(0, x.size, (n_boot, x.size))].mean(1)
    lo, hi = _bounds(boot, level)
    return float(x.mean()), float(lo), float(hi)


def diff_ci(a: Sequence[float], b: Sequence[float], n_boot: int = N_BOOT, level: float = LEVEL, seed: Seed = 0
            ) -> tuple[float, float, float]:
    """(mean(a) - mean(b), low, high), resampling the two groups independently (NaN bounds if either has < 2)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size == 0 or b.size == 0:
        return float("nan"), float("nan"), float("nan")
    estimate = float(a.mean() - b.mean())
    if a.size < 2 or b.size < 2:
        return estimate, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boot = a[rng.integers(0, a.size, (n_boot, a.size))].mean(1) - b[rng.integers(0, b.size, (n_boot, b.size))].mean(1)
    lo, hi = _bounds(boot, level)
    return estimate, float(lo), float(hi)


def pooled_diff_ci(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], n_boot: int = N_BOOT,
                   level: float = LEVEL, seed: Seed = 0) -> tuple[float, float, float]:
    """The mean over cells of mean(a) - mean(b), for (a, b) per cell, with seeds resampled within each cell (NaN
    bounds if any cell has an arm with < 2 values)."""
    pairs = [(np.asarray(a, dtype=float), np.asarray(b, dtype=float)) for a, b in pairs]
    if not pairs or any(a.size == 0 or b.size == 0 for a, b in pairs):
        return float("nan"), float("nan"), float("nan")
    estimate = float(np.mean([a.mean() - b.mean() for a, b in pairs]))
    if any(a.size < 2 or b.size < 2 for a, b in pairs):
        return estimate, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boot = np.mean([a[rng.integers(0, a.size, (n_boot, a.size))].mean(1)
                    - b[rng.integers(0, b.size, (n_boot, b.size))].mean(1) for a, b in pairs], axis=0)
    lo, hi = _bounds(boot, level)
    return estimate, float(lo), float(hi)


def smooth(x: Sequence[float], window: int) -> np.ndarray:
    """Trailing moving average (shorter at the start), the usual way to draw noisy per-episode curves."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    n = np.minimum(np.arange(1, x.size + 1), window)
    return (c[1:] - c[np.arange(1, x.size + 1) - n]) / n


def curve_band(curves: Sequence[Sequence[float]], n_boot: int = 1000, level: float = LEVEL, seed: Seed = 0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean across seeds of curves cut to the shortest, with a pointwise bootstrap band (NaN for one seed)."""
    n = min(len(c) for c in curves)
    y = np.stack([np.asarray(c, dtype=float)[:n] for c in curves])
    mean = y.mean(0)
    if len(y) < 2:
        return mean, np.full(n, np.nan), np.full(n, np.nan)
    rng = np.random.default_rng(seed)
    boot = y[rng.integers(0, len(y), (n_boot, len(y)))].mean(1)
    lo, hi = _bounds(boot, level, axis=0)
    return mean, lo, hi


def time_to_threshold(x: Sequence[float], threshold: float, window: int = 100) -> int | None:
    """First episode (1-based) at which the `window`-episode moving average of `x` reaches `threshold`; None if never.
    The average needs a full window, so a lucky first episode does not count."""
    x = np.asarray(x, dtype=float)
    if x.size < window:
        return None
    avg = smooth(x, window)
    hit = np.flatnonzero(avg[window - 1:] >= threshold)
    return int(hit[0] + window) if hit.size else None


def jumpstart(x: Sequence[float], first: int = 50) -> float:
    """Mean of the first `first` episodes: initial performance, before much learning (Taylor & Stone's jumpstart is
    the difference of this between the transfer and the from-scratch learner). NaN for a run no longer than
    `first`: its first episodes are all of it, the same number as its mean."""
    x = np.asarray(x, dtype=float)
    return float(x[:first].mean()) if x.size > first else float("nan")


def asymptotic(x: Sequence[float], last: int = 100) -> float:
    """Mean of the last `last` episodes: performance at the end of the budget. NaN for a run no longer than
    `last`, whose last episodes are all of it."""
    x = np.asarray(x, dtype=float)
    return float(x[-last:].mean()) if x.size > last else float("nan")


def area(x: Sequence[float]) -> float:
    """Area under a per-episode curve, per episode (the mean), so runs of different lengths compare."""
    x = np.asarray(x, dtype=float)
    return float(x.mean()) if x.size else float("nan")


def _rng(seed: Seed) -> np.random.Generator:
    return np.random.default_rng(seed)  # an int seeds a fresh generator; a Generator is used as it is


def stratified_ci(samples: Sequence[Sequence[float]], statistic, n_boot: int = N_BOOT, level: float = LEVEL,
                  seed: Seed = 0) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray | float]:
    """(statistic(*samples), low, high): `statistic` takes the samples as arrays with the seeds on the last axis
    (and resamples before it) and returns a scalar, or a vector on its first axis, per resample; each sample is
    resampled on its own (the stratified bootstrap). NaN bounds when a sample has fewer than 2 values."""
    samples = [np.asarray(x, dtype=float) for x in samples]
    estimate = statistic(*samples)
    if any(x.size < 2 for x in samples):
        nan = np.full_like(np.asarray(estimate, dtype=float), np.nan)
        return estimate, nan[()], nan[()]
    res = scipy_stats.bootstrap(samples, lambda *xs, axis=-1: statistic(*xs), n_resamples=n_boot,
                                confidence_level=level, method="percentile", axis=-1, rng=_rng(seed))
    return estimate, res.confidence_interval.low, res.confidence_interval.high


def scene_network_diff_ci(highway: Sequence[np.ndarray], batched: Sequence[np.ndarray], n_boot: int = N_BOOT,
                          level: float = LEVEL, seed: Seed = 0) -> tuple[float, float, float]:
    """Mean over networks of (highway - batched success), per cell a [networks, scenes] 0/1 array for each backend,
    where every network of every cell played the same scenes of a backend. Its interval resamples both sources of
    error: the networks within each cell, and each backend's scenes, jointly over all networks (a scene hard for
    one network is hard for all, so resampling networks alone would treat that shared luck as known)."""
    highway = [np.asarray(h, dtype=float) for h in highway]
    batched = [np.asarray(b, dtype=float) for b in batched]
    n_nets = sum(h.shape[0] for h in highway)
    estimate = float(sum((h.mean(1) - b.mean(1)).sum() for h, b in zip(highway, batched)) / n_nets)
    n_h, n_b = highway[0].shape[1], batched[0].shape[1]
    rng = _rng(seed)
    # a resampled scene set as how often it draws each scene: [n_boot, scenes]
    h_draws = rng.multinomial(n_h, np.full(n_h, 1 / n_h), size=n_boot) / n_h
    b_draws = rng.multinomial(n_b, np.full(n_b, 1 / n_b), size=n_boot) / n_b
    total = np.zeros(n_boot)
    for h, b in zip(highway, batched):
        h_rate, b_rate = h_draws @ h.T, b_draws @ b.T  # each network's success on each resampled set
        nets = rng.integers(0, h.shape[0], (n_boot, h.shape[0]))
        total += np.take_along_axis(h_rate - b_rate, nets, 1).sum(1)
    lo, hi = _bounds(total / n_nets, level)
    return estimate, float(lo), float(hi)


def _iqm_last_axis(*per_task: np.ndarray) -> np.ndarray:
    return scipy_stats.trim_mean(np.concatenate(per_task, axis=-1), 0.25, axis=-1)


def iqm_ci(per_task: Sequence[Sequence[float]], n_boot: int = N_BOOT, level: float = LEVEL, seed: Seed = 0
           ) -> tuple[float, float, float]:
    """(IQM, low, high) of the scores of all runs of all tasks pooled (rliable's aggregate IQM), seeds resampled
    within each task; one task gives the IQM over its seeds."""
    if not per_task or any(len(x) == 0 for x in per_task):
        return float("nan"), float("nan"), float("nan")
    est, lo, hi = stratified_ci(per_task, _iqm_last_axis, n_boot, level, seed)
    return float(est), float(lo), float(hi)


def _improvement(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 for X drawn from `a`, Y from `b` (seeds on the last axis)."""
    x, y = a[..., :, None], b[..., None, :]
    return (x > y).mean(axis=(-2, -1)) + 0.5 * (x == y).mean(axis=(-2, -1))


def probability_of_improvement(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], n_boot: int = N_BOOT,
                               level: float = LEVEL, seed: Seed = 0) -> tuple[float, float, float]:
    """(P(A > B), low, high) for one (a, b) of scores per task: rliable's probability of improvement, the
    Mann-Whitney probability that a run of A scores above a run of B (ties count 1/2) on a task, averaged over the
    tasks; both arms' seeds are resampled within each task."""
    if not pairs or any(len(a) == 0 or len(b) == 0 for a, b in pairs):
        return float("nan"), float("nan"), float("nan")

    def statistic(*xs):
        return np.mean([_improvement(xs[2 * k], xs[2 * k + 1]) for k in range(len(xs) // 2)], axis=0)

    est, lo, hi = stratified_ci([x for pair in pairs for x in pair], statistic, n_boot, level, seed)
    return float(est), float(lo), float(hi)


def performance_profile(per_task: Sequence[Sequence[float]], taus: Sequence[float], n_boot: int = 2000,
                        level: float = LEVEL, seed: Seed = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The score distribution of rliable's performance profiles: for each tau, the fraction of runs scoring above
    tau, per task and then averaged over tasks (every task weighs the same whatever its seeds), with a stratified
    bootstrap band (NaN with one seed in a task)."""
    taus = np.asarray(taus, dtype=float)

    def statistic(*xs):  # tau on the first axis: scipy takes a vector statistic's resamples on the last
        return np.mean([(x > taus.reshape(-1, *[1] * x.ndim)).mean(-1) for x in xs], axis=0)

    est, lo, hi = stratified_ci(per_task, statistic, n_boot, level, seed)
    return np.asarray(est), np.asarray(lo), np.asarray(hi)


def min_detectable_difference(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], alpha: float = 0.05,
                              power: float = 0.8) -> float:
    """The smallest true difference of the mean over tasks of mean(a) - mean(b) that a two-sided test at level
    `alpha` detects with probability `power`, at these seeds: (z_{1-alpha/2} + z_power) times the standard error
    from each task's pooled seed SD, sqrt(sum_t sd_t^2 (1/n_a + 1/n_b)) / T. NaN below 2 seeds in an arm."""
    pairs = [(np.asarray(a, dtype=float), np.asarray(b, dtype=float)) for a, b in pairs]
    if not pairs or any(a.size < 2 or b.size < 2 for a, b in pairs):
        return float("nan")
    var = sum(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2)
              * (1 / a.size + 1 / b.size) for a, b in pairs)
    z = scipy_stats.norm.ppf(1 - alpha / 2) + scipy_stats.norm.ppf(power)
    return float(z * np.sqrt(var) / len(pairs))
