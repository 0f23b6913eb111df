"""The paper's claims, each checked against the runs: supported, not supported or inconclusive, with the evidence.

The rule for "A beats B": the 95% bootstrap CI (over seeds) of mean(A) - mean(B) lies above 0 -> supported; below
0 -> not supported; otherwise (or with fewer than MIN_SEEDS seeds in an arm) -> inconclusive. "A and B alike": the CI lies
within +-ALIKE_MARGIN -> supported; it excludes 0 -> not supported; otherwise inconclusive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trl_torchrl.report import stats
from trl_torchrl.report.runs import Run, select
from trl_torchrl.report.tables import transfer_matrix

SUPPORTED, NOT_SUPPORTED, INCONCLUSIVE = "supported", "not supported", "inconclusive"
ALIKE_MARGIN = 0.10  # success-rate points within which two agents count as alike
# Seeds per arm before a verdict: a bootstrap over 2 seeds has 3 distinct resamples, and its interval is far too
# narrow to carry a claim (the estimate and that interval are still reported).
MIN_SEEDS = 3


def _enough(*groups) -> bool:
    return all(len(g) >= MIN_SEEDS for g in groups)


def _diff(a, b) -> tuple[float, float, float]:
    est, lo, hi = stats.diff_ci(a, b)
    return (est, lo, hi) if _enough(a, b) else (est, float("nan"), float("nan"))


def _pooled(pairs) -> tuple[float, float, float]:
    est, lo, hi = stats.pooled_diff_ci(pairs)
    return (est, lo, hi) if all(_enough(a, b) for a, b in pairs) else (est, float("nan"), float("nan"))


@dataclass
class Claim:
    claim: str
    figure: str
    verdict: str
    evidence: str


def _fmt(est: float, lo: float, hi: float) -> str:
    return f"{est:+.2f}" + ("" if np.isnan(lo) else f" [{lo:+.2f}, {hi:+.2f}]")


def _greater(est: float, lo: float, hi: float) -> str:
    if np.isnan(lo):
        return INCONCLUSIVE
    return SUPPORTED if lo > 0 else NOT_SUPPORTED if hi < 0 else INCONCLUSIVE


def _combine(verdicts: list[str]) -> str:
    if not verdicts:
        return INCONCLUSIVE
    if NOT_SUPPORTED in verdicts:
        return NOT_SUPPORTED
    return SUPPORTED if all(v == SUPPORTED for v in verdicts) else INCONCLUSIVE


def _success(group: list[Run]) -> list[float]:
    return [r.eval["success_rate"] for r in group]


def _dueling_vs_dqn(runs: list[Run]) -> list[Claim]:
    claims = []
    verdicts, evidence = [], []
    for task in ("left", "straight"):
        d, q = select(runs, task=task, algo="dueling", source=None), select(runs, task=task, algo="dqn", source=None)
        if d and q:
            diff = _diff(_success(d), _success(q))
            verdicts.append(_greater(*diff))
            evidence.append(f"{task}: dueling - DQN final success {_fmt(*diff)} (seeds {len(d)} vs {len(q)})")
        else:
            verdicts.append(INCONCLUSIVE)
            evidence.append(f"{task}: needs from-scratch runs of both algos")
    claims.append(Claim("Dueling DQN beats DQN on the left turn and going straight", "Figs. 5-7",
                        _combine(verdicts), "; ".join(evidence)))
    d, q = select(runs, task="right", algo="dueling", source=None), select(runs, task="right", algo="dqn", source=None)
    if d and q:
        est, lo, hi = _diff(_success(d), _success(q))
        if np.isnan(lo):
            verdict = INCONCLUSIVE
        elif -ALIKE_MARGIN <= lo and hi <= ALIKE_MARGIN:
            verdict = SUPPORTED
        else:
            verdict = NOT_SUPPORTED if lo > 0 or hi < 0 else INCONCLUSIVE
        evidence = f"right: dueling - DQN final success {_fmt(est, lo, hi)}, margin +-{ALIKE_MARGIN:.2f}"
    else:
        verdict, evidence = INCONCLUSIVE, "right: needs from-scratch runs of both algos"
    claims.append(Claim("Dueling DQN and DQN do alike on the right turn", "Figs. 5-7", verdict, evidence))
    return claims


def _diagonal(runs: list[Run]) -> Claim:
    verdicts, evidence = [], []
    for algo in ("dqn", "dueling"):
        frame = transfer_matrix(runs, algo)
        for target in frame.index:
            if target not in frame.columns or frame.shape[1] < 2 or np.isnan(frame.loc[target, target]):
                continue
            diag = _success(select(runs, algo=algo, task=target, source=target, init="scratch"))
            others = [s for s in frame.columns if s != target and not np.isnan(frame.loc[target, s])]
            diffs = {s: _diff(diag, _success(select(runs, algo=algo, task=target, source=s, init="scratch")))
                     for s in others}
            if any(not np.isnan(hi) and hi < 0 for _, _, hi in diffs.values()):
                verdicts.append(NOT_SUPPORTED)
            elif all(est >= 0 for est, _, _ in diffs.values()) and all(not np.isnan(lo) for _, lo, _ in
                                                                         diffs.values()):
                verdicts.append(SUPPORTED)
            else:
                verdicts.append(INCONCLUSIVE)
            evidence.append(f"{algo} target {target}: diagonal {frame.loc[target, target]:.2f}, diagonal - other "
                            + ", ".join(f"{s} {_fmt(*d)}" for s, d in diffs.items()))
    if not evidence:
        evidence = ["needs transfer runs with source = target and at least one other source"]
    return Claim("Source = target gives the highest success (the matrix diagonal is high)", "Fig. 10",
                 _combine(verdicts), "; ".join(evidence))


def _dueling_tl_vs_dqn_tl(runs: list[Run]) -> Claim:
    d = [r for r in runs if r.algo == "dueling" and r.source is not None and r.init == "scratch"]
    q = [r for r in runs if r.algo == "dqn" and r.source is not None and r.init == "scratch"]
    cells = sorted({(r.task, r.source) for r in d} & {(r.task, r.source) for r in q})
    if not cells:
        return Claim("Dueling DQN + TL beats DQN + TL", "Figs. 8-10", INCONCLUSIVE,
                     "needs transfer runs of both algos for the same source -> target")
    pairs = [(_success(select(d, task=t, source=s)), _success(select(q, task=t, source=s))) for t, s in cells]
    pooled = _pooled(pairs)
    per_cell = ", ".join(f"{s}->{t} {np.mean(a) - np.mean(b):+.2f}" for (t, s), (a, b) in zip(cells, pairs))
    return Claim("Dueling DQN + TL beats DQN + TL", "Figs. 8-10", _greater(*pooled),
                 f"final success, dueling - DQN averaged over {len(cells)} source->target cells {_fmt(*pooled)}; "
                 f"per cell: {per_cell}")


def _transfer_left(runs: list[Run]) -> list[Claim]:
    base = select(runs, task="left", algo="dueling", source=None)
    sources = sorted({r.source for r in runs if r.task == "left" and r.algo == "dueling" and r.source is not None
                      and r.source != "left" and r.init == "scratch"})
    if not base or not sources:
        why = "needs dueling runs on the left turn from scratch and with transfer from another task"
        return [Claim(c, f, INCONCLUSIVE, why) for c, f in (
            ("Transfer raises early reward on the left turn (jumpstart)", "Fig. 11"),
            ("Transfer raises the cumulative reward on the left turn", "Fig. 11"),
            ("Transfer lowers the Q error (TD loss) on the left turn", "Fig. 12"))]
    jump, cum, td = [], [], []
    ev_jump, ev_cum, ev_td = [], [], []
    for source in sources:
        tl = select(runs, task="left", algo="dueling", source=source, init="scratch")
        base = select(runs, task="left", algo="dueling", source=None, budget=tl[0].budget)
        if not base:
            for ev in (ev_jump, ev_cum, ev_td):
                ev.append(f"{source}->left: no from-scratch runs at the same budget ({tl[0].budget})")
            continue
        d = _diff([stats.jumpstart(r.episodes["return"]) for r in tl],
                          [stats.jumpstart(r.episodes["return"]) for r in base])
        jump.append(_greater(*d))
        ev_jump.append(f"{source}->left: mean return of the first 50 episodes, TL - scratch {_fmt(*d)} "
                       f"(seeds {len(tl)} vs {len(base)})")
        d = _diff([stats.area(r.episodes["return"]) for r in tl], [stats.area(r.episodes["return"])
                                                                           for r in base])
        cum.append(_greater(*d))
        ev_cum.append(f"{source}->left: mean training return (cumulative reward / episodes), TL - scratch {_fmt(*d)}")
        d = _diff([-stats.area(r.episodes["td_loss"].dropna()) for r in tl],
                          [-stats.area(r.episodes["td_loss"].dropna()) for r in base])
        td.append(_greater(*d))
        ev_td.append(f"{source}->left: mean TD loss, scratch - TL {_fmt(*d)} (positive: lower with TL)")
    return [
        Claim("Transfer raises early reward on the left turn (jumpstart)", "Fig. 11", _combine(jump),
              "; ".join(ev_jump)),
        Claim("Transfer raises the cumulative reward on the left turn", "Fig. 11", _combine(cum), "; ".join(ev_cum)),
        Claim("Transfer lowers the Q error (TD loss) on the left turn", "Fig. 12", _combine(td), "; ".join(ev_td)),
    ]


def check_claims(runs: list[Run]) -> list[Claim]:
    return [*_dueling_vs_dqn(runs), _diagonal(runs), _dueling_tl_vs_dqn_tl(runs), *_transfer_left(runs)]
