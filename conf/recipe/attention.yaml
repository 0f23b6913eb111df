# @package _global_
# The default: the paper's DQN / dueling DQN with two additions that make it learn the task (how well, against
# always-accelerate and the paper's agent: results/paper/, IV.A with both recipes; results/README.md, oracle/).
#  - an ego-attention trunk (the paper gives no network): it does not depend on the row a vehicle lands in, which
#    the distance sort reshuffles as traffic moves, while a flat MLP reads each row as a fixed input;
#  - the clock: the fraction of the episode left is observed, and a time-out ends the TD target. The paper's state
#    does not show the 15 s limit, so waiting looks free and agents that learn to yield then time out.
algo:
  encoder: attention  # the ego's row attends over the vehicles' rows, whatever their order
  bootstrap_timeouts: false  # a time-out ends the TD target: waiting out the clock is not free
env:
  time_feature: true  # observe the fraction of the episode left, so the time-out is predictable
