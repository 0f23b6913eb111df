# Sweep jobs as local processes through submitit (pip install 'trl-torchrl[slurm]'): the SLURM path without a
# cluster, for testing: `python -m trl_torchrl.train -m hydra/launcher=submitit_local ...`.
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher  # the plugin's local launcher
# submitit's pickled jobs and their stdout/stderr, one folder per job.
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
# Wall-clock limit of one job, minutes.
timeout_min: 120
