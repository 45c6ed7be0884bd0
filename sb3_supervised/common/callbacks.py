"""The supervision schedule as a callback; ``learn()`` adds it by itself.

Per finished episode, per environment of a VecEnv (DESIGN.md):
1. the episode's ``(s, mu_s(s), mu_c(s))`` go to the pioneer buffer ``R_p`` if its return reaches ``r_p``;
2. the pioneer is refreshed from the learner and fitted on ``R_p`` at the next ``k`` (only after
   the episodes that lower ``k``: any other fit is overwritten by the next refresh before it is used);
3. when the schedule lowers ``k``, the learner (and its target) become the pioneer.
Training failures and the hand-over jump are logged alongside.
"""

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_supervised.common.safety import FailureFn, resolve_failure
from sb3_supervised.common.schedule import decay_due, next_k, record_decay


class SupervisionCallback(BaseCallback):
    """Runs k-decay, pioneer refresh and hand-over for a Supervised* model; not meant to be added by hand."""

    def _init_callback(self) -> None:
        n_envs = self.training_env.num_envs
        self._episodes: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in range(n_envs)]
        self._returns = np.zeros(n_envs)
        try:
            env_id = self.training_env.get_attr("spec", [0])[0].id
        except (AttributeError, IndexError):
            env_id = None
        self._failure: FailureFn = resolve_failure(self.model.failure, env_id)

    def _on_step(self) -> bool:
        model = self.model
        raw_obs, supervisor_action, combined = model._supervision_step
        vec_normalize = model._vec_normalize_env
        rewards = vec_normalize.get_original_reward() if vec_normalize is not None else self.locals["rewards"]
        self._returns += rewards
        keep = model.pioneer is not None
        for i, episode in enumerate(self._episodes):
            if keep:
                episode.append((raw_obs[i], supervisor_action[i], combined[i]))
        for i in np.flatnonzero(self.locals["dones"]):
            self._end_episode(int(i), self.locals["infos"][i])
        return True

    def _end_episode(self, env_idx: int, info: dict) -> None:
        model, state = self.model, self.model.supervision_state
        episode_return = float(self._returns[env_idx])
        terminated = not info.get("TimeLimit.truncated", False)
        state.record_episode(episode_return, self._failure(episode_return, terminated, info), model.k_target_window)
        k_next = next_k(state.k, model.k_decay, model.k_min)
        due = decay_due(
            state, model.k_decay_every, model.k_min, model.k_target_return, model.k_target_window,
            model.k_require_no_failure, model.k_require_no_worse,
        )
        if model.pioneer is not None:
            steps = self._episodes[env_idx]
            if steps:
                obs, supervisor_action, combined = (np.stack(column) for column in zip(*steps))
                model.pioneer_buffer.add_episode(episode_return, obs, supervisor_action, combined)
            # The pioneer is refreshed from the learner and fitted only when it is about to replace it:
            # one fitted after an episode without a hand-over would be overwritten by the next refresh
            # before any use, so this is the paper's per-episode refresh without the wasted fits.
            if due:
                pioneer_loss = model.refresh_pioneer(k_next)
                if pioneer_loss is not None:
                    self.logger.record("supervision/pioneer_loss", pioneer_loss)
        if due and model.k_critic_check and model.handover_predicted_worse(k_next):
            state.holds += 1  # checked again after the next episode
            due = False
        if due:
            record_decay(state, model.hand_over(k_next))
            self.logger.record("supervision/handover_jump", state.last_handover_jump)
        self._episodes[env_idx] = []
        self._returns[env_idx] = 0.0
        self.logger.record("supervision/k", state.k)
        self.logger.record("supervision/r_p", model.pioneer_buffer.threshold)
        self.logger.record("supervision/pioneer_buffer_size", len(model.pioneer_buffer))
        self.logger.record("supervision/handovers", state.handovers)
        self.logger.record("safety/failures", state.failures)
        self.logger.record("safety/episodes", state.episodes)
        self.logger.record("safety/failure_rate", state.failures / state.episodes)
        self.logger.record("safety/fallbacks", state.fallbacks)
        self.logger.record("supervision/holds", state.holds)
