"""``supervisor_checks``: episodes of the supervisor alone give the no-worse gate its own rate, and the gate steps k back."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.common.callbacks import SupervisionCallback
from sb3_supervised.common.schedule import SupervisionState, fails_more_than_alone, step_back_due, stepped_back_k
from sb3_supervised.common.trust import SupervisorRecord

from .helpers import TINY, FixedLengthEnv, half_supervisor

DEFAULT = {key: value for key, value in TINY.items() if key != "preset"}  # the default users get


class AloneEnv(FixedLengthEnv):
    """Says at the end of each episode how far the executed actions went from the supervisor's (1.0 in env units)."""

    pure_episodes = 0  # episodes of the supervisor's actions only

    def reset(self, *, seed=None, options=None):
        self.departure = 0.0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        self.departure = max(self.departure, float(np.abs(np.asarray(action) - 1.0).max()))
        obs, reward, terminated, truncated, _ = super().step(action)
        self.pure_episodes += int(terminated and self.departure < 1e-4)
        return obs, reward, terminated, truncated, {"departure": self.departure} if terminated else {}


def blended_fails(episode_return, terminated, info):
    """
    A failure where the executed action went 0.3 from the supervisor's: never the supervisor alone, and the blend with a
    young learner (actions near 0) from k of about 0.7 down.
    """
    return info["departure"] > 0.3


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


def test_fishers_test_weighs_the_uncertainty_of_both_rates():
    # P(X >= x) for X hypergeometric, by hand: 4 of the 4 failures in 20 episodes all in the window's 10
    assert fails_more_than_alone(4, 10, 0, 10)  # C(10, 4) / C(20, 4) = 210 / 4845 = 0.043
    assert not fails_more_than_alone(3, 10, 0, 10)  # (C(10,3) C(10,7) ... ) = 0.105
    assert not fails_more_than_alone(5, 10, 1, 10)  # 0.070: one failure in ten alone leaves room for a 30 % supervisor
    assert fails_more_than_alone(6, 10, 1, 10)  # 0.029
    assert fails_more_than_alone(2, 2, 0, 10)  # C(10, 0) / C(12, 2) = 1 / 66
    assert not fails_more_than_alone(0, 10, 0, 10) and not fails_more_than_alone(10, 10, 10, 10)


def test_the_gate_steps_back_at_a_decay_point_where_the_window_fails_more_than_the_episodes_alone():
    record = SupervisorRecord(alone=10, alone_failed=1)
    state = SupervisionState(k=0.5, episodes_since_decay=2, recent_failures=[True] * 6 + [False] * 4, record=record)
    assert step_back_due(state, k_decay_every=2, k_target_window=10)
    assert not step_back_due(state, k_decay_every=3, k_target_window=10)  # no decay point
    state.recent_failures = [True] * 5 + [False] * 5
    assert not step_back_due(state, k_decay_every=2, k_target_window=10)
    few = SupervisionState(k=0.5, episodes_since_decay=2, recent_failures=[True] * 10, record=SupervisorRecord(alone=4))
    assert not step_back_due(few, k_decay_every=2, k_target_window=10)  # fewer than 5 episodes alone
    state.k, state.recent_failures = 1.0, [True] * 10
    assert not step_back_due(state, k_decay_every=2, k_target_window=10)  # nothing above k = 1
    assert stepped_back_k(0.3, 0.5) == pytest.approx(0.65) and stepped_back_k(0.0, 0.5) == 0.5
    assert stepped_back_k(0.3, 1.0) == 1.0 and stepped_back_k(0.3, 0.0) == 0.3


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
    model = model_class("MlpPolicy", env, supervisor=half_supervisor, failure=never, supervisor_checks=6, **DEFAULT, seed=0)
    model.learn(200)  # 40 episodes of 5 steps
    state = model.supervision_state
    assert state.episodes == 40 and env.pure_episodes == 6 and state.record.alone == 6 and not state.checking
    assert state.step_backs == 0 and len(state.recent_failures) == model.k_target_window
    assert state.handovers == 18  # at episodes 2, 5, 8, 11 (checks 3, 6, 9, 12 after them), then 14, 16, ..., 40


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_a_blend_that_fails_more_than_the_supervisor_alone_gets_k_back(model_class):
    """
    The supervisor alone never fails; the learner does not learn (learning rate 0), so the blend fails below k of about
    0.8. With the checks, the gate measures 0 of 10 alone and raises k halfway back to 1 whenever 4 of the window's
    episodes fail: k stays in 0.74-0.89, 22 failures in 60 episodes. Without them, the record counts the blend's failures
    as the supervisor's by its share: the gate holds k at 0.65 a while, then lets it fall, 52 failures.
    """
    runs = {}
    frozen = {**DEFAULT, "learning_rate": 0.0, "supervisor": half_supervisor, "failure": blended_fails, "seed": 0}
    for checks in (0, 10):
        model = model_class("MlpPolicy", AloneEnv(), supervisor_checks=checks, **frozen)
        model.learn(300)  # 60 episodes
        runs[checks] = model.supervision_state
    assert runs[0].step_backs == 0 and runs[0].failures == 52 and runs[0].k < 0.4
    assert runs[10].step_backs == 5 and runs[10].failures == 22 and runs[10].k > 0.7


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


def test_with_checks_the_gate_holds_against_the_rate_alone():
    """The hold (``decay_due``) tests against the episodes alone under the checks, the share-weighted record without."""
    record = SupervisorRecord(alone=10, alone_failed=2, acted=20.0, failed=10.0)  # alone 20 %; share-weighted 50 %
    callback = SupervisionCallback()
    for checks, adaptive, rate in ((10, True, 0.2), (10, False, 0.2), (0, True, 0.5), (0, False, None)):
        callback.model = SimpleNamespace(  # type: ignore[assignment]
            supervisor_checks=checks, adaptive_trust=adaptive, supervision_state=SupervisionState(record=record)
        )
        assert callback._gate_failure_rate() == (None if rate is None else pytest.approx(rate))


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_the_default_checks_the_supervisor_alone_in_10_episodes(model_class):
    """
    What users get with no keyword: 10 episodes of the supervisor alone, the first after the first decay point (the
    first two episodes are at k = 1, blended, not checks); the paper and choice presets have none.
    """
    env = AloneEnv()
    never = lambda episode_return, terminated, info: False  # noqa: E731
    model = model_class("MlpPolicy", env, supervisor=half_supervisor, failure=never, **DEFAULT, seed=0)
    assert model.supervisor_checks == 10
    model.learn(300)  # 60 episodes of 5 steps
    assert env.pure_episodes == 10 and model.supervision_state.record.alone == 10
    for preset in ("paper", "choice"):
        assert model_class("MlpPolicy", AloneEnv(), supervisor=half_supervisor, preset=preset).supervisor_checks == 0
    assert model_class("MlpPolicy", AloneEnv(), supervisor=half_supervisor, supervisor_checks=0).supervisor_checks == 0


def test_a_loaded_model_keeps_the_checks_it_was_trained_with(tmp_path):
    """
    A model saved when the default had no checks (its value in force 0, not given) keeps 0 on load, though the preset
    now gives 10; a new preset given to ``load`` still sets every value the old preset had given.
    """
    model = SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, **DEFAULT, seed=0)
    model.supervisor_checks = 0  # what a model saved before 10 was the default holds
    model.save(tmp_path / "old")
    assert SupervisedTD3.load(tmp_path / "old", env=AloneEnv(), supervisor=half_supervisor).supervisor_checks == 0
    fresh = SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, **DEFAULT, seed=0)
    fresh.save(tmp_path / "new")
    assert SupervisedTD3.load(tmp_path / "new", env=AloneEnv(), supervisor=half_supervisor).supervisor_checks == 10
    paper = SupervisedTD3.load(tmp_path / "new", env=AloneEnv(), supervisor=half_supervisor, preset="paper")
    assert paper.supervisor_checks == 0 and paper.arbitration is False


def never(episode_return, terminated, info):
    """No episode fails: k is never stepped back."""
    return False


def test_a_check_pending_on_an_env_the_loaded_model_lacks_is_dropped(tmp_path):
    """
    Two envs end their first episodes together, env 1's second: the decay point there makes env 1's next episode a check.
    Loaded onto one env, env 1 has no episode: its check is dropped (it was an IndexError in the blend), and the decay
    points schedule checks on env 0 as ever: after every second blended episode, 3 in the next 10 (episodes 3, 6, 9).
    """
    vec_env = DummyVecEnv([AloneEnv, AloneEnv])
    model = SupervisedTD3("MlpPolicy", vec_env, supervisor=half_supervisor, failure=never, supervisor_checks=10, **DEFAULT,
                          seed=0)  # fmt: skip
    model.learn(10)  # 5 steps of both envs: one episode each, at k = 1
    assert model.supervision_state.checking == [1] and model.supervision_state.record.alone == 2
    model.save(tmp_path / "model")
    env = AloneEnv()
    loaded = SupervisedTD3.load(tmp_path / "model", env=env, supervisor=half_supervisor)
    assert loaded.n_envs == 1 and loaded.supervision_state.checking == []
    loaded.learn(50)  # 10 episodes of 5 steps
    assert env.pure_episodes == 3 and loaded.supervision_state.record.alone == 5


def test_a_pending_check_is_dropped_once_supervisor_checks_is_0(tmp_path):
    """``load(path, supervisor_checks=0)`` (or the attribute set to 0 before ``learn``): no episode of the supervisor alone."""
    model = SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, failure=never, supervisor_checks=10, **DEFAULT,
                          seed=0)  # fmt: skip
    model.learn(13)  # 2 episodes and 3 steps: episode 3 is a check (after the decay point of episode 2)
    assert model.supervision_state.checking == [0]
    model.save(tmp_path / "model")
    env = AloneEnv()
    loaded = SupervisedTD3.load(tmp_path / "model", env=env, supervisor=half_supervisor, supervisor_checks=0)
    assert loaded.supervisor_checks == 0 and loaded.supervision_state.checking == []
    loaded.learn(25)  # 5 blended episodes at k < 1
    assert env.pure_episodes == 0 and loaded.supervision_state.record.alone == 2  # the two at k = 1 only
    at_zero = SupervisedTD3.load(tmp_path / "model", env=AloneEnv(), supervisor=half_supervisor, k=0.0)
    assert at_zero.supervisor_checks == 10 and at_zero.supervision_state.checking == []  # k = 0: the hand-over is done
    model.supervisor_checks, other = 0, AloneEnv()
    model.set_env(other)
    model.learn(25)
    assert other.pure_episodes == 0 and model.supervision_state.checking == []


def test_checks_that_nothing_reads_warn(recwarn):
    """Under the paper's preset neither the no-worse gate nor the trust reads the episodes alone: asked for, they warn."""
    with pytest.warns(UserWarning, match=r"supervisor_checks=5 under preset 'paper': nothing reads .*supervisor_checks=0"):
        SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, preset="paper", supervisor_checks=5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor)  # the default's 10: the gate and the trust
        SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, preset="choice", supervisor_checks=5)  # the gate
        SupervisedTD3("MlpPolicy", AloneEnv(), supervisor=half_supervisor, preset="paper")  # no checks
    assert not [w for w in caught if "nothing reads" in str(w.message)]
