"""Environment wrappers the experiments need beyond gymnasium's ids."""

from typing import Any

import gymnasium as gym
import numpy as np


class CubeOffTable(gym.Wrapper):
    """
    PandaPush's failure, in the safe-RL convention (``info["cost"] > 0`` is a violation): the cube
    leaving the table. panda-gym's table top is at z = 0 and the cube's centre rests 2 cm above it,
    so a cube whose centre is below the top has fallen off. The env does not end the episode then.

    :param env: a panda-gym env whose observation holds the object's position at ``observation[6:9]``
    """

    TABLE_TOP = 0.0

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["cost"] = float(obs["observation"][8] < self.TABLE_TOP)
        return obs, float(reward), terminated, truncated, info


def make(env_id: str) -> gym.Env:
    """``gym.make(env_id)``, importing panda_gym first for its ``Panda*`` ids (it registers them on import)."""
    if env_id.startswith("Panda"):
        import panda_gym  # noqa: F401

    return gym.make(env_id)


def make_panda_push() -> gym.Env:
    """PandaPush-v3 (panda-gym, PyBullet) with :class:`CubeOffTable`."""
    return CubeOffTable(make("PandaPush-v3"))
