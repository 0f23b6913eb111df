"""Q-networks and exploration modules (TensorDict modules; they know keys, not environments)."""

from trl_torchrl.modules.exploration import RULES, SCHEDULES, TransferExploration, epsilon
from trl_torchrl.modules.qnets import ALGOS, DuelingCombine, make_greedy_policy, make_qnet

__all__ = ["ALGOS", "RULES", "SCHEDULES", "DuelingCombine", "TransferExploration", "epsilon", "make_greedy_policy",
           "make_qnet"]
