"""Environment wrappers the experiments need beyond gymnasium's ids."""

from typing import Any

import gymnasium as gym
import numpy as np


class CubeOffTable(gym.Wrapper):
    """
    PandaPush's failure, in the safe-RL convention (``info["cost"] > 0`` is a violation): the cube
    leaving the table. panda-gym's table top is at z = 0 and the cube's centre rests 2 cm above it,
    so a cube whose centre is below the top has fallen off. The env does not end the episode then.

    :param env: a panda-gym env with a cube (PandaPush, PandaPickAndPlace)
    :param height_index: where ``observation`` holds the cube's height: 8 after the push's 6 robot entries
        (gripper position and velocity), 9 after the pick's 7 (and the fingers' width)
    """

    TABLE_TOP = 0.0

    def __init__(self, env: gym.Env, height_index: int = 8):
        super().__init__(env)
        self.height_index = height_index

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["cost"] = float(obs["observation"][self.height_index] < self.TABLE_TOP)
        return obs, float(reward), terminated, truncated, info


def make(env_id: str) -> gym.Env:
    """``gym.make(env_id)``, importing panda_gym first for its ``Panda*`` ids (it registers them on import)."""
    if env_id.startswith("Panda"):
        import panda_gym  # noqa: F401

    return gym.make(env_id)


def make_panda_push() -> gym.Env:
    """PandaPush-v3 (panda-gym, PyBullet) with :class:`CubeOffTable`."""
    return CubeOffTable(make("PandaPush-v3"))


def make_panda_pick_and_place() -> gym.Env:
    """PandaPickAndPlace-v3 (the gripper free: 4 actions, 19 observations) with :class:`CubeOffTable`."""
    return CubeOffTable(make("PandaPickAndPlace-v3"), height_index=9)
