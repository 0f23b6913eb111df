# @package _global_
# Section IV.C (Figs. 11-12): transfer against learning from scratch at the paper's transfer budget, 1000 episodes.
# This experiment is the from-scratch arm, on every target and both algos (the paper shows dueling DQN on the left
# turn); the transfer arms are paper_transfer's runs at the same budget, and the report pairs them:
#   python -m trl_torchrl.train -m +experiment=paper_training      # the experts
#   python -m trl_torchrl.train -m +experiment=paper_transfer      # the transfer arms
#   python -m trl_torchrl.train -m +experiment=tl_vs_scratch       # the from-scratch arms
# (python -m trl_torchrl.reproduce runs all of Section IV and the report.)
experiment:
  name: tl_vs_scratch  # the sweep's directory under runs_dir and its W&B group
env:
  backend: batched  # K x 64 scenes in one simulator (fidelity: results/fidelity/)
  batch_size: 64  # scenes per member, the batched default, so K members step K x 64
train:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]  # one process trains the ten seeds of a grid cell (stacked learner)
  eval_backend: batched  # the fixed evaluation scenes all at once; train.eval_backend=highway for the reference
  final_eval_episodes: 200  # fixed final-evaluation scenes per run, all at once on the batched backend
  episodes: ${trl_scaled:1000,${experiment.scale}}  # the paper's transfer budget, times experiment.scale
  eval_every: ${trl_scaled:100,${experiment.scale}}  # evaluations during training scale with the budget
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}  # <name>[_scale<x>]: apart per scale
  sweeper:
    params:  # the grid: one job per combination
      task: left,straight,right  # every driving task
      algo: dqn,dueling  # both of the paper's algorithms
