# Plain DQN (paper eqs. 7-9): a Q-network (its trunk: conf/recipe/) trained on eq. 8's TD error, with a target
# network and replay.
# The paper gives no hyperparameters: these follow rl-agents' intersection DQN, adapted to short episodes (15
# decisions at most). dueling.yaml takes them all, so the two algorithms compare fairly.
name: dqn  # one head, Q(s, a) per action (dueling: value and advantage heads)
num_cells: [128, 128]  # hidden layer widths: rl-agents' intersection MLP
gamma: 0.95  # a 15 s horizon: 0.95^15 = 0.46, so arrival still credits the first decisions
lr: 5.0e-4  # Adam learning rate
batch_size: 64  # transitions per gradient step
buffer_size: 15000  # replay capacity in transitions
warmup_steps: 256  # env steps collected before the first update: four batches to sample the first one from
updates_per_step: 1  # gradient steps per env step
target_update: hard  # eq. 8's target network, copied every target_period updates (soft: Polyak with tau)
target_period: 512  # updates between hard target copies
tau: 0.005  # soft-update rate (target_update=soft only)
double_dqn: false  # eq. 8's max over the target network's own values
n_steps: 1  # eq. 8's one-step TD target
loss: l2  # eq. 8's squared TD error
grad_clip: 10.0  # max gradient norm: a few large TD errors cannot throw the network far
exploration:
  eps_init: 1.0  # uniform random actions at first
  eps_end: 0.05  # a little exploration to the end
  steps: 6000  # T_exp: epsilon decays over the start of training, leaving the rest for the greedy policy to settle
  schedule: linear  # epsilon falls linearly from eps_init to eps_end over steps
