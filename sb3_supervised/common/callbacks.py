"""The supervision schedule as a callback; ``learn()`` adds it by itself.

Per finished episode, per environment of a VecEnv (``docs/design.md``):
1. the episode's ``(s, mu_s(s), mu_c(s))`` go to the pioneer buffer ``R_p`` if its return reaches ``r_p``;
2. the pioneer is refreshed from the learner and fitted on ``R_p`` at the next ``k`` (only after
   the episodes that lower ``k``: any other fit is overwritten by the next refresh before it is used);
3. when the schedule lowers ``k``, the learner (and its target) become the pioneer.
Training failures and the hand-over jump are logged alongside.

The callback keeps no state of its own: the episodes in progress live on the model
(:class:`~sb3_supervised.common.episodes.RunningEpisodes`), so a second ``learn()`` or a reload
continues them. It talks to the model only through :class:`SupervisedModel`.
"""

import math
from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_supervised.common.episodes import RunningEpisodes
from sb3_supervised.common.observations import stack
from sb3_supervised.common.pioneer import PioneerBuffer, PioneerFit
from sb3_supervised.common.safety import AutoFailure, FailureFn, env_id_of, resolve_failure
from sb3_supervised.common.schedule import (
    K_STEP_BACK,
    SupervisionState,
    decay_due,
    next_k,
    record_decay,
    step_back_due,
    stepped_back_k,
)


class SupervisedModel(Protocol):
    """What the schedule reads and calls on a SupervisedDDPG / SupervisedTD3 (all public)."""

    supervision_state: SupervisionState  # k and the counters
    pioneer_buffer: PioneerBuffer  # R_p
    pioneer: Any  # the pioneer actor, or None when use_pioneer=False
    running_episodes: RunningEpisodes | None  # set by learn()
    last_supervision_step: tuple[np.ndarray, ...] | None  # (raw s, mu_s(s), mu_c(s), executed a) of the last step
    failure: Any
    k_decay: float
    k_decay_every: int
    k_target_return: float | None
    k_target_window: int
    k_require_no_worse: bool
    adaptive_trust: bool
    supervisor_checks: int
    learner_alone_every: int
    learning_starts: int
    num_timesteps: int

    def raw_rewards(self, rewards: np.ndarray) -> np.ndarray: ...

    def failures_in_use(self) -> bool: ...

    def learner_value_bound(self, raw_obs: Any) -> float | None: ...

    def executed_value(self, raw_obs: Any, supervisor_action: np.ndarray, supervisor_alone: bool = False) -> float: ...

    @property
    def trust(self) -> float: ...

    def refresh_pioneer(self, k_next: float) -> PioneerFit | None: ...

    def hand_over(self, k_next: float) -> float: ...


class SupervisionCallback(BaseCallback):
    """Runs k-decay, pioneer refresh and hand-over for a Supervised* model; not meant to be added by hand."""

    model: SupervisedModel  # type: ignore[assignment]

    def _init_callback(self) -> None:
        self._failure: FailureFn = resolve_failure(self.model.failure, env_id_of(self.training_env))

    def _on_step(self) -> bool:
        model = self.model
        episodes = model.running_episodes
        assert episodes is not None
        step, raw_obs, supervisor_action = None, None, None
        if model.last_supervision_step is not None:
            raw_obs, supervisor_action, combined, _ = model.last_supervision_step
            if model.pioneer is not None:
                step = (raw_obs, supervisor_action, combined)
        infos = self.locals["infos"]
        episodes.add_step(model.raw_rewards(self.locals["rewards"]), infos, step, raw_obs, supervisor_action)
        for i in np.flatnonzero(self.locals["dones"]):
            self._end_episode(int(i), infos[i])
        return True

    def _gate_failure_rate(self) -> float | None:
        """The rate the no-worse gate tests against: the supervisor's alone (``supervisor_checks``), its record's, or none."""
        model, record = self.model, self.model.supervision_state.record
        if model.supervisor_checks:
            return record.alone_failure_rate
        return record.gate_failure_rate if model.adaptive_trust else None

    def _step_back(self) -> bool:
        """
        Under ``supervisor_checks``, raise ``k`` ``K_STEP_BACK`` of the way back to 1 where the window fails significantly
        more than the supervisor's episodes alone; the window starts afresh, so the next step back needs new failures.
        """
        model, state = self.model, self.model.supervision_state
        if not (model.supervisor_checks and model.k_require_no_worse):
            return False
        if not step_back_due(state, model.k_decay_every, model.k_target_window):
            return False
        state.k, state.episodes_since_decay = stepped_back_k(state.k, K_STEP_BACK), 0
        state.recent_failures.clear()
        state.step_backs += 1
        return True

    def _learner_alone_due(self) -> bool:
        """Whether the next episode is the learner's alone (``learner_alone_every``): every n-th, once it trains, at k > 0."""
        model = self.model
        every, state = model.learner_alone_every, model.supervision_state
        return bool(every) and state.k > 0 and model.num_timesteps >= model.learning_starts and state.episodes % every == 0

    def _forced(self, env_idx: int) -> tuple[bool, bool]:
        """
        Whether the episode just ended was a check (the supervisor alone: its own record, not the blend's) or the learner's
        alone (training data only, no evidence for either record); both end with it.
        """
        state = self.model.supervision_state
        check, learner_alone = env_idx in state.checking, env_idx in state.learner_alone
        if check:
            state.checking.remove(env_idx)
        if learner_alone:
            state.learner_alone.remove(env_idx)
        return check, learner_alone

    def _end_episode(self, env_idx: int, info: dict) -> None:
        model, state = self.model, self.model.supervision_state
        assert model.running_episodes is not None
        episode = model.running_episodes.pop(env_idx)
        episode_return, episode_cost, steps = episode.ret, episode.cost, episode.steps
        if episode_cost is not None:
            info = {**info, "episode_cost": episode_cost}
        terminated = not info.get("TimeLimit.truncated", False)
        if isinstance(self._failure, AutoFailure):
            self._failure.in_use = model.failures_in_use()
        failed = self._failure(episode_return, terminated, info)
        check, learner_alone = self._forced(env_idx)
        forced = check or learner_alone  # not the blend's episode: no evidence for the schedule's window
        state.record_episode(episode_return, failed, model.k_target_window, forced)
        means = state.close_steps(env_idx)  # this episode's supervisor_share, override_rate, takeback_rate, disagreement
        if not learner_alone and not math.isnan(state.last_supervisor_share):  # steps were recorded since the last end
            value, executed = None, None
            if episode.start is not None:
                value = model.learner_value_bound(episode.start)
                if value is not None and episode.start_supervisor_action is not None:
                    executed = model.executed_value(episode.start, episode.start_supervisor_action, check)
            share = 1.0 if check else means["supervisor_share"]  # a check is the supervisor's alone
            state.record.record_episode(share, failed, episode.discounted, value, executed)
            state.learner_record.record_episode(share, episode.discounted)
        rate = self._gate_failure_rate()
        stepped_back = not forced and self._step_back()
        k_next = next_k(state.k, model.k_decay)
        due = (
            not forced
            and not stepped_back
            and decay_due(
                state, model.k_decay_every, model.k_target_return, model.k_target_window, model.k_require_no_worse, rate
            )
            and k_next < state.k
        )  # fmt: skip  (k_decay = 0: k never drops, so no hand-over either)
        if model.pioneer is not None:
            if steps:
                obs, supervisor_action, combined = (stack(list(column)) for column in zip(*steps, strict=True))
                model.pioneer_buffer.add_episode(episode_return, obs, supervisor_action, combined)  # type: ignore[arg-type]
            # The pioneer is refreshed from the learner and fitted only when it is about to replace it:
            # one fitted after an episode without a hand-over would be overwritten by the next refresh
            # before any use, so this is the paper's per-episode refresh without the wasted fits.
            if due:
                fit = model.refresh_pioneer(k_next)  # fitted for k', the k it will act at
                if fit is not None:
                    self.logger.record("supervision/pioneer_loss", fit.mean)
                    self.logger.record("supervision/pioneer_loss_first", fit.first)
                    self.logger.record("supervision/pioneer_loss_last", fit.last)
        if due:
            record_decay(state, model.hand_over(k_next))
            self.logger.record("supervision/handover_jump", state.last_handover_jump)
        if self._learner_alone_due():  # first: every n-th exactly; a check due now waits for a later decay point
            state.learner_alone.append(env_idx)  # this env's next episode: the learner alone
        elif (due or stepped_back) and state.k > 0 and state.record.alone + len(state.checking) < model.supervisor_checks:
            state.checking.append(env_idx)  # this env's next episode: the supervisor alone
        for name, value in means.items():
            self.logger.record(f"supervision/{name}", value)
        self.logger.record("supervision/trust", model.trust)
        self.logger.record("supervision/k", state.k)
        self.logger.record("supervision/r_p", model.pioneer_buffer.threshold)
        self.logger.record("supervision/pioneer_buffer_size", len(model.pioneer_buffer))
        self.logger.record("supervision/handovers", state.handovers)
        self.logger.record("safety/failures", state.failures)
        self.logger.record("safety/episodes", state.episodes)
        self.logger.record("safety/failure_rate", state.failures / state.episodes)
        self.logger.record("supervision/step_backs", state.step_backs)
        trust = model.trust if model.adaptive_trust else None  # SupervisionMonitor's row: this episode's verdict
        state.record_verdict(env_idx, failed, state.last_handover_jump if due else None, trust)
