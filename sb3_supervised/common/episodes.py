"""The episodes still running in each env: what the schedule has seen of them so far.

Kept on the model, not in the schedule callback, and saved with it: a ``learn()`` that continues
mid-episode (``reset_num_timesteps=False``), or a checkpoint reloaded onto the same running env
(``force_reset=False``), carries on with the episode's whole return and its steps for ``R_p``,
instead of recording a truncated episode.
"""

from typing import Any, NamedTuple

import numpy as np

from sb3_supervised.common.observations import Observations, take

Step = tuple[np.ndarray, np.ndarray, np.ndarray]  # raw s, mu_s(s), mu_c(s)


class Episode(NamedTuple):
    """A finished episode as the schedule and the supervisor's record need it."""

    ret: float  # the env's return
    cost: float | None  # the summed info["cost"], when the env reports one
    steps: list[Step]  # R_p's steps (empty when not kept)
    start: Any  # the raw observation it started from (None if unknown)
    discounted: float  # sum_t gamma^t r_t from that start
    start_supervisor_action: np.ndarray | None = None  # mu_s(start), as the supervisor gave it then


class RunningEpisodes:
    """
    Per env: the return (and its discounted sum from the start), the summed ``info["cost"]`` (when the env
    reports one), the start observation and the pioneer buffer's ``(s, mu_s(s), mu_c(s))`` steps of the episode
    in progress.

    :param n_envs: number of environments of the VecEnv
    :param gamma: the discount of ``discounted``
    """

    def __init__(self, n_envs: int, gamma: float = 1.0):
        self.n_envs, self.gamma = n_envs, gamma
        self.returns = np.zeros(n_envs)
        self.discounted = np.zeros(n_envs)
        self.discounts = np.ones(n_envs)
        self.costs = np.zeros(n_envs)
        self.reports_cost = np.zeros(n_envs, dtype=bool)
        self.starts: list[Any] = [None] * n_envs
        self.start_actions: list[np.ndarray | None] = [None] * n_envs
        self.steps: list[list[Step]] = [[] for _ in range(n_envs)]

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Models saved before ``start_actions`` existed load with none known."""
        state.setdefault("start_actions", [None] * state["n_envs"])
        self.__dict__.update(state)

    def add_step(
        self,
        rewards: np.ndarray,
        infos: list[dict],
        step: Step | None,
        raw_obs: Observations | None = None,
        supervisor_actions: np.ndarray | None = None,
    ) -> None:
        """
        One env step of every env; ``step`` is ``(raw_obs, mu_s, mu_c)`` batched over envs, or None (not kept);
        ``raw_obs`` the observations the step was taken from (the first of an episode is its start) and
        ``supervisor_actions`` the supervisor's actions there (kept at the start: a stateful controller is not asked again).
        """
        self.returns += rewards
        self.discounted += self.discounts * rewards
        self.discounts *= self.gamma
        for i, info in enumerate(infos):
            if "cost" in info:
                self.costs[i] += float(info["cost"])
                self.reports_cost[i] = True
            if step is not None:
                self.steps[i].append((take(step[0], i), step[1][i], step[2][i]))  # type: ignore[arg-type]
            if raw_obs is not None and self.starts[i] is None:
                self.starts[i] = take(raw_obs, i)
                self.start_actions[i] = None if supervisor_actions is None else supervisor_actions[i]

    def pop(self, env_idx: int) -> Episode:
        """The finished episode of one env; that env starts afresh."""
        episode = Episode(
            float(self.returns[env_idx]),
            float(self.costs[env_idx]) if self.reports_cost[env_idx] else None,
            self.steps[env_idx],
            self.starts[env_idx],
            float(self.discounted[env_idx]),
            self.start_actions[env_idx],
        )
        self.returns[env_idx] = self.costs[env_idx] = self.discounted[env_idx] = 0.0
        self.discounts[env_idx] = 1.0
        self.reports_cost[env_idx] = False
        self.starts[env_idx] = self.start_actions[env_idx] = None
        self.steps[env_idx] = []
        return episode
