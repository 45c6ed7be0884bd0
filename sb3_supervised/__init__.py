"""Supervised, physically safe reinforcement learning for Stable-Baselines3."""

from sb3_supervised.common.combined_policy import CombinedPolicy
from sb3_supervised.common.monitor import SupervisionMonitor
from sb3_supervised.ddpg import SupervisedDDPG
from sb3_supervised.sac import SupervisedSAC
from sb3_supervised.common.supervisor import Supervisor, load_supervisor, load_supervisor_for_env
from sb3_supervised.td3 import SupervisedTD3

__version__ = "0.1.0"

__all__ = [
    "CombinedPolicy",
    "SupervisedDDPG",
    "SupervisedSAC",
    "SupervisedTD3",
    "SupervisionMonitor",
    "Supervisor",
    "load_supervisor",
    "load_supervisor_for_env",
]
