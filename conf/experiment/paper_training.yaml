# @package _global_
# Section IV.A (Figs. 5-7): DQN and dueling DQN trained from scratch on each driving task, 4000 episodes.
#   python -m trl_torchrl.train -m +experiment=paper_training            # 3 tasks x 2 algos, 10 seeds per job
#   python -m trl_torchrl.train -m +experiment=paper_training experiment.scale=0.1 'train.seeds=[0,1,2]'
#   python -m trl_torchrl.train -m +experiment=paper_training recipe=paper experiment.name=paper_training_mlp
#     (the paper's agent as stated, in a directory of its own: the runs' names do not tell the recipes apart)
# Runs go to ${runs_dir}/paper_training (…_scale0.1 when scaled); a rerun skips the jobs already finished.
# These runs are the experts of paper_transfer and tl_vs_scratch.
experiment:
  name: paper_training  # the sweep's directory under runs_dir and its W&B group
env:
  backend: batched  # K x 64 scenes in one simulator (fidelity: results/fidelity/)
  batch_size: 64  # scenes per member, the batched default, so K members step K x 64
train:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]  # one process trains the ten seeds of a grid cell (stacked learner)
  eval_backend: batched  # the fixed evaluation scenes all at once; train.eval_backend=highway for the reference
  final_eval_episodes: 200  # fixed final-evaluation scenes per run, all at once on the batched backend
  episodes: ${trl_scaled:4000,${experiment.scale}}  # the paper's budget, times experiment.scale
  eval_every: ${trl_scaled:250,${experiment.scale}}  # evaluations during training scale with the budget
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}  # <name>[_scale<x>]: apart per scale
  sweeper:
    params:  # the grid: one job per combination
      task: left,straight,right  # every driving task
      algo: dqn,dueling  # both of the paper's algorithms
