# @package _global_
# The default: the paper's DQN / dueling DQN with two additions that make it learn the task (results/README.md,
# learning_attention/: 0.73 / 0.74 / 0.92 success on left / straight / right at 20k steps, vs always-accelerate
# 0.54 / 0.59 / 0.87).
#  - an ego-attention trunk (the paper gives no network): it does not depend on the row a vehicle lands in, which
#    the distance sort reshuffles as traffic moves; with the flat MLP, collisions stay at ~40% on the left turn;
#  - the clock: the fraction of the episode left is observed, and a time-out ends the TD target. The paper's state
#    does not show the 15 s limit, so waiting looks free and agents that learn to yield then time out.
algo:
  encoder: attention
  bootstrap_timeouts: false
env:
  time_feature: true
