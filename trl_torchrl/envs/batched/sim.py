"""B intersection scenes as in `TaskIntersectionEnv`: reset (spawning, 3 s warm-up, challenger, ego), one decision
(20 frames with the ego's action), observation, reward, termination, removal and spawning of vehicles.

Random draws are counter-based (`dynamics.uniform`): draw k of a scene depends only on the scene's key, so a scene
replays the same way whatever the batch size or the other scenes do. They follow highway-env's distributions,
not its numpy stream: a batched scene is not the highway-env scene of the same seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from trl_torchrl.envs import KERNELS
from trl_torchrl.envs.batched import dynamics as dyn
from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.dynamics import State
from trl_torchrl.envs.paper import ACTION_CONFIGS, PAPER_CONFIG, VERSIONS, features_range


_PAPER, _OBS = PAPER_CONFIG, PAPER_CONFIG["observation"]


@dataclass
class SimConfig:
    """The simulator's settings; the defaults are the paper's (`envs/paper.py`), as `sim_config` builds them from a
    highway-env config."""

    task: str = "left"
    action: str = "accel"
    version: str = "v0"  # highway-env's intersection-v0 (the paper's) or -v2 (`paper.VERSIONS`)
    duration: float = float(_PAPER["duration"])
    simulation_frequency: int = _PAPER["simulation_frequency"]
    spawn_probability: float = _PAPER["spawn_probability"]
    initial_vehicle_count: int = _PAPER["initial_vehicle_count"]
    vehicles_count: int = _OBS["vehicles_count"]  # observed rows: the ego + the nearest others
    see_behind: bool = _OBS.get("see_behind", False)  # observe vehicles more than two lengths behind the ego too
    absolute: bool = _OBS["absolute"]
    features_range: tuple = features_range(_OBS["features_range"])  # x, y, vx, vy
    accelerations: tuple = tuple(_PAPER["accelerations"])
    speed_range: tuple = tuple(_PAPER["speed_range"])
    target_speeds: tuple = tuple(float(s) for s in ACTION_CONFIGS["meta"]["target_speeds"])
    collision_reward: float = float(_PAPER["collision_reward"])
    high_speed_reward: float = float(_PAPER["high_speed_reward"])
    arrived_reward: float = float(_PAPER["arrived_reward"])
    reward_speed_range: tuple = tuple(_PAPER["reward_speed_range"])
    max_vehicles: int = 32  # slots per scene, the ego included; a spawn into a full scene is skipped


# Draw-number blocks: 8 numbers per spawn attempt; reset uses attempts 0..15, decision t attempt 16 + t.
_EGO_ATTEMPT, _CHALLENGER_ATTEMPT, _FIRST_STEP_ATTEMPT = 14, 15, 16
PERCEPTION_DISTANCE = 200.0  # AbstractEnv.PERCEPTION_DISTANCE = 5 * MAX_SPEED
SEE_BEHIND = 2 * dyn.LENGTH  # close_vehicles_to(see_behind=False): vehicles further behind are not observed


class Simulator:
    """`kernel` steps the frames: "numba" (compiled per scene, CPU; `kernel.py`), "torch" (tensor ops on any device,
    the reference), "auto" (numba on CPU, torch elsewhere). `dtype` of the state: None picks float64 for numba
    (it computes in float64 anyway) and float32 for torch. float32 rounding of headings turns highway-env's
    yielding ties (vehicles on opposite arms, as far "behind" as each other; how often: `benchmarks/scenes.py`)
    into decisions by geometry, so a copied scene ends differently more often (`benchmarks/fidelity.py`'s
    `same_outcome`; both measured in results/README.md, results/fidelity/)."""

    def __init__(self, cfg: SimConfig, batch_size: int, device="cpu", dtype: torch.dtype | None = None,
                 kernel: str = "auto") -> None:
        self.cfg, self.batch_size, self.device = cfg, batch_size, torch.device(device)
        if kernel not in KERNELS:
            raise ValueError(f"unknown kernel {kernel!r}: valid kernels are {', '.join(KERNELS)}")
        if kernel == "auto":
            kernel = "numba" if self.device.type == "cpu" else "torch"
        if kernel == "numba" and self.device.type != "cpu":
            raise ValueError(f"the numba kernel runs on CPU: use kernel='torch' (or 'auto') on {self.device}")
        self.kernel = kernel
        self.dtype = dtype = dtype or (torch.float64 if kernel == "numba" else torch.float32)
        if cfg.version not in VERSIONS:
            raise ValueError(f"unknown intersection version {cfg.version!r}: valid versions are {', '.join(VERSIONS)}")
        self.lanes = geo.build_lanes(self.device, dtype)
        connected = VERSIONS[cfg.version]["neighbour_vehicles_connected_lanes"]
        # where IDM looks for front vehicles; None (v0): the own lane, the torch frame's cheaper path
        self.search = geo.search_lanes(self.lanes, True) if connected else None
        if kernel == "numba":
            from trl_torchrl.envs.batched import kernel as compiled  # numba: compiled on first use, then cached

            self._compiled = compiled
            self._tables = compiled.lane_table(self.lanes, geo.search_lanes(self.lanes, connected))
        self.dt = 1.0 / cfg.simulation_frequency
        self.frames = int(cfg.simulation_frequency)  # one decision per second (policy_frequency 1)
        self.turn = geo.TURN_OF_TASK[cfg.task]
        dest = geo.destination_corner(0, self.turn)
        self.exit_lane = 5 * ((dest + 1) % 4) + geo.EXIT
        self.accelerations = torch.tensor(cfg.accelerations, device=self.device, dtype=dtype)
        self.target_speeds = torch.tensor(cfg.target_speeds, device=self.device, dtype=dtype)
        self.state = State.empty(batch_size, cfg.max_vehicles, self.device, dtype)
        # spawns skipped because a scene had no free slot; a tensor on the state's device, so counting costs no sync
        self._spawn_overflows = torch.zeros((), dtype=torch.long, device=self.device)
        # threads of the numba kernel; None: torch.get_num_threads(), as the torch ops around it use
        self.kernel_threads: int | None = None

    @property
    def spawn_overflows(self) -> int:
        """Spawns skipped so far because a scene's `max_vehicles` slots were all taken (highway-env has no limit)."""
        return int(self._spawn_overflows)

    # -- spawning ---------------------------------------------------------------------------------------------------
    def spawn(self, st: State, attempt: torch.Tensor | int, longitudinal: float, position_deviation: float = 1.0,
              speed_deviation: float = 1.0, probability: float = 0.6, go_straight: bool = False) -> None:
        """`IntersectionEnv._spawn_vehicle` in every scene of `st`: with `probability`, a vehicle on a random
        incoming lane, `longitudinal + 5 + N(0, position_deviation)` m along it at `8 + N(0, speed_deviation)` m/s,
        heading for a random other exit; dropped if it would be within 15 m of a vehicle."""
        # the attempt's 8 draw numbers of every scene in one pass: [B, 8] (uniform) and [B, 2] (normal, numbers 3, 4)
        counters = torch.as_tensor(attempt * 8, device=st.x.device).reshape(-1, 1) + torch.arange(8, device=st.x.device)
        u = dyn.uniform(st.key.unsqueeze(1), counters, self.dtype)
        nrm = dyn.normal(st.key.unsqueeze(1), counters[:, 3:5], self.dtype)
        ok = u[:, 0] <= probability
        r0 = (u[:, 1] * 4).long().clamp(max=3)
        r1 = (r0 + 2) % 4 if go_straight else (r0 + 1 + (u[:, 2] * 3).long().clamp(max=2)) % 4
        turn = torch.tensor([0, geo.LEFT, geo.STRAIGHT, geo.RIGHT], device=st.x.device)[(r1 - r0) % 4]
        lon = longitudinal + 5.0 + nrm[:, 0] * position_deviation
        speed = 8.0 + nrm[:, 1] * speed_deviation
        lane_in = self.lanes.take(5 * r0)
        x, y = geo.position(lane_in, lon)
        heading = geo.heading_at(lane_in, lon)
        d2 = (st.x - x.unsqueeze(1)) ** 2 + (st.y - y.unsqueeze(1)) ** 2
        ok = ok & ~(st.alive & (d2 < 15.0**2)).any(1)
        free = ~st.alive
        free[:, 0] = False  # slot 0 is the ego's
        has_free = free.any(1)
        self._spawn_overflows += (ok & ~has_free).sum()
        ok = ok & has_free
        slot = free.to(torch.int8).argmax(1)
        b = ok.nonzero(as_tuple=True)[0]
        if b.numel() == 0:
            return
        n = slot[b]
        route = torch.stack(geo.route_lanes(r0, turn), -1)
        st.x[b, n], st.y[b, n], st.heading[b, n], st.speed[b, n] = x[b], y[b], heading[b], speed[b]
        st.alive[b, n], st.crashed[b, n], st.yielding[b, n], st.has_impact[b, n] = True, False, False, False
        st.lane[b, n] = geo.closest_lane(self.lanes, x[b], y[b], heading[b])
        st.route[b, n], st.stage[b, n] = route[b], 0
        st.target_speed[b, n] = speed[b]  # ControlledVehicle: target speed = initial speed
        st.delta[b, n] = dyn.DELTA_RANGE[0] + (dyn.DELTA_RANGE[1] - dyn.DELTA_RANGE[0]) * u[b, 5]  # randomize_behavior
        st.impact_x[b, n], st.impact_y[b, n] = 0.0, 0.0
        st.order[b, n] = 2 * attempt if isinstance(attempt, int) else 2 * attempt[b]  # appended to the list

    # -- reset ------------------------------------------------------------------------------------------------------
    def new_scenes(self, keys: torch.Tensor) -> State:
        """`IntersectionEnv._reset` for len(keys) scenes: initial vehicles, 3 s of traffic, the challenger, the
        ego (60 + 5 N(1, 1) m along the south incoming lane at 10 m/s), then nobody within 20 m of the ego."""
        c = self.cfg
        st = State.empty(keys.numel(), c.max_vehicles, self.device, self.dtype)
        st.key = keys.to(self.device)
        n0 = c.initial_vehicle_count
        starts = torch.linspace(0, 80, n0, dtype=torch.float64).tolist() if n0 > 0 else []
        for t in range(n0 - 1):
            self.spawn(st, t, starts[t], probability=0.6)  # _make_vehicles uses the default probability
        self.run_frames(st, 3 * self.frames, ego_present=False)
        self.spawn(st, _CHALLENGER_ATTEMPT, 60.0, position_deviation=0.1, speed_deviation=0.0, probability=1.0,
                   go_straight=True)
        lane0 = self.lanes.take(torch.zeros(keys.numel(), dtype=torch.long, device=self.device))
        lon = 60.0 + 5.0 * (1.0 + dyn.normal(st.key, _EGO_ATTEMPT * 8, self.dtype))
        x, y = geo.position(lane0, lon)
        st.x[:, 0], st.y[:, 0] = x, y
        st.heading[:, 0] = geo.heading_at(lane0, torch.full_like(lon, 60.0))
        st.speed[:, 0] = geo.SPEED_LIMIT
        st.alive[:, 0] = True
        st.order[:, 0] = 2 * _CHALLENGER_ATTEMPT + 1  # appended after the challenger
        st.lane[:, 0] = geo.closest_lane(self.lanes, x, y, st.heading[:, 0])
        st.route[:, 0] = torch.tensor(geo.route_lanes(0, self.turn), device=self.device)
        # MDPVehicle snaps its target to the nearest allowed speed (9 of 0, 4.5, 9); the accel ego ignores it
        st.target_speed[:, 0] = self._snap_speed(st.speed[:, 0], 0) if c.action == "meta" else geo.SPEED_LIMIT
        near = ((st.x - x.unsqueeze(1)) ** 2 + (st.y - y.unsqueeze(1)) ** 2) < 20.0**2
        near[:, 0] = False
        st.alive = st.alive & ~near
        st.time = torch.zeros_like(st.time)
        st.odometer = torch.zeros_like(st.odometer)
        return st

    def run_frames(self, st: State, n: int, ego_present: bool = True) -> None:
        """`n` simulation frames of every scene of `st`, in place."""
        c = self.cfg
        if self.kernel == "numba":
            threads = torch.get_num_threads()
            if self.kernel_threads is None or self.kernel_threads == threads:
                self._compiled.frames(self._tables, st, n, self.dt, c.action, ego_present, c.speed_range)
                return
            torch.set_num_threads(self.kernel_threads)  # the kernel's thread count follows torch's
            try:
                self._compiled.frames(self._tables, st, n, self.dt, c.action, ego_present, c.speed_range)
            finally:
                torch.set_num_threads(threads)
            return
        # the pairwise work grows with the square of the slots: simulate only up to the highest occupied one
        sub, coords = st.slots(self.used_slots(st)), None
        for _ in range(n):
            coords = dyn.frame(self.lanes, sub, self.dt, c.action, ego_present=ego_present,
                               speed_range=c.speed_range, coords=coords, search=self.search)
        st.put_slots(sub)

    @staticmethod
    def used_slots(st: State) -> int:
        """1 + the highest slot occupied in any scene, rounded up to a multiple of 4 (fewer distinct shapes)."""
        occupied = st.alive.any(0).nonzero()
        top = int(occupied.max()) + 1 if occupied.numel() else 1
        return min(st.x.shape[1], -(-top // 4) * 4)

    def _speed_index(self, speed: torch.Tensor) -> torch.Tensor:
        ts = self.target_speeds
        return torch.round((speed - ts[0]) / (ts[-1] - ts[0]) * (ts.numel() - 1)).clamp(0, ts.numel() - 1).long()

    def _snap_speed(self, speed: torch.Tensor, shift: int) -> torch.Tensor:
        return self.target_speeds[(self._speed_index(speed) + shift).clamp(0, self.target_speeds.numel() - 1)]

    def reset(self, idx: torch.Tensor, keys: torch.Tensor) -> None:
        """Replace scenes `idx` of the batch with new scenes of the given keys; the others are untouched."""
        self.state.assign(idx, self.new_scenes(keys))

    # -- one decision -------------------------------------------------------------------------------------------------
    def step(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        st, c = self.state, self.cfg
        action = action.to(self.device).long().view(-1)
        if c.action == "accel":
            st.ego_accel = self.accelerations[action]
        else:  # MDPVehicle: SLOWER / IDLE / FASTER from the current speed's index
            shifted = self._snap_speed(st.speed[:, 0], 0)
            shifted = torch.where(action == 0, self._snap_speed(st.speed[:, 0], -1), shifted)
            shifted = torch.where(action == 2, self._snap_speed(st.speed[:, 0], 1), shifted)
            st.target_speed[:, 0] = torch.where(action == 1, st.target_speed[:, 0], shifted)
        self.run_frames(st, self.frames)
        st.time = st.time + 1
        out = self.observe(st)
        out["truncated"] = st.time >= c.duration
        out["terminated"] = out["crashed"] | out["arrived"]
        # after the observation: vehicles 20 m before the end of an exit lane leave, then maybe a new one comes
        lanes = self.lanes  # exit lanes are straight: the longitudinal coordinate is a projection
        start, direction = lanes.start[st.lane], lanes.direction[st.lane]
        s = (st.x - start[..., 0]) * direction[..., 0] + (st.y - start[..., 1]) * direction[..., 1]
        leaving = lanes.is_exit[st.lane] & (s >= lanes.length[st.lane] - 4 * dyn.LENGTH)
        leaving[:, 0] = False
        st.alive = st.alive & ~leaving
        self.spawn(st, _FIRST_STEP_ATTEMPT + st.time, 0.0, probability=c.spawn_probability)
        return out

    # -- observation, reward ----------------------------------------------------------------------------------------
    def along_ego_lane(self, st: State) -> torch.Tensor:
        """[B, N] how far each vehicle is ahead of the ego along the ego's lane (the observation's sort key)."""
        s, _ = geo.local_coordinates(self.lanes.take(st.lane[:, 0]).unsqueeze(), st.x, st.y)
        return s - s[:, :1]

    def observed(self, st: State | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The slots of the vehicles in the observation's rows after the ego's, [B, k], and which rows hold one: the
        14 nearest along the ego's lane, none more than 200 m away nor, unless `see_behind`, more than SEE_BEHIND
        behind it (by its lane's coordinate)."""
        st = self.state if st is None else st
        lane_dist = self.along_ego_lane(st)
        d2 = (st.x - st.x[:, :1]) ** 2 + (st.y - st.y[:, :1]) ** 2
        valid = st.alive & (d2 < PERCEPTION_DISTANCE**2)
        if not self.cfg.see_behind:
            valid &= lane_dist > -SEE_BEHIND
        valid[:, 0] = False
        k = min(self.cfg.vehicles_count - 1, st.x.shape[1] - 1)
        sort_key = torch.where(valid, lane_dist.abs(), torch.full_like(lane_dist, math.inf))
        # a stable sort in highway-env's list order: vehicles on a crossing road share one lane distance
        by_order = st.order.argsort(dim=1)
        by_key = sort_key.gather(1, by_order).sort(dim=1, stable=True)
        return by_order.gather(1, by_key.indices[:, :k]), torch.isfinite(by_key.values[:, :k])

    def observe(self, st: State | None = None) -> dict[str, torch.Tensor]:
        """Kinematics observation (presence, x, y, vx, vy of the ego and the vehicles `observed` picks, normalised
        and clipped to [-1, 1]), reward and flags."""
        st = self.state if st is None else st
        c = self.cfg
        bsz = st.x.shape[0]
        idx, present = self.observed(st)
        vx, vy = st.speed * torch.cos(st.heading), st.speed * torch.sin(st.heading)
        feats = torch.stack([st.x, st.y, vx, vy], -1)  # [B, N, 4]
        ego = feats[:, 0]
        others = feats.gather(1, idx.unsqueeze(-1).expand(-1, -1, 4))
        if not c.absolute:
            others = others - ego.unsqueeze(1)
        rows = torch.cat([ego.unsqueeze(1), others], 1)
        lo = torch.tensor([r[0] for r in c.features_range], device=self.device, dtype=self.dtype)
        hi = torch.tensor([r[1] for r in c.features_range], device=self.device, dtype=self.dtype)
        rows = (-1 + (rows - lo) * 2 / (hi - lo)).clamp(-1, 1)
        presence = torch.cat([torch.ones(bsz, 1, device=self.device, dtype=torch.bool), present], 1)
        obs = torch.cat([presence.to(self.dtype).unsqueeze(-1), rows], -1) * presence.unsqueeze(-1)
        if obs.shape[1] < c.vehicles_count:
            obs = torch.cat([obs, obs.new_zeros(bsz, c.vehicles_count - obs.shape[1], 5)], 1)

        lane = self.lanes.take(st.lane[:, 0])
        s_e, r_e = geo.local_coordinates(lane, st.x[:, 0], st.y[:, 0])
        crashed = st.crashed[:, 0].clone()  # copies: a reset writes the state in place, these go out in tensordicts
        arrived = (st.lane[:, 0] == self.exit_lane) & (s_e >= 25.0)
        on_road = geo.on_lane(lane, s_e, r_e)
        speed = st.speed[:, 0].clone()
        lo_v, hi_v = c.reward_speed_range
        high_speed = ((speed - lo_v) / (hi_v - lo_v)).clamp(0, 1)
        reward = c.collision_reward * crashed.to(self.dtype) + c.high_speed_reward * high_speed
        reward = torch.where(arrived, torch.full_like(reward, c.arrived_reward), reward) * on_road.to(self.dtype)
        return {"observation": obs, "reward": reward, "crashed": crashed, "arrived": arrived,
                "success": arrived & ~crashed, "speed": speed, "distance": st.odometer.clone()}

