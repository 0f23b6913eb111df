# @package _global_
# Section IV.A (Figs. 5-7): DQN and dueling DQN trained from scratch on each driving task, 4000 episodes.
#   python -m trl_torchrl.train -m +experiment=paper_training                      # 3 tasks x 2 algos x 3 seeds
#   python -m trl_torchrl.train -m +experiment=paper_training experiment.scale=0.1 seed=0,1,2,3,4
# Runs go to ${runs_dir}/paper_training (…_scale0.1 when scaled); a rerun skips the jobs already finished.
# These runs are the experts of paper_transfer and tl_vs_scratch.
defaults:
  - override /recipe: paper  # the paper's agent, as its Section IV ran it
experiment:
  name: paper_training
train:
  episodes: ${trl_scaled:4000,${experiment.scale}}
  eval_every: ${trl_scaled:250,${experiment.scale}}
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}
  sweeper:
    params:
      task: left,straight,right
      algo: dqn,dueling
      seed: 0,1,2
