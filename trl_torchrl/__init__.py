"""trl-torchrl: transfer deep RL for autonomous-vehicle decision-making at an unsignalized intersection."""

__version__ = "0.1.0"


def _register_gymnasium_envs() -> None:
    # Gymnasium 1.x loads no plugin entry points: the ids exist once this package is imported. The entry points are
    # strings, so torch, TorchRL and highway-env load only when an env is made.
    import gymnasium

    # the versions mirror highway-env's intersection-v0 (the paper's) and -v2 (`trl_torchrl/envs/gym.py`)
    for version in ("v0", "v2"):
        if f"trl_torchrl/Intersection-{version}" not in gymnasium.registry:
            gymnasium.register(f"trl_torchrl/Intersection-{version}",
                               entry_point=f"trl_torchrl.envs.gym:gym_env_{version}",
                               vector_entry_point=f"trl_torchrl.envs.gym:vector_env_{version}")


_register_gymnasium_envs()
