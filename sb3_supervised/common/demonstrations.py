"""Logged transitions (e.g. the supervisor's own episodes) put in the replay buffer before ``learn()``,
and behaviour cloning of the supervisor from them (:class:`DemonstrationsMixin`).

SB3's buffers hold one column per env and fill a row of every column at a time; n-step returns and
HER read a column as one env's stream of episodes. So each logged episode must sit whole, in order,
in one column: :func:`episode_columns` deals the episodes to the columns.
"""

from itertools import pairwise
from typing import TYPE_CHECKING

import numpy as np
import torch as th

from sb3_supervised.common.blend import imitation_loss
from sb3_supervised.common.observations import Observations, in_rows, take
from sb3_supervised.common.pioneer import mean_action

if TYPE_CHECKING:  # what the mixin is mixed into, for the type checker
    from stable_baselines3 import TD3 as _MixedInto
else:
    _MixedInto = object


def episode_bounds(done: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each episode in a flat log; a last episode without its end is one too."""
    ends = [int(i) + 1 for i in np.flatnonzero(done)]
    if not ends or ends[-1] != len(done):
        ends.append(len(done))
    return list(pairwise([0, *ends]))


def episode_columns(done: np.ndarray, n_envs: int) -> np.ndarray:
    """
    The transition index at each buffer row and env column, ``(rows, n_envs)``: every episode whole and
    in order in one column, dealt in the logged order to the column filled least so far (round robin for
    episodes of one length). An unfinished last episode stays last in its column.

    :param done: ``(N,)``: where each logged episode ends (terminated or truncated)
    :param n_envs: the buffer's env columns
    :raises ValueError: when the episodes cannot fill the columns to one length without cutting one
    """
    bounds = episode_bounds(np.asarray(done, dtype=bool))
    columns: list[list[int]] = [[] for _ in range(n_envs)]
    for start, stop in bounds:
        min(columns, key=len).extend(range(start, stop))  # min() takes the first of equal columns
    lengths = [len(column) for column in columns]
    if len(set(lengths)) > 1:
        raise ValueError(
            f"prefill_replay_buffer keeps each logged episode whole in one of the buffer's {n_envs} env columns "
            f"(n-step returns and HER read a column as one env's episodes), and the columns must end equally long: "
            f"the {len(bounds)} episodes of lengths {[stop - start for start, stop in bounds]} fill them to {lengths}. "
            f"Pass episodes that split evenly over {n_envs} envs (e.g. a multiple of {n_envs} episodes of one length), "
            "or prefill a model built on one env"
        )
    return np.array(columns, dtype=np.int64).T.reshape(-1, n_envs)


class DemonstrationsMixin(_MixedInto):
    """``prefill_replay_buffer`` and ``pretrain_actor``: start from logged episodes instead of from nothing."""

    if TYPE_CHECKING:

        def _actor_targets(self) -> list[th.nn.Module]: ...  # HandoverMixin's

        imitation_steps: int  # SupervisionSettings'
        k: float

    def prefill_replay_buffer(
        self,
        observations: Observations,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_observations: Observations,
        terminated: np.ndarray,
        truncated: np.ndarray | None = None,
    ) -> None:
        """
        Put logged transitions (e.g. the supervisor's own episodes) in the replay buffer before ``learn()``.

        ``mu_s`` at ``s`` and ``s'`` is computed in one batched supervisor call. With several envs each
        episode goes whole, in order, to one env column of the buffer (``common/demonstrations.py``), so
        n-step returns and HER see the same episodes as with one env.

        :param observations: raw observations ``(N, *obs_shape)``, or a dict of them for a Dict observation space
        :param actions: the actions executed, in the env's units ``(N, *action_shape)``
        :param rewards: ``(N,)``
        :param next_observations: raw next observations (the terminal one where an episode ended)
        :param terminated: ``(N,)``: the episode ended by the task (no bootstrap)
        :param truncated: ``(N,)``: the episode was cut by a time limit (bootstrapped), default none
        """
        n = len(rewards)
        truncated = np.zeros(n, dtype=bool) if truncated is None else np.asarray(truncated, dtype=bool)
        done = np.logical_or(terminated, truncated)
        index = episode_columns(done, self.n_envs)  # (rows, n_envs): each episode whole in one env column
        flat = index.reshape(-1)
        rows = index.shape
        infos = [[{"TimeLimit.truncated": bool(truncated[i])} for i in row] for row in index]
        self.replay_buffer.extend(  # type: ignore[union-attr]
            in_rows(take(observations, flat), rows, self.observation_space),
            in_rows(take(next_observations, flat), rows, self.observation_space),
            self.policy.scale_action(np.asarray(actions)[flat].reshape(*rows, -1)),
            np.asarray(rewards, dtype=np.float32)[flat].reshape(rows),
            done[flat].reshape(rows),
            infos,
        )

    def pretrain_actor(self, gradient_steps: int, batch_size: int | None = None) -> float:
        """
        Behaviour cloning before ``learn()``: fit the actor (and its target) to the supervisor's actions
        stored in the replay buffer, ``min 1/2 mean ||mu_a(s) - mu_s(s)||^2``. Returns the last loss.
        """
        self.policy.set_training_mode(True)
        loss = self._fit_imitation(gradient_steps, batch_size or self.batch_size)
        self.policy.set_training_mode(False)
        for target in self._actor_targets():
            target.load_state_dict(self.actor.state_dict())
        return loss

    def _imitation_after_train(self, gradient_steps: int, batch_size: int) -> None:
        """``imitation_steps`` per gradient step of ``train()`` on the actor alone, while the supervisor is in the loop."""
        if self.imitation_steps and self.k > 0:
            loss = self._fit_imitation(self.imitation_steps * gradient_steps, batch_size)
            self.logger.record("train/imitation_fit_loss", loss)

    def _fit_imitation(self, gradient_steps: int, batch_size: int) -> float:
        """``gradient_steps`` of the actor alone on ``1/2 mean ||mu_a(s) - mu_s(s)||^2`` on sampled batches; the last loss."""
        loss = th.zeros(())
        for _ in range(gradient_steps):
            observations, supervisor_actions = self.replay_buffer.sample_imitation(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            loss = imitation_loss(mean_action(self.actor, observations), supervisor_actions)
            self.actor.optimizer.zero_grad()
            loss.backward()
            self.actor.optimizer.step()
        return float(loss.item())
