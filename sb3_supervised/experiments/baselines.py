"""What users would pick instead of the supervised blend, on SB3's TD3: jump-start RL and residual RL.

- :class:`JSRLTD3`, jump-start RL (Uchendu et al., 2023): the guide (the supervisor) acts for the
  first ``h`` steps of every episode and the learner after them; ``h`` follows a curriculum from the
  episode horizon down to 0, one stage at a time, each stage entered once the mean return of the
  last ``window`` episodes comes within ``tolerance`` of the best window mean of the stages before.
- :class:`ResidualWrapper`, residual RL (Johannink et al., 2019; Silver et al., 2018): the learner
  outputs a correction, and the executed action is ``clip(mu_s(s) + scale * a)`` in the scaled
  space; its deployed controller is the supervisor plus the correction. :class:`ResidualTD3` is SB3's TD3 for it,
  with Silver et al.'s start as options: the correction's last layer at zero (the supervisor alone at first), the
  warm-up acting with that zero correction plus noise instead of uniform corrections, and the critic learning alone
  for a burn-in.
Both log nothing of their own; :attr:`JSRLTD3.k` (the guided share of the horizon) fills the runner's ``k`` column,
:meth:`JSRLTD3.guide_share` (the guided share of an episode's steps) its ``supervisor_share`` column.
"""

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.noise import ActionNoise

from sb3_supervised.common.observations import stack
from sb3_supervised.common.supervisor import SupervisorSpec, load_supervisor


def _scale(space: spaces.Box, action: np.ndarray) -> np.ndarray:
    return 2.0 * (action - space.low) / (space.high - space.low) - 1.0


def _unscale(space: spaces.Box, scaled: np.ndarray) -> np.ndarray:
    return space.low + 0.5 * (scaled + 1.0) * (space.high - space.low)


class ResidualWrapper(gym.Wrapper):
    """
    Residual RL as an env: the agent's action ``a`` in [-1, 1] is a correction of the supervisor's,
    executed as ``unscale(clip(scale(mu_s(s)) + residual_scale * a, -1, 1))``.

    :param env: the environment (Box actions)
    :param supervisor: any supervisor spec of :func:`~sb3_supervised.load_supervisor`
    :param residual_scale: the largest correction, as a fraction of the scaled action range's half-width
    """

    def __init__(self, env: gym.Env, supervisor: SupervisorSpec, residual_scale: float = 0.5):
        super().__init__(env)
        assert isinstance(env.action_space, spaces.Box)
        self.supervisor = load_supervisor(supervisor, env)
        self.residual_scale = residual_scale
        self.env_action_space: spaces.Box = env.action_space
        self.action_space = spaces.Box(-1.0, 1.0, env.action_space.shape, np.float32)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._obs, info = self.env.reset(**kwargs)
        return self._obs, info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        assert self._obs is not None, "reset() first"
        base = _scale(self.env_action_space, self.supervisor(stack([self._obs]))[0])  # a batch of one, Dict or Box
        executed = np.clip(base + self.residual_scale * np.asarray(action), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(_unscale(self.env_action_space, executed).astype(np.float32))
        self._obs = obs
        return obs, float(reward), terminated, truncated, info


class ResidualTD3(TD3):
    """
    SB3's TD3 on a :class:`ResidualWrapper` env; with the defaults it is TD3 exactly. Residual policy learning (Silver
    et al., 2018) starts the correction at zero and trains the critic alone first, so that a random critic does not
    drive the correction before it knows anything; TD3's uniform warm-up would instead add random corrections of
    up to ``residual_scale`` to every action of the supervisor.

    :param zero_init: the actor's (and its target's) last layer at zero: a zero correction until it learns
    :param zero_warmup: during ``learning_starts`` act with the policy (with ``zero_init``: the supervisor) plus the
        action noise, not uniform random corrections
    :param critic_burn_in: gradient steps at the start during which only the critic learns (the actor's
        learning rate is 0; checked at each ``train()`` call, so with ``gradient_steps > 1`` it ends at the first call
        that starts at or after it)
    """

    def __init__(self, *args: Any, zero_init: bool = False, zero_warmup: bool = False, critic_burn_in: int = 0, **kwargs: Any):
        self.zero_init, self.zero_warmup, self.critic_burn_in = zero_init, zero_warmup, critic_burn_in
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.zero_init:
            for actor in (self.actor, self.actor_target):
                last = [module for module in actor.mu if isinstance(module, th.nn.Linear)][-1]
                th.nn.init.zeros_(last.weight)
                th.nn.init.zeros_(last.bias)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        return super()._sample_action(0 if self.zero_warmup else learning_starts, action_noise, n_envs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        if self._n_updates < self.critic_burn_in:  # the critic alone: Adam with a zero rate leaves the actor as it is
            for param_group in self.actor.optimizer.param_groups:
                param_group["lr"] = 0.0


class JSRLTD3(TD3):
    """
    Jump-start RL on TD3 with the curriculum schedule: the guide acts for the first ``h`` steps of
    each episode (its actions are stored as executed), the learner afterwards.

    :param policy: as TD3
    :param env: as TD3
    :param guide: the guide policy, any supervisor spec of :func:`~sb3_supervised.load_supervisor` (not saved:
        a loaded model acts and trains as plain TD3 until one is set)
    :param horizon: the first stage's ``h`` (the episode's step limit: the guide does everything)
    :param stages: number of curriculum stages; stage ``i`` has ``h = horizon * (1 - i / stages)``
    :param window: episodes averaged to decide a stage
    :param tolerance: a stage is passed when the window mean reaches ``best - tolerance * |best|``
    :param kwargs: TD3's keywords
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        guide: SupervisorSpec | None = None,
        horizon: int = 1000,
        stages: int = 10,
        window: int = 10,
        tolerance: float = 0.05,
        action_noise: ActionNoise | None = None,
        **kwargs: Any,
    ):
        super().__init__(policy, env, action_noise=action_noise, **kwargs)
        self.guide = None if guide is None else load_supervisor(guide, self.observation_space, self.action_space)
        self.horizon, self.stages, self.window, self.tolerance = horizon, stages, window, tolerance
        self.stage = 0
        self.best_window_mean = -np.inf
        self.stage_returns: list[float] = []
        self._episode_steps = np.zeros(self.n_envs, dtype=int)
        self._episode_returns = np.zeros(self.n_envs)
        self._guided_steps = np.zeros(self.n_envs, dtype=int)  # steps the guide took in each env's episode so far

    @property
    def guide_steps(self) -> int:
        """``h``: the steps of each episode the guide takes at this stage."""
        return round(self.horizon * (1.0 - self.stage / self.stages))

    @property
    def k(self) -> float:
        """The guided share of the horizon, ``h / horizon`` (1 at the start, 0 once the curriculum is done)."""
        return self.guide_steps / self.horizon

    def guide_share(self, env_idx: int, length: int) -> float:
        """The share of the steps of ``env_idx``'s episode (``length`` steps, the last one included) the guide took."""
        return float(self._guided_steps[env_idx]) / max(length, 1)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "guide"]

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
        guided = (self._episode_steps < self.guide_steps) & (self.guide is not None)
        self._guided_steps += guided
        if self.guide is not None and guided.any():
            raw_obs = self._last_original_obs if self._vec_normalize_env is not None else self._last_obs
            guide_action = np.asarray(self.guide(raw_obs))  # type: ignore[arg-type]
            action = np.where(guided[:, None], guide_action, action)
            buffer_action = np.where(guided[:, None], self.policy.scale_action(guide_action), buffer_action)
        return action, buffer_action

    def _store_transition(
        self, replay_buffer: Any, buffer_action: Any, new_obs: Any, reward: Any, dones: Any, infos: Any
    ) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._episode_steps += 1
        self._episode_returns += reward
        for i in np.flatnonzero(dones):
            self._end_episode(float(self._episode_returns[i]))
            self._episode_steps[i], self._episode_returns[i], self._guided_steps[i] = 0, 0.0, 0

    def _end_episode(self, episode_return: float) -> None:
        """The curriculum: next stage once the window mean comes within tolerance of the best so far."""
        self.stage_returns.append(episode_return)
        if len(self.stage_returns) < self.window or self.stage >= self.stages:
            return
        mean = float(np.mean(self.stage_returns[-self.window :]))
        if self.best_window_mean == -np.inf:
            self.best_window_mean = mean  # the guide's own level, at stage 0
        if mean >= self.best_window_mean - self.tolerance * abs(self.best_window_mean):
            self.best_window_mean = max(self.best_window_mean, mean)
            self.stage += 1
            self.stage_returns = []
