"""The batched critic ensemble: each member is an MLP of its own, and the models build, save and reload it."""

from unittest import mock

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from torch import nn

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.arbitration import subset_min, target_min
from sb3_supervised.common.ensemble import BatchedLinear, EnsembleCritic

from .helpers import TINY, FixedLengthEnv, half_supervisor


def member_as_mlp(critic: EnsembleCritic, index: int) -> nn.Sequential:
    """Member ``index`` copied into ``nn.Linear`` layers: the reference the batched evaluation must match."""
    layers: list[nn.Module] = []
    for layer in critic.layers:
        linear = nn.Linear(layer.weight.shape[1], layer.weight.shape[2])
        with th.no_grad():
            linear.weight.copy_(layer.weight[index].T)
            linear.bias.copy_(layer.bias[index, 0])
        layers += [linear, nn.ReLU()]
    return nn.Sequential(*layers[:-1])


def make_critic(n: int = 4) -> EnsembleCritic:
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=n, **TINY)
    assert isinstance(model.critic, EnsembleCritic)
    return model.critic


def test_each_member_is_an_mlp_of_its_own():
    th.manual_seed(0)
    critic = make_critic(4)
    obs, actions = th.randn(7, 3), th.rand(7, 2) * 2 - 1
    x = th.cat([obs, actions], dim=1)
    expected = th.cat([member_as_mlp(critic, i)(x) for i in range(4)], dim=1)  # (batch, members)
    np.testing.assert_allclose(th.cat(critic(obs, actions), dim=1).detach(), expected.detach(), atol=1e-6)
    np.testing.assert_allclose(critic.all_q(obs, actions).detach(), expected.T.detach(), atol=1e-6)
    np.testing.assert_allclose(critic.q1_forward(obs, actions).detach(), expected[:, :1].detach(), atol=1e-6)
    np.testing.assert_allclose(critic.q_networks[2](x).detach(), expected[:, 2:3].detach(), atol=1e-6)
    assert not th.allclose(expected[:, 0], expected[:, 1])  # members start apart


def test_a_members_loss_moves_only_that_member():
    critic = make_critic(3)
    critic(th.randn(5, 3), th.zeros(5, 2))[1].sum().backward()
    for layer in critic.layers:
        assert layer.weight.grad[0].abs().sum() == 0 and layer.weight.grad[2].abs().sum() == 0
        assert layer.weight.grad[1].abs().sum() > 0


def test_members_are_initialised_as_linear_layers():
    th.manual_seed(0)
    layer = BatchedLinear(64, 16, 8)
    bound = 1 / np.sqrt(16)
    assert layer.weight.abs().max() <= bound and layer.bias.abs().max() <= bound
    linear = nn.Linear(16, 8)  # U(-bound, bound): std bound / sqrt(3)
    assert layer.weight.std().item() == pytest.approx(linear.weight.std().item(), rel=0.15)
    assert layer.weight.std().item() == pytest.approx(bound / np.sqrt(3), rel=0.05)


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_ensemble_size_builds_it_and_it_reloads(algo, tmp_path):
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, k=0.5,
                 failure="terminated", seed=0, **TINY)  # fmt: skip
    assert isinstance(model.critic, EnsembleCritic) and isinstance(model.critic_target, EnsembleCritic)
    assert model.critic.n_critics == 3 and len(model.critic.q_networks) == 3
    model.learn(40)
    obs, actions = th.randn(4, 3), th.zeros(4, 2)
    before = model.critic.all_q(obs, actions)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=FixedLengthEnv(), supervisor=half_supervisor)
    assert isinstance(loaded.critic, EnsembleCritic)
    th.testing.assert_close(loaded.critic.all_q(obs, actions), before)
    loaded.learn(20)


@pytest.mark.parametrize("algo", [SupervisedTD3, SupervisedSAC])
def test_without_ensemble_size_the_critic_is_sb3s(algo):
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **TINY)
    assert type(model.critic) is ContinuousCritic
    four = {**TINY, "policy_kwargs": dict(net_arch=[8, 8], n_critics=4)}
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **four)
    assert type(model.critic) is ContinuousCritic and model.critic.n_critics == 4


def test_target_min_evaluates_the_members_subset_min_would_pick():
    critic = make_critic(5)
    obs, actions = th.randn(6, 3), th.rand(6, 2)
    with th.no_grad():
        th.manual_seed(3)
        full = subset_min(th.cat(critic(obs, actions), dim=1), 2)  # all five evaluated, two drawn
        th.manual_seed(3)
        batched = target_min(critic, obs, actions, 2)  # only the two drawn evaluated
        th.manual_seed(3)
        picked = th.randperm(5)[:2]
    th.testing.assert_close(batched, full)
    expected = th.cat([member_as_mlp(critic, int(i))(th.cat([obs, actions], dim=1)) for i in picked], dim=1).min(dim=1)[0]
    th.testing.assert_close(batched[:, 0], expected.detach())
    assert batched.shape == (6, 1)
    th.testing.assert_close(
        target_min(critic, obs, actions, None), th.cat(critic(obs, actions), dim=1).min(dim=1, keepdim=True)[0]
    )


def test_at_k_zero_the_critic_ensemble_stays():
    """Documented: the hand-over mechanisms stop at k = 0, the ensemble (the critic) and its REDQ target do not."""
    model = SupervisedTD3(
        "MlpPolicy",
        FixedLengthEnv(),
        supervisor=half_supervisor,
        ensemble_size=4,
        k=0.0,
        seed=0,
        **{**TINY, "preset": "adaptive"},
    )  # fmt: skip  (the default's target: 2 members drawn)
    drawn = []
    original = th.randperm
    with mock.patch("sb3_supervised.common.arbitration.th.randperm", lambda n, **kw: drawn.append(n) or original(n, **kw)):
        model.learn(40)
    assert model.critic.n_critics == 4 and drawn and set(drawn) == {4}  # each target drew 2 of the 4 members
