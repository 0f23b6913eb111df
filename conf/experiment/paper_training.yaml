# @package _global_
# Section IV.A (Figs. 5-7): DQN and dueling DQN trained from scratch on each driving task, 4000 episodes.
#   python -m trl_torchrl.train -m +experiment=paper_training            # 3 tasks x 2 algos, 10 seeds per job
#   python -m trl_torchrl.train -m +experiment=paper_training experiment.scale=0.1 'train.seeds=[0,1,2]'
#   python -m trl_torchrl.train -m +experiment=paper_training recipe=paper   # the paper's agent as stated
# Runs go to ${runs_dir}/paper_training (…_scale0.1 when scaled); a rerun skips the jobs already finished.
# These runs are the experts of paper_transfer and tl_vs_scratch.
experiment:
  name: paper_training
env:
  backend: batched  # K x 64 scenes in one simulator (fidelity: results/fidelity/)
  batch_size: 64
train:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]  # one process trains the ten seeds of a grid cell (stacked learner)
  eval_backend: batched  # the fixed evaluation scenes all at once; train.eval_backend=highway for the reference
  final_eval_episodes: 200
  episodes: ${trl_scaled:4000,${experiment.scale}}
  eval_every: ${trl_scaled:250,${experiment.scale}}
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}
  sweeper:
    params:
      task: left,straight,right
      algo: dqn,dueling
