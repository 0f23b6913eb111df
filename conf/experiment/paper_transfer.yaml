# @package _global_
# Section IV.B (Figs. 8-10): experts from each source task guide learning on each target task (three-rule
# exploration, eq. 13), for DQN and dueling DQN. The paper uses sources left and straight; right is added here,
# and source = target is kept as the matrix diagonal. Needs the experts of paper_training at the same scale:
#   python -m trl_torchrl.train -m +experiment=paper_training
#   python -m trl_torchrl.train -m +experiment=paper_transfer
# Each job takes the expert with its own seed (else the newest) from the paper_training directory.
# Budget: 1000 episodes, the paper's only stated transfer budget (IV.C; IV.B states none). Transfer is about
# learning faster, so it is measured where a learner from scratch has not yet converged; tl_vs_scratch holds the
# from-scratch arms at the same budget.
experiment:
  name: paper_transfer  # the sweep's directory under runs_dir and its W&B group
env:
  backend: batched  # K x 64 scenes in one simulator (fidelity: results/fidelity/)
  batch_size: 64  # scenes per member, the batched default, so K members step K x 64
train:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]  # one process trains the ten seeds of a grid cell (stacked learner)
  eval_backend: batched  # the fixed evaluation scenes all at once; train.eval_backend=highway for the reference
  final_eval_episodes: 200  # fixed final-evaluation scenes per run, all at once on the batched backend
  episodes: ${trl_scaled:1000,${experiment.scale}}  # the paper's transfer budget, times experiment.scale
  eval_every: ${trl_scaled:100,${experiment.scale}}  # evaluations during training scale with the budget
transfer:
  experts_dir: ${runs_dir}/${trl_experiment_dir:paper_training,${experiment.scale}}  # paper_training, same scale
hydra:
  sweep:
    dir: ${runs_dir}/${trl_experiment_dir:${experiment.name},${experiment.scale}}  # <name>[_scale<x>]: apart per scale
  sweeper:
    params:  # the grid: one job per combination
      transfer.source: left,straight,right  # sources: the paper's left and straight, plus right
      task: left,straight,right  # every driving task
      algo: dqn,dueling  # both of the paper's algorithms
