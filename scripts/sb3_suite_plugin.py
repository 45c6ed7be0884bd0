"""A pytest plugin that runs SB3's own test suite with our classes in place of DDPG, TD3 and SAC.

Loaded by ``scripts/run_sb3_suite.py`` (``-p sb3_suite_plugin``) before SB3's test modules are imported,
so their ``from stable_baselines3 import DDPG, TD3, SAC`` get ours. ``SB3_SUITE_MODE`` chooses how:

- ``k0``: ``k=0`` (plain SB3, which our classes must reproduce);
- ``default``: the package's defaults with a supervisor that outputs the middle of the action box
  (a fixed controller on any env; given again at ``load``, as a user passes an object supervisor).
"""

import os
from typing import Any

import numpy as np
import stable_baselines3
from gymnasium import spaces

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.observations import batch_size

MODE = os.environ.get("SB3_SUITE_MODE", "default")
assert MODE in ("k0", "default"), f"SB3_SUITE_MODE must be 'k0' or 'default', got {MODE!r}"


class MidpointSupervisor:
    """The middle of the action box, whatever the observation: a fixed controller for any env."""

    def __init__(self, action_space: spaces.Box):
        self.middle = ((action_space.low + action_space.high) / 2).astype(np.float32)

    def __call__(self, obs: Any) -> np.ndarray:
        return np.broadcast_to(self.middle, (batch_size(obs), *self.middle.shape)).copy()


def in_place_of(ours: type, name: str) -> type:
    """A subclass of ``ours`` named as SB3's class, with the mode's settings as its defaults."""

    def __init__(self: Any, policy: Any, env: Any, *args: Any, **kwargs: Any) -> None:
        if MODE == "k0":
            kwargs.setdefault("k", 0.0)
        ours.__init__(self, policy, env, *args, **kwargs)

    def _setup_model(self: Any) -> None:
        if MODE == "default" and self.supervisor is None and isinstance(self.action_space, spaces.Box):
            self.supervisor = MidpointSupervisor(self.action_space)
        ours._setup_model(self)

    return type(name, (ours,), {"__init__": __init__, "_setup_model": _setup_model, "__module__": __name__})


DDPG = in_place_of(SupervisedDDPG, "DDPG")
TD3 = in_place_of(SupervisedTD3, "TD3")
SAC = in_place_of(SupervisedSAC, "SAC")

for module_name, replacements in {
    "stable_baselines3": {"DDPG": DDPG, "TD3": TD3, "SAC": SAC},
    "stable_baselines3.ddpg": {"DDPG": DDPG},
    "stable_baselines3.td3": {"TD3": TD3},
    "stable_baselines3.sac": {"SAC": SAC},
}.items():
    module = __import__(module_name, fromlist=["_"])
    for attribute, replacement in replacements.items():
        setattr(module, attribute, replacement)
assert stable_baselines3.DDPG is DDPG
