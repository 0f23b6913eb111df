# @package _global_
# A transfer variant: the paper's three rules (eq. 13, unchanged) with the student starting from the expert's
# weights (transfer.init=expert), so what the expert knows about the junction is kept, not only shown; as that
# student already acts as the expert does, epsilon starts at 0.2 instead of 1 (the same decay to 0.05 over
# algo.exploration.steps); and the network it ends with is the moving average of its weights (algo.average), since a
# warm-started student can swing into a phase of waiting out the clock and the last weights may be caught in one
# (results/transfer_variant/). Needs an expert with the student's network.
#   python -m trl_torchrl.train task=left transfer=warmstart transfer.source=straight
defaults:
  - default@transfer
  - _self_
transfer:
  init: expert  # the student starts from the expert's weights
algo:
  average: 0.9995  # EMA decay of the weights evaluated and kept: the average, not the last weights
  exploration:
    eps_init: 0.2  # the warm student already acts as the expert: less random exploration
