"""Bridges to highway-env, the reference: lane ids of its network, and a highway-env scene copied into a `State`
(for the fidelity checks in tests/test_batched.py and benchmarks/fidelity.py)."""

from __future__ import annotations

import torch

from trl_torchrl.envs.batched import geometry as geo
from trl_torchrl.envs.batched.dynamics import State


def lane_ids(network) -> dict[tuple[str, str, int], int]:
    """highway-env lane index -> lane id, in the network's own iteration order (that of the lane table)."""
    ids = {}
    for _from, to_dict in network.graph.items():
        for _to, lanes in to_dict.items():
            for k in range(len(lanes)):
                ids[(_from, _to, k)] = len(ids)
    return ids


def _route_of(vehicle, ids) -> tuple[list[int], int]:
    """(route lane ids incoming/turn/exit, stage) of a highway-env vehicle from its target lane and remaining route."""
    remaining = [ids[vehicle.target_lane_index]] + [ids[(a, b, 0)] for a, b, _ in (vehicle.route or [])[1:]]
    if vehicle.route and vehicle.route[0][:2] != vehicle.target_lane_index[:2]:  # route not yet popped: keep it
        remaining = [ids[(a, b, 0)] for a, b, _ in vehicle.route]
    remaining = remaining[-3:]
    stage = 3 - len(remaining)
    return [remaining[0]] * stage + remaining, stage


def state_from_highway(gym_env, max_vehicles: int = 32, dtype=torch.float64) -> tuple[State, list]:
    """A B=1 `State` holding the highway-env scene of `gym_env` (a TaskIntersectionEnv), and the highway-env vehicle
    of each slot (slot 0: the ego)."""
    road, ego = gym_env.road, gym_env.vehicle
    ids = lane_ids(road.network)
    vehicles = [ego] + [v for v in road.vehicles if v is not ego]
    order = {id(v): k for k, v in enumerate(road.vehicles)}
    if len(vehicles) > max_vehicles:
        raise ValueError(f"{len(vehicles)} vehicles do not fit in {max_vehicles} slots")
    st = State.empty(1, max_vehicles, "cpu", dtype)
    for n, v in enumerate(vehicles):
        st.x[0, n], st.y[0, n] = float(v.position[0]), float(v.position[1])
        st.heading[0, n], st.speed[0, n] = float(v.heading), float(v.speed)
        st.alive[0, n], st.crashed[0, n] = True, bool(v.crashed)
        st.order[0, n] = order[id(v)]
        st.lane[0, n] = ids[v.lane_index]
        route, stage = _route_of(v, ids)
        st.route[0, n] = torch.tensor(route)
        st.stage[0, n] = stage
        st.target_speed[0, n] = float(getattr(v, "target_speed", 0.0))
        st.yielding[0, n] = bool(getattr(v, "is_yielding", False))
        st.delta[0, n] = float(getattr(v, "DELTA", 4.0))
        if v.impact is not None:
            st.impact_x[0, n], st.impact_y[0, n] = float(v.impact[0]), float(v.impact[1])
            st.has_impact[0, n] = True
    st.ego_accel[0] = float(getattr(ego, "commanded_acceleration", 0.0))
    st.odometer[0] = float(getattr(ego, "odometer", 0.0))
    st.road_steps[0] = int(road.steps)
    st.time[0] = round(gym_env.time)
    return st, vehicles


def check_lane_table(network, lanes: geo.Lanes) -> None:
    """Raise if the lane ids or kinds of `network` differ from the table's (the routes depend on them)."""
    for (a, b, _), i in lane_ids(network).items():
        kind = i % 5
        want = {geo.IN: ("o", "ir"), geo.EXIT: ("il", "o")}.get(kind, ("ir", "il"))
        if not (a.startswith(want[0]) and b.startswith(want[1]) and not (kind == geo.IN and a.startswith("i"))):
            raise AssertionError(f"lane {i} is {a}->{b}, expected kind {kind}")
