# Dueling DQN (paper eqs. 10-12): shared trunk, value head V(s) and advantage head A(s, a), Q = V + A - mean A.
# Every hyperparameter is plain DQN's (dqn.yaml), so the two algorithms compare fairly.
defaults:
  - dqn
  - _self_
name: dueling  # the value and mean-subtracted advantage heads
