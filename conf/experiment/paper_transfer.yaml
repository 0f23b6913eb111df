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
  name: paper_transfer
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
      transfer.source: left,straight,right
      task: left,straight,right
      algo: dqn,dueling
