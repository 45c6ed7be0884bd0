"""Who acts: the executed action of the supervised algorithms, per state.

``mu_c(s) = w(s) mu_s(s) + (1 - w(s)) mu_a(s)``, with ``w = k`` (the paper), or per state where an
ensemble of critics arbitrates (``common/arbitration.py`` holds the rule, ``common/trust.py`` the
supervisor's record it reads). Mixed into :class:`~sb3_supervised.common.supervised.SupervisedMixin`:
everything that decides or computes what is executed lives here, the training update does not.
"""

from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from stable_baselines3.common.noise import ActionNoise

from sb3_supervised.common.arbitration import (
    ARBITRATION_MARGIN,
    Verdict,
    advantage_lower_bound,
    ensemble_q,
    state_weight,
    verdict,
)
from sb3_supervised.common.blend import blend
from sb3_supervised.common.buffers import SupervisedReplayBuffer
from sb3_supervised.common.observations import Observations, batch_size, first_nonfinite, stack, to_tensor
from sb3_supervised.common.pioneer import mean_action
from sb3_supervised.common.readiness import MARGIN_RAISE
from sb3_supervised.common.schedule import SupervisionState
from sb3_supervised.common.supervisor import Supervisor, check_actions

SupervisionStep = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # raw s, mu_s(s), mu_c(s), executed a

if TYPE_CHECKING:  # what the mixin is mixed into, for the type checker
    from stable_baselines3 import TD3 as _MixedInto
else:
    _MixedInto = object


class ActingMixin(_MixedInto):
    """The supervisor's call, the per-state weight ``w(s)`` and the blend: what acts in training."""

    supervisor: Supervisor | None
    supervision_state: SupervisionState
    arbitration: bool
    learner_takes_states: bool
    adaptive_trust: bool
    choose_action: bool
    pace_choice: bool | str
    check_learner: bool | float
    _supervisor_cache: tuple[Any, np.ndarray] | None
    last_supervision_step: SupervisionStep | None
    release_margin: float | None
    release_confident: bool
    k: float  # SupervisedMixin's property: the combination factor

    @property
    def trust(self) -> float:
        """How far the supervisor's record says to trust it, in [0, 1] (:mod:`sb3_supervised.common.trust`)."""
        return self.supervision_state.record.trust

    @property
    def release_threshold(self) -> float:
        """The release's margin: ``release_margin``, else ``2 trust - 1`` (``adaptive_trust``), else ``ARBITRATION_MARGIN``."""
        if self.release_margin is not None:
            return self.release_margin
        return 2.0 * self.trust - 1.0 if self.adaptive_trust else ARBITRATION_MARGIN

    def chooses(self, k: float) -> bool:
        """Whether one of the two actions acts per state at this ``k`` (``choose_action``; at k = 0 or 1 one acts anyway)."""
        return self.arbitration and self.choose_action and 0 < k < 1

    def releases(self, k: float) -> bool:
        """Whether the actor loss drops the imitation where the learner is surely better at ``k`` (``release_confident``)."""
        return self.release_confident and 0 < k < 1

    @property
    def choice_margin(self) -> float:
        """
        The margin of ``choose_action``: the release's, raised by ``check_learner`` standard deviations (True:
        ``MARGIN_RAISE``; ``inf``: no state for the learner) while the episodes the learner led more of returned
        significantly less (:mod:`sb3_supervised.common.readiness`).
        """
        return self.release_threshold + (self._margin_raise if self.learner_held else 0.0)

    @property
    def _margin_raise(self) -> float:
        return MARGIN_RAISE if self.check_learner is True else float(self.check_learner)

    @property
    def learner_held(self) -> bool:
        """Whether ``check_learner`` holds the learner back now: its episodes returned significantly less."""
        return self._margin_raise > 0 and self.supervision_state.learner_record.learner_worse

    def supervise(self, raw_obs: np.ndarray) -> np.ndarray:
        """Scaled, clipped ``mu_s`` on a batch of raw observations; zeros when there is no supervisor (k = 0 only)."""
        n = batch_size(raw_obs)
        if self.supervisor is None:
            return np.zeros((n, *self.action_space.shape), dtype=np.float32)  # type: ignore[misc]
        actions = self.supervisor(raw_obs)
        check_actions(self.supervisor, actions, n, self.action_space, when=f" at step {self.num_timesteps}")  # type: ignore[arg-type]
        return np.clip(self.policy.scale_action(actions), -1.0, 1.0).astype(np.float32)

    def check_finite(self, raw_obs: Observations, what: str = "observation", envs: list[int] | None = None) -> None:
        """
        Refuse an env's observation that holds NaN or inf before the supervisor, the learner or the replay buffer sees
        it: one such observation stored makes every network's parameters NaN (SB3 passes it on unless ``VecCheckNan``
        wraps the env). ``envs``: the env of each row (default: row i is env i).
        """
        found = first_nonfinite(raw_obs)
        if found is None:
            return
        row, key = found
        in_key = "" if key is None else f" (in {key!r})"
        raise ValueError(
            f"the {what} of env {row if envs is None else envs[row]} at step {self.num_timesteps} (num_timesteps) holds "
            f"NaN or inf{in_key}: nothing of this step is learned, the replay buffer and the networks hold none. Fix the "
            "env, or wrap it in stable_baselines3.common.vec_env.VecCheckNan(env, raise_exception=True) to find where it "
            "comes from"
        )

    def _raw_last_obs(self) -> np.ndarray:
        return self._last_original_obs if self._vec_normalize_env is not None else self._last_obs  # type: ignore[return-value]

    def raw_rewards(self, rewards: np.ndarray) -> np.ndarray:
        """The env's own rewards of the last step (unnormalised under ``VecNormalize``)."""
        return self._vec_normalize_env.get_original_reward() if self._vec_normalize_env is not None else rewards

    def _normalize_obs(self, raw_obs: np.ndarray) -> np.ndarray:
        return self._vec_normalize_env.normalize_obs(raw_obs) if self._vec_normalize_env is not None else raw_obs  # type: ignore[return-value]

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Executed action ``clip(w(s) mu_s(s) + (1 - w(s)) mu_a(s) + noise)``, from the very first step.

        SB3's uniform warm-up (or gSDE's, ``use_sde_at_warmup``) is kept only at ``k = 0`` (plain DDPG): random actions are the
        unsafe trials the supervisor is there to prevent. The noise perturbs the whole executed action, as in the paper.
        """
        if self._supervisor_cache is not None and self._supervisor_cache[0] is self._last_obs:
            supervisor_action = self._supervisor_cache[1]
        else:  # the first step after a reset: the env's observation not yet checked (_store_transition checks the others)
            self.check_finite(self._raw_last_obs())
            supervisor_action = self.supervise(self._raw_last_obs())
        if self.k == 0.0 and self.num_timesteps < learning_starts and not (self.use_sde and self.use_sde_at_warmup):
            learner_unscaled = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:
            learner_unscaled, _ = self.predict(self._last_obs, deterministic=False)  # type: ignore[arg-type]
        learner_action = self.policy.scale_action(learner_unscaled)
        combined, weight, found = self.combine(self._last_obs, supervisor_action, learner_action)  # type: ignore[arg-type]
        state = self.supervision_state
        if state.checking or state.learner_alone:  # ``supervisor_checks``: the supervisor alone; ``learner_alone_every``
            combined, weight = combined.copy(), weight.copy()
            combined[state.checking], weight[state.checking] = supervisor_action[state.checking], 1.0
            combined[state.learner_alone], weight[state.learner_alone] = learner_action[state.learner_alone], 0.0
        if found is not None:
            state.record_steps(
                weight.tolist(),
                found.learner_better.tolist(),
                found.disagreement.tolist(),
                found.supervisor_better.tolist(),
            )
        else:
            state.record_steps(weight.tolist())
        scaled_action = combined if action_noise is None else np.clip(combined + action_noise(), -1, 1)
        self.last_supervision_step = (self._raw_last_obs(), supervisor_action, combined, scaled_action)
        return self.policy.unscale_action(scaled_action), scaled_action

    def arbitrates(self, k: float) -> bool:
        """Whether the ensemble sets ``w(s)`` per state at this ``k`` (``arbitration``; at k = 0 or 1 one k blends all)."""
        return self.arbitration and 0 < k < 1

    def executed_weight(
        self,
        obs: Observations | th.Tensor | dict[str, th.Tensor],
        supervisor_action: np.ndarray | th.Tensor,
        learner_action: np.ndarray | th.Tensor,
        k: float,
        deterministic: bool = False,
    ) -> tuple[float | th.Tensor, Verdict | None]:
        """
        The one rule of who acts: the supervisor's weight ``w(s)`` at ``k`` with this learner (normalised observations,
        scaled actions, arrays or tensors). ``k`` itself (a float) where one k blends every state, else ``w(s)`` per
        state, ``(n,)``, with the ensemble's verdict (:meth:`state_weight`).
        """
        if not self.arbitrates(k):
            return k, None

        def tensor(value: Any) -> Any:
            if isinstance(value, dict):
                return {key: tensor(item) for key, item in value.items()}
            return th.as_tensor(value, device=self.device).float()  # float32, from a float64 action space too

        return self.state_weight(tensor(obs), tensor(supervisor_action), tensor(learner_action), k, deterministic)

    def executed_blend(
        self,
        obs: th.Tensor | dict[str, th.Tensor],
        supervisor_action: th.Tensor,
        learner_action: th.Tensor,
        k: float,
    ) -> th.Tensor:
        """
        The noise-free action that acts at ``k`` with this learner (or a pioneer about to be one), as :meth:`combine` gives
        it, in torch and without gradient: what the hand-over's measures compare at ``k`` and ``k'``. Deterministic: under
        ``pace_choice`` no draw (the state goes to the learner where its chance is at least ½, as a deployed policy does),
        so that a measure neither draws from the training's random stream nor differs between two calls.
        """
        with th.no_grad():
            weight, found = self.executed_weight(obs, supervisor_action, learner_action, k, deterministic=True)
            if found is not None:
                assert isinstance(weight, th.Tensor)
                weight = weight.reshape(len(learner_action), *[1] * (learner_action.ndim - 1))
            return blend(weight, supervisor_action, learner_action)

    def combine(
        self,
        obs: Observations,
        supervisor_action: np.ndarray,
        learner_action: np.ndarray,
        k: float | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, Verdict | None]:
        """
        The noise-free combined action ``mu_c(s) = w(s) mu_s(s) + (1 - w(s)) mu_a(s)`` on a batch of (normalised)
        observations, scaled actions: ``w`` from :meth:`executed_weight`. What acts in training and what
        :class:`~sb3_supervised.CombinedPolicy` predicts (``deterministic``: no draw under ``pace_choice``).

        :return: ``(mu_c, w per state (n,), the ensemble's verdict per state, or None without the arbitration)``
        """
        k = self.k if k is None else k
        n = len(learner_action)
        weight, found = self.executed_weight(obs, supervisor_action, learner_action, k, deterministic)
        if found is None:
            return blend(k, supervisor_action, learner_action), np.full(n, k, dtype=np.float32), None
        assert isinstance(weight, th.Tensor)
        weight_np = weight.cpu().numpy()
        combined = blend(weight_np.reshape(n, *[1] * (learner_action.ndim - 1)), supervisor_action, learner_action)
        return combined, weight_np, found

    def advantage_stats(
        self, obs: th.Tensor | dict[str, th.Tensor], supervisor_action: th.Tensor, learner_action: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """``(mean_i D_i, std_i D_i)`` of the learner's advantage over the supervisor, no grad; each rule sets its margin."""
        n = len(learner_action)
        with th.no_grad():  # both actions in one pass of the ensemble: [learner; supervisor], flat as the critic takes them
            both_obs = (
                {key: th.cat([value, value]) for key, value in obs.items()} if isinstance(obs, dict) else th.cat([obs, obs])
            )
            actions = th.cat([learner_action.reshape(n, -1), supervisor_action.reshape(n, -1)]).to(self.device)
            q_values = ensemble_q(self.critic, both_obs, actions)
            return advantage_lower_bound(q_values[:, :n], q_values[:, n:], margin=0.0)  # margin 0: the mean

    def state_weight(
        self,
        obs: th.Tensor | dict[str, th.Tensor],
        supervisor_action: th.Tensor,
        learner_action: th.Tensor,
        k: float | None = None,
        deterministic: bool = False,
    ) -> tuple[th.Tensor, Verdict]:
        """``w(s)`` per state (:func:`~sb3_supervised.common.arbitration.state_weight`) and the ensemble's verdict."""
        mean, disagreement = self.advantage_stats(obs, supervisor_action, learner_action)
        # the choice hands a state to the learner where its imitation is released: one rule for who acts and who imitates
        found = verdict(mean, disagreement, self.choice_margin if self.choose_action else ARBITRATION_MARGIN)
        trust = self.trust if self.adaptive_trust else 0.0
        weight = state_weight(
            self.k if k is None else k,
            found,
            self.learner_takes_states,
            trust,
            self.choose_action,
            self.pace_choice,
            deterministic,
        )
        return weight, found

    def value_scale(self) -> float:
        """
        What turns the critics' values into the env's own reward units: ``sqrt(var + ε)`` of ``VecNormalize``'s return
        statistics under ``norm_reward`` (the critics learn on rewards divided by it), else 1. The record compares values
        with measured returns, which are the env's own.
        """
        env = self._vec_normalize_env
        if env is None or not env.norm_reward:
            return 1.0
        return float(np.sqrt(env.ret_rms.var + env.epsilon))

    def learner_value_bound(self, raw_obs: Observations) -> float | None:
        """
        The ensemble's lower bound on the learner's value at one raw observation, ``mean_i Q_i(s, μ_a(s)) - β std_i``
        (β = ``ARBITRATION_MARGIN``), in reward units (:meth:`value_scale`): what the critics expect of it, for the
        supervisor's record. None without an ensemble.
        """
        if self.critic.n_critics < 2:
            return None
        obs = to_tensor(self._normalize_obs(stack([raw_obs])), self.device)  # type: ignore[arg-type]
        with th.no_grad():
            q_values = ensemble_q(self.critic, obs, mean_action(self.actor, obs))[:, 0]
        return self.value_scale() * float(q_values.mean() - ARBITRATION_MARGIN * q_values.std(unbiased=False))

    def executed_value(self, raw_obs: Observations, supervisor_action: np.ndarray, supervisor_alone: bool = False) -> float:
        """
        The ensemble's mean value of what acted at one raw observation, in reward units (:meth:`value_scale`): the
        noise-free combined action ``mean_i Q_i(s, μ_c(s))``, or ``mean_i Q_i(s, μ_s(s))`` where the supervisor acted alone
        (a check); ``supervisor_action`` is its ``μ_s(s)`` (scaled). What the critics expect, to calibrate against the return.
        """
        obs_np = self._normalize_obs(stack([raw_obs]))  # type: ignore[arg-type]
        obs = to_tensor(obs_np, self.device)  # type: ignore[arg-type]
        with th.no_grad():
            if supervisor_alone:
                acted = supervisor_action[None]
            else:
                learner_action = mean_action(self.actor, obs).cpu().numpy()
                acted, _, _ = self.combine(obs_np, supervisor_action[None], learner_action)
            action = th.as_tensor(acted, dtype=th.float32, device=self.device)
            return self.value_scale() * float(ensemble_q(self.critic, obs, action).mean())

    def learner_surely_better(
        self, obs: th.Tensor | dict[str, th.Tensor], supervisor_action: th.Tensor, learner_action: th.Tensor
    ) -> th.Tensor:
        """
        Where imitation is released (``release_confident``): ``mean_i D_i - m * std_i D_i > 0`` with ``m`` the
        :attr:`release_threshold` (under ``choose_action`` the :attr:`choice_margin`: released where it acts).
        """
        mean, disagreement = self.advantage_stats(obs, supervisor_action, learner_action)
        margin = self.choice_margin if self.choose_action else self.release_threshold
        return mean - margin * disagreement > 0

    def _store_transition(
        self,
        replay_buffer: SupervisedReplayBuffer,  # type: ignore[override]
        buffer_action: np.ndarray,
        new_obs: np.ndarray,  # type: ignore[override]
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        Compute ``mu_s(s')`` once (at the terminal observation where an episode ended) and store it. An observation with
        NaN or inf is refused first (:meth:`check_finite`): nothing of the step is stored.
        """
        raw_new_obs = self._vec_normalize_env.get_original_obs() if self._vec_normalize_env is not None else new_obs
        self.check_finite(raw_new_obs)  # type: ignore[arg-type]
        ended = [i for i, done in enumerate(dones) if done and infos[i].get("terminal_observation") is not None]
        terminal = stack([infos[i]["terminal_observation"] for i in ended]) if ended else None
        if terminal is not None:
            if self._vec_normalize_env is not None:  # SB3 hands terminal observations over normalised
                terminal = self._vec_normalize_env.unnormalize_obs(terminal)  # type: ignore[assignment, arg-type]
            self.check_finite(terminal, "terminal observation", ended)  # type: ignore[arg-type]
        new_supervisor_action = self.supervise(raw_new_obs)  # type: ignore[arg-type]
        next_supervisor_action = new_supervisor_action.copy()
        if terminal is not None:
            next_supervisor_action[ended] = self.supervise(terminal)  # type: ignore[arg-type]
        assert self.last_supervision_step is not None
        replay_buffer.set_supervisor_actions(self.last_supervision_step[1], next_supervisor_action)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]
        self._supervisor_cache = (new_obs, new_supervisor_action)
