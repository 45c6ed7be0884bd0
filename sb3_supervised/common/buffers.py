"""Replay buffers that also keep the supervisor's action at ``s`` and ``s'`` (one-step and n-step).

``mu_s`` is fixed, so its actions are computed once, when a transition is collected
(docs/design.md); a gradient step reads them from here and never calls the supervisor.
"""

import inspect
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, NStepReplayBuffer, ReplayBuffer
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_supervised.common.observations import batch_size, concatenate, flatten_rows, take


class SupervisedReplayBufferSamples(NamedTuple):
    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    supervisor_actions: th.Tensor
    next_supervisor_actions: th.Tensor
    discounts: th.Tensor | None = None


class SupervisedReplayBuffer(ReplayBuffer):
    """
    :class:`ReplayBuffer` with two more columns: the scaled supervisor action at the observation
    and at the next observation (at the terminal observation when the episode ended).

    The algorithm hands them over with :meth:`set_supervisor_actions` right before SB3's own
    ``_store_transition`` calls :meth:`add`, so SB3's terminal-observation handling is reused as is.
    Called from outside (SB3's ``add`` / ``extend``, e.g. logged supervisor transitions), the buffer
    computes them itself with ``supervise``, the model's scaled supervisor on raw observations
    (batched over everything ``extend`` is given); ``supervise`` is attached by the model and never pickled.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        **kwargs: Any,
    ):
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
            **kwargs,
        )
        shape = (self.buffer_size, self.n_envs, self.action_dim)
        self.supervisor_actions = np.zeros(shape, dtype=np.float32)
        self.next_supervisor_actions = np.zeros(shape, dtype=np.float32)
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self.supervise: Callable[[np.ndarray], np.ndarray] | None = None

    def set_supervisor_actions(self, supervisor_action: np.ndarray, next_supervisor_action: np.ndarray) -> None:
        """Scaled ``mu_s(s)`` and ``mu_s(s')`` for the transition the next :meth:`add` stores."""
        self._pending = (supervisor_action, next_supervisor_action)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self._pending is None:
            self.set_supervisor_actions(*self._supervise_pair(obs, next_obs))
        assert self._pending is not None
        supervisor_action, next_supervisor_action = self._pending
        self.supervisor_actions[self.pos] = supervisor_action.reshape(self.n_envs, self.action_dim)
        self.next_supervisor_actions[self.pos] = next_supervisor_action.reshape(self.n_envs, self.action_dim)
        self._pending = None
        super().add(obs, next_obs, action, reward, done, infos)

    def extend(self, *args: Any, **kwargs: Any) -> None:
        """SB3's ``extend`` (a batch of ``add`` calls), with the supervisor called once for the whole batch."""
        obs, next_obs, *_ = args
        supervisor_actions, next_supervisor_actions = self._supervise_pair(obs, next_obs)
        shape = (-1, self.n_envs, self.action_dim)
        supervisor_actions, next_supervisor_actions = supervisor_actions.reshape(shape), next_supervisor_actions.reshape(shape)
        for i in range(batch_size(obs)):
            self.set_supervisor_actions(supervisor_actions[i], next_supervisor_actions[i])
            self.add(take(obs, i), take(next_obs, i), *(column[i] for column in args[2:]))  # type: ignore[arg-type]

    def _supervise_rows(self, obs: Any) -> np.ndarray:
        """Scaled ``mu_s`` at raw ``obs`` (any leading shape), one row per state, in one supervisor call."""
        if self.supervise is None:
            raise RuntimeError(
                "SupervisedReplayBuffer.add() from outside the algorithm needs the model's supervisor: use the "
                "replay_buffer of a model that has one (model.replay_buffer.add / extend, or model.prefill_replay_buffer)"
            )
        return self.supervise(flatten_rows(obs, self.observation_space))  # type: ignore[arg-type]

    def _supervise_pair(self, obs: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled ``mu_s`` at raw ``obs`` and ``next_obs`` (any leading shape), in one supervisor call."""
        both = concatenate([flatten_rows(obs, self.observation_space), flatten_rows(next_obs, self.observation_space)])
        actions = self._supervise_rows(both)
        return actions[: len(actions) // 2], actions[len(actions) // 2 :]

    def sample_imitation(self, batch_size: int, env: VecNormalize | None = None) -> tuple[Any, th.Tensor]:
        """
        ``(observations, scaled mu_s at them)`` of a sampled batch: all that a cloning step reads
        (``pretrain_actor``, ``imitation_steps``). The same random draws as :meth:`sample`.
        """
        data = self.sample(batch_size, env)
        return data.observations, data.supervisor_actions  # type: ignore[attr-defined]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(super().__getstate__())  # type: ignore[call-overload, misc]  # HER's drops its env too
        state["supervise"] = None  # the model's, attached again when the model loads the buffer
        return state

    def recent(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The last ``n`` stored states (over all envs, newest rows first): raw observations and scaled supervisor actions."""
        size = self.buffer_size if self.full else self.pos
        rows = min(-(-n // self.n_envs), size)  # each row holds one state per env
        indices = (self.pos - 1 - np.arange(rows)) % self.buffer_size
        stored = (
            {key: value[indices] for key, value in self.observations.items()}
            if isinstance(self.observations, dict)
            else self.observations[indices]
        )
        obs = take(flatten_rows(stored, self.observation_space), slice(n))
        return obs, self.supervisor_actions[indices].reshape(-1, self.action_dim)[:n]  # type: ignore[return-value]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> SupervisedReplayBufferSamples:  # type: ignore[override]
        # Mirrors ReplayBuffer._get_samples (same random draws, so plain DDPG is reproduced
        # exactly at k = 0), plus the supervisor columns at the same indices.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self._normalize_obs(self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :], env)
        else:
            next_obs = self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env)
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            next_obs,
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self.supervisor_actions[batch_inds, env_indices, :],
            self.next_supervisor_actions[batch_inds, env_indices, :],
        )
        return SupervisedReplayBufferSamples(*(self.to_torch(array) for array in data))  # type: ignore[arg-type]  # arrays here: not a Dict buffer


class SupervisedNStepReplayBuffer(SupervisedReplayBuffer, NStepReplayBuffer):
    """
    SB3's :class:`NStepReplayBuffer` (``n_steps > 1``) with the supervisor columns: the bootstrap
    state is the n-th next one (or the first terminal / truncated one), so ``next_supervisor_actions``
    is ``mu_s`` there, and the critic target blends at that state.
    """

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> SupervisedReplayBufferSamples:  # type: ignore[override]
        # Mirrors NStepReplayBuffer._get_samples (same random draws: SB3's n-step DDPG at k = 0), plus the
        # supervisor columns: at the sampled state and at the state the n-step return bootstraps from.
        env_indices = np.random.randint(0, self.n_envs, size=batch_inds.shape)
        last_valid_index = self.pos - 1
        original_timeout_values = self.timeouts[last_valid_index].copy()
        self.timeouts[last_valid_index] = np.logical_or(original_timeout_values, np.logical_not(self.dones[last_valid_index]))
        steps = np.arange(self.n_steps).reshape(1, -1)
        indices = (batch_inds[:, None] + steps) % self.buffer_size
        rewards_seq = self._normalize_reward(self.rewards[indices, env_indices[:, None]], env)
        dones_seq = self.dones[indices, env_indices[:, None]]
        truncated_seq = self.timeouts[indices, env_indices[:, None]]
        done_or_truncated = np.logical_or(dones_seq, truncated_seq)
        done_idx = done_or_truncated.argmax(axis=1)
        done_idx = np.where(done_or_truncated.any(axis=1), done_idx, self.n_steps - 1)
        mask = np.arange(self.n_steps).reshape(1, -1) <= done_idx[:, None]
        target_q_discounts = self.gamma ** mask.sum(axis=1, keepdims=True).astype(np.float32)  # γ^(steps taken)
        discounts = self.gamma ** np.arange(self.n_steps, dtype=np.float32).reshape(1, -1)
        n_step_returns = (rewards_seq * discounts * mask).sum(axis=1, keepdims=True)  # Σ_i γ^i r_i up to the end
        last_indices = (batch_inds + done_idx) % self.buffer_size
        next_obs = self._normalize_obs(self.next_observations[last_indices, env_indices], env)
        next_dones = self.dones[last_indices, env_indices][:, None].astype(np.float32)
        next_timeouts = self.timeouts[last_indices, env_indices][:, None].astype(np.float32)
        final_dones = next_dones * (1.0 - next_timeouts)
        self.timeouts[last_valid_index] = original_timeout_values
        obs = self._normalize_obs(self.observations[batch_inds, env_indices], env)
        return SupervisedReplayBufferSamples(
            observations=self.to_torch(obs),  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations=self.to_torch(next_obs),  # type: ignore[arg-type]
            dones=self.to_torch(final_dones),
            rewards=self.to_torch(n_step_returns),
            supervisor_actions=self.to_torch(self.supervisor_actions[batch_inds, env_indices]),
            next_supervisor_actions=self.to_torch(self.next_supervisor_actions[last_indices, env_indices]),
            discounts=self.to_torch(target_q_discounts),
        )


class SupervisedDictReplayBuffer(SupervisedReplayBuffer, DictReplayBuffer):  # type: ignore[misc]
    """SB3's :class:`DictReplayBuffer` (Dict observation spaces, ``MultiInputPolicy``) with the supervisor columns."""

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> SupervisedReplayBufferSamples:  # type: ignore[override]
        # Mirrors DictReplayBuffer._get_samples (same random draws), plus the supervisor columns
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs = self._normalize_obs({key: obs[batch_inds, env_indices, :] for key, obs in self.observations.items()}, env)
        next_obs = self._normalize_obs(
            {key: obs[batch_inds, env_indices, :] for key, obs in self.next_observations.items()}, env
        )
        assert isinstance(obs, dict) and isinstance(next_obs, dict)
        return SupervisedReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in obs.items()},  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={key: self.to_torch(value) for key, value in next_obs.items()},  # type: ignore[arg-type]
            dones=self.to_torch(self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(
                -1, 1
            ),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
            supervisor_actions=self.to_torch(self.supervisor_actions[batch_inds, env_indices]),
            next_supervisor_actions=self.to_torch(self.next_supervisor_actions[batch_inds, env_indices]),
        )


class SupervisedHerReplayBuffer(SupervisedReplayBuffer, HerReplayBuffer):  # type: ignore[misc]
    """
    SB3's :class:`HerReplayBuffer` for a supervised model. A relabelled goal changes what the
    supervisor would have done, so ``mu_s`` is computed at sampling time on the sampled (relabelled)
    raw observations, in one batched call for ``s`` and ``s'``: the one place where a gradient step
    calls the supervisor. (The stored columns still serve ``recent()`` and the pioneer.)

    :param imitation_her_ratio: the share of relabelled goals in a cloning batch (:meth:`sample_imitation`:
        ``pretrain_actor``, ``imitation_steps``); default HER's own ``her_ratio``. ``0``: the episodes' own goals only.
        The push's clone alone succeeded more on its episodes' own goals (``docs/results/bench/clone_check.md``)
    """

    def __init__(self, *args: Any, imitation_her_ratio: float | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        if imitation_her_ratio is not None and not 0.0 <= imitation_her_ratio <= 1.0:
            raise ValueError(
                f"imitation_her_ratio={imitation_her_ratio}: the share of relabelled goals in a cloning batch is in "
                "[0, 1] (0: the episodes' own goals only; None: HER's her_ratio)"
            )
        self.imitation_her_ratio = imitation_her_ratio

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> SupervisedReplayBufferSamples:  # type: ignore[override]
        data = HerReplayBuffer.sample(self, batch_size, env)
        obs = {key: value.cpu().numpy() for key, value in data.observations.items()}  # type: ignore[union-attr]
        next_obs = {key: value.cpu().numpy() for key, value in data.next_observations.items()}  # type: ignore[union-attr]
        if env is not None:  # the supervisor acts on raw observations
            obs, next_obs = env.unnormalize_obs(obs), env.unnormalize_obs(next_obs)  # type: ignore[assignment]
        supervisor_actions, next_supervisor_actions = self._supervise_pair(obs, next_obs)  # type: ignore[arg-type]
        return SupervisedReplayBufferSamples(
            observations=data.observations,  # type: ignore[arg-type]
            actions=data.actions,
            next_observations=data.next_observations,  # type: ignore[arg-type]
            dones=data.dones,
            rewards=data.rewards,
            supervisor_actions=self.to_torch(supervisor_actions),
            next_supervisor_actions=self.to_torch(next_supervisor_actions),
        )

    def sample_imitation(self, batch_size: int, env: VecNormalize | None = None) -> tuple[Any, th.Tensor]:
        """
        HER's :meth:`sample` cut to what a cloning step reads: the same random draws (the same transitions and
        relabelled goals), but no next observations, no rewards and the supervisor at ``s`` only (half its calls):
        sampling was about half of a cloning step's time on PandaPush.
        """
        is_valid = self.ep_length > 0
        if not np.any(is_valid):
            return super().sample_imitation(batch_size, env)  # SB3's error: no episode has ended yet
        sampled = np.random.choice(np.flatnonzero(is_valid), size=batch_size, replace=True)  # as HerReplayBuffer.sample
        batch_indices, env_indices = np.unravel_index(sampled, is_valid.shape)
        ratio = getattr(self, "imitation_her_ratio", None)  # a buffer pickled before the keyword: HER's ratio
        nb_virtual = int((self.her_ratio if ratio is None else ratio) * batch_size)
        virtual_batch, real_batch = np.split(batch_indices, [nb_virtual])
        virtual_env, real_env = np.split(env_indices, [nb_virtual])
        real = {key: obs[real_batch, real_env, :] for key, obs in self.observations.items()}
        virtual = {key: obs[virtual_batch, virtual_env, :] for key, obs in self.observations.items()}
        virtual["desired_goal"] = self._sample_goals(virtual_batch, virtual_env)
        real, virtual = self._normalize_obs(real, env), self._normalize_obs(virtual, env)  # type: ignore[assignment]
        observations = {key: np.concatenate((real[key], virtual[key])) for key in virtual}
        raw = env.unnormalize_obs(observations) if env is not None else observations  # the supervisor acts on raw ones
        return {key: self.to_torch(value) for key, value in observations.items()}, self.to_torch(self._supervise_rows(raw))


SUPERVISED_BUFFERS = (SupervisedReplayBuffer, SupervisedNStepReplayBuffer, SupervisedDictReplayBuffer)
SB3_BUFFERS = (ReplayBuffer, DictReplayBuffer, NStepReplayBuffer)
NSTEP_DEFAULT: int = inspect.signature(NStepReplayBuffer.__init__).parameters["n_steps"].default  # SB3's, 3


def supervised_buffer(
    algorithm: str,
    buffer_class: type[ReplayBuffer] | None,
    buffer_kwargs: dict[str, Any],
    observation_space: spaces.Space,
    n_steps: int,
    gamma: float,
) -> tuple[type[SupervisedReplayBuffer], dict[str, Any]]:
    """
    The supervised buffer in place of the one SB3 would build (it stores ``mu_s(s)`` and ``mu_s(s')``), and its
    keywords: HER's, Dict's, n-step's (the bootstrap blends at the n-th next state) or the plain one. Any class but SB3's
    and ours is refused. As in SB3, ``n_steps > 1`` asks for n-step returns without a class, and a class given is built
    as given (``NStepReplayBuffer`` with ``replay_buffer_kwargs={"n_steps": ..., "gamma": ...}``; ``n_steps`` is then
    ignored, and SB3 warns), so a loaded model, whose class is the one chosen here, gets the same buffer again. The
    n-step bootstrap takes the model's ``gamma`` unless the keywords give one.
    """
    if buffer_class is not None and issubclass(buffer_class, HerReplayBuffer):
        return SupervisedHerReplayBuffer, buffer_kwargs  # SB3's HER, with mu_s at the relabelled observations
    if buffer_class not in (None, *SB3_BUFFERS, *SUPERVISED_BUFFERS):
        raise ValueError(
            f"{algorithm} needs a replay buffer that stores the supervisor's actions: leave replay_buffer_class unset or "
            f"give one of SB3's (ReplayBuffer, DictReplayBuffer, NStepReplayBuffer, HerReplayBuffer), not {buffer_class}"
        )
    if buffer_class is not None:  # the class decides, with its keywords: SB3's n-step default, else one step
        n_steps = NSTEP_DEFAULT if issubclass(buffer_class, NStepReplayBuffer) else 1
    n_steps = buffer_kwargs.get("n_steps", n_steps)
    if isinstance(observation_space, spaces.Dict):
        if n_steps > 1:  # SB3's own check, with its exception type
            raise AssertionError("N-step returns are not supported for Dict observation spaces yet: leave n_steps at 1")
        return SupervisedDictReplayBuffer, buffer_kwargs
    if n_steps > 1:
        return SupervisedNStepReplayBuffer, {**buffer_kwargs, "n_steps": n_steps, "gamma": buffer_kwargs.get("gamma", gamma)}
    return SupervisedReplayBuffer, {key: value for key, value in buffer_kwargs.items() if key not in ("n_steps", "gamma")}
