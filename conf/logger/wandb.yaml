# Weights & Biases: offline (no account, no network; `wandb sync <run>/wandb/offline-run-*` later) unless
# WANDB_API_KEY is set. Runs carry task/algo/seed/source as config and tags; group defaults to the run name
# without its seed, so seeds of one setting group together.
backend: wandb
project: trl-torchrl
group: null
mode: auto
tags: []
