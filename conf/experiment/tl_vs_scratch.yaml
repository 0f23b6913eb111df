# @package _global_
# Section IV.C (Figs. 11-12): dueling DQN on the left turn for 1000 episodes, from scratch and guided by the
# straight-crossing expert of paper_training (same scale). transfer.source=null is the from-scratch arm.
#   python -m trl_torchrl.train -m +experiment=paper_training task=straight algo=dueling
#   python -m trl_torchrl.train -m +experiment=tl_vs_scratch
defaults:
  - override /task: left
  - override /algo: dueling
experiment:
  name: tl_vs_scratch
env:
  backend: batched  # K x 64 scenes in one simulator (fidelity: results/fidelity/)
  batch_size: 64
train:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]  # one process trains the ten seeds of a grid cell (stacked learner)
  eval_backend: batched  # the fixed evaluation scenes all at once; train.eval_backend=highway for the reference
  final_eval_episodes: 200
  episodes: ${trl_scaled:1000,${experiment.scale}}
  eval_every: ${trl_scaled:100,${experiment.scale}}
transfer:
  experts_dir: ${runs_dir}/${trl_experiment_dir:paper_training,${experiment.scale}}
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}
  sweeper:
    params:
      transfer.source: null,straight
