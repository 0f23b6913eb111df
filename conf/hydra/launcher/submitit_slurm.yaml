# Sweep jobs as a SLURM job array: `python -m trl_torchrl.train -m hydra/launcher=submitit_slurm ...`
# (pip install 'trl-torchrl[slurm]'). Same name as hydra-submitit-launcher's config, its schema here; every other
# field of that schema (qos, account, constraint, gres, additional_parameters, ...) can be set from the command line.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher  # the plugin's SLURM launcher
# submitit's pickled jobs and their stdout/stderr, one folder per SLURM job id, beside the runs.
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
# Wall-clock limit of one job, minutes (how long runs take: results/README.md).
timeout_min: 120
# Cores per job: one for the simulator and learner, one spare for Python and I/O; raise it with env.num_workers.
cpus_per_task: 2
# Memory per job, GB (a job's peak memory, replay buffer and networks included: results/README.md, Speed).
mem_gb: 4
# GPUs per job's node: 0 trains on CPU; 1 puts the learner on CUDA (device=auto).
gpus_per_node: 0
# SLURM partition; null: the cluster's default.
partition: null
# Most jobs of the array running at once.
array_parallelism: 64
# Shell lines run before each job, e.g. ["source /shared/venv/bin/activate"]; null: none.
setup: null
