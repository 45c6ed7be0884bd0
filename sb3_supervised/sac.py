"""SupervisedSAC: SAC that acts with ``k mu_s + (1 - k) a`` (a: SAC's sampled action) and hands over through a pioneer."""

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac import policies as sb3_policies
from stable_baselines3.sac.policies import SACPolicy
from torch.nn import functional as F

from sb3_supervised.common.arbitration import chosen_target, target_min
from sb3_supervised.common.blend import blend, supervised_actor_loss
from sb3_supervised.common.ensemble import EnsembleCriticPolicy
from sb3_supervised.common.keywords import document_supervision
from sb3_supervised.common.safety import FailureFn
from sb3_supervised.common.spaces import check_action_space
from sb3_supervised.common.supervised import SupervisedMixin
from sb3_supervised.common.supervisor import SupervisorSpec


class MlpPolicy(EnsembleCriticPolicy, sb3_policies.MlpPolicy):
    """SB3's SAC ``MlpPolicy``; ``ensemble_critic=True`` (set by ``ensemble_size``) batches its critics."""


class CnnPolicy(EnsembleCriticPolicy, sb3_policies.CnnPolicy):
    """SB3's SAC ``CnnPolicy``; ``ensemble_critic=True`` (set by ``ensemble_size``) batches its critics."""


class MultiInputPolicy(EnsembleCriticPolicy, sb3_policies.MultiInputPolicy):
    """SB3's SAC ``MultiInputPolicy``; ``ensemble_critic=True`` (set by ``ensemble_size``) batches its critics."""


@document_supervision
class SupervisedSAC(SupervisedMixin, SAC):  # type: ignore[misc]
    """
    Supervised SAC with a pioneer network: the supervised method on SB3's most used continuous algorithm.

    The executed action is ``clip(k mu_s(s) + (1 - k) a)`` with ``a`` SAC's sampled (squashed) action;
    the critic target blends the supervisor with the sampled next action and keeps SAC's entropy term
    (the blend only shifts the log-density by a constant); the actor loss is SAC's through the blend
    plus ``lambda/2 ||mu_a(s) - mu_s(s)||^2`` on SAC's deterministic action ``mu_a``. Under ``preset="choice"`` the
    sampled action or the supervisor's acts per state, never a blend, and the target takes the better of the learner's
    soft value and the supervisor's value at ``s'``. The rest is shared (the pioneer is fitted on the deterministic
    action). With ``k=0, imitation_coef=0, use_pioneer=False`` it is exactly SB3's SAC.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: learning rate for adam optimizer (actor, critics, entropy coefficient and pioneer)
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
        (the combined policy acts during them; uniform random actions only when ``k = 0``)
    :param batch_size: Minibatch size for each gradient update
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1)
    :param gamma: the discount factor
    :param train_freq: Update the model every ``train_freq`` steps, or a tuple like ``(5, "step")``
    :param gradient_steps: How many gradient steps to do after each rollout (-1: as many as env steps)
    :param action_noise: the action noise added to the combined action (usually None for SAC)
    :param replay_buffer_class: None, or ``HerReplayBuffer`` (the supervised buffers are chosen by the model)
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation.
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
    :param n_steps: n-step returns (the bootstrap blends at the n-th next state)
    :param ent_coef: Entropy regularization coefficient (``"auto"`` to learn it, ``"auto_0.1"`` to start at 0.1)
    :param target_update_interval: update the target network every ``target_update_interval`` gradient steps
    :param target_entropy: target entropy when learning ``ent_coef`` (``"auto"``: -dim(A))
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE)
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
    :param use_sde_at_warmup: Whether to use gSDE instead of uniform sampling during the warm up phase
    {supervision_params}
    :param stats_window_size: Window size for the rollout logging
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }

    def __init__(
        self,
        policy: str | type[SACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        supervisor: SupervisorSpec | None = None,
        failure: str | FailureFn = "auto",
        preset: str = "adaptive",
        k: float = 1.0,
        k_decay: float = 0.06,
        k_decay_every: int | None = None,
        k_target_return: float | None = None,
        k_target_window: int = 10,
        imitation_coef: float | str | None = None,
        use_pioneer: bool = True,
        pioneer_gradient_steps: int = 50,
        pioneer_batch_size: int = 256,
        pioneer_learning_rate: float | None = None,
        pioneer_buffer_size: int = 50_000,
        pioneer_threshold: float | None = None,
        ensemble_size: int | None = None,
        supervisor_checks: int | None = None,
        release_margin: float | None = None,
        check_learner: bool | float | None = None,
        imitation_steps: int = 0,
        pace_choice: bool | str | None = None,
        learner_alone_every: int = 0,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        env = check_action_space(env, verbose)  # type: ignore[assignment]
        super().__init__(  # type: ignore[call-arg]
            policy=policy,  # type: ignore[arg-type]
            env=env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=None if policy_kwargs is None else dict(policy_kwargs),  # SB3 writes into it: a copy
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self._init_supervision(
            supervisor=supervisor,
            failure=failure,
            preset=preset,
            k=k,
            k_decay=k_decay,
            k_decay_every=k_decay_every,
            k_target_return=k_target_return,
            k_target_window=k_target_window,
            imitation_coef=imitation_coef,
            use_pioneer=use_pioneer,
            pioneer_gradient_steps=pioneer_gradient_steps,
            pioneer_batch_size=pioneer_batch_size,
            pioneer_learning_rate=pioneer_learning_rate,
            pioneer_buffer_size=pioneer_buffer_size,
            pioneer_threshold=pioneer_threshold,
            ensemble_size=ensemble_size,
            supervisor_checks=supervisor_checks,
            release_margin=release_margin,
            check_learner=check_learner,
            imitation_steps=imitation_steps,
            pace_choice=pace_choice,
            learner_alone_every=learner_alone_every,
        )
        if _init_setup_model:
            self._setup_model()

    def min_q(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``min_i Q_i(s, a)`` over the critics, ``(batch, 1)``: SAC's actor objective."""
        return th.min(th.cat(self.critic(observations, actions), dim=1), dim=1, keepdim=True)[0]

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's update with the combined policy in the critic target and in the actor loss."""
        self.policy.set_training_mode(True)
        entropy = [] if self.ent_coef_optimizer is None else [self.ent_coef_optimizer]
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer, *entropy, *self._pioneer_optimizers()])
        k, imitation_coef = self.k, self.imitation_lambda
        ent_coef_losses, ent_coefs, actor_losses, critic_losses, imitation_losses = [], [], [], [], []
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()  # type: ignore[operator]
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)  # type: ignore[operator]
            log_prob = log_prob.reshape(-1, 1)
            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(data.next_observations)  # type: ignore[operator]
                next_entropy = -ent_coef * next_log_prob.reshape(-1, 1)
                next_supervisor = data.next_supervisor_actions  # type: ignore[union-attr]
                chooses = self.chooses(k)
                if chooses:  # IBRL: the better of the learner's soft value and the supervisor's value at s'
                    next_q_values = chosen_target(
                        self.critic_target, data.next_observations, next_actions, next_supervisor, 0.0, self.target_subset,
                        learner_bonus=next_entropy,
                    )  # fmt: skip
                else:
                    next_weight: float | th.Tensor = k
                    if self.arbitration and 0 < k < 1:  # the target follows what acts: the per-state blend at s'
                        next_weight = self.state_weight(data.next_observations, next_supervisor, next_actions)[0][:, None]
                    next_combined = blend(next_weight, next_supervisor, next_actions)
                    # y = r + γ (1 - d) (min_i Q'_i(s', k μ_s(s') + (1 - k) a') - α log π(a'|s'))
                    next_q_values = target_min(self.critic_target, data.next_observations, next_combined, self.target_subset)
                    next_q_values = next_q_values + next_entropy
                target_q_values = data.rewards + (1 - data.dones) * discounts * next_q_values

            current_q_values = self.critic(data.observations, data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            # L = (α log π(a|s) - min_i Q_i(s, k μ_s(s) + (1 - k) a)) / c + λ · ½ w(s) ||μ_a(s) - μ_s(s)||²
            supervisor_action = data.supervisor_actions  # type: ignore[union-attr]
            release, release_weights = self.releases(k), None
            mean_actions = self.actor(data.observations, deterministic=True) if imitation_coef != 0.0 or release else None
            if release and mean_actions is not None:  # imitation kept where the ensemble is unsure
                trusted = self.learner_surely_better(data.observations, supervisor_action, mean_actions.detach())
                release_weights = (~trusted).float()
            actor_loss, imitation = supervised_actor_loss(
                self.min_q,
                data.observations,
                actions_pi,
                supervisor_action,
                0.0 if chooses else k,  # chosen, the learner's action is all of what it executes
                imitation_coef,
                normalize_q=self.normalize_q and k > 0,
                imitation_weights=release_weights,
                entropy=ent_coef * log_prob,
                imitation_action=mean_actions,
            )
            actor_losses.append(actor_loss.item())
            imitation_losses.append(imitation.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._imitation_after_train(gradient_steps, batch_size)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/imitation_loss", np.mean(imitation_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if len(ent_coef_losses) > 0:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))
