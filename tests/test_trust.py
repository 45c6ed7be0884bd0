"""The supervisor's record (common/trust.py) by value, and what the adaptive default does with it."""

import math

import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.common.trust import FAILURE_BAD, FAILURE_OK, MIN_ACTED, SupervisorRecord

from .helpers import TINY, FixedLengthEnv, half_supervisor


def test_a_clean_record_keeps_full_trust():
    record = SupervisorRecord()
    for episode in range(50):
        record.record_episode(share=0.8, failed=False, discounted_return=10.0 + episode % 2, learner_value=9.0)
    # p = (0 + 0.5) / (40 + 10) = 1 %: below FAILURE_OK; the learner is expected to do worse than G = 10.5
    assert record.failure_rate == pytest.approx(0.5 / 50) and record.trust_failures == 1.0
    assert record.supervisor_return == pytest.approx((10.5, 0.5))
    assert record.trust_returns == 1.0 and record.trust == 1.0


def test_failures_while_it_acted_release_it():
    record = SupervisorRecord()
    for episode in range(20):  # one in five fails at share 1: p = (4 + 0.5) / (20 + 10) = 15 %
        record.record_episode(share=1.0, failed=episode % 5 == 0, discounted_return=0.0, learner_value=None)
    assert record.failure_rate == pytest.approx(4.5 / 30)
    assert record.trust_failures == pytest.approx(0.0, abs=1e-9) and record.trust == pytest.approx(0.0, abs=1e-9)
    between = SupervisorRecord(acted=20.0, failed=1.5)  # p = 2 / 30: a sixth of the way from OK to BAD
    assert between.trust_failures == pytest.approx((FAILURE_BAD - 2 / 30) / (FAILURE_BAD - FAILURE_OK))


def test_failures_count_with_the_supervisors_share():
    """A failure at share 0.1 is mostly the learner's: it costs the supervisor a tenth of one at share 1."""
    learner_led, supervisor_led = SupervisorRecord(), SupervisorRecord()
    for _ in range(3):
        learner_led.record_episode(share=0.1, failed=True, discounted_return=0.0, learner_value=None)
        supervisor_led.record_episode(share=1.0, failed=True, discounted_return=0.0, learner_value=None)
    assert learner_led.failure_rate == pytest.approx((0.3 + 0.5) / (0.3 + 10))
    assert supervisor_led.failure_rate == pytest.approx((3 + 0.5) / (3 + 10))
    assert learner_led.trust_failures == pytest.approx((FAILURE_BAD - 0.8 / 10.3) / (FAILURE_BAD - FAILURE_OK))
    assert supervisor_led.trust_failures == 0.0


def test_a_supervisor_that_never_fails_loses_trust_when_the_critics_expect_the_learner_to_beat_its_returns():
    """HalfCheetah's weak gait never falls: only its returns, against the critics' view of the learner, can show it."""
    record = SupervisorRecord()
    for episode in range(10):  # G: 100 and 104 in turn, share 1: mean 102, spread 2
        record.record_episode(share=1.0, failed=False, discounted_return=100.0 + 4 * (episode % 2), learner_value=90.0)
    assert record.supervisor_return == pytest.approx((102.0, 2.0)) and record.trust == 1.0  # V = 90 <= G
    record.record_episode(share=0.0, failed=False, discounted_return=200.0, learner_value=190.0)  # share 0: G unchanged
    v = 0.9 * 90.0 + 0.1 * 190.0  # 100: the recent average of the critics' lower bound
    assert record.learner_value == pytest.approx(v) and record.trust == 1.0
    for _ in range(5):
        record.record_episode(share=0.0, failed=False, discounted_return=200.0, learner_value=106.0)
    v = 0.9**5 * 100.0 + (1 - 0.9**5) * 106.0  # 102.46
    assert record.learner_value == pytest.approx(v)
    assert record.trust_returns == pytest.approx(1 - (v - 102.0) / 2.0)  # V above G by (V - G) / σ_G of a spread
    assert 0.7 < record.trust < 0.8
    for _ in range(30):
        record.record_episode(share=0.0, failed=False, discounted_return=200.0, learner_value=110.0)
    assert record.trust == 0.0  # V - G > 1 spread: no trust left


def test_returns_are_not_compared_before_the_supervisor_has_acted_enough():
    record = SupervisorRecord()
    for _ in range(4):
        record.record_episode(share=1.0, failed=False, discounted_return=1.0, learner_value=1e6)
    assert record.acted < MIN_ACTED and record.trust_returns == 1.0
    record.record_episode(share=1.0, failed=False, discounted_return=1.0, learner_value=1e6)
    assert record.trust_returns == 0.0


def test_the_critics_are_calibrated_against_the_returns_measured():
    """An untrained critic near 0 above returns of -5 must not read as a learner far better than the supervisor."""
    calibrated, uncalibrated = SupervisorRecord(), SupervisorRecord()
    for episode in range(10):  # G: -5 and -4 in turn (mean -4.5, spread 0.5); the critics say 0 of both actions
        ret = -5.0 + episode % 2
        calibrated.record_episode(share=1.0, failed=False, discounted_return=ret, learner_value=0.0, executed_value=0.0)
        uncalibrated.record_episode(share=1.0, failed=False, discounted_return=ret, learner_value=0.0)
    assert uncalibrated.bias is None and uncalibrated.trust == 0.0  # V = 0 is 9 spreads above G
    c = 0.0
    for episode in range(10):
        c = -(-5.0 + episode % 2) if episode == 0 else 0.9 * c + 0.1 * -(-5.0 + episode % 2)
    assert calibrated.bias == pytest.approx(c) and calibrated.calibrated_learner_value == pytest.approx(-c)
    assert calibrated.trust_returns == pytest.approx(min(1.0, 1 - (-c + 4.5) / 0.5))
    assert calibrated.trust == 1.0  # V - C = -4.56 <= G = -4.5 + a ninth of a spread
    # the critics see the learner's action 2 above what acted: V - C = G + 2, four spreads: no trust left
    for episode in range(40):
        calibrated.record_episode(share=1.0, failed=False, discounted_return=-5.0 + episode % 2, learner_value=2.0,
                                  executed_value=0.0)  # fmt: skip
    assert calibrated.calibrated_learner_value == pytest.approx(2.0 - 4.5, abs=0.1) and calibrated.trust == 0.0


def test_the_adaptive_default_reads_the_record():
    """Release margin 2 trust - 1; in the states where the learner is surely better, w = k · max(trust, k)."""
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5,
                           **{**TINY, "preset": "adaptive"})  # fmt: skip
    assert (model.adaptive_trust, model.learner_takes_states, model.arbitration, model.k_decay_every) == (True, True, True, 2)
    assert model.critic.n_critics == 5 and model.release_threshold == 1.0 and model.imitation_lambda == 1.0
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=1.5)
    trust = (FAILURE_BAD - 2 / 30) / (FAILURE_BAD - FAILURE_OK)
    assert model.trust == pytest.approx(trust)
    assert model.release_threshold == pytest.approx(2 * trust - 1)
    assert model.imitation_lambda == 1.0  # the floor does not move: the release decides where it applies
    sure = lambda obs, sup, learner: (th.full((len(sup),), 10.0), th.zeros(len(sup)))  # noqa: E731
    model.advantage_stats = sure  # the ensemble is sure the learner is better everywhere
    weight, _ = model.state_weight(th.zeros(2, 3), th.zeros(2, 2), th.zeros(2, 2))
    np.testing.assert_allclose(weight.numpy(), 0.5 * trust, rtol=1e-6)
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=10.0)  # no trust: w = k², k still the clock
    assert model.release_threshold == -1.0
    assert model.state_weight(th.zeros(2, 3), th.zeros(2, 2), th.zeros(2, 2))[0].tolist() == [0.25, 0.25]
    model.k = 0.1
    np.testing.assert_allclose(model.state_weight(th.zeros(2, 3), th.zeros(2, 2), th.zeros(2, 2))[0].numpy(), 0.01)
    model.release_margin = 0.3  # a margin the user gives is used as is
    assert model.release_threshold == 0.3


def test_the_learner_value_bound_by_hand():
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5, seed=0,
                          **{**TINY, "preset": "adaptive"})  # fmt: skip
    obs = np.array([1.0, 2.0, 3.0], dtype=np.float32)
    with th.no_grad():
        tensor = th.as_tensor(obs[None])
        q = th.cat(model.critic(tensor, model.actor(tensor)), dim=1)[0]
    assert model.learner_value_bound(obs) == pytest.approx((q.mean() - q.std(unbiased=False)).item(), rel=1e-5)
    plain = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **{**TINY, "preset": "paper"})
    assert plain.learner_value_bound(obs) is None  # one critic: no bound


def test_the_executed_value_by_hand():
    """``mean_i Q_i(s, mu_c(s))``: at k = 1 of the supervisor's action, at k = 0 of the learner's, between of the blend."""
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **{**TINY, "preset": "paper"},
                          ensemble_size=3)  # fmt: skip
    obs, supervisor_action = np.array([1.0, 2.0, 3.0], dtype=np.float32), np.array([0.5, -0.25], dtype=np.float32)
    tensor = th.as_tensor(obs[None])
    with th.no_grad():
        learner_action = model.actor(tensor)
        q_of = lambda action: th.cat(model.critic(tensor, action), dim=1).mean().item()  # noqa: E731
        for k, action in [(1.0, th.as_tensor(supervisor_action[None])), (0.0, learner_action),
                          (0.25, 0.25 * th.as_tensor(supervisor_action[None]) + 0.75 * learner_action)]:  # fmt: skip
            model.k = k
            assert model.executed_value(obs, supervisor_action) == pytest.approx(q_of(action), rel=1e-5, abs=1e-6)


def test_the_record_is_kept_by_the_schedule_and_saved(tmp_path):
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, failure="terminated", seed=0,
                           gamma=0.5, **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.learn(30)  # 6 episodes of 5 steps, reward 1 each, each a termination: a failure
    record = model.supervision_state.record
    assert record.episodes == 6 and record.failed == record.acted > 0  # every episode failed, at its share
    assert record.supervisor_return[0] == pytest.approx(1 + 0.5 + 0.25 + 0.125 + 0.0625)  # Σ γ^t r_t from the start
    assert not math.isnan(record.learner_value) and record.bias is not None  # the critics' error, calibrated
    model.save(tmp_path / "model")
    loaded = SupervisedDDPG.load(tmp_path / "model", supervisor=half_supervisor)
    assert loaded.supervision_state.record == record and loaded.trust == model.trust


def test_an_episode_keeps_its_start_and_the_supervisors_action_there():
    """The calibration reads mu_s(s_0) as the supervisor gave it: a stateful controller is not asked again."""
    from sb3_supervised.common.episodes import RunningEpisodes

    episodes = RunningEpisodes(n_envs=2, gamma=0.5)
    for t in range(3):
        obs, actions = np.full((2, 3), float(t)), np.array([[t, -t], [10 + t, -10 - t]], dtype=np.float32)
        episodes.add_step(np.array([1.0, 2.0]), [{}, {}], None, obs, actions)
    first = episodes.pop(1)
    np.testing.assert_array_equal(first.start, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(first.start_supervisor_action, [10.0, -10.0])
    assert first.discounted == pytest.approx(2 * (1 + 0.5 + 0.25)) and first.ret == 6.0
    episodes.add_step(np.array([1.0, 2.0]), [{}, {}], None, np.full((2, 3), 7.0), np.full((2, 2), 7.0, dtype=np.float32))
    np.testing.assert_array_equal(episodes.pop(1).start_supervisor_action, [7.0, 7.0])  # the new episode's start
    old = RunningEpisodes(n_envs=2)
    del old.start_actions  # as pickled before the calibration
    restored = RunningEpisodes.__new__(RunningEpisodes)
    restored.__setstate__(dict(old.__dict__))
    assert restored.start_actions == [None, None]


def test_the_no_worse_gate_tests_against_the_rate_observed_once_the_supervisor_has_acted_enough():
    """Before MIN_ACTED the posterior mean; after, the observed rate where it is higher (a failing one's own rate)."""
    failing = SupervisorRecord()
    for n in range(1, 8):
        failing.record_episode(share=1.0, failed=True, discounted_return=0.0, learner_value=None)
        posterior = (n + 0.5) / (n + 10)
        assert failing.failure_rate == pytest.approx(posterior)
        assert failing.gate_failure_rate == pytest.approx(posterior if n < MIN_ACTED else 1.0)
    good = SupervisorRecord(acted=40.0, failed=0.0)  # observed 0 %, below the posterior's 0.5 / 50
    assert good.gate_failure_rate == pytest.approx(0.5 / 50) == good.failure_rate
    weak = SupervisorRecord(acted=20.0, failed=4.0)  # observed 20 %, the posterior 4.5 / 30 = 15 %
    assert weak.gate_failure_rate == pytest.approx(0.2)


@pytest.mark.parametrize("model_class", [SupervisedDDPG, SupervisedTD3])
def test_a_supervisor_that_fails_every_episode_does_not_hold_k_by_its_own_failures(model_class):
    """
    Every episode fails (``failure="terminated"``). The gate holds k at episodes 2-4 (2 of 2 against the posterior
    2.5 / 12: tail 0.043), releases at 5 (the observed rate is 1). Without the checks k then drops every 2 episodes to
    29: 13 decays (against the posterior alone it held through episode 26: 2 decays). The default's checks (episodes
    1-5 at k = 1 count, then 6, 9, 12, 15, 18 alone) stay out of the window: decays at 5, 8, ..., 20, then every 2
    episodes to 30: 11.
    """
    tiny = {key: value for key, value in TINY.items() if key != "preset"}  # the default users get
    for checks, decays in ((None, 11), (0, 13)):
        model = model_class(
            "MlpPolicy",
            FixedLengthEnv(),
            supervisor=half_supervisor,
            failure="terminated",
            supervisor_checks=checks,
            **tiny,
            seed=0,
        )
        assert model.adaptive_trust and model.k_require_no_worse
        model.learn(150)  # 30 episodes of 5 steps
        state = model.supervision_state
        assert state.failures == 30 and state.handovers == decays
        assert model.k == pytest.approx(0.94**decays)
        assert state.record.alone == (10 if checks is None else 5)  # the checks, or the episodes at k = 1


def test_a_blends_failures_do_not_lower_the_trust_in_a_supervisor_whose_own_episodes_never_fail():
    """Review item 12: the failures' trust reads the supervisor's own episodes (w̄ = 1) once MIN_ACTED are in."""
    record = SupervisorRecord()
    for _ in range(10):  # alone: at k = 1 or a check, never failing
        record.record_episode(share=1.0, failed=False, discounted_return=5.0, learner_value=None)
    for _ in range(20):  # the blend at share 0.7 fails every time (a saturating controller under-driven)
        record.record_episode(share=0.7, failed=True, discounted_return=-50.0, learner_value=None)
    assert record.clean and record.failure_rate == pytest.approx(0.5 / 20)  # 0 failures in 10 alone, the prior's 0.5 / 10
    assert record.trust_failures == 1.0  # share-weighted: (14 + 0.5) / (24 + 10) = 43 %, no trust
    assert record.supervisor_return == pytest.approx((5.0, 0.0))  # the blend's -50 is not the supervisor's return
    assert record.gate_failure_rate == pytest.approx(14 / 24)  # the gate without checks keeps the share-weighted rate
    weak = SupervisorRecord()
    for episode in range(10):  # a supervisor failing 3 in 10 alone still loses its trust
        weak.record_episode(share=1.0, failed=episode < 3, discounted_return=0.0, learner_value=None)
    assert weak.failure_rate == pytest.approx(3.5 / 20) and weak.trust_failures == 0.0
    few = SupervisorRecord()  # fewer than MIN_ACTED episodes alone: every episode by its share, as before
    for _ in range(4):
        few.record_episode(share=1.0, failed=False, discounted_return=0.0, learner_value=None)
    few.record_episode(share=0.5, failed=True, discounted_return=0.0, learner_value=None)
    assert not few.clean and few.failure_rate == pytest.approx(1.0 / 14.5)


def test_the_returns_factor_is_continuous_where_the_supervisors_returns_do_not_vary():
    """Review item 10: an LQR that never falls has σ_G = 0; the bar is then RETURN_FLOOR of |G|, not a step at 1e-6 |G|."""
    from sb3_supervised.common.trust import RETURN_FLOOR

    def trust_at(gap: float) -> float:
        record = SupervisorRecord()
        for _ in range(10):
            record.record_episode(share=1.0, failed=False, discounted_return=100.0, learner_value=100.0 + gap)
        assert record.supervisor_return == (100.0, 0.0)
        return record.trust_returns

    assert RETURN_FLOOR == 0.01  # the bar: V - C one point above G = 100 leaves no trust
    assert trust_at(1e-5) == pytest.approx(1 - 1e-5, abs=1e-9)  # was 0.9
    assert trust_at(1e-4) == pytest.approx(1 - 1e-4, abs=1e-9)  # was 0
    assert trust_at(0.25) == pytest.approx(0.75) and trust_at(0.5) == pytest.approx(0.5)
    assert trust_at(-3.0) == 1.0 and trust_at(1.0) == 0.0 and trust_at(2.0) == 0.0
    near_zero = SupervisorRecord()  # |G| below 1: the bar is 1 % of 1
    for _ in range(10):
        near_zero.record_episode(share=1.0, failed=False, discounted_return=0.0, learner_value=0.004)
    assert near_zero.trust_returns == pytest.approx(0.6)


def _ensemble_model(env):
    """The default (an ensemble of 5 critics), tiny."""
    tiny = {key: value for key, value in TINY.items() if key != "preset"}
    return SupervisedTD3("MlpPolicy", env, supervisor=half_supervisor, seed=0, failure=lambda *episode: False, **tiny)


def test_the_critics_values_are_in_the_envs_reward_units_under_a_normalised_reward():
    """Review item 9: VecNormalize(norm_reward=True) trains the critics on r / sqrt(var + ε); the record has raw returns."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_supervised.common.arbitration import ensemble_q
    from sb3_supervised.common.pioneer import mean_action

    env = VecNormalize(make_vec_env(FixedLengthEnv, n_envs=1), norm_obs=False, norm_reward=True)
    model = _ensemble_model(env)
    assert model.critic.n_critics == 5
    env.ret_rms.var = np.array(99.0)  # sqrt(99 + 1e-8): the critics' values are about 10x smaller than the returns
    scale = np.sqrt(99.0 + env.epsilon)
    assert model.value_scale() == pytest.approx(scale)
    raw = np.full(3, 0.3, dtype=np.float32)
    obs = th.as_tensor(raw[None])
    with th.no_grad():
        q_learner = ensemble_q(model.critic, obs, mean_action(model.actor, obs))[:, 0]
        q_supervisor = ensemble_q(model.critic, obs, th.full((1, 2), 0.5))[:, 0]
    bound = float(q_learner.mean() - 1.0 * q_learner.std(unbiased=False))  # one standard deviation of the ensemble
    assert model.learner_value_bound(raw) == pytest.approx(scale * bound, rel=1e-5)
    alone = model.executed_value(raw, np.full(2, 0.5, dtype=np.float32), supervisor_alone=True)
    assert alone == pytest.approx(scale * float(q_supervisor.mean()), rel=1e-5)
    plain = _ensemble_model(make_vec_env(FixedLengthEnv, n_envs=1))
    assert plain.value_scale() == 1.0
    unnormalised = VecNormalize(make_vec_env(FixedLengthEnv, n_envs=1), norm_reward=False)
    assert _ensemble_model(unnormalised).value_scale() == 1.0


def test_a_check_is_calibrated_against_the_value_of_the_supervisors_own_action():
    """Review item 11: in a check the supervisor acted alone: C compares its return with Q(s_0, μ_s(s_0)), not the blend's."""
    model = _ensemble_model(FixedLengthEnv(length=20))
    model.k = 0.5
    raw, supervisor_action = np.full(3, 0.3, dtype=np.float32), np.full(2, 0.5, dtype=np.float32)
    alone = model.executed_value(raw, supervisor_action, supervisor_alone=True)
    with th.no_grad():
        q = model.critic(th.as_tensor(raw[None]), th.full((1, 2), 0.5))
    assert alone == pytest.approx(float(th.cat(q).mean()), rel=1e-5)
    assert alone != pytest.approx(model.executed_value(raw, supervisor_action), rel=1e-3)  # the blend's action differs
    seen = []
    executed_value = model.executed_value
    model.executed_value = lambda obs, action, supervisor_alone=False: (  # type: ignore[method-assign]
        seen.append((model.k, supervisor_alone)) or executed_value(obs, action, supervisor_alone)
    )
    model.k = 1.0
    model.learn(400)  # 20 episodes of 20 steps: k = 1 at first, then a check after each decay point
    record = model.supervision_state.record
    assert len(seen) == record.episodes == 20
    at_one = sum(k == 1.0 for k, _ in seen)
    checks = [k for k, flag in seen if flag]
    assert at_one >= 1 and len(checks) >= 3 and all(k < 1.0 for k in checks)
    assert len(checks) == record.alone - at_one  # every check, and only the checks
