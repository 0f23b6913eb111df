"""The paper's intersection (Section III.A / III.C), stated once: both backends, the trainer's config schema and
`conf/env/paper.yaml` take their env settings from here.

Plain data, no simulator imports: the batched backend and the config schema read it without loading highway-env.
"""

from __future__ import annotations

from typing import Any

# The highway-env config of the paper; highway-env's intersection starts from its own defaults and these replace
# them (`TaskIntersectionEnv.default_config`). The batched simulator's defaults are the same values (`SimConfig`).
PAPER_CONFIG: dict[str, Any] = {
    "simulation_frequency": 20,  # [Hz] paper: 20 Hz (highway-env default 15)
    "policy_frequency": 1,  # one decision per second
    "duration": 15,  # [s] paper: 15 s (highway-env default 13)
    "spawn_probability": 0.6,  # chance per second that a new surrounding vehicle enters (highway-env's value)
    "initial_vehicle_count": 10,  # surrounding vehicles placed at reset (highway-env's value)
    "observation": {
        "type": "Kinematics",
        "vehicles_count": 15,  # ego + 14 nearest, paper's N = 15
        "features": ["presence", "x", "y", "vx", "vy"],  # paper's {s_x, s_y, v_x, v_y} (+ presence mask)
        "features_range": {"x": [-100, 100], "y": [-100, 100], "vx": [-20, 20], "vy": [-20, 20]},
        "absolute": True,
        "normalize": True,
        "flatten": False,
        "observe_intentions": False,
    },
    "collision_reward": -5,  # eq. 28
    "high_speed_reward": 1,
    "arrived_reward": 1,
    "reward_speed_range": [7.0, 9.0],  # "highest speed" as highway-env grades it: 0 below 7 m/s, 1 above 9
    "accelerations": [-5.0, 0.0, 5.0],  # [m/s^2] eq. 21, used by action="accel"
    "speed_range": [0.0, 10.0],  # [m/s] ego speed limits under action="accel" (the lanes' limit is 10 m/s)
}

# highway-env action configs of the two action spaces: the paper's accelerations, or highway-env's target speeds.
ACTION_CONFIGS: dict[str, dict[str, Any]] = {
    "accel": {"type": "Accel"},
    "meta": {"type": "DiscreteMetaAction", "longitudinal": True, "lateral": False, "target_speeds": [0, 4.5, 9]},
}
ACTIONS: tuple[str, ...] = tuple(ACTION_CONFIGS)

# highway-env's versions of the intersection, as the config they differ by. v2 (`ConnectedLaneIntersectionEnv`)
# lets other vehicles find their front vehicle on the lanes connected to theirs, not only on their own lane segment
# (HighwayEnv PR 667); v0 is the paper's.
VERSIONS: dict[str, dict[str, Any]] = {
    "v0": {"neighbour_vehicles_connected_lanes": False},
    "v2": {"neighbour_vehicles_connected_lanes": True},
}

# The settings the trainer's config exposes as env.<key> (the rest go through env.extra).
SCHEMA_KEYS: tuple[str, ...] = ("duration", "simulation_frequency", "spawn_probability", "initial_vehicle_count")

FEATURE_AXES: tuple[str, ...] = ("x", "y", "vx", "vy")  # the normalised features, in observation order


def features_range(ranges: dict[str, list]) -> tuple[tuple[float, float], ...]:
    """An observation config's `features_range` as (lo, hi) pairs in `FEATURE_AXES` order."""
    return tuple((float(ranges[k][0]), float(ranges[k][1])) for k in FEATURE_AXES)
