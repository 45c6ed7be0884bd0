"""The pioneer ``mu_p`` and its buffer ``R_p``.

The pioneer is a copy of the actor, refreshed after every episode and fitted on high-return past
behaviour so that the *next* blend ``k' mu_s + (1 - k') mu_p`` does what the current one did (under the
arbitration ``w'(s)`` per state in place of ``k'``: what will act).
When the schedule lowers ``k``, it replaces the learner: the hand-over is then (nearly) seamless.
"""

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.td3.policies import Actor

from sb3_supervised.common.blend import pioneer_loss
from sb3_supervised.common.observations import batch_size as count
from sb3_supervised.common.observations import concatenate, take


class PioneerBuffer:
    """
    ``R_p``: whole episodes of ``(s, mu_s(s), mu_c(s))`` whose return reached the threshold ``r_p``.

    Bounded to ``capacity`` transitions; when full, the lowest-return episodes are dropped and
    ``r_p`` rises to the lowest return still kept. ``r_p`` never decreases.

    :param capacity: maximum number of transitions kept
    :param threshold: initial ``r_p``
    """

    def __init__(self, capacity: int, threshold: float | None = None):
        threshold = -np.inf if threshold is None else threshold
        if capacity < 1:
            raise ValueError(f"pioneer_buffer_size must be >= 1, got {capacity}")
        self.capacity = capacity
        self.threshold = float(threshold)
        self.returns: list[float] = []
        self.episodes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._flat: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return sum(count(obs) for obs, _, _ in self.episodes)

    def add_episode(
        self, episode_return: float, observations: np.ndarray, supervisor_actions: np.ndarray, actions: np.ndarray
    ) -> bool:
        """
        Offer one finished episode.

        :return: whether it was kept
        """
        if episode_return < self.threshold or count(observations) == 0:
            return False
        obs = observations if isinstance(observations, dict) else np.asarray(observations)
        episode = (obs, np.asarray(supervisor_actions), np.asarray(actions))
        self.returns.append(float(episode_return))
        self.episodes.append(episode)
        self._evict()
        return any(kept is episode for kept in self.episodes)

    def _evict(self) -> None:
        """Drop the lowest-return episodes while over capacity; ``r_p`` rises to the lowest return kept."""
        self._flat = None
        evicted = False
        while len(self) > self.capacity and len(self.episodes) > 1:
            worst = int(np.argmin(self.returns))
            del self.returns[worst], self.episodes[worst]
            evicted = True
        if evicted:
            self.threshold = max(self.threshold, min(self.returns))

    def reconfigure(self, capacity: int, threshold: float | None = None) -> None:
        """A new capacity (the lowest-return episodes go first) and, if given, a new ``r_p`` (episodes below it go)."""
        if capacity < 1:
            raise ValueError(f"pioneer_buffer_size must be >= 1, got {capacity}")
        self.capacity = capacity
        if threshold is not None:
            self.threshold = float(threshold)
            kept = [i for i, ret in enumerate(self.returns) if ret >= self.threshold]
            self.returns = [self.returns[i] for i in kept]
            self.episodes = [self.episodes[i] for i in kept]
        self._evict()

    def sample(self, batch_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Uniform minibatch of raw observations, scaled supervisor actions and target actions."""
        if self._flat is None:
            self._flat = tuple(concatenate(list(column)) for column in zip(*self.episodes, strict=False))  # type: ignore[assignment]
        assert self._flat is not None
        indices = np.random.randint(0, count(self._flat[0]), size=batch_size)
        return tuple(take(column, indices) for column in self._flat)  # type: ignore[return-value]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_flat"] = None
        return state


class PioneerFit(NamedTuple):
    """The pioneer loss at the first and the last gradient step of a fit, and its mean: did the fit converge?"""

    first: float
    last: float
    mean: float


def mean_action(actor: th.nn.Module, obs: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
    """The actor's deterministic action: TD3's actor is deterministic, SAC's samples unless told not to."""
    return actor(obs, deterministic=True) if hasattr(actor, "action_dist") else actor(obs)


def train_pioneer(
    pioneer: Actor,
    buffer: PioneerBuffer,
    k_next: float,
    gradient_steps: int,
    batch_size: int,
    to_tensor: Callable[[np.ndarray], th.Tensor],
    normalize_obs: Callable[[np.ndarray], np.ndarray],
    weights: Callable[[th.Tensor, th.Tensor], th.Tensor] | None = None,
) -> PioneerFit | None:
    """
    Fit the pioneer on ``R_p`` with :func:`~sb3_supervised.common.blend.pioneer_loss` at ``k_next``.

    :param weights: ``(obs, mu_s) -> w'(s)``, ``(batch, 1)``: the supervisor's weight per state that will act at
        ``k_next`` (the arbitration's), in place of ``k_next``; None: ``k_next`` in every state (the paper)
    :return: the losses of the fit, or None when ``R_p`` holds less than one batch
    """
    if len(buffer) < batch_size or gradient_steps <= 0:
        return None
    pioneer.set_training_mode(True)
    losses = []
    for _ in range(gradient_steps):
        obs, supervisor_action, target = buffer.sample(batch_size)
        obs_t, supervisor_t = to_tensor(normalize_obs(obs)), to_tensor(supervisor_action)
        weight = k_next if weights is None else weights(obs_t, supervisor_t)
        loss = pioneer_loss(mean_action(pioneer, obs_t), supervisor_t, to_tensor(target), weight)
        pioneer.optimizer.zero_grad()
        loss.backward()
        pioneer.optimizer.step()
        losses.append(loss.item())
    pioneer.set_training_mode(False)
    return PioneerFit(losses[0], losses[-1], float(np.mean(losses)))
