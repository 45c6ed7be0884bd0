"""What counts as a failure (a crash) during training, per environment.

A failure predicate takes ``(episode_return, terminated, info)`` of one finished episode.
"""

from collections.abc import Callable
from typing import Any

FailureFn = Callable[[float, bool, dict[str, Any]], bool]


def negative_return(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """LunarLander: a crash is an episode whose return is below 0 (the paper's definition)."""
    return episode_return < 0


def terminated(episode_return: float, terminated: bool, info: dict[str, Any]) -> bool:
    """Balance tasks (InvertedPendulum, Hopper, ...): any termination before the time limit is a fall."""
    return terminated


FAILURE_PREDICATES: dict[str, FailureFn] = {"negative_return": negative_return, "terminated": terminated}


def resolve_failure(failure: str | FailureFn, env_id: str | None) -> FailureFn:
    """
    :param failure: a predicate, its name, or ``"auto"``: ``negative_return`` for LunarLander,
        ``terminated`` otherwise
    :param env_id: the environment's registered id, if known
    """
    if callable(failure):
        return failure
    if failure == "auto":
        failure = "negative_return" if env_id is not None and env_id.startswith("LunarLander") else "terminated"
    if failure not in FAILURE_PREDICATES:
        raise ValueError(f"Unknown failure predicate {failure!r}; known: auto, {', '.join(FAILURE_PREDICATES)}")
    return FAILURE_PREDICATES[failure]
