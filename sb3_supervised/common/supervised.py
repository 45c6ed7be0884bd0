"""What SupervisedDDPG and SupervisedTD3 share: acting with the blend, the supervised ``train()``,
the pioneer and the hand-over. Mixed in front of SB3's ``TD3`` / ``DDPG`` so their code is reused.
"""

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_supervised.common.blend import blend, supervised_actor_loss
from sb3_supervised.common.buffers import SupervisedReplayBuffer
from sb3_supervised.common.pioneer import PioneerBuffer, train_pioneer
from sb3_supervised.common.presets import resolve_preset
from sb3_supervised.common.schedule import SupervisionState, check_unit_interval
from sb3_supervised.common.supervisor import Supervisor, load_supervisor


class SupervisedMixin:
    """
    Turns SB3's TD3 (and DDPG, TD3's special case) into the supervised method of DESIGN.md.

    Subclasses call :meth:`_init_supervision` between the base ``__init__`` (with
    ``_init_setup_model=False``) and ``_setup_model``.
    """

    supervisor: Supervisor | None
    pioneer: Any

    def _init_supervision(
        self,
        supervisor: Any = None,
        k: float = 1.0,
        k_decay: float = 0.06,
        k_decay_every: int = 4,
        k_min: float = 0.0,
        k_target_return: float | None = None,
        k_target_window: int = 10,
        imitation_coef: float | str = "k",
        pioneer: bool = True,
        pioneer_gradient_steps: int = 50,
        pioneer_batch_size: int = 256,
        pioneer_buffer_size: int = 50_000,
        pioneer_threshold: float | None = None,
        handover_states: int = 1000,
        failure: Any = "auto",
        preset: str = "safe",
        imitation_floor: float | None = None,
        q_filter: bool | None = None,
        critic_burn_in: int | None = None,
        k_require_no_failure: bool | None = None,
        k_require_no_worse: bool | None = None,
        k_critic_check: bool | None = None,
        fallback_threshold: float | None = None,
        normalize_q: bool | None = None,
        imitation_release_k: float | None = None,
    ) -> None:
        check_unit_interval("k", k)
        self.k_decay = check_unit_interval("k_decay", k_decay)
        self.k_min = check_unit_interval("k_min", k_min)
        if k_decay_every < 1 or k_target_window < 1:
            raise ValueError(f"k_decay_every and k_target_window must be >= 1, got {k_decay_every}, {k_target_window}")
        if imitation_coef != "k" and not (isinstance(imitation_coef, (int, float)) and imitation_coef >= 0):
            raise ValueError(f"imitation_coef must be 'k' or a float >= 0, got {imitation_coef!r}")
        self.supervisor = supervisor
        self.supervisor_spec = supervisor if isinstance(supervisor, str) else None
        self.k_decay_every = k_decay_every
        self.k_target_return = k_target_return
        self.k_target_window = k_target_window
        self.imitation_coef = imitation_coef
        self.use_pioneer = pioneer
        self.pioneer_gradient_steps = pioneer_gradient_steps
        self.pioneer_batch_size = pioneer_batch_size
        self.handover_states = handover_states
        self.failure = failure
        self.preset = preset
        mechanisms = resolve_preset(
            preset,
            imitation_floor=imitation_floor,
            q_filter=q_filter,
            critic_burn_in=critic_burn_in,
            k_require_no_failure=k_require_no_failure,
            k_require_no_worse=k_require_no_worse,
            k_critic_check=k_critic_check,
            fallback_threshold=fallback_threshold,
            normalize_q=normalize_q,
            imitation_release_k=imitation_release_k,
        )
        self.normalize_q = bool(mechanisms["normalize_q"])
        self.imitation_floor = float(mechanisms["imitation_floor"])
        self.imitation_release_k = check_unit_interval("imitation_release_k", float(mechanisms["imitation_release_k"]))
        self.q_filter = bool(mechanisms["q_filter"])
        self.critic_burn_in = int(mechanisms["critic_burn_in"])
        self.k_require_no_failure = bool(mechanisms["k_require_no_failure"])
        self.k_require_no_worse = bool(mechanisms["k_require_no_worse"])
        self.k_critic_check = bool(mechanisms["k_critic_check"])
        self.fallback_threshold = mechanisms["fallback_threshold"]
        self.supervision_state = SupervisionState(k=float(k))
        self.pioneer_buffer = PioneerBuffer(pioneer_buffer_size, -np.inf if pioneer_threshold is None else pioneer_threshold)
        self._supervisor_cache: tuple[Any, np.ndarray] | None = None
        self._supervision_step: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def k(self) -> float:
        """The combination factor: the supervisor's weight in the executed action."""
        return self.supervision_state.k

    @k.setter
    def k(self, value: float) -> None:
        self.supervision_state.k = check_unit_interval("k", value)

    @property
    def imitation_lambda(self) -> float:
        """lambda of the actor loss: the current k by default (the paper's ``lambda <- k``),
        at least ``imitation_floor`` while ``k > 0`` (faded by ``k / imitation_release_k`` below that k)."""
        lam = self.k if self.imitation_coef == "k" else float(self.imitation_coef)
        if self.k <= 0:
            return lam
        floor = self.imitation_floor
        if self.k < self.imitation_release_k:
            floor *= self.k / self.imitation_release_k
        return max(lam, floor)

    def _setup_model(self) -> None:
        if self.replay_buffer_class not in (None, SupervisedReplayBuffer):
            raise ValueError(f"{type(self).__name__} needs its own SupervisedReplayBuffer, not {self.replay_buffer_class}")
        if self.n_steps > 1:
            raise NotImplementedError("n-step returns are not supported with a supervisor yet")
        if "k" in self.__dict__:  # `load(..., k=...)` sets the attribute: route it to the state
            self.k = self.__dict__.pop("k")
        self.replay_buffer_class = SupervisedReplayBuffer
        super()._setup_model()  # type: ignore[misc]
        self.pioneer = None
        if self.use_pioneer:
            self.pioneer = self.policy.make_actor(features_extractor=None)
            self.pioneer.load_state_dict(self.actor.state_dict())
            self.pioneer.optimizer = self.policy.optimizer_class(
                self.pioneer.parameters(), lr=self.lr_schedule(1), **self.policy.optimizer_kwargs
            )
            self.pioneer.set_training_mode(False)
        spec = self.supervisor if self.supervisor is not None else self.supervisor_spec
        if isinstance(spec, str):
            self.supervisor_spec = spec
        self.supervisor = None if spec is None else load_supervisor(spec, self.observation_space, self.action_space)
        self._supervisor_cache = None

    # -- acting -----------------------------------------------------------------------------

    def _supervise(self, raw_obs: np.ndarray) -> np.ndarray:
        """Scaled, clipped ``mu_s`` on raw observations; zeros when there is no supervisor (k = 0 only)."""
        if self.supervisor is None:
            return np.zeros((len(raw_obs), *self.action_space.shape), dtype=np.float32)
        actions = self.supervisor(raw_obs)
        if not np.all(np.isfinite(actions)):
            raise ValueError(f"Supervisor {self.supervisor} returned NaN or inf actions at step {self.num_timesteps}")
        return np.clip(self.policy.scale_action(actions), -1.0, 1.0).astype(np.float32)

    def _raw_last_obs(self) -> np.ndarray:
        return self._last_original_obs if self._vec_normalize_env is not None else self._last_obs

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Executed action ``clip(k mu_s(s) + (1 - k) mu_a(s) + noise)``, from the very first step.

        SB3's uniform warm-up is kept only at ``k = 0`` (plain DDPG): random actions are the
        unsafe trials the supervisor is there to prevent.
        """
        if self._supervisor_cache is not None and self._supervisor_cache[0] is self._last_obs:
            supervisor_action = self._supervisor_cache[1]
        else:
            supervisor_action = self._supervise(self._raw_last_obs())
        if self.k == 0.0 and self.num_timesteps < learning_starts:
            learner_unscaled = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:
            learner_unscaled, _ = self.predict(self._last_obs, deterministic=False)
        learner_action = self.policy.scale_action(learner_unscaled)
        combined = blend(self.k, supervisor_action, learner_action)
        if self.fallback_threshold is not None and self.k > 0:
            # project onto the box of half-width `fallback_threshold` around the supervisor's action
            bound = self.fallback_threshold
            departs = np.abs(combined - supervisor_action).max(axis=1) > bound
            combined = supervisor_action + np.clip(combined - supervisor_action, -bound, bound)
            self.supervision_state.fallbacks += int(departs.sum())
        scaled_action = combined
        if action_noise is not None:
            scaled_action = np.clip(combined + action_noise(), -1, 1)
        self._supervision_step = (self._raw_last_obs(), supervisor_action, combined)
        return self.policy.unscale_action(scaled_action), scaled_action

    def _store_transition(
        self,
        replay_buffer: SupervisedReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Compute ``mu_s(s')`` once (at the terminal observation where an episode ended) and store it."""
        raw_new_obs = self._vec_normalize_env.get_original_obs() if self._vec_normalize_env is not None else new_obs
        new_supervisor_action = self._supervise(raw_new_obs)
        next_supervisor_action = new_supervisor_action.copy()
        ended = [i for i, done in enumerate(dones) if done and infos[i].get("terminal_observation") is not None]
        if ended:
            terminal = np.stack([infos[i]["terminal_observation"] for i in ended])
            if self._vec_normalize_env is not None:  # SB3 hands terminal observations over normalised
                terminal = self._vec_normalize_env.unnormalize_obs(terminal)
            next_supervisor_action[ended] = self._supervise(terminal)
        assert self._supervision_step is not None
        replay_buffer.set_supervisor_actions(self._supervision_step[1], next_supervisor_action)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]
        self._supervisor_cache = (new_obs, new_supervisor_action)

    # -- learning ---------------------------------------------------------------------------

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """``learn()`` runs the supervision schedule first, then the user's callbacks."""
        from sb3_supervised.common.callbacks import SupervisionCallback

        callbacks: list[BaseCallback] = [SupervisionCallback()]
        if isinstance(callback, list):
            callbacks += callback
        elif isinstance(callback, BaseCallback):
            callbacks.append(callback)
        elif callback is not None:
            callbacks.append(ConvertCallback(callback))
        return super()._init_callback(callbacks, progress_bar)  # type: ignore[misc]

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ):
        """SB3's ``learn``; the supervision schedule callback is added by itself. Logs under the class name."""
        return super().learn(  # type: ignore[misc]
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _setup_learn(self, total_timesteps: int, callback: MaybeCallback = None, *args: Any, **kwargs: Any):
        if self.supervisor is None and self.k > 0:
            raise ValueError(
                f"{type(self).__name__} needs a supervisor to learn with k = {self.k}: pass supervisor= "
                "to the constructor, or again to load() when it was an object"
            )
        self._supervisor_cache = None
        return super()._setup_learn(total_timesteps, callback, *args, **kwargs)  # type: ignore[misc]

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """TD3's update with the combined policy in the critic target and in the actor loss."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.pioneer is not None:
            optimizers.append(self.pioneer.optimizer)
        self._update_learning_rate(optimizers)
        k, imitation_coef = self.k, self.imitation_lambda
        actor_losses, critic_losses, imitation_losses = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            with th.no_grad():
                # Target policy smoothing as in TD3 (zero noise for DDPG), around the combined target policy
                noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_combined = blend(k, data.next_supervisor_actions, self.actor_target(data.next_observations))
                next_actions = (next_combined + noise).clamp(-1, 1)
                next_q_values = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                target_q_values = data.rewards + (1 - data.dones) * discounts * next_q_values

            current_q_values = self.critic(data.observations, data.actions)
            critic_loss = sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            if self._n_updates % self.policy_delay == 0:
                actor_loss, imitation = supervised_actor_loss(
                    self.critic.q1_forward,
                    data.observations,
                    self.actor(data.observations),
                    data.supervisor_actions,
                    k,
                    imitation_coef,
                    policy_gradient=not (k > 0 and self._n_updates <= self.critic_burn_in),
                    normalize_q=self.normalize_q and k > 0,
                    q_filter=self.q_filter and k > 0,
                )
                actor_losses.append(actor_loss.item())
                imitation_losses.append(imitation.item())
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()

                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
                polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
                polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if len(actor_losses) > 0:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
            self.logger.record("train/imitation_loss", np.mean(imitation_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))

    # -- pioneer and hand-over --------------------------------------------------------------

    def _normalize_obs(self, raw_obs: np.ndarray) -> np.ndarray:
        return self._vec_normalize_env.normalize_obs(raw_obs) if self._vec_normalize_env is not None else raw_obs

    def refresh_pioneer(self, k_next: float) -> float | None:
        """``theta_p <- theta``, then fit the pioneer on ``R_p`` at ``k_next``; returns its mean loss."""
        assert self.pioneer is not None
        self.pioneer.load_state_dict(self.actor.state_dict())
        return train_pioneer(
            self.pioneer,
            self.pioneer_buffer,
            k_next,
            self.pioneer_gradient_steps,
            self.pioneer_batch_size,
            lambda array: th.as_tensor(array, dtype=th.float32, device=self.device),
            self._normalize_obs,
        )

    def _recent_states(self) -> tuple[th.Tensor, th.Tensor] | None:
        """The last ``handover_states`` states (normalised) and their scaled supervisor actions, as tensors."""
        raw_obs, supervisor_action = self.replay_buffer.recent(self.handover_states)
        if len(raw_obs) == 0:
            return None
        obs = th.as_tensor(self._normalize_obs(raw_obs), dtype=th.float32, device=self.device)
        return obs, th.as_tensor(supervisor_action, device=self.device)

    def handover_jump(self, k_next: float) -> float:
        """Mean ``||mu_c,before(s) - mu_c,after(s)||`` over the last ``handover_states`` states."""
        recent = self._recent_states()
        if recent is None:
            return 0.0
        obs, supervisor_action = recent
        successor = self.pioneer if self.pioneer is not None else self.actor
        with th.no_grad():
            before = blend(self.k, supervisor_action, self.actor(obs))
            after = blend(k_next, supervisor_action, successor(obs))
        return float(th.linalg.vector_norm(before - after, dim=1).mean())

    def handover_predicted_worse(self, k_next: float, tolerance: float = 0.01) -> bool:
        """The critic's forecast: would the next blend (``k_next``, with the pioneer) score lower on recent states?"""
        recent = self._recent_states()
        if recent is None:
            return False
        obs, supervisor_action = recent
        successor = self.pioneer if self.pioneer is not None else self.actor
        with th.no_grad():
            q_now = self.critic.q1_forward(obs, blend(self.k, supervisor_action, self.actor(obs))).mean().item()
            q_next = self.critic.q1_forward(obs, blend(k_next, supervisor_action, successor(obs))).mean().item()
        return q_next < q_now - tolerance * abs(q_now)

    def hand_over(self, k_next: float) -> float:
        """Lower ``k`` to ``k_next``; the learner and its target become the pioneer. Returns the jump."""
        jump = self.handover_jump(k_next)
        if self.pioneer is not None:
            self.actor.load_state_dict(self.pioneer.state_dict())
            self.actor_target.load_state_dict(self.pioneer.state_dict())
        self.k = k_next
        return jump

    # -- saving -----------------------------------------------------------------------------

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params() + ["supervisor", "pioneer", "_supervisor_cache", "_supervision_step"]  # type: ignore[misc]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, torch_variables = super()._get_torch_save_params()  # type: ignore[misc]
        if self.pioneer is not None:
            state_dicts = [*state_dicts, "pioneer", "pioneer.optimizer"]
        return state_dicts, torch_variables
