"""trl-torchrl: transfer deep RL for autonomous-vehicle decision-making at an unsignalized intersection."""

__version__ = "0.1.0"


def _register_gymnasium_envs() -> None:
    # Gymnasium 1.x loads no plugin entry points: the ids exist once this package is imported. The entry points are
    # strings, so torch, TorchRL and highway-env load only when an env is made.
    import gymnasium

    if "trl_torchrl/Intersection-v0" not in gymnasium.registry:
        gymnasium.register("trl_torchrl/Intersection-v0", entry_point="trl_torchrl.envs.gym:make_gym_env",
                           vector_entry_point="trl_torchrl.envs.gym:make_vector_env")


_register_gymnasium_envs()
