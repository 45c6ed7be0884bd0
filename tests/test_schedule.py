"""k after N episodes, the target-return gate, and the hand-over to the pioneer."""

import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG
from sb3_supervised.common.schedule import SupervisionState, decay_due, next_k, significantly_more

from .helpers import TINY, FixedLengthEnv, half_supervisor


def test_next_k_multiplicative():
    assert next_k(1.0, 0.06) == pytest.approx(0.94)
    assert next_k(0.5, 0.5) == pytest.approx(0.25)
    assert next_k(0.0, 0.5) == 0.0
    # the paper: 0.94^75 < 1 % after 300 episodes at every 4
    k = 1.0
    for _ in range(75):
        k = next_k(k, 0.06)
    assert k == pytest.approx(0.94**75) and k < 0.01


def test_decay_due_every_n_episodes_and_gated_by_target():
    state = SupervisionState(k=1.0)
    due = []
    for _ in range(8):
        state.record_episode(10.0, failed=False, window=3)
        due.append(decay_due(state, 4, None, 3))
        if due[-1]:
            state.episodes_since_decay = 0
    assert due == [False, False, False, True, False, False, False, True]
    gated = SupervisionState(k=1.0)
    for ret in (10.0, 10.0, 10.0, 10.0, 30.0, 30.0):
        gated.record_episode(ret, failed=False, window=3)
    # last 3 = 10, 30, 30 -> 23.3 < 25; one more 30 -> 30 >= 25
    assert not decay_due(gated, 4, 25.0, 3)
    gated.record_episode(30.0, failed=False, window=3)
    assert decay_due(gated, 4, 25.0, 3)


@pytest.mark.parametrize("pioneer", [True, False])
def test_k_after_n_episodes_of_training(pioneer):
    length, episodes = 5, 12
    model = SupervisedDDPG(
        "MlpPolicy",
        FixedLengthEnv(length=length),
        supervisor=half_supervisor,
        k_decay=0.1,
        k_decay_every=3,
        use_pioneer=pioneer,
        pioneer_batch_size=8,
        pioneer_gradient_steps=2,
        seed=0,
        **TINY,
    )
    model.learn(length * episodes)
    assert model.supervision_state.episodes == episodes
    assert model.supervision_state.handovers == episodes // 3
    assert model.k == pytest.approx(0.9 ** (episodes // 3))


def test_target_return_holds_k_until_reached():
    model = SupervisedDDPG(
        "MlpPolicy",
        FixedLengthEnv(length=5, reward=1.0),
        supervisor=half_supervisor,
        k_decay_every=1,
        k_target_return=6.0,
        seed=0,
        **TINY,
    )
    model.learn(50)  # every return is 5 < 6: k never moves
    assert model.k == 1.0 and model.supervision_state.episodes == 10
    model.k_target_return = 5.0
    model.learn(10, reset_num_timesteps=False)
    assert model.k == pytest.approx(0.94**2)


def test_hand_over_makes_the_learner_the_pioneer():
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **TINY)
    model.learn(30)
    with th.no_grad():
        for p in model.pioneer.parameters():
            p.add_(0.5)
    k_before = model.k
    jump = model.hand_over(0.5)
    assert model.k == 0.5
    for name, value in model.pioneer.state_dict().items():
        assert th.equal(model.actor.state_dict()[name], value)
        assert th.equal(model.actor_target.state_dict()[name], value)
    assert jump > 0 and k_before != 0.5


def test_handover_jump_by_hand():
    model = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, use_pioneer=False, k=0.8, k_decay=0.0, seed=0, **TINY
    )
    model.learn(20)
    obs, supervisor_action = model.replay_buffer.recent(1000)
    learner = model.actor(th.as_tensor(obs)).detach().numpy()
    # without a pioneer the learner stays: the jump is |k - k'| * ||mu_s - mu_a||
    expected = np.mean(np.linalg.norm((0.8 - 0.5) * (supervisor_action - learner), axis=1))
    assert model.handover_jump(0.5) == pytest.approx(expected, rel=1e-5)


def test_significantly_more_is_the_binomial_tail_by_hand():
    # P(X >= 3 | 10, 0.05) = 1 - (0.95^10 + 10 0.05 0.95^9 + 45 0.05^2 0.95^8) = 0.0115
    assert significantly_more(3, 10, 0.05) and not significantly_more(2, 10, 0.05)  # P(X >= 2) = 0.086
    assert not significantly_more(4, 10, 0.2) and significantly_more(5, 10, 0.2)  # 0.121 and 0.033
    assert not significantly_more(0, 10, 0.0)


def test_the_no_worse_gate_tests_against_the_supervisors_own_rate():
    """The window's failures against the supervisor's rate (binomial tail < 0.05), a partial window judged as it is."""
    state = SupervisionState(k=0.9)
    for failed in (False, False, True):
        state.record_episode(0.0, failed=failed, window=10)
    assert decay_due(state, 1, None, 10, k_require_no_worse=True, supervisor_failure_rate=0.05)  # 1 of 3: chance
    assert decay_due(state, 1, None, 10, k_require_no_worse=True)  # no rate: the gate is off
    for _ in range(2):
        state.record_episode(0.0, failed=True, window=10)  # 3 of 5 at a 5 % rate: P = 0.0012
    assert not decay_due(state, 1, None, 10, k_require_no_worse=True, supervisor_failure_rate=0.05)
    assert decay_due(state, 1, None, 10, k_require_no_worse=True, supervisor_failure_rate=0.5)  # a weak one's
