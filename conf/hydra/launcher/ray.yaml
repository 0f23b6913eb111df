# Sweep jobs as Ray tasks: `python -m trl_torchrl.train -m hydra/launcher=ray ...` (pip install 'trl-torchrl[ray]').
# Same name as hydra-ray-launcher's own config, which Hydra then uses as this file's schema (train.py explains the
# silenced warning); without the plugin the file still composes, and trl_torchrl/launchers.py names the extra.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher  # the plugin's launcher class
ray:  # what the plugin passes to Ray
  init:  # keyword arguments of ray.init, once per sweep
    # null: RAY_ADDRESS if set, else a fresh local Ray on this machine; host:port: the head of a running cluster.
    address: null
    # null: Ray's default. The plugin would pass 75 MB, which Ray refuses when joining a cluster (hydra#2893).
    object_store_memory: null
  remote:  # keyword arguments of ray.remote, for each job
    # Cores one job reserves: its simulator and its learner share one thread; raise it with env.num_workers.
    num_cpus: 1
    # GPUs one job reserves (device=auto then puts its learner on CUDA); a fraction shares a GPU between jobs.
    num_gpus: 0
