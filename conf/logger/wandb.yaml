# Weights & Biases: offline (no account, no network; `wandb sync <run>/wandb/offline-run-*` later) unless
# WANDB_API_KEY is set. Runs carry task/algo/seed/source (and experiment) as config and tags. group defaults to the
# experiment (+experiment=...: one sweep, one group), else to the run name without its seed; job_type is always the
# run name without its seed, so a dashboard can group seeds of one setting.
backend: wandb  # Weights & Biases (episodes.csv is written as well)
project: trl-torchrl  # the W&B project every run and report logs to
group: null  # null: the experiment, else the run name without its seed (above)
mode: auto  # online when WANDB_API_KEY is set, else offline; or online / offline
tags: []  # extra tags, beside task, algo, seed and source
