"""The paper's claims, each checked against the runs: supported, not supported or inconclusive, with the evidence.

Every claim rests on comparisons of an arm A with an arm B on a metric, over strata (tasks, or source -> target
cells): the probability of improvement P(A > B) (rliable's, averaged over the strata) and the difference of means
mean over strata of mean(A) - mean(B), each with a stratified bootstrap 95% CI over seeds, and the smallest
difference the seeds could detect (80% power, two-sided 0.05, from the pooled seed SD).

The rule for "A beats B": the CI of P(A > B) lies above 0.5 and the CI of the difference above 0 -> supported; the
CI of P lies below 0.5 or that of the difference below 0 -> not supported; otherwise (or with fewer than MIN_SEEDS
seeds in an arm) -> inconclusive. "A and B alike": the CI of the difference lies within +-ALIKE_MARGIN ->
supported; it excludes 0 -> not supported; otherwise inconclusive. A claim over several comparisons (one per
transfer source, say) is supported when all are, not supported when any is.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from trl_torchrl.report import stats
from trl_torchrl.report.runs import Run, longest, main_recipe, select
from trl_torchrl.report.tables import transfer_matrix

SUPPORTED, NOT_SUPPORTED, INCONCLUSIVE = "supported", "not supported", "inconclusive"
ALIKE_MARGIN = 0.10  # success-rate points within which two agents count as alike
# Seeds per arm before a verdict: a bootstrap over 2 seeds has 3 distinct resamples, and its interval is far too
# narrow to carry a claim (the estimate and that interval are still reported).
MIN_SEEDS = 3
FIRST = 50  # training episodes of the jumpstart


@dataclass
class Comparison:
    section: str  # the paper's subsection: IV.A, IV.B or IV.C
    recipe: str
    comparison: str  # "A vs B"
    metric: str
    strata: str  # the tasks or source->target cells P and the difference average over
    seeds: str  # seeds of A/B per stratum
    p_improvement: float
    p_improvement_lo: float
    p_improvement_hi: float
    diff: float
    diff_lo: float
    diff_hi: float
    mdd: float  # minimum detectable difference at 80% power
    verdict: str

    def p_text(self) -> str:
        lo, hi = self.p_improvement_lo, self.p_improvement_hi
        return f"{self.p_improvement:.2f}" + ("" if np.isnan(lo) else f" [{lo:.2f}, {hi:.2f}]")

    def text(self) -> str:
        mdd = "" if np.isnan(self.mdd) else f", detectable {self.mdd:.2f}"
        return (f"{self.strata}: P = {self.p_text()}, difference {_fmt(self.diff, self.diff_lo, self.diff_hi)} "
                f"(seeds {self.seeds}{mdd})")


@dataclass
class Claim:
    claim: str
    figure: str
    verdict: str
    evidence: str
    recipe: str = ""
    p_improvement: str = ""  # P(A > B) [CI] of each comparison the verdict rests on
    detectable: str = ""  # their minimum detectable differences
    comparisons: list[Comparison] = field(default_factory=list, repr=False)

    def row(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k != "comparisons"}


def _fmt(est: float, lo: float, hi: float) -> str:
    return f"{est:+.2f}" + ("" if np.isnan(lo) else f" [{lo:+.2f}, {hi:+.2f}]")


def compare(section: str, recipe: str, comparison: str, metric: str, strata: dict[str, tuple[list, list]],
            alike: bool = False) -> Comparison:
    """A vs B on `metric` over `strata` (label -> (A's values, B's values), one value per seed), with its verdict."""
    pairs = list(strata.values())
    enough = bool(pairs) and all(len(a) >= MIN_SEEDS and len(b) >= MIN_SEEDS for a, b in pairs)
    p = stats.probability_of_improvement(pairs)
    d = stats.pooled_diff_ci(pairs)
    if not enough:  # estimates only: no interval, no verdict
        p, d = (p[0], np.nan, np.nan), (d[0], np.nan, np.nan)
        verdict = INCONCLUSIVE
    elif alike:
        verdict = (SUPPORTED if -ALIKE_MARGIN <= d[1] and d[2] <= ALIKE_MARGIN
                   else NOT_SUPPORTED if d[1] > 0 or d[2] < 0 else INCONCLUSIVE)
    else:
        verdict = (SUPPORTED if p[1] > 0.5 and d[1] > 0
                   else NOT_SUPPORTED if p[2] < 0.5 or d[2] < 0 else INCONCLUSIVE)
    return Comparison(section, recipe, comparison, metric, ", ".join(strata),
                      ", ".join(f"{len(a)}/{len(b)}" for a, b in pairs), *p, *d,
                      stats.min_detectable_difference(pairs), verdict)


def _combine(verdicts: list[str]) -> str:
    if not verdicts:
        return INCONCLUSIVE
    if NOT_SUPPORTED in verdicts:
        return NOT_SUPPORTED
    return SUPPORTED if all(v == SUPPORTED for v in verdicts) else INCONCLUSIVE


def _claim(claim: str, figure: str, recipe: str, comparisons: list[Comparison], missing: str,
           extra: str = "") -> Claim:
    """A claim resting on `comparisons`; `missing` says what runs it needs when there are none."""
    if not comparisons:
        return Claim(claim, figure, INCONCLUSIVE, missing, recipe)
    evidence = "; ".join(f"{c.comparison}, {c.metric}, {c.text()}" for c in comparisons) + extra

    def named(c: Comparison, text: str) -> str:  # which comparison a number is, where there are several
        return f"{c.comparison}: {text}" if len(comparisons) > 1 else text
    return Claim(claim, figure, _combine([c.verdict for c in comparisons]), evidence, recipe,
                 "; ".join(named(c, c.p_text()) for c in comparisons),
                 "; ".join(named(c, "n/a" if np.isnan(c.mdd) else f"{c.mdd:.2f}") for c in comparisons), comparisons)


def _success(group: list[Run]) -> list[float]:
    return [r.eval["success_rate"] for r in group]


def _mean_return(group: list[Run]) -> list[float]:
    return [stats.area(r.episodes["return"]) for r in group]


def _jumpstart(group: list[Run]) -> list[float]:
    return [stats.jumpstart(r.episodes["return"], FIRST) for r in group]


def _neg_td(group: list[Run]) -> list[float]:
    return [-stats.area(r.episodes["td_loss"].dropna()) for r in group]


def _iva(runs: list[Run], recipe: str) -> tuple[list[Claim], list[Comparison]]:
    def strata(tasks, metric):
        out = {}
        for t in tasks:
            scratch = longest(select(runs, task=t, source=None))  # full-length training, not a shorter baseline
            d, q = select(scratch, algo="dueling"), select(scratch, algo="dqn")
            if d and q:
                out[t] = (metric(d), metric(q))
        return out

    both = strata(("left", "straight"), _success)
    # the claim names both tasks: one alone is a per-task comparison, not the claim's verdict
    main = [compare("IV.A", recipe, "dueling vs DQN", "final success", both)] if len(both) == 2 else []
    per_task = [compare("IV.A", recipe, "dueling vs DQN", "final success", {t: v}) for t, v in both.items()]
    returns = strata(("left", "straight", "right"), _mean_return)
    extra = [compare("IV.A", recipe, "dueling vs DQN", "mean training return", returns)] if returns else []
    right = strata(("right",), _success)
    alike = [compare("IV.A", recipe, "dueling vs DQN", "final success", right, alike=True)] if right else []
    per = "; per task: " + ", ".join(f"{c.strata} {_fmt(c.diff, c.diff_lo, c.diff_hi)}" for c in per_task)
    claims = [
        _claim("Dueling DQN beats DQN on the left turn and going straight", "Figs. 5-7", recipe, main,
               f"{', '.join(t for t in ('left', 'straight') if t not in both)}: needs from-scratch runs of both "
               "algos" + (f" (compared on {', '.join(both)} alone{per})" if per_task else ""),
               per if per_task else ""),
        _claim("Dueling DQN and DQN do alike on the right turn", "Figs. 5-7", recipe, alike,
               "right: needs from-scratch runs of both algos", f" (margin +-{ALIKE_MARGIN:.2f})"),
    ]
    return claims, main + per_task + alike + extra


def _transfer(runs: list[Run], **where) -> list[Run]:
    return [r for r in select(runs, **where) if r.source is not None and r.init == "scratch"]


def _ivb(runs: list[Run], recipe: str) -> tuple[list[Claim], list[Comparison]]:
    diag, evidence = {}, []
    for algo in ("dqn", "dueling"):
        frame = transfer_matrix(runs, algo)
        for target in frame.index:
            if target not in frame.columns or np.isnan(frame.loc[target, target]):
                continue
            on = _success(_transfer(runs, algo=algo, task=target, source=target))
            for s in frame.columns:
                if s != target and not np.isnan(frame.loc[target, s]):
                    diag[f"{algo} {s}->{target}"] = (on, _success(_transfer(runs, algo=algo, task=target, source=s)))
                    evidence.append(f"{algo} {target}: diagonal {frame.loc[target, target]:.2f}, from {s} "
                                    f"{frame.loc[target, s]:.2f}")
    diagonal = [compare("IV.B", recipe, "source = target vs other source", "final success", diag)] if diag else []
    d, q = _transfer(runs, algo="dueling"), _transfer(runs, algo="dqn")
    cells = sorted({(r.source, r.task) for r in d} & {(r.source, r.task) for r in q})
    pairs = {f"{s}->{t}": (select(d, task=t, source=s), select(q, task=t, source=s)) for s, t in cells}
    algos = [compare("IV.B", recipe, "dueling + TL vs DQN + TL", "final success",
                     {k: (_success(a), _success(b)) for k, (a, b) in pairs.items()})] if pairs else []
    returns = [compare("IV.B", recipe, "dueling + TL vs DQN + TL", "final greedy return",
                       {k: ([r.eval["return"] for r in a], [r.eval["return"] for r in b])
                        for k, (a, b) in pairs.items()})] if pairs else []
    claims = [
        _claim("Source = target gives the highest success (the matrix diagonal is high)", "Fig. 10", recipe,
               diagonal, "needs transfer runs with source = target and at least one other source",
               "; " + ", ".join(evidence) if evidence else ""),
        _claim("Dueling DQN + TL beats DQN + TL", "Figs. 8-10", recipe, algos,
               "needs transfer runs of both algos for the same source -> target",
               f"; final greedy return {returns[0].text()}" if returns else ""),
    ]
    return claims, diagonal + algos + returns


METRICS = {"jumpstart return": _jumpstart, "mean training return": _mean_return, "final success": _success}


def _ivc(runs: list[Run], recipe: str) -> tuple[list[Claim], list[Comparison]]:
    """Transfer vs scratch at the transfer runs' budget: on the left turn with dueling DQN (Figs. 11-12), and on
    every target per algo and source."""
    def strata(algo, source, targets, metric):
        out = {}
        for t in targets:
            tl = _transfer(runs, algo=algo, task=t, source=source)
            base = select(runs, algo=algo, task=t, source=None, budget=tl[0].budget) if tl else []
            if tl and base and np.isfinite([*metric(tl), *metric(base)]).all():  # NaN: runs too short for it
                out[f"{source}->{t}"] = (metric(tl), metric(base))
        return out

    left_sources = sorted({r.source for r in _transfer(runs, task="left", algo="dueling") if r.source != "left"})
    left = {m: [compare("IV.C", recipe, f"TL from {s} vs scratch", m, st) for s in left_sources
                if (st := strata("dueling", s, ("left",), fn))] for m, fn in METRICS.items()}
    td = [compare("IV.C", recipe, f"TL from {s} vs scratch", "minus mean TD loss", st) for s in left_sources
          if (st := strata("dueling", s, ("left",), _neg_td))]
    every = {m: [] for m in METRICS}
    for algo in ("dueling", "dqn"):
        for source in sorted({r.source for r in _transfer(runs, algo=algo)}):
            targets = sorted({r.task for r in _transfer(runs, algo=algo, source=source)})
            for m, fn in METRICS.items():
                if st := strata(algo, source, targets, fn):
                    every[m].append(compare("IV.C", recipe, f"{algo} + TL from {source} vs scratch", m, st))
    need_left = "needs dueling runs on the left turn from scratch and with transfer from another task"
    need_every = "needs transfer runs and from-scratch runs of their targets at the same budget"
    longer = f", of more than {FIRST} episodes (a shorter run's first episodes are all of it)"
    claims = [
        _claim("Transfer raises early reward on the left turn (jumpstart)", "Fig. 11", recipe,
               left["jumpstart return"], need_left + longer),
        _claim("Transfer raises the cumulative reward on the left turn", "Fig. 11", recipe,
               left["mean training return"], need_left),
        _claim("Transfer lowers the Q error (TD loss) on the left turn", "Fig. 12", recipe, td, need_left),
        _claim("Transfer raises the jumpstart on every target, per source", "Figs. 8-9, 11", recipe,
               every["jumpstart return"], need_every + longer),
        _claim("Transfer raises the cumulative reward on every target, per source", "Figs. 8-9, 11", recipe,
               every["mean training return"], need_every),
        _claim("Transfer raises final success on every target, per source", "Fig. 10", recipe,
               every["final success"], need_every),
    ]
    return claims, [c for m in METRICS for c in left[m]] + td + [c for m in METRICS for c in every[m]]


def _check(runs: list[Run], recipe: str) -> tuple[list[Claim], list[Comparison]]:
    claims, comparisons = [], []
    for section in (_iva, _ivb, _ivc):
        c, p = section(runs, recipe)
        claims += c
        comparisons += p
    return claims, comparisons


def check_all(runs: list[Run]) -> tuple[list[Claim], pd.DataFrame]:
    """Every claim of the main recipe (main_recipe: the default), then those of each other recipe that its runs
    bear on (the paper's agent is run for IV.A only); and every comparison made, as a table."""
    main = main_recipe(runs)
    claims, comparisons = _check([r for r in runs if r.recipe == main], main)
    for recipe in sorted({r.recipe for r in runs} - {main}):
        c, p = _check([r for r in runs if r.recipe == recipe], recipe)
        claims += [claim for claim in c if claim.comparisons]
        comparisons += p
    return claims, pd.DataFrame([asdict(c) for c in comparisons], columns=list(Comparison.__dataclass_fields__))


def check_claims(runs: list[Run]) -> list[Claim]:
    return check_all(runs)[0]
