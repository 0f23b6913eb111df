# A transfer variant: the paper's three rules (eq. 13, unchanged) with the student starting from the expert's
# weights (transfer.init=expert), so what the expert knows about the junction is kept, not only shown.
# Needs an expert with the student's network. Measured against scratch in results/transfer_variant/.
#   python -m trl_torchrl.train task=left transfer=warmstart transfer.source=straight
defaults:
  - default
  - _self_
init: expert
