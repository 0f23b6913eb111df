# @package _global_
# The agent exactly as the paper states it: a flat MLP over the paper's state (presence, x, y, vx, vy of the ego and
# the 14 nearest vehicles), with TorchRL's default of bootstrapping the TD target at the 15 s time limit.
# `python -m trl_torchrl.reproduce` runs IV.A with it too; results/paper/ compares it with the default recipe.
algo:
  encoder: mlp  # a flat MLP over all rows: the plainest reading of the paper's unstated network
  bootstrap_timeouts: true  # TorchRL's default: the time limit is not a terminal state
env:
  time_feature: false  # the paper's state: no clock
