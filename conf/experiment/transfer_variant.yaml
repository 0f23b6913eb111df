# @package _global_
# The transfer variant (transfer=warmstart: the three rules from the expert's weights, ending with the average of its
# weights) on the six source -> target pairs, dueling DQN, at IV.C's budget; its from-scratch arm is
# tl_vs_scratch's. Needs paper_training's experts. Its runs go to transfer_variant_avg/ (transfer_variant/ holds
# the same students evaluated on their last weights, from before the average: algo.average=null
# experiment.name=transfer_variant).
# The sweep below is the full 3 x 3 grid; the six off-diagonal pairs, as results/transfer_variant/ ran them:
#   for t in left straight right; do s=$(echo left straight right | tr ' ' '\n' | grep -vx $t | paste -sd,)
#     python -m trl_torchrl.train -m +experiment=transfer_variant task=$t transfer.source=$s; done
defaults:
  - paper_transfer
  - override /transfer: warmstart
  - _self_
experiment:
  name: transfer_variant_avg  # the students that end with their weights' average (above)
hydra:
  sweeper:
    params:  # the grid: one job per combination
      transfer.source: left,straight,right  # every source task
      task: left,straight,right  # every target task
      algo: dueling  # the paper's transfer algorithm
