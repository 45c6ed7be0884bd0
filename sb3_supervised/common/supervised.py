"""What SupervisedDDPG and SupervisedTD3 share: the supervised ``train()``, the pioneer, the hand-over,
and the supervision keywords through the constructor, ``save`` and ``load``; who acts is ``common/acting.py``.
Mixed in front of SB3's ``TD3`` so its code is reused (SupervisedDDPG is SupervisedTD3 with DDPG's settings).
"""

import difflib
import inspect
import math
import pathlib
import warnings
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.utils import polyak_update, update_learning_rate
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer
from torch.nn import functional as F

from sb3_supervised.common.acting import ActingMixin, SupervisionStep
from sb3_supervised.common.ensemble import EnsembleCriticPolicy
from sb3_supervised.common.arbitration import target_min
from sb3_supervised.common.blend import blend, imitation_loss, supervised_actor_loss
from sb3_supervised.common.buffers import (
    SupervisedDictReplayBuffer,
    SupervisedHerReplayBuffer,
    SupervisedNStepReplayBuffer,
    SupervisedReplayBuffer,
)
from sb3_supervised.common.demonstrations import episode_columns
from sb3_supervised.common.episodes import RunningEpisodes
from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
from sb3_supervised.common.observations import Observations, batch_size, in_rows, take, to_tensor
from sb3_supervised.common.pioneer import PIONEER_TARGETS, PioneerBuffer, PioneerFit, mean_action, train_pioneer
from sb3_supervised.common.presets import MECHANISMS, resolve_preset
from sb3_supervised.common.schedule import SupervisionState, check_unit_interval
from sb3_supervised.common.supervisor import Supervisor, load_supervisor


def supervisor_spec_of(supervisor: Any) -> str | None:
    """The string to save in place of a supervisor: its spec, or that of the Supervisor built from one."""
    if isinstance(supervisor, str):
        return supervisor
    return supervisor.spec if isinstance(supervisor, Supervisor) else None


class UnsupportedActionSpace(ValueError, AssertionError):
    """A non-Box action space: a ``ValueError`` that names the fix, and the ``AssertionError`` SB3's DDPG/TD3/SAC raise."""


def check_action_space(env: GymEnv | str | None, verbose: int = 0) -> GymEnv | None:
    """The env (made from its id as SB3 would), checked for a Box action space before SB3's own assertion (ours says why)."""
    env = maybe_make_env(env, verbose) if env is not None else None
    action_space = getattr(env, "action_space", None)
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise UnsupportedActionSpace(
            f"Supervised RL blends continuous actions: the action space must be a gymnasium Box, not {action_space}. "
            "Discrete actions cannot be blended; use a continuous version of the env (e.g. LunarLanderContinuous-v3)"
        )
    return env


def constructor_keywords(cls: type) -> set[str]:
    """
    The keywords ``cls(...)`` takes by name: its ``__init__``'s, and, where that ``__init__`` passes
    ``**kwargs`` on (a user's subclass), those of the classes it passes them to, down the MRO.
    """
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in klass.__dict__:
            continue
        parameters = inspect.signature(klass.__dict__["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return names - {"self", "policy", "env", "_init_setup_model"}


# what reads the critic ensemble: a preset's are switched off on a single critic, a user's are refused there
ENSEMBLE_MECHANISMS = ("arbitration", "release_confident", "learner_takes_states", "k_require_learner_ready")


class SupervisedMixin(ActingMixin):
    """
    Turns SB3's TD3 (and DDPG, TD3's special case) into the supervised method of ``docs/design.md``.

    Subclasses call :meth:`_init_supervision` with the supervision keywords between the base
    ``__init__`` (with ``_init_setup_model=False``) and ``_setup_model``.
    """

    supervisor: Supervisor | None
    pioneer: Any
    # the supervision keywords' attributes (set by _configure_supervision from common/keywords.py)
    k_decay: float
    k_decay_every: int
    k_min: float
    k_target_return: float | None
    k_target_window: int
    imitation_coef: float | str
    use_pioneer: bool
    pioneer_gradient_steps: int
    pioneer_batch_size: int
    pioneer_learning_rate: float | None
    pioneer_buffer_size: int
    pioneer_threshold: float | None
    pioneer_target: str
    handover_states: int
    failure: Any
    preset: str
    imitation_floor: float
    imitation_release_k: float
    q_filter: bool
    critic_burn_in: int
    k_require_no_failure: bool
    k_require_no_worse: bool
    k_critic_check: bool
    k_require_learner_ready: bool
    fallback_threshold: float | None
    normalize_q: bool
    arbitration: bool
    arbitration_margin: float
    arbitration_default: str
    release_confident: bool
    release_margin: float | None
    ensemble_size: int | None
    target_subset: int | None
    learner_takes_states: bool
    adaptive_trust: bool

    def _init_supervision(self, **keywords: Any) -> None:
        unknown = set(keywords) - set(SUPERVISION_KEYWORDS)
        assert not unknown, f"not supervision keywords: {sorted(unknown)}"
        self.supervisor = keywords.get("supervisor")
        self.supervisor_spec = supervisor_spec_of(self.supervisor)
        self.supervision_state = SupervisionState(k=check_unit_interval("k", keywords.get("k", 1.0)))
        self.supervision_given: list[str] = []
        self._configure_supervision(keywords)
        if self.k == 0 and "ensemble_size" not in self.supervision_given:  # no hand-over to decide: plain SB3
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
                if self.ensemble_size < 2:  # no ensemble to arbitrate with: one global k, as the safe preset
                    warnings.warn(
                        f"policy_kwargs['n_critics']={n_critics}: preset {self.preset!r} arbitrates per state with an "
                        "ensemble of critics, which needs at least 2; it runs with one global k instead",
                        stacklevel=3,
                    )
                    for name in ENSEMBLE_MECHANISMS:
                        if name not in self.supervision_given:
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

    def _configure_supervision(self, given: dict[str, Any]) -> None:
        """
        Set the attribute of every supervision keyword: from ``given`` (validated), else the value in
        force (after ``load``), else the default. Mechanisms the user never gave follow the preset.
        """
        values = {
            name: given[name] if name in given else getattr(self, name, keyword.default)
            for name, keyword in SUPERVISION_KEYWORDS.items()
            if name not in ("supervisor", "k")
        }
        explicit = set(self.supervision_given) | {name for name in MECHANISMS if given.get(name) is not None}
        explicit -= {name for name in MECHANISMS if name in given and given[name] is None}
        values.update(
            resolve_preset(values["preset"], **{name: values[name] if name in explicit else None for name in MECHANISMS})
        )
        check_unit_interval("k_decay", values["k_decay"])
        check_unit_interval("k_min", values["k_min"])
        for name in ("k_decay_every", "k_target_window", "pioneer_batch_size", "pioneer_buffer_size", "handover_states"):
            if int(values[name]) < 1:
                raise ValueError(f"{name} must be >= 1, got {values[name]}")
        coef = values["imitation_coef"]
        if coef != "k" and not (isinstance(coef, (int, float)) and not isinstance(coef, bool) and coef >= 0):
            raise ValueError(f"imitation_coef must be 'k' or a float >= 0, got {coef!r}")
        check_unit_interval("imitation_release_k", values["imitation_release_k"])
        if values["arbitration_default"] not in ("supervisor", "learner"):
            raise ValueError(f"arbitration_default must be 'supervisor' or 'learner', got {values['arbitration_default']!r}")
        if values["pioneer_target"] not in PIONEER_TARGETS:
            raise ValueError(f"pioneer_target must be one of {PIONEER_TARGETS}, got {values['pioneer_target']!r}")
        if values["fallback_threshold"] is not None and math.isinf(values["fallback_threshold"]):
            values["fallback_threshold"] = None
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
        """lambda of the actor loss at the current k (the table in :mod:`sb3_supervised.common.presets`)."""
        lam = self.k if self.imitation_coef == "k" else float(self.imitation_coef)
        if self.k <= 0:
            return lam
        floor = self.imitation_floor
        if self.k < self.imitation_release_k:
            floor *= self.k / self.imitation_release_k
        return max(lam, floor)

    def failures_in_use(self) -> bool:
        """Whether a gate reads the training failures now (else they are only counted and logged)."""
        return self.k > self.k_min and (self.k_require_no_failure or self.k_require_no_worse)

    def _setup_model(self) -> None:
        overrides = self.__dict__.pop("_supervision_overrides", None)  # the supervision keywords given to load()
        if overrides:
            self._apply_load_overrides(overrides)
        her = self.replay_buffer_class is not None and issubclass(self.replay_buffer_class, HerReplayBuffer)
        own = (None, SupervisedReplayBuffer, SupervisedNStepReplayBuffer, SupervisedDictReplayBuffer)
        if not her and self.replay_buffer_class not in own:
            raise ValueError(
                f"{type(self).__name__} needs its own replay buffer (ReplayBuffer, n-step, Dict or HerReplayBuffer), "
                f"not {self.replay_buffer_class}"
            )
        if her:  # SB3's HER, with the supervisor's action at the relabelled observations
            self.replay_buffer_class = SupervisedHerReplayBuffer
        elif isinstance(self.observation_space, spaces.Dict):
            if self.n_steps > 1:
                raise NotImplementedError("n-step returns are not supported for Dict observation spaces (nor by SB3)")
            self.replay_buffer_class = SupervisedDictReplayBuffer
        elif self.n_steps > 1:  # SB3's n-step returns; the bootstrap blends at the n-th next state
            self.replay_buffer_class = SupervisedNStepReplayBuffer
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_steps": self.n_steps, "gamma": self.gamma}
        else:
            self.replay_buffer_class = SupervisedReplayBuffer
        with warnings.catch_warnings():
            if not her:  # SB3 warns that n_steps is "ignored" with a buffer class given: ours use it. HER's does not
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
        if self.critic.n_critics < 2:
            for name in ENSEMBLE_MECHANISMS:
                if (
                    getattr(self, name)
                    and name in self.supervision_given
                    and name in ("arbitration", "k_require_learner_ready")
                ):
                    raise ValueError(
                        f"{name} needs an ensemble of critics, this model has {self.critic.n_critics}: "
                        "pass ensemble_size >= 2 (or policy_kwargs=dict(n_critics=...))"
                    )
                if name not in self.supervision_given:  # a preset's: one global k
                    setattr(self, name, False)
        self.pioneer = None
        if self.use_pioneer:
            self.pioneer = self.policy.make_actor(features_extractor=None)
            self.pioneer.load_state_dict(self.actor.state_dict())
            self.pioneer.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
                self.pioneer.parameters(), lr=self.pioneer_learning_rate or self.lr_schedule(1), **self.policy.optimizer_kwargs
            )
            self.pioneer.set_training_mode(False)
            if self.shares_features_extractor():  # the critic's too: the pioneer fits its head only (see hand_over)
                self.pioneer.features_extractor.requires_grad_(False)
        spec = self.supervisor if self.supervisor is not None else self.supervisor_spec
        self.supervisor = None if spec is None else load_supervisor(spec, self.observation_space, self.action_space)
        self.supervisor_spec = supervisor_spec_of(spec)
        self._supervisor_cache = None

    def _apply_load_overrides(self, overrides: dict[str, Any]) -> None:
        """``load(path, **kwargs)``: each supervision keyword takes effect as it would in the constructor."""
        if "supervisor" in overrides:
            self.supervisor = overrides["supervisor"]
            self.supervisor_spec = supervisor_spec_of(self.supervisor)
        self._configure_supervision(overrides)
        if "k" in overrides:
            self.k = overrides["k"]
        if "pioneer_buffer_size" in overrides or "pioneer_threshold" in overrides:
            self.pioneer_buffer.reconfigure(self.pioneer_buffer_size, overrides.get("pioneer_threshold"))

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | pathlib.Path,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ):
        """
        SB3's ``load``. A supervision keyword given here takes effect exactly as in the constructor
        (``preset`` re-resolves the mechanisms not given explicitly, ``use_pioneer`` adds or drops the
        pioneer, ``pioneer_buffer_size`` resizes ``R_p``, ``k`` sets k); any other keyword must be a
        constructor keyword, else it is refused (SB3 would set it as an attribute and ignore it).
        """
        known = constructor_keywords(cls)
        unknown = [name for name in kwargs if name not in known]
        if unknown:
            hints = {name: difflib.get_close_matches(name, sorted(known), n=1) for name in unknown}
            details = ", ".join(
                f"{name!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "") for name, hint in hints.items()
            )
            raise TypeError(f"{cls.__name__}.load() got keywords that are not constructor keywords: {details}")
        overrides = {name: kwargs.pop(name) for name in list(kwargs) if name in SUPERVISION_KEYWORDS}
        if kwargs.get("policy_kwargs") is not None:  # SB3 compares them with the saved ones, which hold what we added
            saved = (load_from_zip_file(path, device="cpu", load_data=True)[0] or {}).get("policy_kwargs") or {}
            added = {name: saved[name] for name in ("n_critics", "ensemble_critic") if name in saved}
            kwargs["policy_kwargs"] = {**added, **kwargs["policy_kwargs"]}
        return super().load(  # type: ignore[misc]
            path, env, device, custom_objects, print_system_info, force_reset, _supervision_overrides=overrides, **kwargs
        )

    def set_parameters(self, load_path_or_dict: Any, exact_match: bool = True, device: th.device | str = "auto") -> None:
        """
        SB3's (a zip or a dict of state dicts), with the pioneer matched to this model: dropped when it has none,
        and started as the loaded actor when the source has none (a plain SB3 zip, or a model without a pioneer).
        """
        if isinstance(load_path_or_dict, dict):
            params = dict(load_path_or_dict)
        else:
            _, params, _ = load_from_zip_file(load_path_or_dict, device=device, load_data=False)
        if self.pioneer is None:
            params = {name: value for name, value in params.items() if not name.startswith("pioneer")}
        elif "pioneer" not in params and "policy" in params:
            params["pioneer"] = {name[6:]: value for name, value in params["policy"].items() if name.startswith("actor.")}
            params["pioneer.optimizer"] = self.pioneer.optimizer.state_dict()  # a fresh one
        super().set_parameters(params, exact_match=exact_match, device=device)  # type: ignore[misc]

    def load_replay_buffer(self, path: Any, truncate_last_traj: bool = True) -> None:
        """SB3's, with the model's supervisor attached again to the loaded buffer."""
        super().load_replay_buffer(path, truncate_last_traj)  # type: ignore[misc]
        self.replay_buffer.supervise = self.supervise  # type: ignore[union-attr]

    # -- demonstrations ---------------------------------------------------------------------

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
        loss = th.zeros(())
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size or self.batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            loss = imitation_loss(mean_action(self.actor, data.observations), data.supervisor_actions)  # type: ignore[union-attr]
            self.actor.optimizer.zero_grad()
            loss.backward()
            self.actor.optimizer.step()
        self.policy.set_training_mode(False)
        for target in self._actor_targets():
            target.load_state_dict(self.actor.state_dict())
        return float(loss.item())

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
        return result

    def _pioneer_optimizers(self) -> list[th.optim.Optimizer]:
        """The pioneer's optimizer where it follows the actor's learning rate; with its own it is set here instead."""
        if self.pioneer is None:
            return []
        if self.pioneer_learning_rate is None:
            return [self.pioneer.optimizer]
        update_learning_rate(self.pioneer.optimizer, self.pioneer_learning_rate)
        return []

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
                next_weight: float | th.Tensor = k
                if self.arbitration and 0 < k < 1:  # the target follows what acts: the per-state blend at s'
                    next_supervisor = data.next_supervisor_actions  # type: ignore[union-attr]
                    next_weight = self.state_weight(data.next_observations, next_supervisor, next_learner)[0][:, None]
                next_combined = blend(next_weight, data.next_supervisor_actions, next_learner)  # type: ignore[union-attr]
                next_actions = (next_combined + noise).clamp(-1, 1)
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
                if self.release_confident and 0 < k < 1:  # imitation kept where the ensemble is unsure
                    trusted = self.learner_surely_better(
                        data.observations,
                        data.supervisor_actions,  # type: ignore[union-attr]
                        learner_actions.detach(),
                    )
                    release = (~trusted).float()
                # L = -Q_1(s, k μ_s(s) + (1 - k) μ_a(s)) / c + λ · ½ w(s) ||μ_a(s) - μ_s(s)||²  (c, w: normalize_q, q_filter)
                actor_loss, imitation = supervised_actor_loss(
                    self.critic.q1_forward,
                    data.observations,
                    learner_actions,
                    data.supervisor_actions,  # type: ignore[union-attr]
                    k,
                    imitation_coef,
                    policy_gradient=not (k > 0 and self._n_updates <= self.critic_burn_in),
                    normalize_q=self.normalize_q and k > 0,
                    q_filter=self.q_filter and k > 0,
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

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if len(actor_losses) > 0:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
            self.logger.record("train/imitation_loss", np.mean(imitation_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))

    # -- pioneer and hand-over --------------------------------------------------------------

    def refresh_pioneer(self, k_next: float) -> PioneerFit | None:
        """
        ``theta_p <- theta``, then fit the pioneer at ``k_next`` so that the next blend reproduces
        ``pioneer_target``: ``R_p``'s noise-free blend (``"buffer"``, docs/design.md), ``R_p``'s executed
        actions, noise included (``"executed"``, the paper's wording), or the current blend on the last
        ``pioneer_buffer_size`` replay states (``"current_blend"``: distillation of what acts now).
        """
        assert self.pioneer is not None
        buffer = self.pioneer_buffer
        if self.pioneer_target == "current_blend":
            raw_obs, supervisor_action = self.replay_buffer.recent(self.pioneer_buffer_size)  # type: ignore[union-attr]
            obs = to_tensor(self._normalize_obs(raw_obs), self.device)
            with th.no_grad():  # the target: k mu_s + (1 - k) mu_a at the current k, before the refresh
                sup = th.as_tensor(supervisor_action, device=self.device)
                current = blend(self.k, sup, mean_action(self.actor, obs)).cpu().numpy()
            buffer = PioneerBuffer(max(batch_size(raw_obs), 1))
            buffer.add_episode(0.0, raw_obs, supervisor_action, current)
        self.pioneer.load_state_dict(self.actor.state_dict())
        return train_pioneer(
            self.pioneer,
            buffer,
            k_next,
            self.pioneer_gradient_steps,
            self.pioneer_batch_size,
            lambda array: to_tensor(array, self.device),  # type: ignore[arg-type, return-value]
            self._normalize_obs,
        )

    def _actor_targets(self) -> list[th.nn.Module]:
        """The actor's target network(s): TD3's one; SAC has none."""
        return [self.actor_target] if hasattr(self, "actor_target") else []

    def _recent_states(self) -> tuple[th.Tensor, th.Tensor] | None:
        """The last ``handover_states`` states (normalised) and their scaled supervisor actions, as tensors."""
        raw_obs, supervisor_action = self.replay_buffer.recent(self.handover_states)  # type: ignore[attr-defined, union-attr]
        if batch_size(raw_obs) == 0:
            return None
        obs = to_tensor(self._normalize_obs(raw_obs), self.device)
        return obs, th.as_tensor(supervisor_action, device=self.device)  # type: ignore[return-value]

    def handover_jump(self, k_next: float) -> float:
        """Mean ``||mu_c,before(s) - mu_c,after(s)||`` over the last ``handover_states`` states."""
        recent = self._recent_states()
        if recent is None:
            return 0.0
        obs, supervisor_action = recent
        successor = self.pioneer if self.pioneer is not None else self.actor
        with th.no_grad():
            before = blend(self.k, supervisor_action, mean_action(self.actor, obs))
            after = blend(k_next, supervisor_action, mean_action(successor, obs))
        return float(th.linalg.vector_norm(before - after, dim=1).mean())

    def handover_predicted_worse(self, k_next: float, tolerance: float = 0.01) -> bool:
        """The critic's forecast: would the next blend (``k_next``, with the pioneer) score lower on recent states?"""
        recent = self._recent_states()
        if recent is None:
            return False
        obs, supervisor_action = recent
        successor = self.pioneer if self.pioneer is not None else self.actor
        with th.no_grad():
            q_now = self.critic.q1_forward(obs, blend(self.k, supervisor_action, mean_action(self.actor, obs))).mean().item()
            q_next = self.critic.q1_forward(obs, blend(k_next, supervisor_action, mean_action(successor, obs))).mean().item()
        return q_next < q_now - tolerance * abs(q_now)

    def shares_features_extractor(self) -> bool:
        """Whether the actor's features extractor has weights and is the critic's too (``share_features_extractor``)."""
        shared = bool(getattr(self.policy, "share_features_extractor", False))
        return shared and any(True for _ in self.actor.features_extractor.parameters())

    def hand_over(self, k_next: float) -> float:
        """Lower ``k`` to ``k_next``; the learner and its target become the pioneer. Returns the jump."""
        jump = self.handover_jump(k_next)
        if self.pioneer is not None:
            state, shared = self.pioneer.state_dict(), self.shares_features_extractor()
            if shared:  # the actor's extractor is the critic's: a hand-over must not move Q (the pioneer's is a copy)
                state = {name: value for name, value in state.items() if not name.startswith("features_extractor.")}
            self.actor.load_state_dict(state, strict=not shared)
            for target in self._actor_targets():
                target.load_state_dict(self.pioneer.state_dict())
        self.k = k_next
        return jump

    # -- saving -----------------------------------------------------------------------------

    def _excluded_save_params(self) -> list[str]:
        live = ["supervisor", "pioneer", "_supervisor_cache", "last_supervision_step"]  # objects, or saved as torch state
        return [*super()._excluded_save_params(), *live]  # type: ignore[misc]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, torch_variables = super()._get_torch_save_params()  # type: ignore[misc]
        if self.pioneer is not None:
            state_dicts = [*state_dicts, "pioneer", "pioneer.optimizer"]
        return state_dicts, torch_variables
