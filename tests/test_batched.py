"""The batched backend against highway-env, the reference: lanes and routes, one decision from injected scenes,
whole episodes without spawns, collision tests, partial resets, seeding, specs, a tiny training run."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import torch
from highway_env import utils
from torchrl.envs.utils import check_env_specs

from tests.conftest import rows, train
from trl_torchrl.envs import TASKS, make_env
from trl_torchrl.envs.batched import dynamics as dyn
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.reference import check_lane_table, lane_ids, state_from_highway
from trl_torchrl.envs.batched.sim import SimConfig, Simulator
from trl_torchrl.envs.highway import TaskIntersectionEnv
from trl_torchrl.envs.intersection import highway_config

F64 = torch.float64


@pytest.fixture(autouse=True)
def one_thread():
    """As the trainer runs it: small tensors, where OpenMP threads only spin (and stall on a busy machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def highway(task="left", action="accel", **overrides) -> TaskIntersectionEnv:
    return TaskIntersectionEnv(config=highway_config(task, action, **overrides))


def sim_for(task="left", action="accel", batch=1, dtype=F64, kernel="auto", **kw) -> Simulator:
    return Simulator(SimConfig(task=task, action=action, **kw), batch, dtype=dtype, kernel=kernel)


def state_error(st: dyn.State, b: int, vehicles, alive_in) -> float:
    """Max |position|, |speed|, |heading| error in scene b over the slots whose highway-env vehicle is still on the
    road."""
    worst = 0.0
    for n, v in enumerate(vehicles):
        if v in alive_in:
            dh = float(geo.wrap_to_pi(st.heading[b, n] - torch.tensor(v.heading, dtype=F64)))
            worst = max(worst, abs(float(st.x[b, n]) - v.position[0]), abs(float(st.y[b, n]) - v.position[1]),
                        abs(float(st.speed[b, n]) - v.speed), abs(dh))
    return worst


# -- geometry ---------------------------------------------------------------------------------------------------
def test_lane_table_matches_highway_lanes():
    env = highway()
    env.reset(seed=0)
    net = env.road.network
    lanes = geo.build_lanes(dtype=F64)
    check_lane_table(net, lanes)
    rng = np.random.default_rng(0)
    for index, i in lane_ids(net).items():
        hl, lane = net.get_lane(index), lanes.take(torch.tensor(i))
        assert float(lane.length) == pytest.approx(hl.length, abs=1e-9)
        assert int(lane.priority) == hl.priority
        for s in np.linspace(-5, hl.length + 5, 13):
            for r in (-1.5, 0.0, 2.0):
                x, y = geo.position(lane, torch.tensor(s, dtype=F64), torch.tensor(r, dtype=F64))
                np.testing.assert_allclose([float(x), float(y)], hl.position(s, r), atol=1e-9)
            assert float(geo.heading_at(lane, torch.tensor(s, dtype=F64))) == pytest.approx(hl.heading_at(s), abs=1e-9)
        pts = rng.uniform(-60, 60, size=(50, 2))
        s, r = geo.local_coordinates(lane, torch.tensor(pts[:, 0]), torch.tensor(pts[:, 1]))
        np.testing.assert_allclose(np.stack([s, r], 1), [hl.local_coordinates(p) for p in pts], atol=1e-9)
    # the closest-lane lookup (distance with heading) over random poses
    pts, heads = rng.uniform(-40, 40, size=(400, 2)), rng.uniform(-np.pi, np.pi, size=400)
    ours = geo.closest_lane(lanes, torch.tensor(pts[:, 0]), torch.tensor(pts[:, 1]), torch.tensor(heads))
    ids = lane_ids(net)
    theirs = [ids[net.get_closest_lane_index(p, h)] for p, h in zip(pts, heads)]
    assert ours.tolist() == theirs


@pytest.mark.parametrize("task", list(TASKS))
def test_route_geometry_matches_the_ego_route(task):
    env = highway(task)
    env.reset(seed=1)
    ids = lane_ids(env.road.network)
    route = [ids[(a, b, 0)] for a, b, _ in env.vehicle.route]
    assert route == list(geo.route_lanes(0, geo.TURN_OF_TASK[task]))
    lanes = geo.build_lanes(dtype=F64)
    for index, i in zip(env.vehicle.route, route):
        hl, lane = env.road.network.get_lane((*index[:2], 0)), lanes.take(torch.tensor(i))
        for s in np.linspace(0, hl.length, 9):
            x, y = geo.position(lane, torch.tensor(s, dtype=F64))
            np.testing.assert_allclose([float(x), float(y)], hl.position(s, 0), atol=1e-9)
            assert float(geo.heading_at(lane, torch.tensor(s, dtype=F64))) == pytest.approx(hl.heading_at(s), abs=1e-9)


# -- dynamics -----------------------------------------------------------------------------------------------------
# Each kernel at the precision the env gives it (test_state_precision_follows_the_kernel): numba float64 on the three
# tasks and both action types, torch float32. The torch frames in float64 equal the numba ones frame by frame
# (test_compiled_frames_match_the_torch_frames), so they match highway-env through them.
@pytest.mark.parametrize("task,action,dtype,kernel,see_behind", [
    ("left", "accel", F64, "numba", False), ("straight", "accel", F64, "numba", False),
    ("right", "meta", F64, "numba", False), ("right", "accel", torch.float32, "torch", False),
    ("straight", "accel", F64, "numba", True)])
def test_each_decision_matches_highway_from_injected_scenes(task, action, dtype, kernel, see_behind):
    """Every decision of whole episodes: copy the highway-env scenes in (one batch), step both with the same
    actions, compare every vehicle, the observation, reward and flags. highway-env spawns; its new vehicles are
    copied in with the rest at the next decision. `see_behind`: the observation option, set on both."""
    envs = [highway(task, action, observation={"see_behind": see_behind}) for _ in range(3)]
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
    actions = np.random.default_rng(0).integers(0, 3, size=(15, len(envs)))
    sim = sim_for(task, action, batch=len(envs), dtype=dtype, kernel=kernel, spawn_probability=0.0,
                  see_behind=see_behind)
    tol = 1e-6 if dtype == F64 else 1e-3
    # float32 state: a yielding vehicle (target 0 -> IDM divides by 0.01 m/s) hovers near 0.01 m/s, where IDM is
    # ill-conditioned; its speed may differ by about that much
    state_tol = tol if dtype == F64 else 2e-2
    worst, steps, running = 0.0, 0, list(range(len(envs)))
    for t in range(15):
        copies = [state_from_highway(envs[k], dtype=dtype) for k in running]
        sim.state = dyn.State.cat([c[0] for c in copies])
        sim.batch_size = len(running)
        out = sim.step(torch.as_tensor(actions[t, running]))
        for b, k in enumerate(running):
            obs, reward, terminated, truncated, info = envs[k].step(int(actions[t, k]))
            worst = max(worst, state_error(sim.state, b, copies[b][1], envs[k].road.vehicles))
            ours = out["observation"][b].numpy()
            if dtype != F64:  # float32 breaks the exact lane-distance ties of crossing-road vehicles differently
                ours, obs = (o[np.lexsort(o.T[::-1].round(3))] for o in (ours, obs))
            np.testing.assert_allclose(ours, obs, atol=tol)
            assert float(out["reward"][b]) == pytest.approx(reward, abs=tol)
            assert bool(out["crashed"][b]) == info["crashed"] and bool(out["arrived"][b]) == info["arrived"]
            assert bool(out["terminated"][b]) == terminated and bool(out["truncated"][b]) == truncated
            assert float(out["distance"][b]) == pytest.approx(info["distance"], abs=tol)
            steps += 1
        running = [k for b, k in enumerate(running) if not (out["terminated"][b] or out["truncated"][b])]
        if not running:
            break
    assert worst < state_tol, worst
    assert steps >= 15


def test_steering_at_standstill_has_the_same_sign_in_float32():
    """A stopped vehicle off its lane heading saturates the controller (asin(1)); float32 must not flip it."""
    lanes32, lanes64 = geo.build_lanes(dtype=torch.float32), geo.build_lanes(dtype=F64)
    ids = torch.tensor([geo.EXIT, geo.EXIT])
    s, r, heading = [2.0, 2.0], [0.3, -0.3], [-0.16, 0.16]
    out = [dyn.steering_control(lanes, ids, torch.tensor(s, dtype=dt), torch.tensor(r, dtype=dt),
                                torch.tensor(heading, dtype=dt), torch.zeros(2, dtype=dt))
           for lanes, dt in ((lanes32, torch.float32), (lanes64, F64))]
    torch.testing.assert_close(out[0].double(), out[1], atol=1e-6, rtol=0)
    assert out[1].abs().max() == pytest.approx(math.pi / 3)


@pytest.mark.parametrize("kernel", ["numba", "torch"])
def test_whole_episode_without_spawns_matches_highway(kernel):
    """One copy at reset, then both run on their own for whole episodes (always accelerate: collisions too)."""
    envs = [highway("left", spawn_probability=0.0) for _ in range(3)]
    copies = []
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
        copies.append(state_from_highway(env))
    sim = sim_for("left", batch=len(envs), kernel=kernel, spawn_probability=0.0)
    sim.state = dyn.State.cat([c[0] for c in copies])
    over = [False] * len(envs)
    for _ in range(15):
        out = sim.step(torch.full((len(envs),), 2))
        for b, env in enumerate(envs):
            if over[b]:
                continue
            _, reward, terminated, truncated, info = env.step(2)
            assert state_error(sim.state, b, copies[b][1], env.road.vehicles) < 1e-5
            assert bool(out["crashed"][b]) == info["crashed"]
            assert float(out["reward"][b]) == pytest.approx(reward, abs=1e-6)
            over[b] = terminated or truncated
        if all(over):
            break


class CheckedSimulator(Simulator):
    """The torch path, every frame also run by the numba kernel from the same state and compared (float64)."""

    DISCRETE = ("alive", "crashed", "lane", "stage", "yielding", "has_impact")
    EVENTS = ("crashed", "has_impact", "yielding", "stage", "lane")

    def __init__(self, cfg: SimConfig, batch: int) -> None:
        super().__init__(cfg, batch, dtype=F64, kernel="torch")
        self.compiled = Simulator(cfg, batch, dtype=F64, kernel="numba")
        self.checked = {"frames": 0, "warm-up frames": 0} | {name: 0 for name in self.EVENTS}

    def run_frames(self, st: dyn.State, n: int, ego_present: bool = True) -> None:
        for _ in range(n):
            before, theirs = st.clone(), st.clone()
            super().run_frames(st, 1, ego_present)
            self.compiled.run_frames(theirs, 1, ego_present)
            live = st.alive
            for name in self.DISCRETE:
                assert torch.equal(getattr(theirs, name)[live], getattr(st, name)[live]), name
            for name in ("x", "y", "heading", "speed", "target_speed", "impact_x", "impact_y"):
                torch.testing.assert_close(getattr(theirs, name)[live], getattr(st, name)[live], atol=1e-9, rtol=0)
            torch.testing.assert_close(theirs.odometer, st.odometer, atol=1e-9, rtol=0)
            assert torch.equal(theirs.road_steps, st.road_steps)
            self.checked["frames" if ego_present else "warm-up frames"] += 1
            for name in self.EVENTS:
                self.checked[name] += int((getattr(st, name) != getattr(before, name))[live].sum())


@pytest.mark.parametrize("task,action", [("left", "accel"), ("right", "meta")])
def test_compiled_frames_match_the_torch_frames(task, action):
    """The numba kernel against the torch path, frame by frame, through new scenes' warm-up (no ego) and 15
    decisions of 48 scenes with spawns and removals. One frame at a time, not whole episodes: a vehicle yielding
    at a standstill steers chaotically (IDM overshoots to negative speeds), so any rounding difference between
    two correct implementations grows over seconds."""
    sim = CheckedSimulator(SimConfig(task=task, action=action), 48)
    sim.state = sim.new_scenes(torch.arange(48) + 7)
    gen = torch.Generator().manual_seed(0)
    for _ in range(15):
        sim.step(torch.randint(0, 3, (48,), generator=gen))
    assert sim.checked["frames"] == 15 * 20 and sim.checked["warm-up frames"] == 60
    assert all(sim.checked[name] > 0 for name in sim.EVENTS), sim.checked  # crashes, pushes, yields, lanes happened


def box(x, y, h, speed=0.0):
    values = {"x": x, "y": y, "h": h, "vx": speed * math.cos(h), "vy": speed * math.sin(h)}
    return {k: torch.tensor([v], dtype=F64) for k, v in values.items()}


def sat(a, b, dt=0.05):
    return dyn.sat_collision(a["x"], a["y"], a["h"], a["vx"], a["vy"], b["x"], b["y"], b["h"], b["vx"], b["vy"], dt)


def test_collision_constructed_boxes():
    inter, will, _, _ = sat(box(0, 0, 0), box(4.9, 0, 0))  # 5 m long boxes, 0.1 m overlap
    assert inter.item() and will.item()
    inter, will, _, _ = sat(box(0, 0, 0), box(5.05, 0, 0))  # a 5 cm gap: a near miss, standing still
    assert not inter.item() and not will.item()
    inter, will, tx, _ = sat(box(0, 0, 0, speed=2.0), box(5.05, 0, 0))  # closes the gap within dt: a push back
    assert not inter.item() and will.item() and tx.item() < 0
    inter, will, _, _ = sat(box(0, 0, math.pi / 2), box(3.4, 0, 0))  # T-bone: 1 + 2.5 m reach, 0.1 m overlap
    assert inter.item()
    inter, will, _, _ = sat(box(0, 0, math.pi / 4), box(4.5, 0, math.pi / 4))  # diagonal neighbours: no contact
    assert not inter.item()


def test_collision_matches_highway_on_random_boxes():
    rng = np.random.default_rng(0)
    n = 3000
    a, b = rng.uniform(-4, 4, size=(n, 2)), rng.uniform(-4, 4, size=(n, 2))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    va, vb = rng.uniform(0, 10, n), rng.uniform(0, 10, n)

    def t(v):
        return torch.tensor(v, dtype=F64)

    inter, will, tx, ty = dyn.sat_collision(t(a[:, 0]), t(a[:, 1]), t(ha), t(va * np.cos(ha)), t(va * np.sin(ha)),
                                            t(b[:, 0]), t(b[:, 1]), t(hb), t(vb * np.cos(hb)), t(vb * np.sin(hb)), 0.05)

    def rect(p, h):
        return np.array([[-2.5, -1], [-2.5, 1], [2.5, 1], [2.5, -1]]) @ np.array(
            [[np.cos(h), np.sin(h)], [-np.sin(h), np.cos(h)]]) + p

    for k in range(n):
        pa, pb = rect(a[k], ha[k]), rect(b[k], hb[k])
        ref = utils.are_polygons_intersecting(np.vstack([pa, pa[:1]]), np.vstack([pb, pb[:1]]),
                                              va[k] * np.array([np.cos(ha[k]), np.sin(ha[k])]) * 0.05,
                                              vb[k] * np.array([np.cos(hb[k]), np.sin(hb[k])]) * 0.05)
        assert (bool(inter[k]), bool(will[k])) == (ref[0], ref[1]), k
        if ref[1]:
            np.testing.assert_allclose([float(tx[k]), float(ty[k])], ref[2], atol=1e-9)
    assert 0.1 < inter.double().mean() < 0.9  # both outcomes are exercised
    # the regulation's corner test, against utils.rotated_rectangles_intersect
    box_ = (7.5, 1.8)
    hit = dyn.corners_inside(t(a[:, 0]), t(a[:, 1]), t(ha), *box_, t(b[:, 0]), t(b[:, 1]), t(hb), *box_) | \
        dyn.corners_inside(t(b[:, 0]), t(b[:, 1]), t(hb), *box_, t(a[:, 0]), t(a[:, 1]), t(ha), *box_)
    ref = [utils.rotated_rectangles_intersect((a[k], *box_, ha[k]), (b[k], *box_, hb[k])) for k in range(n)]
    assert hit.tolist() == ref


# -- the env ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action", ["accel", "meta"])
def test_specs_match_the_highway_backend(action):
    env = make_env("left", backend="batched", batch_size=3, seed=0, action=action)
    ref = make_env("left", seed=0, action=action)
    check_env_specs(env)
    assert env.batch_size == torch.Size([3])
    for spec_name in ("full_observation_spec", "full_action_spec", "full_reward_spec", "full_done_spec"):
        ours, theirs = getattr(env, spec_name), getattr(ref, spec_name)
        assert set(ours.keys(True, True)) == set(theirs.keys(True, True)), spec_name
        for key in theirs.keys(True, True):
            assert ours[key].shape == torch.Size([3]) + theirs[key].shape, key
            assert ours[key].dtype == theirs[key].dtype, key
            assert type(ours[key]) is type(theirs[key]), key
    assert env.action_spec.space.n == ref.action_spec.space.n


def rollout(env, steps, seed=0):
    gen = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", torch.randint(0, 3, td.batch_size, generator=gen))

    env.set_seed(0)
    return env.rollout(steps, policy, break_when_any_done=False)


def test_seeding_is_reproducible_and_independent_of_the_batch():
    a = rollout(make_env("left", backend="batched", batch_size=3, seed=0), 4)
    b = rollout(make_env("left", backend="batched", batch_size=3, seed=0), 4)
    assert (a["next", "observation"] == b["next", "observation"]).all()
    # scene 1's first episode is the same scene whatever the batch size (first observations)
    small = make_env("left", backend="batched", batch_size=2, seed=5).reset()
    large = make_env("left", backend="batched", batch_size=4, seed=5).reset()
    assert (small["observation"][1] == large["observation"][1]).all()
    other = make_env("left", backend="batched", batch_size=2, seed=6).reset()
    assert not (other["observation"] == small["observation"]).all()


def test_spawns_into_a_full_scene_are_skipped_and_counted():
    # 4 slots: the ego and 3 vehicles; the reset's 10 arrivals cannot all fit, and each one left out is counted
    small = sim_for(batch=8, max_vehicles=4)
    small.reset(torch.arange(8), torch.arange(8))
    assert int(small.state.alive.sum(1).max()) <= 4 and small.spawn_overflows > 0
    roomy = sim_for(batch=8)
    roomy.reset(torch.arange(8), torch.arange(8))
    assert roomy.spawn_overflows == 0 and int(roomy.state.alive.sum(1).max()) > 4


def test_partial_reset_leaves_other_scenes_untouched():
    env = make_env("left", backend="batched", batch_size=4, seed=0)
    td = env.reset()
    td = env.step(td.set("action", torch.full((4,), 1)))["next"]
    sim = env.base_env.sim
    before = sim.state.clone()
    episodes = env.base_env._episodes.clone()
    reset = torch.tensor([False, True, False, False]).unsqueeze(-1)
    out = env.reset(td.clone().set("_reset", reset))
    after = sim.state
    keep = torch.tensor([0, 2, 3])
    for name in ("x", "y", "heading", "speed", "alive", "crashed", "time", "odometer"):
        assert torch.equal(getattr(after, name)[keep], getattr(before, name)[keep]), name
    assert int(after.time[1]) == 0 and float(after.odometer[1]) == 0.0
    assert (out["observation"][keep] == td["observation"][keep]).all()
    assert env.base_env._episodes.tolist() == (episodes + torch.tensor([0, 1, 0, 0])).tolist()


def test_auto_reset_rollout_counts_episodes():
    env = make_env("left", backend="batched", batch_size=8, seed=1, duration=4)
    td = rollout(env, 9)
    done = td["next", "done"].squeeze(-1)
    assert done.any(1).all()  # 4 s episodes: every scene finished at least once in 9 decisions
    assert (td["next", "step_count"].squeeze(-1).max() <= 4)
    finished = td["next"][done]
    assert (finished["success"] == (finished["arrived"] & ~finished["crashed"])).all()
    assert env.base_env.episodes_started > 8


def test_auto_reset_keeps_each_episodes_last_transition():
    # the collector's data: a reset of finished scenes must not overwrite their last step's reward and flags
    accelerate = lambda td: td.set("action", torch.full(td.batch_size, 2))  # noqa: E731
    env = make_env("left", backend="batched", batch_size=16, seed=3)
    auto = env.rollout(15, accelerate, break_when_any_done=False)["next"]
    env.set_seed(3)
    td, by_hand = env.reset(), []
    for _ in range(15):
        td = env.step(accelerate(td))
        by_hand.append(td["next"].clone())
        td = env.reset(td["next"].clone().set("_reset", td["next", "done"])) if td["next", "done"].any() \
            else td["next"]
    by_hand = torch.stack(by_hand, 1)
    for key in ("reward", "crashed", "arrived", "distance", "done"):
        assert torch.equal(auto[key], by_hand[key]), key
    crashed = auto["crashed"] & auto["done"]
    assert crashed.any()  # always accelerating on the left turn crashes about half the episodes
    assert (auto["reward"][crashed] <= -4.0).all() and (auto["distance"][auto["done"]] > 0).all()


def episodes_played(env, steps: int, seed: int = 3) -> list[list[list]]:
    """Each scene's episodes under always-accelerate: [first observation, success] per episode."""
    accelerate = lambda td: td.set("action", torch.full(td.batch_size, 2))  # noqa: E731
    env.set_seed(seed)
    td, n = env.reset(), env.batch_size[0]
    played = [[[td["observation"][b].clone(), None]] for b in range(n)]
    for _ in range(steps):
        td = env.step(accelerate(td))["next"]
        done = td["done"].view(-1)
        for b in done.nonzero().view(-1).tolist():
            played[b][-1][1] = bool(td["success"][b])
        if done.any():
            td = env.reset(td.clone().set("_reset", td["done"]))
            for b in done.nonzero().view(-1).tolist():
                played[b].append([td["observation"][b].clone(), None])
    return played


def test_retry_failed_replays_failed_scenes_and_only_those():
    plain = episodes_played(make_env("left", backend="batched", batch_size=16, duration=5), 40)
    env = make_env("left", backend="batched", batch_size=16, duration=5)
    env.base_env.retry_failed = 0.5
    retried, again = episodes_played(env, 40), episodes_played(env, 40)
    replays = 0
    for p, r, a in zip(plain, retried, again):
        assert all(torch.equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(r, a))  # reproducible
        # the scenes played are the plain stream's, in order, each failed one possibly more than once
        distinct = [r[0]] + [e for prev, e in zip(r, r[1:]) if not torch.equal(prev[0], e[0])]
        assert all(torch.equal(x[0], y[0]) for x, y in zip(distinct, p))
        for prev, e in zip(r, r[1:]):
            if torch.equal(prev[0], e[0]):
                replays += 1
                assert prev[1] is False  # only a failure is replayed (always-accelerate fails it again)
    assert replays > 5
    assert env.base_env.episodes_started < sum(len(r) for r in retried)  # replays leave the stream position


def test_batched_evaluation_plays_one_episode_per_scene():
    from trl_torchrl.evaluation import run_episodes, summarize

    env = make_env("left", backend="batched", batch_size=32)
    top = int(env.action_spec.space.n) - 1
    metrics = summarize(run_episodes(env, lambda td: td.set("action", torch.full(td.batch_size, top)), 32))
    assert metrics["episodes"] == 32 and 0.2 < metrics["collision_rate"] < 0.8
    assert metrics["arrival_rate"] - metrics["collision_rate"] <= metrics["success_rate"] <= metrics["arrival_rate"]
    with pytest.raises(ValueError, match="batch_size=10"):
        run_episodes(env, lambda td: td, 10)


def test_state_precision_follows_the_kernel():
    """float64 state with numba (highway-env's yielding ties survive), float32 with torch; the env's outputs are
    float32 either way."""
    assert Simulator(SimConfig(), 2, kernel="numba").state.x.dtype == F64
    assert Simulator(SimConfig(), 2, kernel="torch").state.x.dtype == torch.float32
    assert Simulator(SimConfig(), 2, dtype=torch.float32, kernel="numba").state.x.dtype == torch.float32
    env = make_env("left", backend="batched", batch_size=2, seed=0)
    assert env.base_env.sim.state.x.dtype == F64
    td = env.rollout(2)
    assert td["next", "observation"].dtype == td["next", "speed"].dtype == td["next", "reward"].dtype == torch.float32


def test_bad_settings_fail_by_name():
    with pytest.raises(ValueError, match="unknown backend"):
        make_env("left", backend="gpu")
    with pytest.raises(ValueError, match="does not model other_vehicles_type"):
        make_env("left", backend="batched", other_vehicles_type="highway_env.vehicle.behavior.LinearVehicle")
    with pytest.raises(ValueError, match="batch_size"):
        make_env("left", batch_size=4)
    with pytest.raises(ValueError, match="unknown kernel 'fast'"):
        make_env("left", backend="batched", kernel="fast")


def test_tiny_training_on_the_batched_backend(tmp_path):
    out = train(tmp_path, "run_name=batched", "train.eval_backend=batched", "train.final_eval_episodes=6")
    assert out.returncode == 0, out.stderr[-3000:]
    episodes = rows(tmp_path / "batched" / "episodes.csv")
    assert len(episodes) >= 4
    assert all(int(r["length"]) <= 5 for r in episodes)
    final = json.loads((tmp_path / "batched" / "eval.json").read_text())
    assert final["eval_backend"] == "batched" and final["episodes"] == 6


def test_a_slow_first_kernel_call_says_it_compiles(monkeypatch, capsys):
    """A cold numba cache makes the first call compile for about a minute: past the note's delay it says so on
    stderr; once the kernel is compiled, a call says nothing."""
    from trl_torchrl.envs.batched import kernel

    compiled = kernel.run_frames

    class Cold:  # the compile of a cold cache: nothing compiled yet, and slow
        signatures = []

        def __call__(self, *args):
            time.sleep(0.6)
            compiled(*args)

    sim = sim_for("left", batch=2, kernel="numba")
    monkeypatch.setattr(kernel, "COMPILE_NOTE_AFTER_S", 0.1)
    monkeypatch.setattr(kernel, "run_frames", Cold())
    sim.step(torch.full((2,), 2))
    assert "compiling the batched simulator's numba kernel" in capsys.readouterr().err
    monkeypatch.setattr(kernel, "run_frames", compiled)
    sim.step(torch.full((2,), 2))
    time.sleep(0.3)  # past the delay: a note started by this call would have printed
    assert capsys.readouterr().err == ""
