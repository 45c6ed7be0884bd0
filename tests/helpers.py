"""Tiny environments, supervisors and model settings shared by the tests (tiny nets, few steps)."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

TINY = dict(policy_kwargs=dict(net_arch=[8, 8]), learning_starts=20, batch_size=16, buffer_size=2_000, preset="paper")


class FixedLengthEnv(gym.Env):
    """Episodes of exactly ``length`` steps; reward = ``reward``; obs drifts from ``offset``.

    Terminates (not truncates) at the end, so every episode ends the same way.
    """

    def __init__(
        self, length: int = 5, reward: float = 1.0, offset: float = 0.0, obs_dim: int = 3, act_dim: int = 2, high: float = 2.0
    ):
        self.length, self.reward, self.offset = length, reward, offset
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-high, high, (act_dim,), np.float32)
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.full(self.observation_space.shape, self.offset + self.t, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), self.reward, self.t >= self.length, False, {}


def zero_supervisor(obs: np.ndarray) -> np.ndarray:
    return np.zeros((len(obs), 2), dtype=np.float32)


def half_supervisor(obs: np.ndarray) -> np.ndarray:
    """Constant action 1.0 in env units: 0.5 in the scaled space of a [-2, 2] Box."""
    return np.ones((len(obs), 2), dtype=np.float32)


class ActionRewardEnv(FixedLengthEnv):
    """FixedLengthEnv whose reward is ``-sum |action - 1|``: the return tells which controller acted."""

    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        return obs, -float(np.abs(np.asarray(action) - 1.0).sum()), terminated, truncated, info


class InfoEnv(FixedLengthEnv):
    """FixedLengthEnv whose last step's info carries ``info`` and every step's info ``cost`` (if given)."""

    def __init__(self, info: dict | None = None, cost: float | None = None, **kwargs):
        super().__init__(**kwargs)
        self.info, self.cost = info or {}, cost

    def step(self, action):
        obs, reward, terminated, truncated, _ = super().step(action)
        info = dict(self.info) if terminated else {}
        if self.cost is not None:
            info["cost"] = self.cost if self.t == 2 else 0.0
        return obs, reward, terminated, truncated, info
