task:
  name: right
algo:
  name: dueling
  num_cells:
  - 128
  - 128
  encoder: attention
  embed: 64
  heads: 2
  fourier: 0
  out_layers: 1
  interactions: 0
  gamma: 0.95
  lr: 0.0005
  lr_end: null
  lr_decay_updates: 40000
  batch_size: 64
  buffer_size: 15000
  warmup_steps: 256
  updates_per_step: 1
  target_update: hard
  target_period: 512
  tau: 0.005
  double_dqn: false
  n_steps: 1
  bootstrap_timeouts: true
  loss: l2
  grad_clip: 10.0
  replay: uniform
  priority_alpha: 0.6
  priority_beta: 0.4
  priority_beta_updates: 40000
  average: null
  compile: true
  exploration:
    eps_init: 1.0
    eps_end: 0.05
    steps: 6000
    schedule: linear
transfer:
  source: null
  checkpoint: null
  experts_dir: null
  zoo: true
  init: scratch
  beta0: 0.8
  steps: 3000
env:
  action: accel
  version: v0
  num_workers: 1
  backend: batched
  batch_size: 64
  kernel: auto
  collector: sync
  duration: 15
  simulation_frequency: 20
  spawn_probability: 0.6
  initial_vehicle_count: 10
  relative: false
  see_behind: false
  time_feature: true
  velocity_change: false
  extra: {}
logger:
  backend: csv
  project: trl-torchrl
  group: null
  mode: auto
  tags: []
train:
  episodes: 4000
  frames: 0
  eval_every: 500
  eval_episodes: 100
  video_every: 0
  final_eval_episodes: 200
  eval_backend: batched
  final_eval_workers: 2
  checkpoint_every: 100
  resume: false
  progress: true
  seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  retry_failed: 0.0
experiment:
  name: ''
  scale: 1.0
seed: 1
device: auto
runs_dir: runs/ceiling/bootstrap_timeouts
run_name: ''
