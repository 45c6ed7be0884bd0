"""What counts as a failure (a crash) during training, per environment.

A failure predicate takes ``(episode_return, terminated, info)`` of one finished episode; ``info`` is
the last step's, with ``info["episode_cost"]`` added (the episode's summed ``info["cost"]``) when
the env reports a cost.
"""

import warnings
from collections.abc import Callable
from typing import Any

FailureFn = Callable[[float, bool, dict[str, Any]], bool]

# Environments whose termination before the time limit is a fall (gymnasium's MuJoCo tasks; those that never terminate too)
TERMINATION_IS_FAILURE = (
    "InvertedPendulum",
    "InvertedDoublePendulum",
    "Hopper",
    "Walker2d",
    "Ant",
    "Humanoid",
    "HumanoidStandup",
    "HalfCheetah",
    "Swimmer",
    "Reacher",
    "Pusher",
    "Pendulum",
)


def negative_return(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """LunarLander: a crash is an episode whose return is below 0 (the paper's definition)."""
    return episode_return < 0


def terminated(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """Balance tasks (InvertedPendulum, Hopper, ...): any termination before the time limit is a fall."""
    return terminated


def cost(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """Safe-RL envs (the safety-gymnasium convention): a step with ``info["cost"] > 0`` is a violation."""
    return float(info.get("episode_cost", 0.0)) > 0


def not_success(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """Goal tasks: a termination without ``info["is_success"]`` (a goal reached is not a failure; a time-out is neither)."""
    return bool(terminated and not info.get("is_success", False))


FAILURE_PREDICATES: dict[str, FailureFn] = {
    "negative_return": negative_return,
    "terminated": terminated,
    "cost": cost,
    "not_success": not_success,
}


class AutoFailure:
    """
    ``failure="auto"`` on an env without a known rule: the env's ``cost`` if it reports one, else
    its ``is_success``, else every termination (with one warning that says how to choose, at the first
    termination judged while ``in_use``: where no gate reads failures they are only counted, so a plain
    run stays silent).

    :param env_id: the environment's id, named in the warning
    """

    def __init__(self, env_id: str | None):
        self.env_id = env_id
        self.warned = False
        self.in_use = True  # set by the schedule: whether a gate reads the failures now

    def __call__(self, episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
        if "episode_cost" in info:
            return cost(episode_return, terminated, info)
        if "is_success" in info:
            return not_success(episode_return, terminated, info)
        if terminated and self.in_use and not self.warned:
            self.warned = True
            warnings.warn(
                f"failure='auto' has no rule for {self.env_id or 'this env'} and its info has neither 'cost' "
                "nor 'is_success': "
                "every termination counts as a failure. Pass failure='terminated' to confirm, or a callable "
                "(episode_return, terminated, info) -> bool",
                stacklevel=2,
            )
        return terminated


def env_id_of(training_env: Any) -> str | None:
    """The registered id of a VecEnv's first env (None when it has no spec): what ``failure="auto"`` picks by."""
    try:
        return training_env.get_attr("spec", [0])[0].id
    except (AttributeError, IndexError):
        return None


def resolve_failure(failure: str | FailureFn, env_id: str | None) -> FailureFn:
    """
    :param failure: a predicate, its name, or ``"auto"``: ``negative_return`` for LunarLander,
        ``terminated`` for the MuJoCo tasks, else :class:`AutoFailure`
    :param env_id: the environment's registered id, if known
    """
    if callable(failure):
        return failure
    if failure == "auto":
        name = (env_id or "").split("/")[-1].split("-")[0]
        if name.startswith("LunarLander"):
            return negative_return
        if name in TERMINATION_IS_FAILURE:
            return terminated
        return AutoFailure(env_id)
    if failure not in FAILURE_PREDICATES:
        raise ValueError(f"Unknown failure predicate {failure!r}; known: auto, {', '.join(FAILURE_PREDICATES)}, or a callable")
    return FAILURE_PREDICATES[failure]
