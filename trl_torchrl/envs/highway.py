"""highway-env's intersection, configured as in the paper (Section III), with the paper's action space.

Everything that knows highway-env lives here: the task table, the acceleration action type (eqs. 21-27) and the
gymnasium env subclass that applies the paper's config (`paper.py`) and adds a per-task arrival test and an odometer.
"""

from __future__ import annotations

import functools
import os
import numpy as np
from gymnasium import spaces
from highway_env.envs.common.action import ActionType, DiscreteMetaAction
from highway_env.envs.common.observation import observation_factory
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from trl_torchrl.envs.paper import ACTION_CONFIGS, ACTIONS, PAPER_CONFIG  # noqa: F401 (ACTIONS: re-exported)

_SPEED_RANGE = tuple(PAPER_CONFIG["speed_range"])

# The ego always enters from the south arm (o0); exits: o1 west (left), o2 north (straight), o3 east (right).
TASKS: dict[str, str] = {"left": "o1", "straight": "o2", "right": "o3"}


class OdometerMixin:
    """Accumulates the distance driven (m) along the actual path, one simulation frame at a time."""

    odometer: float = 0.0

    def step(self, dt: float) -> None:
        self.odometer += abs(self.speed) * dt  # position advances with the pre-update speed
        super().step(dt)


class AccelVehicle(OdometerMixin, ControlledVehicle):
    """The ego of eqs. 21-27: a held longitudinal acceleration, with highway-env's lateral controller (eqs. 14-18)
    steering along the planned route on every simulation frame."""

    def __init__(self, *args, speed_range: tuple[float, float] = _SPEED_RANGE, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.speed_range = tuple(float(s) for s in speed_range)
        self.commanded_acceleration = 0.0

    def act(self, action: float | None = None) -> None:
        # road.act() calls this every frame with no action: keep the last command.
        if action is not None:
            self.commanded_acceleration = float(action)
        self.follow_road()
        Vehicle.act(self, {"steering": self.steering_control(self.target_lane_index),
                           "acceleration": self.commanded_acceleration})

    def step(self, dt: float) -> None:
        if not self.crashed:  # a crashed vehicle brakes to a stop (Vehicle.clip_actions)
            lo, hi = self.speed_range
            acc = self.action["acceleration"]
            self.action["acceleration"] = min(max(acc, (lo - self.speed) / dt), (hi - self.speed) / dt)
        super().step(dt)


class OdometerMDPVehicle(OdometerMixin, MDPVehicle):
    """highway-env's target-speed ego (action="meta"), with the odometer."""


class AccelAction(ActionType):
    """Discrete longitudinal accelerations, held for the whole decision period."""

    def __init__(self, env, accelerations=tuple(PAPER_CONFIG["accelerations"]), speed_range=_SPEED_RANGE,
                 **kwargs) -> None:
        super().__init__(env)
        self.accelerations = np.asarray(accelerations, dtype=float)
        self.speed_range = tuple(speed_range)

    def space(self) -> spaces.Space:
        return spaces.Discrete(len(self.accelerations))

    @property
    def vehicle_class(self):
        return functools.partial(AccelVehicle, speed_range=self.speed_range)

    def act(self, action: int | np.ndarray) -> None:
        self.controlled_vehicle.act(self.accelerations[int(action)])

    def get_available_actions(self) -> list[int]:
        return list(range(len(self.accelerations)))


class MetaAction(DiscreteMetaAction):
    """highway-env's SLOWER / IDLE / FASTER target-speed actions, on an ego with the odometer."""

    @property
    def vehicle_class(self):
        return functools.partial(OdometerMDPVehicle, target_speeds=self.target_speeds)


class TaskIntersectionEnv(IntersectionEnv):
    """highway-env's intersection with the paper's config, a task (destination) and the chosen action space.

    Differences from the parent: `has_arrived` also checks that the exit is the task's own, `info` carries the
    odometer and the arrival flag, and `action={"type": "Accel"}` selects :class:`AccelAction`.
    """

    frame_hook = None  # called before each simulation frame, if set (a background reset pauses there)

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(PAPER_CONFIG)
        config["action"] = dict(ACTION_CONFIGS["accel"])
        return config

    def render(self) -> np.ndarray | None:
        if self.viewer is not None or self.render_mode != "rgb_array" or "SDL_VIDEODRIVER" in os.environ:
            return super().render()
        # Frames need no display, and SDL's default driver looks for a desktop and prints a false "error:". SDL
        # reads the driver when the first render starts the viewer's display; unset again after it, a later
        # render_mode="human" env in this process (or a child) still gets a window.
        os.environ["SDL_VIDEODRIVER"] = "offscreen"
        try:
            return super().render()
        finally:
            del os.environ["SDL_VIDEODRIVER"]

    def define_spaces(self) -> None:
        # The parent's action_factory knows only highway-env's own types.
        self.observation_type = observation_factory(self, self.config["observation"])
        action_config = dict(self.config["action"])
        kind = action_config.pop("type")
        if kind == "Accel":
            self.action_type = AccelAction(
                self, accelerations=self.config["accelerations"], speed_range=self.config["speed_range"]
            )
        elif kind == "DiscreteMetaAction":
            self.action_type = MetaAction(self, **action_config)
        else:
            raise ValueError(f"unknown action type {kind!r}: use 'Accel' or 'DiscreteMetaAction'")
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    def _make_road(self) -> None:
        super()._make_road()
        step = self.road.step

        def hooked_step(dt: float) -> None:
            if self.frame_hook is not None:
                self.frame_hook()
            step(dt)

        self.road.step = hooked_step

    def has_arrived(self, vehicle: Vehicle, exit_distance: float = 25) -> bool:
        return super().has_arrived(vehicle, exit_distance) and vehicle.lane_index[1] == self.config["destination"]

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["distance"] = float(getattr(self.vehicle, "odometer", 0.0))
        info["arrived"] = bool(self.has_arrived(self.vehicle))
        return info
