# @package _global_
# The default: the paper's DQN / dueling DQN with two additions that make it learn the task (how well, against
# always-accelerate and the paper's agent: results/paper/, IV.A with both recipes; results/README.md, oracle/).
#  - an ego-attention trunk (the paper gives no network): it does not depend on the row a vehicle lands in, which
#    the distance sort reshuffles as traffic moves; with the flat MLP, left-turn collisions stop falling early
#    (results/learning_batched/, in git history);
#  - the clock: the fraction of the episode left is observed, and a time-out ends the TD target. The paper's state
#    does not show the 15 s limit, so waiting looks free and agents that learn to yield then time out.
algo:
  encoder: attention
  bootstrap_timeouts: false
env:
  time_feature: true
