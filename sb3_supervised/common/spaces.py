"""The action spaces the supervised algorithms take: a gymnasium Box, since the method blends actions."""

from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.type_aliases import GymEnv


class UnsupportedActionSpace(ValueError, AssertionError):
    """A non-Box action space: a ``ValueError`` that names the fix, and the ``AssertionError`` SB3's DDPG/TD3/SAC raise."""


def check_action_space(env: GymEnv | str | None, verbose: int = 0) -> GymEnv | None:
    """The env (made from its id as SB3 would), checked for a Box action space before SB3's own assertion (ours says why)."""
    env = maybe_make_env(env, verbose) if env is not None else None
    action_space = getattr(env, "action_space", None)
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise UnsupportedActionSpace(
            f"Supervised RL blends continuous actions: the action space must be a gymnasium Box, not {action_space}. "
            "Discrete actions cannot be blended; use a continuous version of the env (e.g. LunarLanderContinuous-v3)"
        )
    return env
