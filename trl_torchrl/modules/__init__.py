"""Q-networks and exploration modules (TensorDict modules; they know keys, not environments)."""

from trl_torchrl.modules.exploration import RULES, SCHEDULES, TransferExploration, epsilon
from trl_torchrl.modules.qnets import (ALGOS, ATTENTION_ENCODERS, ATTENTION_KEYS, ENCODERS, DuelingCombine,
                                       EgoAttention, attention_only, make_greedy_policy, make_qnet, net_config)

__all__ = ["ALGOS", "ATTENTION_ENCODERS", "ATTENTION_KEYS", "ENCODERS", "RULES", "SCHEDULES", "DuelingCombine",
           "EgoAttention", "TransferExploration", "attention_only", "epsilon", "make_greedy_policy", "make_qnet",
           "net_config"]
