# Transfer (paper Section II.C, eq. 13). Inactive until an expert is named:
#   transfer.source=<task>       best checkpoint of the finished from-scratch run of <task> with the same algo and
#                                env version: the student's network and observation first, then its seed, the newest
#   transfer.checkpoint=<path>   an explicit expert checkpoint
# (transfer=warmstart: the same rules, the student starting from the expert's weights; conf/transfer/warmstart.yaml)
# Defaults: beta0 = 0.8 trusts the expert for most early actions but keeps 20% for the student's own
# epsilon-greedy rules from the first step, so the replay buffer also sees the student's mistakes; T_tran = 3000
# steps hands over before epsilon ends (T_exp = algo.exploration.steps = 6000), so the
# student then explores around the expert's behaviour rather than the random one.
source: null  # the expert's task (null: no transfer, unless checkpoint is given)
checkpoint: null  # an explicit expert checkpoint, used instead of the lookup by source
init: scratch  # fresh student weights, the expert guiding only its actions (expert: start from its weights)
beta0: 0.8  # eq. 13's initial belief in the expert (above: why 0.8)
steps: 3000  # T_tran: env steps over which the belief decays to 0 (above: why 3000)
experts_dir: null  # where transfer.source is looked up (null: runs_dir)
zoo: true  # no run of the source under runs_dir: use the shipped zoo's agent (false: stop with an error)
