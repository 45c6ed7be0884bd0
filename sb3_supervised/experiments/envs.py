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


class SeededResets(gym.Wrapper):
    """
    Repeatable episodes after one seeded reset. panda-gym's PandaPush and PandaPickAndPlace re-seed their task from
    the OS on every reset without a seed (panda-gym issue #94), so the goals and cubes of every episode after the
    first differ from run to run, and a seeded run does not repeat. After ``reset(seed=s)``, each unseeded reset
    gets the next seed of a generator seeded with ``s``; an env never seeded stays unseeded.

    :param env: the env to make repeatable
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._seeds: np.random.Generator | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
        elif self._seeds is not None:
            seed = int(self._seeds.integers(2**31 - 1))
        return self.env.reset(seed=seed, options=options)


def make(env_id: str) -> gym.Env:
    """
    ``gym.make(env_id)``, importing panda_gym first for its ``Panda*`` ids (it registers them on import) and wrapping
    them in :class:`SeededResets`.
    """
    if not env_id.startswith("Panda"):
        return gym.make(env_id)
    import panda_gym  # noqa: F401

    return SeededResets(gym.make(env_id))


def make_panda_push() -> gym.Env:
    """PandaPush-v3 (panda-gym, PyBullet) with :class:`CubeOffTable`."""
    return CubeOffTable(make("PandaPush-v3"))


def make_panda_pick_and_place() -> gym.Env:
    """PandaPickAndPlace-v3 (the gripper free: 4 actions, 19 observations) with :class:`CubeOffTable`."""
    return CubeOffTable(make("PandaPickAndPlace-v3"), height_index=9)
