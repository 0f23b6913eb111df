# @package _global_
# The agent exactly as the paper states it: a flat MLP over the paper's state (presence, x, y, vx, vy of the ego and
# the 14 nearest vehicles), with TorchRL's default of bootstrapping the TD target at the 15 s time limit.
# `python -m trl_torchrl.reproduce` runs IV.A with it too (results/paper/). How it compares with always-accelerate:
# results/learning_batched/, in git history.
algo:
  encoder: mlp
  bootstrap_timeouts: true
env:
  time_feature: false
