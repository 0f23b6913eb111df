# @package _global_
# The agent exactly as the paper states it: a flat MLP over the paper's state (presence, x, y, vx, vy of the ego and
# the 14 nearest vehicles), with TorchRL's default of bootstrapping the TD target at the 15 s time limit.
# Section IV's experiments (conf/experiment/) use it. How it compares with always-accelerate: results/README.md,
# learning_batched/.
algo:
  encoder: mlp
  bootstrap_timeouts: true
env:
  time_feature: false
