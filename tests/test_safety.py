"""What counts as a failure: the named predicates and failure="auto" on envs it knows and does not know."""

import warnings

import pytest

from sb3_supervised import SupervisedDDPG
from sb3_supervised.common.safety import AutoFailure, resolve_failure

from .helpers import TINY, FixedLengthEnv, InfoEnv, half_supervisor


def failures_after(env, episodes: int = 4, **kwargs) -> int:
    model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, k_decay=0.0, seed=0, **{**TINY, **kwargs})
    model.learn(5 * episodes)
    assert model.supervision_state.episodes == episodes
    return model.supervision_state.failures


def test_auto_rules_of_known_envs():
    assert resolve_failure("auto", "LunarLanderContinuous-v3")(-1.0, True, {}) is True
    assert resolve_failure("auto", "LunarLanderContinuous-v3")(10.0, True, {}) is False
    assert resolve_failure("auto", "InvertedPendulum-v5")(1000.0, True, {}) is True
    assert resolve_failure("auto", "InvertedPendulum-v5")(1000.0, False, {}) is False


def test_auto_success_is_not_a_failure():
    assert failures_after(InfoEnv(info={"is_success": True})) == 0
    assert failures_after(InfoEnv(info={"is_success": False})) == 4


def test_auto_counts_cost_over_the_whole_episode():
    """Only step 2 of each 5-step episode carries a cost: the last step's info alone would miss it."""
    assert failures_after(InfoEnv(cost=1.0)) == 4
    assert failures_after(InfoEnv(cost=0.0)) == 0
    assert failures_after(InfoEnv(cost=1.0), failure="terminated") == 4  # every episode terminates
    assert failures_after(InfoEnv(cost=0.0, info={"is_success": True}), failure="cost") == 0


def test_auto_falls_back_to_terminated_with_one_warning():
    auto = resolve_failure("auto", "MyRobot-v0")
    assert isinstance(auto, AutoFailure)
    with pytest.warns(UserWarning, match=r"no rule for MyRobot-v0.*failure='terminated'"):
        assert auto(1.0, True, {}) is True
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert auto(1.0, False, {}) is False  # no second warning
    assert failures_after(FixedLengthEnv(), failure="terminated") == 4


def test_unknown_failure_name():
    with pytest.raises(ValueError, match=r"Unknown failure predicate 'crash'.*cost, not_success"):
        resolve_failure("crash", None)


@pytest.mark.parametrize("settings", [dict(k=0.0), dict(preset="paper")], ids=["k0", "paper"])
def test_auto_is_silent_where_no_gate_reads_failures(settings):
    """SB3's test_warn_buffer expects a silent learn(): at k = 0, or without a failure gate, nothing reads the rule."""
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **{**TINY, **settings})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.learn(30)  # 6 terminated episodes
    assert model.supervision_state.failures == 6  # still counted: every termination, as the warning would say


def test_auto_is_silent_on_episodes_that_only_time_out():
    auto = resolve_failure("auto", "MyRobot-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert auto(1.0, False, {}) is False  # a time-out is never a failure: nothing to warn about yet
    with pytest.warns(UserWarning, match="every termination counts as a failure"):
        auto(1.0, True, {})


def test_auto_warns_where_the_default_gate_reads_failures():
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **{**TINY, "preset": "adaptive"})
    with pytest.warns(UserWarning, match="failure='auto' has no rule"):
        model.learn(30)
