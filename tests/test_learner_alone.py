"""``learner_alone_every``: every n-th episode the learner acts alone, and the imitation term gets the states it reaches."""

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_supervised import SupervisedDDPG, SupervisedTD3

from .helpers import TINY, FixedLengthEnv, half_supervisor

DEFAULT = {key: value for key, value in TINY.items() if key != "preset"}  # the default users get
# a fixed actor and no noise, so that executed actions can be compared with the learner's; no failures
FROZEN = {**DEFAULT, "learning_rate": 0.0, "action_noise": None, "failure": lambda ret, terminated, info: False, "seed": 0}


class DriftEnv(FixedLengthEnv):
    """The observation is the running sum of the actions (from ``offset``): who acts decides the states. Logs each episode."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.episodes: list[list[tuple[np.ndarray, np.ndarray]]] = []

    def reset(self, *, seed=None, options=None):
        self.position = np.full(self.observation_space.shape, self.offset, dtype=np.float32)
        self.episodes.append([])
        return super().reset(seed=seed, options=options)

    def _obs(self) -> np.ndarray:
        return self.position.copy()

    def step(self, action):
        self.episodes[-1].append((self.position.copy(), np.asarray(action, dtype=np.float32).copy()))
        self.position = self.position + float(np.asarray(action).sum())
        self.t += 1
        return self.position.copy(), self.reward, self.t >= self.length, False, {}


def towards_zero(obs: np.ndarray) -> np.ndarray:
    """A supervisor whose action depends on the state (in env units, inside the [-2, 2] box)."""
    return np.clip(-0.5 * obs[:, :2], -2.0, 2.0).astype(np.float32)


def pure_learner_episodes(model, episodes) -> list[int]:
    """The 1-based episodes in which every executed action is the (frozen, noise-free) learner's at that state."""
    pure = []
    for number, steps in enumerate(episodes, start=1):
        obs, actions = np.stack([s for s, _ in steps]), np.stack([a for _, a in steps])
        learner, _ = model.predict(obs, deterministic=True)
        pure += [number] if np.abs(actions - learner).max() < 1e-5 else []
    return pure


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_every_nth_episode_from_learning_starts_is_the_learner_alone(model_class):
    """
    ``learning_starts`` is 20 steps (4 episodes of 5): after episodes 5, 10, ..., 35 the next is the learner's, 7 in 40;
    every other episode is the default's blend at k < 1 (or the supervisor at k = 1), which the learner's action is not.
    """
    env = DriftEnv()
    model = model_class("MlpPolicy", env, supervisor=towards_zero, learner_alone_every=5, **FROZEN)
    model.learn(200)
    state = model.supervision_state
    assert state.episodes == 40 and state.learner_alone == [0]  # episode 41 would be the learner's too
    assert pure_learner_episodes(model, env.episodes[:40]) == [6, 11, 16, 21, 26, 31, 36]
    # no evidence for the schedule or the records: 33 of the 40 episodes are in the supervisor's, none at share 0 in the
    # learner's (its last 20)
    assert state.record.episodes == 33 and min(state.learner_record.shares) > 0.3
    without = model_class("MlpPolicy", DriftEnv(), supervisor=towards_zero, **FROZEN)
    without.learn(200)
    assert without.supervision_state.record.episodes == 40  # the record counts every episode of the default


def test_the_learners_episodes_store_the_supervisors_action_at_the_states_it_reached():
    """What the imitation term reads: ``mu_s(s)`` (scaled) at the learner's own states, which the supervisor never visits."""
    env = DriftEnv()
    model = SupervisedTD3("MlpPolicy", env, supervisor=towards_zero, learner_alone_every=5, **FROZEN)
    model.learn(200)
    buffer, n = model.replay_buffer, model.replay_buffer.size()
    learner_states = {tuple(s) for number in (6, 11, 16) for s, _ in env.episodes[number - 1]}
    stored = [i for i in range(n) if tuple(buffer.observations[i, 0]) in learner_states]
    assert len(stored) >= 15  # the three episodes' 15 states are in the buffer
    labels = model.policy.scale_action(towards_zero(buffer.observations[stored, 0]))
    np.testing.assert_allclose(buffer.supervisor_actions[stored, 0], labels, atol=1e-6)


def test_each_env_of_a_vec_env_gets_its_own_learner_episodes():
    """Two envs: the episode counter is shared, so every 4th ending forces the next episode of the env that ended it."""
    envs = [DriftEnv(), DriftEnv()]
    vec_env = DummyVecEnv([lambda env=env: env for env in envs])
    model = SupervisedTD3("MlpPolicy", vec_env, supervisor=towards_zero, learner_alone_every=4, **FROZEN)
    # 20 episodes per env, ending together, env 0's first: endings 4, 8, 12, ... are env 1's; learning starts at 20 steps
    # of the two envs together, at ending 4 (each env's 2nd episode)
    model.learn(200)
    assert pure_learner_episodes(model, envs[0].episodes[:20]) == []
    assert pure_learner_episodes(model, envs[1].episodes[:20]) == [3, 5, 7, 9, 11, 13, 15, 17, 19]


def test_no_learner_episodes_at_k_0_nor_before_learning_starts():
    env = DriftEnv()
    untrained = {**FROZEN, "learning_starts": 1000}
    model = SupervisedTD3("MlpPolicy", env, supervisor=towards_zero, learner_alone_every=1, **untrained)
    model.learn(100)
    assert pure_learner_episodes(model, env.episodes[:20]) == []  # none trained yet
    late = SupervisedTD3("MlpPolicy", DriftEnv(), supervisor=towards_zero, learner_alone_every=1, **FROZEN)
    late.supervision_state.k = 0.0  # the hand-over is done: the learner acts alone anyway
    late.learn(100)
    assert late.supervision_state.record.episodes == 20 and not late.supervision_state.learner_alone


def test_a_learner_episode_in_progress_is_saved_with_the_model(tmp_path):
    model = SupervisedTD3("MlpPolicy", DriftEnv(), supervisor=half_supervisor, learner_alone_every=5, **FROZEN)
    model.learn(27)  # 5 episodes and 2 steps: episode 6 is the learner's
    assert model.supervision_state.learner_alone == [0]
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model", env=DriftEnv(), supervisor=half_supervisor)
    assert loaded.learner_alone_every == 5 and loaded.supervision_state.learner_alone == [0]


def test_learner_alone_every_must_be_a_count():
    with pytest.raises(ValueError, match="learner_alone_every must be an int >= 0"):
        SupervisedTD3("MlpPolicy", DriftEnv(), supervisor=half_supervisor, learner_alone_every=0.5, **DEFAULT)


def test_a_pending_learner_episode_is_dropped_once_learner_alone_every_is_0(tmp_path):
    """``load(path, learner_alone_every=0)``: the episode that was to be the learner's is the default's blend."""
    model = SupervisedTD3("MlpPolicy", DriftEnv(), supervisor=towards_zero, learner_alone_every=5, **FROZEN)
    model.learn(27)  # 5 episodes and 2 steps: episode 6 is the learner's
    assert model.supervision_state.learner_alone == [0]
    model.save(tmp_path / "model")
    env = DriftEnv()
    loaded = SupervisedTD3.load(tmp_path / "model", env=env, supervisor=towards_zero, learner_alone_every=0)
    assert loaded.learner_alone_every == 0 and loaded.supervision_state.learner_alone == []
    loaded.learn(25)
    assert pure_learner_episodes(loaded, env.episodes[:5]) == []


def test_a_learner_episode_pending_on_an_env_the_loaded_model_lacks_is_dropped(tmp_path):
    """Ending 4 (env 1's 2nd episode, once learning starts) makes env 1's next the learner's; loaded onto one env, dropped."""
    vec_env = DummyVecEnv([DriftEnv, DriftEnv])
    model = SupervisedTD3("MlpPolicy", vec_env, supervisor=towards_zero, learner_alone_every=4, **FROZEN)
    model.learn(20)  # 10 steps of both envs: endings 1-4
    assert model.supervision_state.learner_alone == [1]
    model.save(tmp_path / "model")
    env = DriftEnv()
    loaded = SupervisedTD3.load(tmp_path / "model", env=env, supervisor=towards_zero)
    assert loaded.supervision_state.learner_alone == []
    loaded.learn(50)  # learning starts at 20 steps: endings 8 and 12 make episodes 5 and 9 the learner's
    assert pure_learner_episodes(loaded, env.episodes[:10]) == [5, 9]
