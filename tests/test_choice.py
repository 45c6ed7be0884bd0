"""``choose_action`` (``preset="choice"``): per state one of the two actions acts, and the target takes the better one."""

import math

import numpy as np
import pytest
import torch as th

from sb3_supervised import CombinedPolicy, SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common import supervised as supervised_module
from sb3_supervised.common.arbitration import chosen_target, state_weight, verdict
from sb3_supervised.common.readiness import MARGIN_RAISE, READINESS_WINDOW, LearnerRecord, share_slope
from sb3_supervised.common.schedule import SupervisionState
from sb3_supervised.common.trust import SupervisorRecord

from .helpers import TINY, FixedLengthEnv, half_supervisor
from .test_arbitration import FakeEnsemble

CHOICE = {**TINY, "preset": "choice"}
OBS3 = np.array([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=np.float32)  # FakeEnsemble's three states
LEARNER3 = np.array([[0.9, 0.0]] * 3, dtype=np.float32)  # scaled; the supervisor's is 0.5


def test_the_choice_by_hand_ignores_k():
    """Learner surely better, unsure (mean > 0), unsure (mean < 0), supervisor surely better: 0, 1, 1, 1 at any k."""
    found = verdict(th.tensor([2.0, 0.5, -0.5, -2.0]), th.ones(4), margin=1.0)
    for k in (0.1, 0.3, 0.9):
        assert state_weight(k, found, takes_states=True, trust=0.5, choose=True).tolist() == [0, 1, 1, 1]


def test_the_paced_choice_hands_a_surely_better_state_over_with_the_blends_weight():
    """
    ``pace_choice``: where the learner is surely better it acts with probability ``1 - k max(trust, k)`` (k = 0.5,
    trust 0.2: 0.75; trust 1: 0.5), never elsewhere; each draw is a whole action, 0 or 1, never a blend.
    """
    th.manual_seed(0)
    n = 20_000
    found = verdict(th.cat([th.full((n,), 2.0), th.full((n,), 0.5)]), th.ones(2 * n), margin=1.0)  # sure, then unsure
    for trust, learner_share in ((0.2, 0.75), (1.0, 0.5)):
        weight = state_weight(0.5, found, takes_states=True, trust=trust, choose=True, pace=True)
        assert set(weight.unique().tolist()) <= {0.0, 1.0}
        assert (1 - weight[:n]).mean().item() == pytest.approx(learner_share, abs=0.015)
        assert weight[n:].eq(1.0).all()
    unpaced = state_weight(0.5, found, takes_states=True, trust=1.0, choose=True)
    assert unpaced[:n].eq(0.0).all() and unpaced[n:].eq(1.0).all()


def test_the_retired_blend_pace_is_refused_and_the_paced_choice_draws_only_where_the_learner_is_surely_better():
    """
    ``pace_choice="blend"`` (every state drawn with the blend's weight) was retired in issue 46: refused, naming what to
    use. ``True`` (k = 0.5, trust 0.2): the learner's chance is 0.75 where it is surely better (1 - k max(trust, k)), 0
    where the ensemble is unsure or finds it worse; whole actions.
    """
    with pytest.raises(ValueError, match=r"pace_choice='blend'.*retired in issue 46.*Use pace_choice=True"):
        _choice_model(pace_choice="blend")
    for wrong in ("yes", 0.5):
        with pytest.raises(ValueError, match="pace_choice must be"):
            _choice_model(pace_choice=wrong)
    th.manual_seed(0)
    n = 20_000
    found = verdict(th.cat([th.full((n,), 2.0), th.full((n,), 0.5), th.full((n,), -2.0)]), th.ones(3 * n), margin=1.0)
    weight = state_weight(0.5, found, takes_states=True, trust=0.2, choose=True, pace=True)
    assert set(weight.unique().tolist()) == {0.0, 1.0}
    assert (1 - weight).reshape(3, n).mean(dim=1).tolist() == pytest.approx([0.75, 0.0, 0.0], abs=0.015)


def test_the_deterministic_paced_choice_hands_a_state_over_where_its_chance_is_at_least_a_half():
    """
    ``deterministic`` (a deployed policy): no draw; the surely better state is the learner's where ``1 - k max(trust, k)
    >= ½`` (k = 0.5, trust 0.2: 0.75, the learner's; k = 0.8, trust 1: 0.2, the supervisor's), unsure ones never.
    """
    found = verdict(th.tensor([2.0, 2.0, 0.5]), th.ones(3), margin=1.0)
    kwargs = {"takes_states": True, "choose": True, "pace": True, "deterministic": True}
    for _ in range(20):  # the same answer every call
        assert state_weight(0.5, found, trust=0.2, **kwargs).tolist() == [0.0, 0.0, 1.0]
        assert state_weight(0.8, found, trust=1.0, **kwargs).tolist() == [1.0, 1.0, 1.0]


def test_the_chosen_target_by_hand():
    """``max(min_i Q'_i(s', μ_a'), min_i Q'_i(s', μ_s))`` with FakeEnsemble's ``Q_i = c_i a_0``, no noise."""
    next_learner, next_supervisor = th.tensor([[0.9, 0.0]] * 3), th.tensor([[0.5, 0.0]] * 3)
    target = chosen_target(FakeEnsemble(), th.as_tensor(OBS3), next_learner, next_supervisor, th.zeros(3, 2), None)
    # state 0: slopes 1, 1.1, 0.9: min 0.81 vs 0.45; state 1: 3, -2, 0.5: -1.8 vs -1.0; state 2: all -1: -0.9 vs -0.5
    np.testing.assert_allclose(target.numpy(), [[0.81], [-1.0], [-0.5]], rtol=1e-6)
    noise = th.full((3, 2), 0.2)  # the same smoothing noise on both actions, clipped to [-1, 1]
    noisy = chosen_target(FakeEnsemble(), th.as_tensor(OBS3), th.ones(3, 2), next_supervisor, noise, None)
    np.testing.assert_allclose(noisy.numpy(), [[0.9], [-1.4], [-0.7]], rtol=1e-6)
    # SAC's entropy bonus counts on the learner's side only: state 1 goes to the learner, -1.8 + 1 > -1
    bonus = th.tensor([[0.1], [1.0], [0.0]])
    soft = chosen_target(FakeEnsemble(), th.as_tensor(OBS3), next_learner, next_supervisor, 0.0, None, learner_bonus=bonus)
    np.testing.assert_allclose(soft.numpy(), [[0.91], [-0.8], [-0.5]], rtol=1e-6)


def _choice_model(**kwargs):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, k=0.25, k_decay=0.0,
                          seed=0, **{**CHOICE, **kwargs})  # fmt: skip
    model.critic = FakeEnsemble()
    return model


def test_one_of_the_two_acts_at_the_margin_the_supervisors_record_sets():
    """
    Full trust: the learner acts only where the ensemble is surely better at margin 1 (state 0); no trust left
    (margin -1): also where it is unsure (state 1); never where it is surely worse (state 2). Never a blend.
    """
    model = _choice_model()
    assert model.choose_action and model.trust == 1.0
    obs, supervisor = th.as_tensor(OBS3), th.full((3, 2), 0.5)
    assert model.state_weight(obs, supervisor, th.as_tensor(LEARNER3))[0].tolist() == [0.0, 1.0, 1.0]
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=10.0)  # half its episodes failed
    assert model.trust == 0.0
    assert model.state_weight(obs, supervisor, th.as_tensor(LEARNER3))[0].tolist() == [0.0, 0.0, 1.0]
    model._last_obs, model.num_timesteps, model.n_envs = OBS3, 1_000, 3
    model.predict = lambda o, deterministic=False: (model.policy.unscale_action(LEARNER3), None)
    _, executed = model._sample_action(learning_starts=0, n_envs=3)
    np.testing.assert_allclose(executed, [[0.9, 0.0], [0.9, 0.0], [0.5, 0.5]], atol=1e-6)
    assert [model.supervision_state.close_steps(i)["supervisor_share"] for i in range(3)] == [0.0, 0.0, 1.0]


def test_the_model_paces_its_choice_by_k_and_the_supervisors_record():
    """k = 0.25, full trust: state 0 (surely better) is the learner's 75 % of the time, states 1 and 2 never."""
    model = _choice_model(pace_choice=True)
    assert model.pace_choice and not _choice_model().pace_choice  # off in the choice preset
    th.manual_seed(0)
    obs = th.as_tensor(np.repeat(OBS3, 4000, axis=0))
    learner = th.as_tensor(np.repeat(LEARNER3, 4000, axis=0))
    weight = model.state_weight(obs, th.full((12_000, 2), 0.5), learner)[0].reshape(3, 4000)
    assert (1 - weight[0]).mean().item() == pytest.approx(0.75, abs=0.02)
    assert weight[1:].eq(1.0).all()


def test_a_deployed_paced_choice_predicts_the_same_action_every_time():
    """
    CombinedPolicy.predict(deterministic=True) under ``pace_choice`` at k = 0.25, full trust (the learner's chance at
    state 0 is 0.75): state 0 gets the learner's action every call, states 1 and 2 the supervisor's;
    ``deterministic=False`` draws, as training does, and gives state 0 to the supervisor in some calls.
    """
    model = _choice_model(pace_choice=True)
    model.predict = lambda o, deterministic=False: (model.policy.unscale_action(np.repeat(LEARNER3, len(o) // 3, 0)), None)
    policy = CombinedPolicy(model)
    supervisor = model.policy.unscale_action(np.full((3, 2), 0.5, dtype=np.float32))
    learner = model.policy.unscale_action(LEARNER3)
    for _ in range(20):
        action, _ = policy.predict(OBS3, deterministic=True)
        np.testing.assert_allclose(action, [learner[0], supervisor[1], supervisor[2]], atol=1e-5)
    th.manual_seed(0)
    drawn = np.stack([policy.predict(OBS3, deterministic=False)[0][0] for _ in range(200)])
    to_supervisor = np.isclose(drawn, supervisor[0], atol=1e-5).all(axis=1).mean()
    assert 0.1 < to_supervisor < 0.4  # 0.25 expected


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3])
def test_train_bootstraps_on_the_better_action_and_the_actor_on_its_own(algo, monkeypatch):
    """
    The critic's target is ``r + γ (1 - d) chosen_target(...)`` (here a constant 2: y = 1 + 0.99 · 2 while episodes
    go on), and the actor's Q term is ``Q(s, μ_a(s))``: the blend weight handed to the loss is 0, not k.
    """
    model = algo("MlpPolicy", FixedLengthEnv(length=50), supervisor=half_supervisor, k=0.5, k_decay=0.0, seed=0,
                 ensemble_size=3, **{**CHOICE, "learning_starts": 10_000})  # fmt: skip
    model.learn(20)
    calls, targets, ks = [], [], []

    def fake_target(critic, next_obs, next_learner, next_supervisor, noise, subset):
        calls.append((next_learner, next_supervisor))
        return th.full((len(next_learner), 1), 2.0)

    loss = supervised_module.F.mse_loss
    monkeypatch.setattr(supervised_module, "chosen_target", fake_target)
    monkeypatch.setattr(supervised_module.F, "mse_loss", lambda q, y: targets.append(y) or loss(q, y))
    actor_loss = supervised_module.supervised_actor_loss
    monkeypatch.setattr(supervised_module, "supervised_actor_loss", lambda *a, **kw: ks.append(a[4]) or actor_loss(*a, **kw))
    model.policy_delay = 1
    model.train(gradient_steps=1, batch_size=16)
    assert len(calls) == 1
    np.testing.assert_allclose(calls[0][1].numpy(), 0.5)  # μ_s(s') of the half supervisor, scaled
    np.testing.assert_allclose(targets[0].numpy(), 1.0 + model.gamma * 2.0, rtol=1e-6)
    assert ks == [0.0]


def test_sac_bootstraps_on_the_better_of_its_soft_value_and_the_supervisors(monkeypatch):
    """
    SAC's target under the choice is ``r + γ (1 - d) chosen_target(...)`` with ``-α log π(a'|s')`` of its sampled
    next action as the learner's bonus; the actor's Q term is on its own sampled action (blend weight 0, not k).
    """
    from sb3_supervised import sac as sac_module

    model = SupervisedSAC("MlpPolicy", FixedLengthEnv(length=50), supervisor=half_supervisor, k=0.5, k_decay=0.0, seed=0,
                          ensemble_size=3, ent_coef=0.5, **{**CHOICE, "learning_starts": 10_000})  # fmt: skip
    assert model.choose_action and model.pioneer is None
    model.learn(20)
    calls, log_probs, targets, ks = [], [], [], []

    def fake_target(critic, next_obs, next_learner, next_supervisor, noise, subset, learner_bonus=0.0):
        calls.append((next_learner, next_supervisor, learner_bonus))
        return th.full((len(next_learner), 1), 2.0)

    sample = model.actor.action_log_prob
    monkeypatch.setattr(model.actor, "action_log_prob", lambda obs: log_probs.append(sample(obs)) or log_probs[-1])
    loss = sac_module.F.mse_loss
    monkeypatch.setattr(sac_module, "chosen_target", fake_target)
    monkeypatch.setattr(sac_module.F, "mse_loss", lambda q, y: targets.append(y) or loss(q, y))
    actor_loss = sac_module.supervised_actor_loss
    monkeypatch.setattr(sac_module, "supervised_actor_loss", lambda *a, **kw: ks.append(a[4]) or actor_loss(*a, **kw))
    model.train(gradient_steps=1, batch_size=16)
    assert len(calls) == 1 and len(log_probs) == 2  # the sampled actions at s, then at s'
    next_actions, next_log_prob = log_probs[1]
    np.testing.assert_allclose(calls[0][0].numpy(), next_actions.numpy())
    np.testing.assert_allclose(calls[0][1].numpy(), 0.5)  # μ_s(s') of the half supervisor, scaled
    np.testing.assert_allclose(calls[0][2].numpy(), -0.5 * next_log_prob.reshape(-1, 1).numpy(), rtol=1e-6)
    np.testing.assert_allclose(targets[0].numpy(), 1.0 + model.gamma * 2.0, rtol=1e-6)
    assert ks == [0.0]


def test_choice_has_no_pioneer_and_survives_save_and_load(tmp_path):
    model = SupervisedTD3("MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", seed=0, **CHOICE)
    assert model.pioneer is None and model.arbitration and model.choose_action
    model.learn(30)
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model")
    assert loaded.choose_action and loaded.preset == "choice" and loaded.pioneer is None


def test_a_choice_without_its_ensemble_blends_with_one_global_k():
    # on one critic the preset's choice goes with the arbitration it needs (one global k, a warning says so)
    with pytest.warns(UserWarning, match="n_critics"):
        model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor,
                              **{**CHOICE, "policy_kwargs": dict(net_arch=[8, 8], n_critics=1)})  # fmt: skip
    assert not model.choose_action and not model.arbitration


def test_the_slope_of_returns_on_the_share_by_hand():
    """G = 1 + 2 w̄ + (1, -1, 1, -1)/10 at w̄ = 0, 0, 1, 1: b = 2 by least squares, se(b) = sqrt(0.04/2 / 1) = 0.1414."""
    slope, error = share_slope([0.0, 0.0, 1.0, 1.0], [1.1, 0.9, 3.1, 2.9])
    assert slope == pytest.approx(2.0) and error == pytest.approx(math.sqrt(0.04 / 2), rel=1e-6)
    assert all(math.isnan(v) for v in share_slope([0.5, 0.5, 0.5], [1.0, 2.0, 3.0]))  # shares that do not vary
    assert all(math.isnan(v) for v in share_slope([0.0, 1.0], [1.0, 2.0]))  # too few episodes


def test_the_learner_is_found_worse_only_on_significant_evidence():
    record = LearnerRecord()
    for share, ret in [(0.2, -18.0), (0.9, -11.0), (0.3, -17.0), (0.8, -12.0), (0.25, -18.5), (0.85, -10.5)]:
        record.record_episode(share, ret)
    assert record.learner_worse  # the episodes the learner led returned less
    flat = LearnerRecord()
    for share, ret in [(0.2, -11.0), (0.9, -18.0), (0.3, -12.0), (0.8, -17.0), (0.25, -11.5), (0.85, -18.5)]:
        flat.record_episode(share, ret)  # the learner's episodes returned more: no evidence against it
    assert not flat.learner_worse
    noisy = LearnerRecord()
    for share, ret in [(0.2, -18.0), (0.9, -11.0), (0.3, -11.0), (0.8, -18.0), (0.25, -12.0), (0.85, -12.0)]:
        noisy.record_episode(share, ret)
    assert not noisy.learner_worse  # a slope within the noise
    for _ in range(READINESS_WINDOW):
        record.record_episode(1.0, -11.0)
    assert len(record.shares) == READINESS_WINDOW and not record.learner_worse  # the window forgets


def test_a_learner_found_worse_gives_the_states_back():
    """State 1 (mean D 0.2, std 0.82) goes to the learner at margin -1 (no trust) but not at -1 + MARGIN_RAISE = 1."""
    model = _choice_model()
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=10.0)  # no trust left: margin -1
    obs, supervisor = th.as_tensor(OBS3), th.full((3, 2), 0.5)
    assert model.state_weight(obs, supervisor, th.as_tensor(LEARNER3))[0].tolist() == [0.0, 0.0, 1.0]
    for share, ret in [(0.2, -18.0), (0.9, -11.0), (0.3, -17.0), (0.8, -12.0), (0.25, -18.5), (0.85, -10.5)]:
        model.supervision_state.learner_record.record_episode(share, ret)
    assert model.choice_margin == pytest.approx(-1.0 + MARGIN_RAISE)
    assert model.state_weight(obs, supervisor, th.as_tensor(LEARNER3))[0].tolist() == [0.0, 1.0, 1.0]
    released = model.learner_surely_better(obs, supervisor, th.as_tensor(LEARNER3))
    assert released.tolist() == [True, False, False]  # imitation is released where the learner acts
    model.check_learner = False  # the keyword that turns the learner's record off
    assert model.choice_margin == pytest.approx(-1.0)
    model.check_learner = math.inf  # the supervisor alone while the learner's episodes go worse
    assert model.state_weight(obs, supervisor, th.as_tensor(LEARNER3))[0].tolist() == [1.0, 1.0, 1.0]
    assert not model.learner_surely_better(obs, supervisor, th.as_tensor(LEARNER3)).any()
    with pytest.raises(ValueError, match="check_learner"):
        _choice_model(check_learner=-1.0)


def test_the_schedule_keeps_the_learners_record_and_saves_it(tmp_path):
    model = SupervisedTD3("MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", seed=0, **CHOICE)
    model.learn(600)  # 3 episodes of 200 steps
    record = model.supervision_state.learner_record
    assert len(record.shares) == 3 and all(0.0 <= share <= 1.0 for share in record.shares)
    model.save(tmp_path / "model")
    assert SupervisedTD3.load(tmp_path / "model").supervision_state.learner_record.returns == record.returns
    state = model.supervision_state.__dict__.copy()
    del state["learner_record"]  # a model saved before the record was kept
    old = SupervisionState.__new__(SupervisionState)
    old.__setstate__(state)
    assert old.learner_record.shares == []


class FixedActor(th.nn.Module):
    """An actor whose deterministic action is ``actions``, whatever the state: the learner of a hand-computed case."""

    def __init__(self, actions: np.ndarray):
        super().__init__()
        self.actions = th.as_tensor(actions)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.actions


def test_a_drop_of_k_under_the_choice_moves_nothing_that_acts():
    """
    k 0.25 -> 0.2 with the same learner (no pioneer under the choice): the same action acts in every state (the
    learner's at state 0, the supervisor's at 1 and 2), so the jump is 0. The global blend said
    0.05 · ||μ_s - μ_a|| = 0.05 · sqrt(0.41) = 0.032. At k' = 0 the learner acts everywhere: states 1 and 2 move by
    sqrt(0.41), a jump of 2 · 0.6403 / 3 = 0.4269.
    """
    model = _choice_model()
    assert model.pioneer is None
    model.actor = FixedActor(LEARNER3)
    model._recent_states = lambda: (th.as_tensor(OBS3), th.full((3, 2), 0.5))
    assert model.handover_jump(0.2) == 0.0
    assert model.handover_jump(0.0) == pytest.approx(2 * math.sqrt(0.41) / 3, rel=1e-6)
    assert model.hand_over(0.2) == 0.0 and model.k == 0.2
