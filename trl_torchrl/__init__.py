"""trl-torchrl: transfer deep RL for autonomous-vehicle decision-making at an unsignalized intersection."""

__version__ = "0.1.0"


def _register_gymnasium_envs() -> None:
    # Gymnasium 1.x loads no plugin entry points: the ids exist once this package is imported. The entry points are
    # strings, so torch, TorchRL and highway-env load only when an env is made.
    import warnings

    import gymnasium

    # v0 is the paper's scene, kept on purpose: Gymnasium calls an id "out of date" wherever a newer version exists
    warnings.filterwarnings("ignore", message=r".*trl_torchrl/Intersection-v0 is out of date",
                            category=DeprecationWarning)
    # the versions mirror highway-env's intersection-v0 (the paper's) and -v2 (`trl_torchrl/envs/gym.py`)
    for version in ("v0", "v2"):
        if f"trl_torchrl/Intersection-{version}" not in gymnasium.registry:
            gymnasium.register(f"trl_torchrl/Intersection-{version}",
                               entry_point=f"trl_torchrl.envs.gym:gym_env_{version}",
                               vector_entry_point=f"trl_torchrl.envs.gym:vector_env_{version}")


_register_gymnasium_envs()
