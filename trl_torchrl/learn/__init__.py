"""The parts the training loops compose: episode accounting, evaluation, checkpoints, the stacked K-member learner."""
