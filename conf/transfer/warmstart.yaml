# @package _global_
# A transfer variant: the paper's three rules (eq. 13, unchanged) with the student starting from the expert's
# weights (transfer.init=expert), so what the expert knows about the junction is kept, not only shown; and, as
# that student already acts as the expert does, epsilon starts at 0.2 instead of 1 (the same decay to 0.05 over
# algo.exploration.steps). Needs an expert with the student's network. Measured against scratch in
# results/transfer_variant/ (runs of the first version, epsilon from 1, differ in this setting: move them aside
# before running +experiment=transfer_variant again over them).
#   python -m trl_torchrl.train task=left transfer=warmstart transfer.source=straight
defaults:
  - default@transfer
  - _self_
transfer:
  init: expert
algo:
  exploration:
    eps_init: 0.2
