"""Can the default recipe's network drive like the fair planner? DAgger from the planner, on the batched backend.

    python benchmarks/imitation.py --task left --scenes 512 --rounds 5 --out results/ceiling/imitation

The question it answers: is the gap between the DQN agent and the fair planner (`oracle.py --hypotheses 8`: it knows
the traffic model, not the future) one of what the network and its observation can represent, or one of what
Q-learning finds? The default recipe's Q-network (dueling, ego attention, the clock; the composed config's `algo`
and `env`) is trained by supervised learning to pick the planner's action, reading its `action_value` as logits
(cross-entropy), with DAgger (Ross et al., 2011): round 0 records the planner driving `--scenes` training scenes
(stream `--seed`, one episode per scene, disjoint from the evaluation stream); each later round the student drives
`--scenes` new scenes greedily, the planner labels every state the student visits, and the student trains on all
the states gathered so far. After each round the student plays the first `--eval-episodes` fixed batched
evaluation scenes greedily (`ensemble/` and `oracle/` use the same ones). The planner cannot see the future: its
labels are what the traffic model and the observable state decide, so a student that matches it shows what the
observation and the network can carry. With `--observed --targets speed` the planner knows no more of the present
than the student's observation holds either (the vehicles in its rows, each driver's target read off its speed:
`oracle.py`), so its labels are, up to its sampled futures, a function of what the student sees.

Writes, after every round, <out>/<task>.json: per round the states gathered, the planner's (round 0) or the
student's success on the round's training scenes, the student's training accuracy, and its evaluation (success,
collisions, time-outs); and <out>/<task>_student.pt, the last round's student as a trl-torchrl checkpoint (the
composed config, the env specs, `qnet`), which `python -m trl_torchrl.evaluate --checkpoint` plays in highway-env.
`--states` (a path) also saves every gathered observation with its label and round (`torch.save`; large: keep it
out of results/), to refit other networks on the same states (`--refit STATES`, with `--holdout R`, `--fit-rounds N`,
`--members K`, `--input`: below); with `--privileged`, also what the student cannot see (`privileged_rows`).
`--repeat` (no student) writes
<out>/<task>_repeat.json: how often the planner's label at a state is the same under a second, independent draw of
its futures, which bounds the share of its labels that any function of the state can fit.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from _common import add_overwrite, compose_config, one_line_errors, refuse_overwrite
from omegaconf import OmegaConf
from oracle import ACCELERATE, best_actions, plans
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from trl_torchrl.apps import non_negative_int, positive_int
from trl_torchrl import checkpoint
from trl_torchrl.config import env_overrides_from
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.sim import Simulator
from trl_torchrl.errors import ArgumentParser, fail
from trl_torchrl.evaluation import EVAL_SEED, run_episodes, summarize
from trl_torchrl.modules import make_greedy_policy, make_qnet, net_config
from trl_torchrl.transfer import env_specs, load_expert


def privileged_rows(sim: Simulator, clock: torch.Tensor) -> torch.Tensor:
    """[B, rows, 11]: the observation of the simulator's state as it is now, which the planner labels (the env's
    observation was taken before the step's last vehicles left and new ones spawned), with `clock` (its last
    column), then what no frame shows of each row's vehicle: its turn (right, left, straight: one-hot), whether it
    yields, and how far along its route it is (0, 0.5, 1); zero where no row."""
    st = sim.state
    now = sim.observe(st)["observation"]
    idx, present = sim.observed(st)
    slots = torch.cat([torch.zeros_like(idx[:, :1]), idx], 1)  # the ego's slot first, as in the observation
    turn = st.route[..., 1].gather(1, slots) % 5
    onehot = torch.stack([turn == t for t in (geo.RIGHT, geo.LEFT, geo.STRAIGHT)], -1)
    hidden = torch.cat([onehot, st.yielding.gather(1, slots).unsqueeze(-1),
                        (st.stage.gather(1, slots) / 2).unsqueeze(-1)], -1).to(now.dtype)
    hidden = hidden * torch.cat([torch.ones_like(present[:, :1]), present], 1).unsqueeze(-1)
    hidden = torch.cat([hidden, hidden.new_zeros(len(hidden), now.shape[1] - hidden.shape[1], 5)], 1)
    return torch.cat([now, clock.to(now.dtype), hidden], -1)


PRIVILEGED_INPUTS = {"now": 6, "privileged": 11}  # --input: how many of privileged_rows' columns the student reads


def gather(env, student, planner_drives: bool, wait: int, m: int, observed: bool = False, targets: str = "known",
           draws: int = 1, privileged: list | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One episode per scene of `env`: every live state's observation and the fair planner's action there, with
    the planner (round 0) or the student driving; and whether the driver succeeded, scene by scene. `observed`,
    `targets`: the planner knows only the vehicles of `env`'s own observation, and what it takes the drivers'
    target speeds for (`oracle.hypotheses`). `draws` > 1: the labels are [states, draws], the planner's action
    under that many independent draws of its `m` futures (the first is the one that drives). `privileged` (a
    list): each step's `privileged_rows` of the live states are appended to it."""
    sim, family = env.base_env.sim, plans(wait)
    observer = Simulator(sim.cfg, 1) if observed else None
    horizon, n = int(env.base_env.cfg.duration), env.batch_size.numel()
    td = env.reset()
    ended = torch.zeros(n, dtype=torch.bool)
    success = torch.zeros(n, dtype=torch.bool)
    observations, labels = [], []
    with torch.no_grad():
        for t in range(horizon):
            live = (~ended).nonzero().view(-1)
            start = sim.state.index(live)
            planner = Simulator(sim.cfg, len(live) * len(family) * max(m, 1))  # m = 0: the clairvoyant one
            label = torch.stack([best_actions(planner, start, family, horizon - t, m, t + 100 * d, observer=observer,
                                              targets=targets) for d in range(draws)], -1)  # 100 d: a fresh salt
            observations.append(td["observation"][live])
            if privileged is not None:
                rows = privileged_rows(sim, td["observation"][..., -1:])  # the clock: the env's last column
                privileged.append(rows[live].to(td["observation"].dtype))
            labels.append(label if draws > 1 else label[:, 0])
            if planner_drives:
                action = torch.full((n,), ACCELERATE)  # ended scenes: any action (they are not kept)
                action[live] = label[:, 0]
            else:
                action = student(td)["action"]
            td["action"] = action
            td = env.step(td)
            nxt = td["next"]
            done = nxt["done"].view(-1) & ~ended
            success |= done & nxt["success"].view(-1)
            ended |= done
            if ended.all():
                break
            td = step_mdp(td)
    return torch.cat(observations), torch.cat(labels), success


def fit(qnet, observations: torch.Tensor, labels: torch.Tensor, epochs: int, batch: int, lr: float,
        generator: torch.Generator) -> float:
    """`epochs` passes of cross-entropy between `action_value` (as logits) and the labels; the training accuracy."""
    optim = torch.optim.Adam(qnet.parameters(), lr=lr)
    for _ in range(epochs):
        for idx in torch.randperm(len(labels), generator=generator).split(batch):
            logits = qnet(TensorDict(observation=observations[idx], batch_size=[len(idx)]))["action_value"]
            loss = F.cross_entropy(logits, labels[idx])
            optim.zero_grad()
            loss.backward()
            optim.step()
    return accuracy(qnet, observations, labels)


def accuracy(qnet, observations: torch.Tensor, labels: torch.Tensor) -> float:
    """The share of states where the network's greedy action (argmax of `action_value`) is the label."""
    with torch.no_grad():
        logits = qnet(TensorDict(observation=observations, batch_size=[len(labels)]))["action_value"]
    return float((logits.argmax(-1) == labels).float().mean())


def confusion(qnet, observations: torch.Tensor, labels: torch.Tensor) -> list[list[int]]:
    """Counts of [the planner's label][the network's greedy action] (brake, keep speed, accelerate)."""
    with torch.no_grad():
        action = qnet(TensorDict(observation=observations, batch_size=[len(labels)]))["action_value"].argmax(-1)
    return torch.bincount(labels * 3 + action, minlength=9).view(3, 3).tolist()


def save_student(path: Path, cfg, env, qnet_state: dict) -> None:
    """The student as a checkpoint `load_expert` reads: the config its network and env were built from, the env
    specs, the weights."""
    checkpoint.save(path, {"config": OmegaConf.to_container(cfg, resolve=True),
                           "specs": env_specs(env, cfg.env.action), "qnet": qnet_state,
                           "trained_by": "benchmarks/imitation.py (DAgger from the fair planner)"})


def evaluate(env, student, episodes: int) -> dict[str, float]:
    """The student's greedy play of the fixed evaluation scenes: success, collision, time-out rates, mean return."""
    played = run_episodes(env, student, episodes)
    summary = summarize(played)
    return {"eval_success": summary["success_rate"], "eval_collision": summary["collision_rate"],
            "eval_timeout": sum(not e["success"] and not e["crashed"] for e in played) / len(played),
            "eval_return": summary["return"]}


class MeanProbabilities(torch.nn.Module):
    """An ensemble's `action_value`: its members' softmax over `action_value`, averaged (the argmax is the vote)."""

    def __init__(self, members: list) -> None:
        super().__init__()
        self.members = torch.nn.ModuleList(members)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        td = TensorDict(observation=observation, batch_size=observation.shape[:-2])
        return torch.stack([m(td.copy())["action_value"].softmax(-1) for m in self.members]).mean(0)


def refit(args, qnets: list, eval_env, generator: torch.Generator, out: Path) -> None:
    """`--refit`: a fresh student fitted on every state a DAgger run gathered (`--holdout R`: but round R's, on
    which it is then scored: scenes it never saw, in the states a student visits; `--fit-rounds N`: only rounds
    0 to N-1's), and evaluated. More than one of `qnets` (`--members K`): each is fitted and scored, and their
    ensemble (mean probabilities) is scored and evaluated as the student. `--input now` or `privileged`: the
    student reads the states' `privileged_rows` (saved with `--privileged`), the first 6 columns or all 11, and,
    since its env cannot show them, it is scored on the states only, not driven."""
    data = torch.load(args.refit)
    if args.input != "observation":
        if "privileged" not in data:
            fail(f"{args.refit} holds no privileged rows: gather it with --privileged --states")
        data["observation"] = data["privileged"][..., :PRIVILEGED_INPUTS[args.input]]
    held = data["round"] == (-1 if args.holdout is None else args.holdout)  # rounds count from 0
    if args.holdout is not None and not held.any():
        fail(f"{args.refit} has no round {args.holdout}: its rounds are 0-{int(data['round'].max())}")
    keep = ~held if args.fit_rounds is None else ~held & (data["round"] < args.fit_rounds)
    if not keep.any():
        fail(f"no states left to fit in {args.refit}: hold out another round, or raise --fit-rounds")
    t0 = time.perf_counter()
    fitted = [fit(q, data["observation"][keep], data["label"][keep], args.epochs, args.batch, args.lr, generator)
              for q in qnets]
    each, qnet, train = {}, qnets[0], fitted[0]
    if len(qnets) > 1:
        each = {"member_train_accuracy": fitted, "member_holdout_accuracy":
                [accuracy(q, data["observation"][held], data["label"][held]) for q in qnets] if held.any() else []}
        qnet = TensorDictModule(MeanProbabilities(qnets), in_keys=["observation"], out_keys=["action_value"])
        train = accuracy(qnet, data["observation"][keep], data["label"][keep])
    student = make_greedy_policy(qnet, eval_env.action_spec_unbatched)
    scored = {} if not held.any() else {
        "holdout_states": int(held.sum()),
        "holdout_accuracy": accuracy(qnet, data["observation"][held], data["label"][held]),
        "holdout_confusion": confusion(qnet, data["observation"][held], data["label"][held])}
    row = {"refit": str(args.refit), "set": args.set, "states_total": int(keep.sum()), "train_accuracy": train,
           **scored, **each, **({} if args.input != "observation" else evaluate(eval_env, student, args.eval_episodes)),
           "fit_s": round(time.perf_counter() - t0, 1)}
    print(json.dumps(row), flush=True)
    out.write_text(json.dumps({"task": args.task, "args": vars(args), **row}, indent=1) + "\n")


def score(args, env, action: str, out: Path) -> None:
    """`--refit STATES --score CHECKPOINT...`: each network's agreement with the planner's labels on the states,
    over all of them and per label (brake, keep speed, accelerate); a network whose env does not fit `env` fails."""
    data = torch.load(args.refit)
    rows = []
    for path in args.score:
        policy = load_expert(path, env, action, torch.device("cpu"))[0]
        with torch.no_grad():
            action = policy(TensorDict(observation=data["observation"], batch_size=[len(data["label"])]))["action"]
        same = action == data["label"]
        rows.append({"checkpoint": str(path), "agreement": float(same.float().mean()),
                     "agreement_by_label": [float(same[data["label"] == a].float().mean()) if (data["label"] == a).any()
                                            else None for a in range(3)],
                     "action_share": torch.bincount(action, minlength=3).div(len(action)).tolist()})
        print(json.dumps(rows[-1]), flush=True)
    labels = data["label"]
    out.write_text(json.dumps({"task": args.task, "states": str(args.refit), "states_total": len(labels),
                               "label_share": torch.bincount(labels, minlength=3).div(len(labels)).tolist(),
                               "networks": rows}, indent=1) + "\n")


def repeat(args, overrides: dict, out: Path) -> None:
    """`--repeat`: the planner drives `--scenes` scenes, labelling every state under two independent draws of its
    futures; how often the two labels agree bounds what any function of the state, a student's included, can fit."""
    env = make_env(args.task, seed=args.seed, backend="batched", batch_size=args.scenes, **overrides)
    _, labels, success = gather(env, None, True, args.wait, args.hypotheses, args.observed, args.targets, draws=2)
    env.close()
    same = labels[:, 0] == labels[:, 1]
    row = {"task": args.task, "args": vars(args),
           "states": len(labels), "driver_success": float(success.float().mean()),
           "agreement": float(same.float().mean()),
           "agreement_by_label": [float(same[labels[:, 0] == a].float().mean()) if (labels[:, 0] == a).any() else None
                                  for a in range(3)],
           "label_share": torch.bincount(labels[:, 0], minlength=3).div(len(labels)).tolist()}
    print(json.dumps(row), flush=True)
    out.write_text(json.dumps(row, indent=1) + "\n")


def main() -> None:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="left", choices=list(TASKS))
    parser.add_argument("--scenes", type=positive_int, default=512, help="training scenes per round")
    parser.add_argument("--rounds", type=positive_int, default=5, help="round 0: the planner drives; then the student")
    parser.add_argument("--hypotheses", type=non_negative_int, default=8,
                        help="the fair planner's futures per plan (oracle.py)")
    parser.add_argument("--wait", type=non_negative_int, default=6, help="the planner's longest wait (oracle.py)")
    parser.add_argument("--observed", action="store_true",
                        help="the planner knows only the vehicles the student's observation holds (oracle.py)")
    parser.add_argument("--targets", choices=("known", "spawn", "speed"), default="known",
                        help="what the planner takes the drivers' target speeds for (oracle.py)")
    parser.add_argument("--epochs", type=positive_int, default=20, help="passes over the gathered states per round")
    parser.add_argument("--batch", type=positive_int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=non_negative_int, default=100, help="first training stream (round r: seed + r)")
    parser.add_argument("--eval-episodes", type=positive_int, default=300)
    parser.add_argument("--out", default="results/ceiling/imitation")
    parser.add_argument("--states", default=None, help="also save the gathered states and labels here")
    parser.add_argument("--refit", default=None, metavar="STATES",
                        help="no rounds: fit a fresh student on the states a run saved (--states), then evaluate it")
    parser.add_argument("--holdout", type=non_negative_int, default=None, metavar="R",
                        help="with --refit: leave round R's states out of the fit and score the fit on them")
    parser.add_argument("--fit-rounds", type=positive_int, default=None, metavar="N",
                        help="with --refit: fit on the states of rounds 0 to N-1 only (but the --holdout round)")
    parser.add_argument("--members", type=positive_int, default=1, metavar="K",
                        help="with --refit: fit K students from different initialisations, and score their ensemble")
    parser.add_argument("--privileged", action="store_true",
                        help="save with the states the observation of the state the planner labels, and what no "
                             "frame shows of each row's vehicle (its turn, whether it yields, its route stage)")
    parser.add_argument("--input", choices=tuple(PRIVILEGED_INPUTS) + ("observation",), default="observation",
                        help="with --refit: what the student reads: the env's observation, the observation of the "
                             "labelled state (now), or that and the privileged columns; only the first is driven")
    parser.add_argument("--score", nargs="*", default=[], metavar="CHECKPOINT",
                        help="with --refit STATES: instead of fitting, how often each network's greedy action is the "
                             "planner's on those states")
    parser.add_argument("--repeat", action="store_true",
                        help="no student: how often the planner's label repeats under a second draw of its futures")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="config overrides for the student's network, e.g. algo.embed=128")
    add_overwrite(parser)
    args = parser.parse_args()
    if ((args.holdout is not None or args.fit_rounds is not None) and not args.refit) or (
            args.repeat and (args.refit or args.score)):
        parser.error("--holdout and --fit-rounds go with --refit STATES, and --repeat with neither --refit nor --score")
    if args.privileged and (args.repeat or args.refit or not args.states):
        parser.error("--privileged saves the rows with the rounds' states: give --states PATH, not --repeat/--refit")
    if args.input != "observation" and (not args.refit or args.score):
        parser.error("--input goes with --refit STATES, not --score (a checkpoint reads its env's observation)")
    if args.members > 1 and not args.refit:
        parser.error("--members goes with --refit STATES")
    if args.refit and not Path(args.refit).is_file():
        parser.error(f"--refit {args.refit}: no such file: give the states a run saved with --states")
    out = Path(args.out) / f"{args.task}{'_repeat' if args.repeat else ''}.json"
    written = [out]
    if not (args.repeat or args.refit):  # DAgger's rounds: also the student and the gathered states
        written += [out.with_name(f"{args.task}_student.pt"), *([args.states] if args.states else [])]
    refuse_overwrite(written, args.overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = compose_config(f"task={args.task}", "env.backend=batched", *args.set)
    overrides = env_overrides_from(dict(cfg.env))
    if args.repeat:
        repeat(args, overrides, out)
        return
    eval_env = make_env(args.task, seed=EVAL_SEED, backend="batched", batch_size=args.eval_episodes, **overrides)
    obs_shape = eval_env.observation_spec["observation"].shape[1:]
    if args.input != "observation":  # the student reads the privileged_rows
        obs_shape = (obs_shape[0], PRIVILEGED_INPUTS[args.input])
    a = cfg.algo
    qnet = make_qnet(obs_shape=obs_shape, n_actions=int(eval_env.action_spec.space.n), **net_config(a))
    student = make_greedy_policy(qnet, eval_env.action_spec_unbatched)
    members = [qnet]  # --members: more students, each initialised from its own seed
    for k in range(1, args.members):
        torch.manual_seed(k)
        members.append(make_qnet(obs_shape=obs_shape, n_actions=int(eval_env.action_spec.space.n), **net_config(a)))
    generator = torch.Generator().manual_seed(0)
    if args.refit and args.score:
        with one_line_errors():
            score(args, eval_env, cfg.env.action, out)
        return
    if args.refit:
        refit(args, members, eval_env, generator, out)
        return
    observations, labels, rounds, privileged = [], [], [], []
    for r in range(args.rounds):
        t0 = time.perf_counter()
        env = make_env(args.task, seed=args.seed + r, backend="batched", batch_size=args.scenes, **overrides)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            obs, lab, driver_success = gather(env, student, r == 0, args.wait, args.hypotheses, args.observed,
                                              args.targets, privileged=privileged if args.privileged else None)
            driver_success = float(driver_success.float().mean())
        env.close()
        observations.append(obs)
        labels.append(lab)
        t1 = time.perf_counter()
        fitted = fit(qnet, torch.cat(observations), torch.cat(labels), args.epochs, args.batch, args.lr, generator)
        t2 = time.perf_counter()
        row = {"round": r, "driver": "planner" if r == 0 else "student", "states": len(lab),
               "states_total": sum(len(x) for x in labels), "driver_success": driver_success,
               "label_share": torch.bincount(lab, minlength=3).div(len(lab)).tolist(), "train_accuracy": fitted,
               **evaluate(eval_env, student, args.eval_episodes), "gather_s": round(t1 - t0, 1),
               "fit_s": round(t2 - t1, 1)}
        rounds.append(row)
        print(json.dumps(row), flush=True)
        # after every round, so that a long run's rounds so far are kept
        out.write_text(json.dumps({"task": args.task, "args": vars(args), "eval_episodes": args.eval_episodes,
                                   "rounds": rounds}, indent=1) + "\n")
        save_student(out.with_name(f"{args.task}_student.pt"), cfg, eval_env, qnet.state_dict())
        if args.states:
            Path(args.states).parent.mkdir(parents=True, exist_ok=True)
            torch.save({"observation": torch.cat(observations), "label": torch.cat(labels),
                        "round": torch.cat([torch.full((len(x),), i) for i, x in enumerate(labels)]),
                        **({"privileged": torch.cat(privileged)} if args.privileged else {})}, args.states)
    eval_env.close()


if __name__ == "__main__":
    main()
