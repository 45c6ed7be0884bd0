"""What SupervisedDDPG, SupervisedTD3 and SupervisedSAC share: the supervision keywords through the constructor,
SB3's hooks (``_setup_model``, ``learn``, the supervised ``train()``), and the parts they call, one module each:
who acts (``common/acting.py``), the pioneer and hand-over (``common/handover.py``), logged episodes
(``common/demonstrations.py``), saving and loading (``common/saving.py``); when ``k`` moves is the schedule
callback's (``common/callbacks.py``, ``common/schedule.py``). Mixed in front of SB3's ``TD3`` so its code is reused
(SupervisedDDPG is SupervisedTD3 with DDPG's settings).
"""

import warnings
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_supervised.common.acting import ActingMixin, SupervisionStep
from sb3_supervised.common.arbitration import chosen_target, target_min
from sb3_supervised.common.blend import blend, supervised_actor_loss
from sb3_supervised.common.buffers import supervised_buffer
from sb3_supervised.common.demonstrations import DemonstrationsMixin
from sb3_supervised.common.ensemble import EnsembleCriticPolicy
from sb3_supervised.common.episodes import RunningEpisodes
from sb3_supervised.common.handover import HandoverMixin
from sb3_supervised.common.keywords import (
    SUPERVISION_KEYWORDS,
    SupervisionSettings,
    check_supervision_values,
    checks_read,
)
from sb3_supervised.common.pioneer import PioneerBuffer
from sb3_supervised.common.presets import MECHANISMS, PRESETS, SETTINGS, resolve_preset
from sb3_supervised.common.retired import ENSEMBLE_MECHANISMS, check_saved_settings, refuse_retired_keywords
from sb3_supervised.common.saving import SavingMixin
from sb3_supervised.common.schedule import SupervisionState, check_unit_interval
from sb3_supervised.common.supervisor import Supervisor, load_supervisor, supervisor_spec_of


class SupervisedMixin(SavingMixin, HandoverMixin, DemonstrationsMixin, ActingMixin, SupervisionSettings):
    """
    Turns SB3's TD3 (and DDPG, TD3's special case) into the supervised method of ``docs/design.md``.

    Subclasses call :meth:`_init_supervision` with the supervision keywords between the base
    ``__init__`` (with ``_init_setup_model=False``) and ``_setup_model``.
    """

    supervisor: Supervisor | None
    pioneer: Any

    def __new__(cls, *args: Any, **kwargs: Any):
        """Refuse a keyword retired in issue 46 by name (Python's own TypeError would not say what became of it)."""
        refuse_retired_keywords(f"{cls.__name__}()", kwargs)
        return super().__new__(cls)

    def _init_supervision(self, **keywords: Any) -> None:
        unknown = set(keywords) - set(SUPERVISION_KEYWORDS)
        assert not unknown, f"not supervision keywords: {sorted(unknown)}"
        self.supervisor = keywords.get("supervisor")
        self.supervisor_spec = supervisor_spec_of(self.supervisor)
        self.supervision_state = SupervisionState(k=check_unit_interval("k", keywords.get("k", 1.0)))
        self.supervision_given: list[str] = []
        self._configure_supervision(keywords)
        if self.k == 0 and not self._ensemble_asked():  # no hand-over to decide: plain SB3
            self.ensemble_size, self.target_subset, self.arbitration = None, None, False
        if self.ensemble_size is not None:
            n_critics = self.policy_kwargs.get("n_critics")
            if n_critics is not None and n_critics != self.ensemble_size:
                if "ensemble_size" in self.supervision_given:
                    raise ValueError(
                        f"ensemble_size={self.ensemble_size} and policy_kwargs['n_critics']={n_critics} ask for two "
                        "ensembles: give one of them (ensemble_size sets n_critics)"
                    )
                self.ensemble_size = int(n_critics)  # the preset's size yields to the critics the user asked for
                if self.ensemble_size < 2:  # no ensemble to arbitrate with: one global k
                    warnings.warn(
                        f"policy_kwargs['n_critics']={n_critics}: preset {self.preset!r} arbitrates per state with an "
                        "ensemble of critics, which needs at least 2; it runs with one global k instead",
                        stacklevel=3,
                    )
                    for name in ENSEMBLE_MECHANISMS:
                        setattr(self, name, False)
                    self.ensemble_size = None
        if self.ensemble_size is not None:
            self.policy_kwargs = {**self.policy_kwargs, "n_critics": int(self.ensemble_size)}  # a copy: never the caller's
            if issubclass(self.policy_class, EnsembleCriticPolicy):  # one batched network (common/ensemble.py)
                self.policy_kwargs["ensemble_critic"] = True
        self.pioneer_buffer = PioneerBuffer(self.pioneer_buffer_size, self.pioneer_threshold)
        self.running_episodes: RunningEpisodes | None = None
        self._supervisor_cache: tuple[Any, np.ndarray] | None = None
        self.last_supervision_step: SupervisionStep | None = None

    def _ensemble_asked(self) -> bool:
        """
        Whether the user asked for the critic ensemble (``ensemble_size`` given): at k = 0 it is then built with the
        preset's settings (the critic stays at k = 0), else a model that starts at k = 0 is plain SB3.
        """
        return "ensemble_size" in self.supervision_given

    def _configure_supervision(self, given: dict[str, Any]) -> None:
        """
        Set the attribute of every supervision keyword: from ``given`` (validated), else the value in
        force (after ``load``), else the default. Mechanisms the user never gave follow the preset, and so do its
        settings (:data:`~sb3_supervised.common.presets.SETTINGS`) but where a loaded model's differ from its preset's
        (the ensemble dropped, a chosen imitation_coef's floor): those stay.
        """
        values = {
            name: given[name] if name in given else getattr(self, name, keyword.default)
            for name, keyword in SUPERVISION_KEYWORDS.items()
            if name not in ("supervisor", "k")
        }
        explicit = set(self.supervision_given) | {name for name in MECHANISMS if given.get(name) is not None}
        kept: dict[str, Any] = {}
        if hasattr(self, "preset"):  # loaded: a value in force that its preset does not give stays
            in_force = PRESETS[self.preset]
            explicit |= {name for name in MECHANISMS if hasattr(self, name) and getattr(self, name) != in_force[name]}
            kept = {name: getattr(self, name) for name in SETTINGS if getattr(self, name) != in_force[name]}
        explicit -= {name for name in MECHANISMS if name in given and given[name] is None}
        chosen = {name: values[name] if name in explicit else None for name in MECHANISMS}
        values.update(resolve_preset(values["preset"], **chosen))
        # a loaded None in force stays (the ensemble dropped at k = 0): resolve_preset reads None as "the preset's"
        values.update({name: None for name in explicit & set(MECHANISMS) if chosen[name] is None})
        values.update(kept)
        if not values["arbitration"]:  # the ensemble dropped on a loaded model: what reads it stays off
            values.update({name: False for name in ENSEMBLE_MECHANISMS})
        check_supervision_values(values)
        if values["supervisor_checks"] and not checks_read(values):
            warnings.warn(
                f"supervisor_checks={values['supervisor_checks']} under preset {values['preset']!r}: nothing reads the "
                "episodes of the supervisor alone (neither the no-worse gate nor the supervisor's record is on), so they "
                "only cost episodes. Pass supervisor_checks=0, or preset='adaptive', which reads them",
                stacklevel=4,
            )
        for name, value in values.items():
            setattr(self, name, value)
        self.supervision_given = sorted(explicit)

    @property
    def k(self) -> float:
        """The combination factor: the supervisor's weight in the executed action."""
        return self.supervision_state.k

    @k.setter
    def k(self, value: float) -> None:
        self.supervision_state.k = check_unit_interval("k", value)

    @property
    def imitation_lambda(self) -> float:
        """lambda of the actor loss at the current k: ``max(k or imitation_coef, imitation_floor)`` while ``k > 0``."""
        lam = self.k if self.imitation_coef == "k" else float(self.imitation_coef)
        return max(lam, self.imitation_floor) if self.k > 0 else lam

    def _drop_stale_forced_episodes(self) -> None:
        """
        Drop the pending forced episodes (``supervision_state.checking``, ``.learner_alone``: env indices whose next or
        current episode is the supervisor's alone or the learner's alone) that can no longer run as scheduled: those of
        an env this model's env lacks (loaded onto fewer envs: that env has no episode; a dropped check is scheduled again
        at a later decay point while there are fewer than ``supervisor_checks``, a learner's episode at the next n-th),
        and every one of a kind whose keyword is now 0 (``load(path, supervisor_checks=0)``, ``learner_alone_every=0``)
        or while ``k = 0`` (neither is scheduled then). Called when the model is set up (load) and when ``learn`` starts.
        """
        state, n_envs = self.supervision_state, self.n_envs
        checks_on, learner_on = self.supervisor_checks > 0 and self.k > 0, self.learner_alone_every > 0 and self.k > 0
        state.checking = [i for i in state.checking if i < n_envs] if checks_on else []
        state.learner_alone = [i for i in state.learner_alone if i < n_envs] if learner_on else []

    def failures_in_use(self) -> bool:
        """Whether a gate reads the training failures now (else they are only counted and logged)."""
        return self.k > 0 and self.k_require_no_worse

    def _setup_model(self) -> None:
        check_saved_settings(self.__dict__)  # a model saved before issue 46: its retired settings, or a clear refusal
        overrides = self.__dict__.pop("_supervision_overrides", None)  # the supervision keywords given to load()
        if overrides:
            self._apply_load_overrides(overrides)
        self._drop_stale_forced_episodes()  # load() onto fewer envs, or with supervisor_checks=0 / learner_alone_every=0
        self.replay_buffer_class, self.replay_buffer_kwargs = supervised_buffer(
            type(self).__name__, self.replay_buffer_class, self.replay_buffer_kwargs, self.observation_space, self.n_steps,
            self.gamma,
        )  # fmt: skip
        with warnings.catch_warnings():
            # SB3 warns that n_steps is "ignored" since the class is now given: true only where the buffer has another n
            if self.replay_buffer_kwargs.get("n_steps", 1) == self.n_steps:
                warnings.filterwarnings("ignore", message="`n_steps=")
            super()._setup_model()  # type: ignore[misc]
        self.replay_buffer.supervise = self.supervise  # type: ignore[union-attr]  # for add / extend from outside
        if self.ensemble_size is not None and self.critic.n_critics != self.ensemble_size:  # load() onto saved critics
            source = "" if "ensemble_size" in self.supervision_given else f" (preset {self.preset!r})"
            raise ValueError(
                f"ensemble_size={self.ensemble_size}{source}, but the saved model has {self.critic.n_critics} critics, "
                f"whose weights are loaded: the ensemble's size is chosen at construction. Load with "
                f"ensemble_size={self.critic.n_critics} to arbitrate on the saved critics, or train a new model"
            )
        if self.arbitration and self.critic.n_critics < 2:  # no ensemble to arbitrate with: one global k
            for name in ENSEMBLE_MECHANISMS:
                setattr(self, name, False)
        self._make_pioneer()
        spec = self.supervisor if self.supervisor is not None else self.supervisor_spec
        self.supervisor = None if spec is None else load_supervisor(spec, self.observation_space, self.action_space)
        self.supervisor_spec = supervisor_spec_of(spec)
        self._supervisor_cache = None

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

    def _setup_learn(
        self, total_timesteps: int, callback: MaybeCallback = None, reset_num_timesteps: bool = True, *args: Any, **kwargs: Any
    ):
        if self.supervisor is None and self.k > 0:
            raise ValueError(
                f"{type(self).__name__} needs a supervisor to learn with k = {self.k}: pass supervisor= "
                "to the constructor, or again to load() when it was an object"
            )
        self._supervisor_cache = None
        env_restarts = reset_num_timesteps or self._last_obs is None  # SB3 resets the env exactly then
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, *args, **kwargs)  # type: ignore[misc]
        if env_restarts or self.running_episodes is None or self.running_episodes.n_envs != self.n_envs:
            self.running_episodes = RunningEpisodes(self.n_envs, self.gamma)  # episodes in progress were cut off
            self.supervision_state.clear_steps()  # and so were their steps' tallies
        self._drop_stale_forced_episodes()  # a keyword set to 0 on the model since, or k = 0
        return result

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """TD3's update with the combined policy in the critic target and in the actor loss."""
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer, *self._pioneer_optimizers()])
        k, imitation_coef = self.k, self.imitation_lambda
        actor_losses, critic_losses, imitation_losses = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            with th.no_grad():
                # Target policy smoothing as in TD3 (zero noise for DDPG), around the combined target policy
                noise = data.actions.clone().data.normal_(0, self.target_policy_noise)
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_learner = self.actor_target(data.next_observations)
                next_supervisor = data.next_supervisor_actions  # type: ignore[union-attr]
                chooses = self.chooses(k)
                if chooses:  # IBRL: the better of the two actions at s'
                    next_q_values = chosen_target(
                        self.critic_target, data.next_observations, next_learner, next_supervisor, noise, self.target_subset
                    )
                else:
                    next_weight: float | th.Tensor = k
                    if self.arbitration and 0 < k < 1:  # the target follows what acts: the per-state blend at s'
                        next_weight = self.state_weight(data.next_observations, next_supervisor, next_learner)[0][:, None]
                    next_actions = (blend(next_weight, next_supervisor, next_learner) + noise).clamp(-1, 1)
                    next_q_values = target_min(self.critic_target, data.next_observations, next_actions, self.target_subset)
                # y = r + γ (1 - d) min_i Q'_i(s', clip(w(s') μ_s(s') + (1 - w(s')) μ_a'(s') + ε))
                target_q_values = data.rewards + (1 - data.dones) * discounts * next_q_values

            current_q_values = self.critic(data.observations, data.actions)
            critic_loss = sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            assert isinstance(critic_loss, th.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            if self._n_updates % self.policy_delay == 0:
                learner_actions = self.actor(data.observations)
                release = None
                if self.releases(k):  # imitation kept where the ensemble is unsure
                    trusted = self.learner_surely_better(
                        data.observations,
                        data.supervisor_actions,  # type: ignore[union-attr]
                        learner_actions.detach(),
                    )
                    release = (~trusted).float()
                # L = -Q_1(s, k μ_s(s) + (1 - k) μ_a(s)) / c + λ · ½ w(s) ||μ_a(s) - μ_s(s)||²  (c: normalize_q; w: release)
                actor_loss, imitation = supervised_actor_loss(
                    self.critic.q1_forward,
                    data.observations,
                    learner_actions,
                    data.supervisor_actions,  # type: ignore[union-attr]
                    0.0 if chooses else k,  # chosen, the learner's action is all of what it executes
                    imitation_coef,
                    normalize_q=self.normalize_q and k > 0,
                    imitation_weights=release,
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

        self._imitation_after_train(gradient_steps, batch_size)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if len(actor_losses) > 0:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
            self.logger.record("train/imitation_loss", np.mean(imitation_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
