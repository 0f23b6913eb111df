"""trl-torchrl: transfer deep RL for autonomous-vehicle decision-making at an unsignalized intersection."""

__version__ = "0.1.0"
