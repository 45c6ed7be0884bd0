"""The supervisor's record (common/trust.py) by value, and what the adaptive default does with it."""

import pytest

from sb3_supervised import SupervisedDDPG
from sb3_supervised.common.trust import FAILURE_BAD, FAILURE_OK, SupervisorRecord

from .helpers import TINY, FixedLengthEnv, half_supervisor


def test_a_clean_record_keeps_full_trust():
    record = SupervisorRecord()
    for _ in range(50):
        record.record_episode(share=0.8, failed=False, learner_better=0.01, supervisor_better=0.02)
    # p = (0 + 0.5) / (40 + 10) = 1 %: below FAILURE_OK
    assert record.failure_rate == pytest.approx(0.5 / 50) and record.trust_failures == 1.0
    # verdicts: u = 0.02, o = 0.01 (every episode the same, so the average is exact): (0.02 + 0.1) / (0.01 + 0.02 + 0.1)
    assert record.trust_returns == pytest.approx(0.12 / 0.13)
    assert record.trust == pytest.approx(0.12 / 0.13)


def test_failures_while_it_acted_release_it():
    record = SupervisorRecord()
    for episode in range(20):  # one in five fails at share 1: p = (4 + 0.5) / (20 + 10) = 15 %
        record.record_episode(share=1.0, failed=episode % 5 == 0, learner_better=0.0, supervisor_better=0.0)
    assert record.failure_rate == pytest.approx(4.5 / 30)
    assert record.trust_failures == pytest.approx(0.0, abs=1e-9) and record.trust == pytest.approx(0.0, abs=1e-9)
    between = SupervisorRecord(acted=20.0, failed=1.5)  # p = 2 / 30: a third of the way from OK to BAD
    assert between.trust_failures == pytest.approx((FAILURE_BAD - 2 / 30) / (FAILURE_BAD - FAILURE_OK))


def test_failures_count_with_the_supervisors_share():
    """A failure at share 0.1 is mostly the learner's: it costs the supervisor a tenth of one at share 1."""
    learner_led = SupervisorRecord()
    supervisor_led = SupervisorRecord()
    for _ in range(3):
        learner_led.record_episode(share=0.1, failed=True, learner_better=0.0, supervisor_better=0.0)
        supervisor_led.record_episode(share=1.0, failed=True, learner_better=0.0, supervisor_better=0.0)
    assert learner_led.failure_rate == pytest.approx((0.3 + 0.5) / (0.3 + 10))
    assert supervisor_led.failure_rate == pytest.approx((3 + 0.5) / (3 + 10))
    assert learner_led.trust_failures == pytest.approx((FAILURE_BAD - 0.8 / 10.3) / (FAILURE_BAD - FAILURE_OK))
    assert supervisor_led.trust_failures == 0.0


def test_a_supervisor_that_never_fails_loses_trust_when_the_critics_find_the_learner_better():
    """HalfCheetah's weak gait never falls: only its returns, through the critics, can show it is weak."""
    record = SupervisorRecord()
    record.record_episode(share=1.0, failed=False, learner_better=0.0, supervisor_better=0.0)
    assert record.trust == 1.0  # nothing seen either way
    for _ in range(30):
        record.record_episode(share=0.5, failed=False, learner_better=0.6, supervisor_better=0.0)
    # o -> 0.6 exponentially: after 30 episodes o = 0.6 (1 - 0.9^30)
    o = 0.6 * (1 - 0.9**30)
    assert record.learner_better == pytest.approx(o)
    assert record.trust == pytest.approx(0.1 / (o + 0.1)) and record.trust < 0.2


def test_the_adaptive_default_reads_the_record():
    """Release margin 2 trust - 1 and imitation floor 1 x trust; lambda = max(k, floor)."""
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5,
                           **{**TINY, "preset": "adaptive"})  # fmt: skip
    assert (model.adaptive_trust, model.learner_takes_states, model.arbitration, model.k_decay_every) == (True, True, True, 2)
    assert model.critic.n_critics == 5 and model.release_threshold == 1.0 and model.imitation_lambda == 1.0
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=1.5)  # trust_failures = 5/6
    trust = (FAILURE_BAD - 2 / 30) / (FAILURE_BAD - FAILURE_OK)
    assert model.trust == pytest.approx(trust)
    assert model.release_threshold == pytest.approx(2 * trust - 1)
    assert model.imitation_lambda == pytest.approx(max(0.5, trust))
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=10.0)  # no trust: lambda = k, the paper's
    assert model.release_threshold == -1.0 and model.imitation_lambda == 0.5
    model.release_margin = 0.3  # a margin the user gives is used as is
    assert model.release_threshold == 0.3


def test_the_record_is_kept_by_the_schedule_and_saved(tmp_path):
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, failure="terminated", seed=0,
                           **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.learn(30)  # 6 episodes of 5 steps, each a termination: a failure
    record = model.supervision_state.record
    assert record.episodes == 6 and record.failed == record.acted > 0  # every episode failed, at its share
    model.save(tmp_path / "model")
    loaded = SupervisedDDPG.load(tmp_path / "model", supervisor=half_supervisor)
    assert loaded.supervision_state.record == record and loaded.trust == model.trust
