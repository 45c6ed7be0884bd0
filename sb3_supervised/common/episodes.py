"""The episodes still running in each env: what the schedule has seen of them so far.

Kept on the model, not in the schedule callback, and saved with it: a ``learn()`` that continues
mid-episode (``reset_num_timesteps=False``), or a checkpoint reloaded onto the same running env
(``force_reset=False``), carries on with the episode's whole return and its steps for ``R_p``,
instead of recording a truncated episode.
"""

import numpy as np

from sb3_supervised.common.observations import take


class RunningEpisodes:
    """
    Per env: the return, the summed ``info["cost"]`` (when the env reports one) and the pioneer
    buffer's ``(s, mu_s(s), mu_c(s))`` steps of the episode in progress.

    :param n_envs: number of environments of the VecEnv
    """

    def __init__(self, n_envs: int):
        self.n_envs = n_envs
        self.returns = np.zeros(n_envs)
        self.costs = np.zeros(n_envs)
        self.reports_cost = np.zeros(n_envs, dtype=bool)
        self.steps: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in range(n_envs)]

    def add_step(self, rewards: np.ndarray, infos: list[dict], step: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        """One env step of every env; ``step`` is ``(raw_obs, mu_s, mu_c)`` batched over envs, or None (not kept)."""
        self.returns += rewards
        for i, info in enumerate(infos):
            if "cost" in info:
                self.costs[i] += float(info["cost"])
                self.reports_cost[i] = True
            if step is not None:
                self.steps[i].append((take(step[0], i), step[1][i], step[2][i]))  # type: ignore[arg-type]

    def pop(self, env_idx: int) -> tuple[float, float | None, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """The finished episode of one env, ``(return, summed cost or None, steps)``; that env starts afresh."""
        episode = (
            float(self.returns[env_idx]),
            float(self.costs[env_idx]) if self.reports_cost[env_idx] else None,
            self.steps[env_idx],
        )
        self.returns[env_idx] = self.costs[env_idx] = 0.0
        self.reports_cost[env_idx] = False
        self.steps[env_idx] = []
        return episode
