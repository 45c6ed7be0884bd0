"""``supervisor_checks``: episodes of the supervisor alone give the no-worse gate its own rate, and the gate steps k back."""

import numpy as np
import pytest

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.common.schedule import SupervisionState, previous_k, step_back_due
from sb3_supervised.common.trust import SupervisorRecord

from .helpers import TINY, FixedLengthEnv, half_supervisor

DEFAULT = {key: value for key, value in TINY.items() if key != "preset"}  # the default users get


class AloneEnv(FixedLengthEnv):
    """Says at the end of each episode whether every executed action was the supervisor's (1.0 in env units)."""

    pure_episodes = 0

    def reset(self, *, seed=None, options=None):
        self.alone = True
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.alone &= bool(np.abs(np.asarray(action) - 1.0).max() < 1e-4)
        obs, reward, terminated, truncated, _ = super().step(action)
        self.pure_episodes += int(terminated and self.alone)
        return obs, reward, terminated, truncated, {"alone": self.alone} if terminated else {}


def blended_fails(episode_return, terminated, info):
    """A failure wherever anything but the supervisor acted: the supervisor alone never fails, the blend always."""
    return not info["alone"]


def test_the_rate_of_the_episodes_alone_is_not_the_blends():
    record = SupervisorRecord()
    for episode in range(6):  # alone (share 1): one of six fails
        record.record_episode(share=1.0, failed=episode == 0, discounted_return=0.0, learner_value=None)
    for _ in range(10):  # blended at share 0.5, every one failing
        record.record_episode(share=0.5, failed=True, discounted_return=0.0, learner_value=None)
    assert (record.alone, record.alone_failed) == (6, 1)
    # observed 1 / 6 above the posterior (1 + 0.5) / (6 + 10); the share-weighted rate counts the blend's: 6 / 11
    assert record.alone_failure_rate == pytest.approx(1 / 6)
    assert record.gate_failure_rate == pytest.approx(6 / 11)
    few = SupervisorRecord()
    for _ in range(4):  # fewer than MIN_ACTED episodes alone: the record's rate
        few.record_episode(share=1.0, failed=False, discounted_return=0.0, learner_value=None)
    few.record_episode(share=0.5, failed=True, discounted_return=0.0, learner_value=None)
    assert few.alone == 4 and few.alone_failure_rate == few.gate_failure_rate == pytest.approx(1.0 / 14.5)


def test_the_gate_steps_back_at_a_decay_point_where_the_window_fails_significantly_more():
    state = SupervisionState(k=0.5, episodes_since_decay=2, recent_failures=[True] * 4 + [False] * 6)
    assert step_back_due(state, k_decay_every=2, k_target_window=10, supervisor_failure_rate=0.05)  # tail 0.001
    assert not step_back_due(state, k_decay_every=2, k_target_window=10, supervisor_failure_rate=0.3)  # tail 0.35
    assert not step_back_due(state, k_decay_every=3, k_target_window=10, supervisor_failure_rate=0.05)  # no decay point
    state.k = 1.0
    assert not step_back_due(state, k_decay_every=2, k_target_window=10, supervisor_failure_rate=0.05)  # nothing above
    assert previous_k(0.47, 0.06) == pytest.approx(0.5) and previous_k(0.97, 0.06) == 1.0


def test_a_check_episode_counts_but_is_not_in_the_gates_window():
    state = SupervisionState(k=0.5)
    state.record_episode(-1.0, failed=True, window=10, check=True)
    assert (state.episodes, state.failures) == (1, 1)
    assert state.recent_failures == [] and state.recent_returns == [] and state.episodes_since_decay == 0
    state.record_episode(2.0, failed=False, window=10)
    assert state.recent_failures == [False] and state.recent_returns == [2.0] and state.episodes_since_decay == 1


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_check_episodes_are_the_supervisor_alone_and_stop_at_the_number_asked(model_class):
    """
    Episodes 1-2 are at k = 1; after each decay point (every 2 blended episodes) the next episode is a check, until 6
    episodes alone: the env sees exactly 6 episodes of the supervisor's actions only, and none is in the gate's window.
    """
    env = AloneEnv()
    never = lambda episode_return, terminated, info: False  # noqa: E731  (no failure: k is never stepped back)
    model = model_class("MlpPolicy", env, supervisor=half_supervisor, failure=never, supervisor_checks=6, **DEFAULT)
    model.learn(200)  # 40 episodes of 5 steps
    state = model.supervision_state
    assert state.episodes == 40 and env.pure_episodes == 6 and state.record.alone == 6 and not state.checking
    assert state.step_backs == 0 and len(state.recent_failures) == model.k_target_window
    assert state.handovers == 18  # at episodes 2, 5, 8, 11 (checks 3, 6, 9, 12 after them), then 14, 16, ..., 40


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_a_blend_that_fails_more_than_the_supervisor_alone_gets_k_back(model_class):
    """
    The supervisor alone never fails, the blend always. With the checks, the gate measures 0 of 10 alone and raises k
    back to 1 whenever the window fails: training fails in a minority of its 60 episodes. Without them, the record counts
    the blend's failures as the supervisor's by its share, and k falls away.
    """
    runs = {}
    for checks in (0, 10):
        model = model_class(
            "MlpPolicy", AloneEnv(), supervisor=half_supervisor, failure=blended_fails, supervisor_checks=checks, **DEFAULT
        )
        model.set_random_seed(0)
        model.learn(300)  # 60 episodes
        runs[checks] = model.supervision_state
    assert runs[0].step_backs == 0 and runs[0].failures > 35 and runs[0].k < 0.3
    assert runs[10].step_backs > 0 and runs[10].failures < 30 and runs[10].k > 0.85


def test_the_checks_are_saved_with_the_model(tmp_path):
    model = SupervisedTD3(
        "MlpPolicy", AloneEnv(), supervisor=half_supervisor, failure=blended_fails, supervisor_checks=10, **DEFAULT, seed=0
    )
    model.learn(13)  # 2 episodes and 3 steps: episode 3 is a check (after the decay point of episode 2)
    assert model.supervision_state.checking == [0]
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model", env=AloneEnv(), supervisor=half_supervisor, failure=blended_fails)
    assert loaded.supervisor_checks == 10 and loaded.supervision_state.checking == [0]
    assert loaded.supervision_state.record.alone == model.supervision_state.record.alone


def test_supervisor_checks_must_be_a_count():
    with pytest.raises(ValueError, match="supervisor_checks must be an int >= 0"):
        SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, supervisor_checks=-1, **DEFAULT)
