# Dueling DQN (paper eqs. 10-12): shared trunk, value head V(s) and advantage head A(s, a), Q = V + A - mean A.
# Hyperparameters (the paper gives none) follow rl-agents' intersection DQN, adapted to short episodes (15
# decisions at most): MLP [128, 128], gamma 0.95 (a 15 s horizon: 0.95^15 = 0.46 still credits arrival), batch 64,
# buffer 15000, hard target copy every 512 updates; epsilon 1 -> 0.05 over 6000 steps (under a third of the 20k-step
# learning benchmark, so the greedy policy has most of it to settle); lr 5e-4 with gradient-norm clip 10.
name: dueling
num_cells: [128, 128]
gamma: 0.95
lr: 5.0e-4
batch_size: 64
buffer_size: 15000
warmup_steps: 256
updates_per_step: 1
target_update: hard
target_period: 512
tau: 0.005
double_dqn: false
n_steps: 1
loss: l2
grad_clip: 10.0
exploration:
  eps_init: 1.0
  eps_end: 0.05
  steps: 6000
  schedule: linear
