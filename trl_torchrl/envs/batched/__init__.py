"""A batched intersection simulator: highway-env's intersection task (paper Section III), B scenes at once.

`geometry` (the lane table), `dynamics` (controllers, IDM, regulation, kinematics, collisions, as tensor ops: the
reference, and the GPU path), `kernel` (the same frames compiled per scene with numba: the CPU path), `sim`
(spawning, reset, decisions, observation, reward), `env` (the TorchRL env), `reference` (copying highway-env scenes
in).
"""

from trl_torchrl.envs.batched.env import BatchedIntersectionEnv, sim_config

__all__ = ["BatchedIntersectionEnv", "sim_config"]
