"""RL Baselines3 Zoo integration: the entry point, the optuna sampler, the failure-aware objective
and zoo run folders as supervisors. Nothing here imports rl_zoo3 until a command runs."""

from sb3_supervised.zoo.entry import HYPERPARAMS_DIR, main, prepare_train_argv, register

__all__ = ["HYPERPARAMS_DIR", "main", "prepare_train_argv", "register"]
