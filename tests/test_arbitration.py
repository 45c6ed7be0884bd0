"""Per-state arbitration by an ensemble of critics: the bound, the weight, the acting rule, the REDQ target."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.arbitration import advantage_lower_bound, state_weight, subset_min, verdict
from sb3_supervised.common.blend import supervised_actor_loss

from .helpers import TINY, FixedLengthEnv, half_supervisor


def test_lower_bound_by_hand():
    q_learner = th.tensor([[3.0, 1.0], [5.0, 3.0]])  # 2 critics x 2 states
    q_supervisor = th.tensor([[1.0, 2.0], [1.0, 0.0]])
    # advantages: state 0: 2, 4 (mean 3, std 1); state 1: -1, 3 (mean 1, std 2)
    lower_bound, disagreement = advantage_lower_bound(q_learner, q_supervisor, margin=1.0)
    np.testing.assert_allclose(lower_bound.numpy(), [3 - 1, 1 - 2])
    np.testing.assert_allclose(disagreement.numpy(), [1, 2])
    found = verdict(th.tensor([3.0, 1.0]), th.tensor([1.0, 2.0]), margin=1.0)
    assert found.learner_better.tolist() == [True, False] and found.supervisor_better.tolist() == [False, False]


def test_state_weight_by_hand():
    """Four states: learner surely better, unsure with mean > 0, unsure with mean < 0, supervisor surely better."""
    found = verdict(th.tensor([2.0, 0.5, -0.5, -2.0]), th.ones(4), margin=1.0)
    assert found.learner_better.tolist() == [True, False, False, False]
    assert found.supervisor_better.tolist() == [False, False, False, True]
    np.testing.assert_allclose(state_weight(0.3, found).numpy(), [0.3, 0.3, 0.3, 1])  # 1 only where surely worse
    # where it is surely better the learner gets more than 1 - k: k · max(trust, k), k² with no trust left
    np.testing.assert_allclose(state_weight(0.3, found, takes_states=True).numpy(), [0.09, 0.3, 0.3, 1])
    np.testing.assert_allclose(state_weight(0.3, found, True, trust=0.5).numpy(), [0.15, 0.3, 0.3, 1])
    np.testing.assert_allclose(state_weight(0.3, found, True, trust=1.0).numpy(), [0.3, 0.3, 0.3, 1])


def test_subset_min():
    q = th.tensor([[4.0, 1.0, 3.0, 2.0]])
    assert subset_min(q, None).item() == 1.0
    th.manual_seed(0)
    picked = th.randperm(4)[:2]
    th.manual_seed(0)
    assert subset_min(q, 2).item() == q[0, picked].min().item()


def test_imitation_weights_mask_by_hand():
    learner = th.tensor([[1.0], [2.0], [3.0]], requires_grad=True)
    _, imitation = supervised_actor_loss(
        lambda o, a: a, th.zeros(3, 1), learner, th.zeros(3, 1), 0.5, 1.0, imitation_weights=th.tensor([1.0, 0.0, 1.0])
    )
    assert imitation.item() == pytest.approx(0.5 * (1 + 9) / 3)


class FakeEnsemble(th.nn.Module):
    """Three critics scoring ``Q_i(s, a) = c_i(s) * a_0``: by state, they agree or disagree on which action is better."""

    # per state t = s_0: the members' slopes. t=0: all +, t=1: mean + but split, t=2: all -
    SLOPES = th.tensor([[1.0, 1.1, 0.9], [3.0, -2.0, 0.5], [-1.0, -1.0, -1.0]])

    def forward(self, obs, actions):
        slopes = self.SLOPES[obs[:, 0].long()]
        return tuple((slopes[:, i] * actions[:, 0]).unsqueeze(1) for i in range(3))


def test_the_ensemble_judges_each_state():
    env = FixedLengthEnv()
    model = SupervisedTD3("MlpPolicy", env, supervisor=half_supervisor, ensemble_size=3, k=0.25, k_decay=0.0, seed=0,
                          **{**TINY, "preset": "adaptive"})  # fmt: skip
    assert len(model.critic.q_networks) == 3
    model.critic = FakeEnsemble()
    obs = np.array([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=np.float32)
    learner = np.array([[0.9, 0.0], [0.9, 0.0], [0.9, 0.0]], dtype=np.float32)  # scaled; the supervisor's is 0.5
    weight, found = model.state_weight(th.as_tensor(obs), th.full((3, 2), 0.5), th.as_tensor(learner))
    # advantage = slope * (0.9 - 0.5): state 0 agrees (+), state 1 has mean > 0 but a wide spread, state 2 agrees (-)
    assert found.learner_better.tolist() == [True, False, False] and found.supervisor_better.tolist() == [False, False, True]
    assert found.disagreement[1] > found.disagreement[0]
    # the supervisor acts only where surely better (state 2); full trust: k · max(trust, k) = k where the learner is
    assert model.trust == 1.0 and weight.tolist() == [0.25, 0.25, 1.0]
    # imitation is released only where the learner is surely better, whoever acts where the ensemble is unsure
    released = model.learner_surely_better(th.as_tensor(obs), th.full((3, 2), 0.5), th.as_tensor(learner))
    assert released.tolist() == [True, False, False]
    model.release_margin = 0.0  # the ensemble's mean: state 1's mean advantage is positive
    released = model.learner_surely_better(th.as_tensor(obs), th.full((3, 2), 0.5), th.as_tensor(learner))
    assert released.tolist() == [True, True, False]


def test_the_learner_acts_where_the_ensemble_is_unsure():
    """The default's rule at full trust, executed: w = k on states 0 (surely better) and 1 (unsure), 1 on state 2 only."""
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3,
                          k=0.25, k_decay=0.0, seed=0, **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.critic = FakeEnsemble()
    obs = np.array([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=np.float32)
    learner = np.array([[0.9, 0.0]] * 3, dtype=np.float32)
    model._last_obs, model.num_timesteps, model.n_envs = obs, 1_000, 3
    model.predict = lambda o, deterministic=False: (model.policy.unscale_action(learner), None)
    _, executed = model._sample_action(learning_starts=0, n_envs=3)
    np.testing.assert_allclose(executed[:2], 0.25 * 0.5 + 0.75 * learner[:2], atol=1e-6)
    np.testing.assert_allclose(executed[2], 0.5, atol=1e-6)
    logged = [model.supervision_state.close_steps(i) for i in range(3)]  # each env's episode: its own steps
    assert [means["supervisor_share"] for means in logged] == pytest.approx([0.25, 0.25, 1.0])
    # [LB > 0]: state 0 only, not every state the learner acts on
    assert [means["override_rate"] for means in logged] == [1.0, 0.0, 0.0]


@pytest.mark.parametrize("algo", [SupervisedTD3, SupervisedSAC])
def test_imitation_is_released_where_surely_better_not_where_the_learner_acts(algo, monkeypatch):
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5, k_decay=0.0, ensemble_size=3,
                 failure="terminated", seed=0, **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.learn(40)
    everywhere = lambda obs, sup, learner, k=None: (th.full((len(sup),), 0.5), None)  # noqa: E731
    monkeypatch.setattr(model, "state_weight", everywhere)  # the learner acts on every state
    monkeypatch.setattr(model, "learner_surely_better", lambda obs, sup, learner: th.arange(len(sup)) % 2 == 0)
    seen = []
    module = "sb3_supervised.common.supervised" if algo is SupervisedTD3 else "sb3_supervised.sac"
    original = supervised_actor_loss
    monkeypatch.setattr(
        f"{module}.supervised_actor_loss", lambda *a, **kw: seen.append(kw["imitation_weights"]) or original(*a, **kw)
    )
    model.train(gradient_steps=2, batch_size=8)  # TD3 updates the actor every second step
    # kept (weight 1) on the odd samples, where the learner acts but is not surely better
    assert seen and seen[-1].tolist() == [0.0, 1.0] * 4


def test_the_default_arbitrates_trains_and_logs(tmp_path):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5, k_decay=0.1, k_decay_every=2,
                          failure="negative_return", seed=0, **{**TINY, "preset": "adaptive"})  # fmt: skip
    assert (model.arbitration, model.release_confident, model.target_subset, model.release_margin) == (True, True, 2, None)
    assert len(model.critic.q_networks) == 5
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(60, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("supervision/supervisor_share", "supervision/override_rate", "supervision/disagreement"):
        assert key in header, key
    share = model.supervision_state.last_supervisor_share
    assert model.k <= share <= 1.0


def test_the_ensemble_is_loaded_at_its_size(tmp_path):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, **TINY)
    model.save(tmp_path / "model")
    with pytest.raises(ValueError, match=r"ensemble_size=5, but the saved model has 3 critics.*ensemble_size=3"):
        SupervisedTD3.load(tmp_path / "model", supervisor=half_supervisor, ensemble_size=5)


def test_the_ensemble_size_is_the_number_of_critics_or_refused(tmp_path):
    """ensemble_size never says 5 where the critic has 2: at load (given, or by a preset) and at construction."""
    plain = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **TINY)  # SB3's 2 critics
    plain.save(tmp_path / "plain")
    with pytest.raises(ValueError, match="ensemble_size=5, but the saved model has 2 critics"):
        SupervisedTD3.load(tmp_path / "plain", supervisor=half_supervisor, ensemble_size=5)
    with pytest.raises(ValueError, match=r"ensemble_size=5 \(preset 'adaptive'\), but the saved model has 2 critics"):
        SupervisedTD3.load(tmp_path / "plain", supervisor=half_supervisor, preset="adaptive")
    on_two = SupervisedTD3.load(tmp_path / "plain", supervisor=half_supervisor, preset="adaptive", ensemble_size=2)
    assert on_two.ensemble_size == on_two.critic.n_critics == 2 and on_two.arbitration
    with pytest.raises(ValueError, match=r"ensemble_size=5 and policy_kwargs\['n_critics'\]=2 ask for two ensembles"):
        SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=5,
                      **{**TINY, "policy_kwargs": dict(net_arch=[8], n_critics=2)})  # fmt: skip
    asked = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor,
                          **{**TINY, "preset": "adaptive", "policy_kwargs": dict(net_arch=[8], n_critics=3)})  # fmt: skip
    assert asked.ensemble_size == asked.critic.n_critics == 3  # the preset's 5 yields to the critics asked for


def test_under_the_default_the_learner_takes_the_states_where_it_is_surely_better():
    """
    preset="adaptive", with a supervisor whose record leaves no trust: w = k² on state 0 (surely better: k is no cap
    there), k on state 1 (unsure), 1 on state 2 (the supervisor surely better). With full trust, state 0 gets k.
    """
    from sb3_supervised.common.trust import SupervisorRecord

    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, k=0.25, k_decay=0.0,
                          seed=0, **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.critic = FakeEnsemble()
    obs3 = th.as_tensor(np.array([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=np.float32))
    weight, _ = model.state_weight(obs3, th.full((3, 2), 0.5), th.tensor([[0.9, 0.0]] * 3))
    assert model.trust == 1.0 and weight.tolist() == [0.25, 0.25, 1.0]
    model.supervision_state.record = SupervisorRecord(acted=20.0, failed=10.0)  # half its episodes failed
    assert model.trust == 0.0
    obs = np.array([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=np.float32)
    learner = np.array([[0.9, 0.0]] * 3, dtype=np.float32)
    model._last_obs, model.num_timesteps, model.n_envs = obs, 1_000, 3
    model.predict = lambda o, deterministic=False: (model.policy.unscale_action(learner), None)
    _, executed = model._sample_action(learning_starts=0, n_envs=3)
    np.testing.assert_allclose(executed[0], 0.0625 * 0.5 + 0.9375 * learner[0], atol=1e-6)
    np.testing.assert_allclose(executed[1], 0.25 * 0.5 + 0.75 * learner[1], atol=1e-6)
    np.testing.assert_allclose(executed[2], 0.5, atol=1e-6)
    logged = [model.supervision_state.close_steps(i) for i in range(3)]
    assert [means["supervisor_share"] for means in logged] == pytest.approx([0.0625, 0.25, 1.0])
    assert [means["override_rate"] for means in logged] == [1.0, 0.0, 0.0]
    assert [means["takeback_rate"] for means in logged] == [0.0, 0.0, 1.0]


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_the_critic_target_follows_the_per_state_weight_at_the_next_state(algo, monkeypatch):
    """y = r + γ (1 - d) Q'(s', w(s') μ_s(s') + (1 - w(s')) μ_a'(s')): with w(s') = 0 where the learner takes s'."""
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5, k_decay=0.0, seed=0,
                 **{**TINY, "preset": "adaptive", "learning_starts": 10_000})  # fmt: skip
    model.learn(20)
    seen = []
    module = "sb3_supervised.common.supervised" if algo is not SupervisedSAC else "sb3_supervised.sac"
    from sb3_supervised.common import blend as blend_module

    monkeypatch.setattr(f"{module}.blend", lambda w, s, a: seen.append(w) or blend_module.blend(w, s, a))
    weights = th.tensor([0.0, 0.5, 1.0, 0.0] * 4)
    monkeypatch.setattr(model, "state_weight", lambda obs, sup, learner, k=None: (weights, None))
    model.train(gradient_steps=1, batch_size=16)
    assert th.equal(seen[0], weights[:, None])  # the target's blend at s', not the global k
