"""Each hand-over mechanism of the safe preset, against a value computed by hand."""

import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.common.blend import imitation_loss, supervised_actor_loss
from sb3_supervised.common.presets import PRESETS, resolve_preset
from sb3_supervised.common.schedule import SupervisionState, decay_due, record_decay

from .helpers import TINY, FixedLengthEnv, half_supervisor
from .test_arbitration import FakeEnsemble
from .test_choice import LEARNER3, OBS3, FixedActor


def make(**kwargs):
    return SupervisedDDPG("MlpPolicy", FixedLengthEnv(), **{**TINY, "supervisor": half_supervisor, "seed": 0, **kwargs})


def test_presets_and_overrides():
    assert resolve_preset("paper") == PRESETS["paper"]
    assert resolve_preset("safe", q_filter=False)["q_filter"] is False
    assert resolve_preset("safe", imitation_floor=None)["imitation_floor"] == PRESETS["safe"]["imitation_floor"]
    with pytest.raises(ValueError, match="Unknown preset 'fast'"):
        make(preset="fast")
    paper = make(preset="paper")
    assert (
        paper.imitation_floor,
        paper.q_filter,
        paper.critic_burn_in,
        paper.k_require_no_failure,
        paper.k_require_no_worse,
        paper.k_critic_check,
        paper.fallback_threshold,
        paper.normalize_q,
    ) == (0.0, False, 0, False, False, False, None, False)
    assert SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor).preset == "adaptive"


def test_imitation_floor_only_while_k_positive():
    model = make(imitation_floor=0.8, k=0.5)
    assert model.imitation_lambda == 0.8
    model.k = 0.9
    assert model.imitation_lambda == 0.9
    model.k = 0.0
    assert model.imitation_lambda == 0.0


def test_imitation_floor_fades_below_the_release_k():
    model = make(imitation_floor=1.0, imitation_release_k=0.05, k=0.5)
    assert model.imitation_lambda == 1.0
    model.k = 0.02
    assert model.imitation_lambda == pytest.approx(1.0 * 0.02 / 0.05)
    model.k = 0.001
    assert model.imitation_lambda == pytest.approx(0.02)
    model.k = 0.0
    assert model.imitation_lambda == 0.0
    with pytest.raises(ValueError, match="imitation_release_k"):
        make(imitation_release_k=1.5)


def test_weighted_imitation_loss_by_hand():
    learner = th.tensor([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    supervisor = th.zeros(3, 2)
    weights = th.tensor([1.0, 0.0, 1.0])
    assert imitation_loss(learner, supervisor, weights).item() == pytest.approx(0.5 * (1.0 + 0.0 + 2.0) / 3)


def test_q_filter_imitates_where_the_critic_prefers_the_supervisor():
    obs = th.zeros(4, 1)
    learner = th.tensor([[0.5], [-0.5], [0.2], [-0.2]], requires_grad=True)
    supervisor = th.zeros(4, 1)

    def q_value(_, action):  # Q peaks at action 0.1: the supervisor (0) beats the blend where it is farther
        return -((action - 0.1) ** 2)

    k = 0.5
    _, imitation = supervised_actor_loss(q_value, obs, learner, supervisor, k, 1.0, q_filter=True)
    combined = k * 0.0 + (1 - k) * learner.detach()
    mask = (-((0.0 - 0.1) ** 2) >= -((combined - 0.1) ** 2)).float().squeeze(-1)  # [1, 1, 0, 1]
    assert mask.tolist() == [1.0, 1.0, 0.0, 1.0]
    expected = 0.5 * (mask * (learner.detach() ** 2).squeeze(-1)).mean()
    assert imitation.item() == pytest.approx(expected.item())
    _, unfiltered = supervised_actor_loss(q_value, obs, learner, supervisor, k, 1.0, q_filter=False)
    assert unfiltered.item() == pytest.approx(0.5 * (learner.detach() ** 2).mean().item())


def test_critic_burn_in_trains_the_actor_on_imitation_only():
    model = make(critic_burn_in=2, k=0.5, k_decay=0.0, learning_starts=1000)
    model.learn(40)
    model.train(gradient_steps=1, batch_size=16)  # update 1 <= 2: imitation alone
    logged = model.logger.name_to_value
    assert logged["train/actor_loss"] == pytest.approx(logged["train/imitation_loss"])
    model.train(gradient_steps=2, batch_size=16)  # updates 2 and 3: the last one has the policy gradient
    logged = model.logger.name_to_value
    assert model._n_updates == 3
    assert logged["train/actor_loss"] != pytest.approx(logged["train/imitation_loss"])


def test_no_failure_gate():
    state = SupervisionState(k=1.0)
    for failed in (False, True, False, False):
        state.record_episode(1.0, failed, window=3)
    assert decay_due(state, 4, 0.0, None, 3, k_require_no_failure=False)
    assert not decay_due(state, 4, 0.0, None, 3, k_require_no_failure=True)  # a failure in the last 3
    state.record_episode(1.0, False, window=3)
    assert decay_due(state, 4, 0.0, None, 3, k_require_no_failure=True)


def test_no_worse_gate_compares_with_the_rate_before_the_last_decay():
    state = SupervisionState(k=1.0)
    for failed in (True, False, False, False):  # 1 failure in 4 at k = 1
        state.record_episode(1.0, failed, window=4)
    assert decay_due(state, 4, 0.0, None, 4, k_require_no_worse=True)  # no baseline yet
    record_decay(state, 0.1)
    assert state.baseline_failure_rate == 0.25 and state.handovers == 1 and state.episodes_since_decay == 0
    for failed in (True, True, False, False):  # 2 in the last 4: worse than 0.25
        state.record_episode(1.0, failed, window=4)
    assert not decay_due(state, 4, 0.0, None, 4, k_require_no_worse=True)
    assert decay_due(state, 4, 0.0, None, 4, k_require_no_worse=False)
    state.record_episode(1.0, False, window=4)  # last 4: 1 failure = 0.25, no worse
    assert decay_due(state, 4, 0.0, None, 4, k_require_no_worse=True)


@pytest.mark.parametrize("failure, expected_k", [("terminated", 1.0), ("negative_return", 0.94**3)])
def test_no_failure_gate_in_training(failure, expected_k):
    # every FixedLengthEnv episode terminates: a failure under "terminated", not under "negative_return"
    model = make(k_require_no_failure=True, k_decay_every=2, k_target_window=2, failure=failure)
    model.learn(30)  # 6 episodes
    assert model.k == pytest.approx(expected_k)
    # the no-worse gate lets a constant failure rate through: 1.0 before, 1.0 now
    no_worse = make(k_require_no_worse=True, k_decay_every=2, k_target_window=2, failure=failure)
    no_worse.learn(30)
    assert no_worse.k == pytest.approx(0.94**3)


def test_critic_check_by_hand_and_holding():
    model = make(k_critic_check=True, k_decay_every=2, use_pioneer=False)
    model.learn(10)
    # a critic that scores an action by its distance to a target: the verdict is known without the code's formula
    for target, worse in ((0.5, True), (-1.0, False)):  # mu_s = 0.5 (scaled): moving away from it / towards the learner
        model.critic.q1_forward = lambda obs, action, target=target: -((action - target) ** 2).sum(dim=1, keepdim=True)
        with th.no_grad():
            learner = model.actor(th.as_tensor(model.replay_buffer.recent(1000)[0]))
        assert (learner < 0.5).all()  # so lowering k moves the blend from 0.5 towards the learner, away from 0.5
        if target == -1.0:
            assert (learner > -1.0).all()  # and towards -1
        assert model.handover_predicted_worse(0.5) is worse
    k = model.k
    model.handover_predicted_worse = lambda k_next: True
    model.learn(20, reset_num_timesteps=False)
    assert model.k == k and model.supervision_state.holds == 3  # due from the 2nd of 4 episodes on, held each time


def test_normalized_q_term_by_hand():
    obs = th.zeros(4, 3)
    learner = th.tensor([[0.1, 0.2], [0.3, 0.4], [-0.1, 0.0], [0.5, -0.5]], requires_grad=True)
    supervisor = th.zeros(4, 2)

    def q_value(_, action):
        return -100.0 + 10.0 * action.sum(dim=1, keepdim=True)

    loss, imitation = supervised_actor_loss(q_value, obs, learner, supervisor, 0.5, 1.0, normalize_q=True)
    q = q_value(obs, 0.5 * learner.detach())
    expected = -q.mean() / q.abs().mean() + imitation.item()
    assert loss.item() == pytest.approx(expected.item())
    loss.backward()
    # d/da of -Q/mean|Q| is -(0.5 * 10) / (4 * mean|Q|) per element (the scale is a constant), plus imitation's a / 4
    np.testing.assert_allclose(learner.grad.numpy(), (-5.0 / (4 * q.abs().mean()) + learner.detach() / 4).numpy(), rtol=1e-5)


def test_fallback_executes_the_supervisor_where_the_blend_departs():
    model = make(fallback_threshold=0.0, k=0.5, k_decay=0.0, learning_starts=1000)
    model.learn(20)
    np.testing.assert_array_equal(model.replay_buffer.actions[:20, 0], 0.5)
    assert model.supervision_state.fallbacks == 20
    wide = make(fallback_threshold=10.0, k=0.5, k_decay=0.0, learning_starts=1000)
    wide.learn(20)
    assert wide.supervision_state.fallbacks == 0
    assert not np.allclose(wide.replay_buffer.actions[:20, 0], 0.5)


@pytest.mark.parametrize("preset", ["safe", "paper"])
def test_imitation_lambda_at_each_k(preset):
    """The preset supplies lambda's rule; an imitation_coef the user gives is used as is (it was dead under "safe")."""
    cases = {  # imitation_coef given -> lambda at k = 0.5, 0.01, 0
        None: {"safe": (1.0, 1.0, 0.0), "paper": (0.5, 0.01, 0.0)},
        0.0: {"safe": (0.0, 0.0, 0.0), "paper": (0.0, 0.0, 0.0)},
        0.5: {"safe": (0.5, 0.5, 0.5), "paper": (0.5, 0.5, 0.5)},
        "k": {"safe": (0.5, 0.01, 0.0), "paper": (0.5, 0.01, 0.0)},
    }
    for coef, expected in cases.items():
        model = make(preset=preset, imitation_coef=coef)
        lambdas = []
        for k in (0.5, 0.01, 0.0):
            model.k = k
            lambdas.append(model.imitation_lambda)
        assert tuple(lambdas) == pytest.approx(expected[preset]), coef
    both = make(preset=preset, imitation_coef=0.2, imitation_floor=0.7, k=0.5)
    assert both.imitation_lambda == 0.7  # a floor given too is kept


def test_imitation_coef_changes_training_under_the_default_preset():
    actors = []
    for coef in (0.0, 0.5):
        env = FixedLengthEnv()
        model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, imitation_coef=coef, k_decay=0.0, seed=0,
                               **{**TINY, "preset": "safe"})  # fmt: skip
        model.learn(60)
        actors.append(model.actor.state_dict())
    assert any(not th.equal(actors[0][name], actors[1][name]) for name in actors[0])


def test_fallback_bounds_the_executed_action_noise_included():
    from stable_baselines3.common.noise import NormalActionNoise

    noise = NormalActionNoise(np.zeros(2), 0.5 * np.ones(2))
    model = make(fallback_threshold=0.1, k=0.5, k_decay=0.0, learning_starts=1000, action_noise=noise)
    model.learn(100)
    executed = model.replay_buffer.actions[:100, 0]
    supervisor = model.replay_buffer.supervisor_actions[:100, 0]  # 0.5 in the scaled space
    assert np.abs(executed - supervisor).max() <= 0.1 + 1e-6
    assert np.abs(executed - supervisor).max() > 0.09  # the noise did push against the box


def test_no_failure_gate_waits_for_a_full_window():
    state = SupervisionState(k=1.0)
    for _ in range(4):
        state.record_episode(1.0, False, window=10)
    assert not decay_due(state, 4, 0.0, None, 10, k_require_no_failure=True)  # 4 failure-free episodes, window 10
    for _ in range(6):
        state.record_episode(1.0, False, window=10)
    assert decay_due(state, 4, 0.0, None, 10, k_require_no_failure=True)


@pytest.mark.parametrize("default, moved", [("supervisor", 1), ("learner", 2)])
def test_the_jump_and_the_critic_check_measure_the_arbitrations_weights(default, moved):
    """
    The arbitration at k 0.25 -> 0.2, no pioneer: ``w = k`` only where the learner may act (state 0 under
    ``"supervisor"``; states 0 and 1 under ``"learner"``), 1 elsewhere, so only those states move, each by
    0.05 · ||μ_s - μ_a|| = 0.05 · sqrt(0.41); the global blend moved all three (0.032). A critic that likes a larger
    first action at state 0 and a smaller one at states 1 and 2 (slopes 1, -10, -10) finds the step better where only
    state 0 moves (its first action 0.8 -> 0.82), worse where state 1 moves too (0.8 -> 0.82 at slope -10).
    """
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, arbitration=True, ensemble_size=3,
                          arbitration_default=default, k=0.25, k_decay=0.0, use_pioneer=False, seed=0, **TINY)  # fmt: skip
    model.critic = FakeEnsemble()
    model.actor = FixedActor(LEARNER3)
    model._recent_states = lambda: (th.as_tensor(OBS3), th.full((3, 2), 0.5))
    assert model.handover_jump(0.2) == pytest.approx(moved * 0.05 * np.sqrt(0.41) / 3, rel=1e-5)
    slopes = th.tensor([1.0, -10.0, -10.0])
    model.critic.q1_forward = lambda obs, action: (slopes[obs[:, 0].long()] * action[:, 0]).unsqueeze(1)
    assert model.handover_predicted_worse(0.2) is (moved == 2)
