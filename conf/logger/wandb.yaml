# Weights & Biases: offline (no account, no network; `wandb sync <run>/wandb/offline-run-*` later) unless
# WANDB_API_KEY is set. Runs carry task/algo/seed/source (and experiment) as config and tags. group defaults to the
# experiment (+experiment=...: one sweep, one group), else to the run name without its seed; job_type is always the
# run name without its seed, so a dashboard can group seeds of one setting.
backend: wandb
project: trl-torchrl
group: null
mode: auto
tags: []
