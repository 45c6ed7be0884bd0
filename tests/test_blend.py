"""The blend and the three losses against values computed by hand."""

import numpy as np
import pytest
import torch as th

from sb3_supervised.common.blend import blend, imitation_loss, pioneer_loss, supervised_actor_loss


@pytest.mark.parametrize(
    "k, expected",
    [(0.0, [-0.5, 0.2]), (0.3, [0.3 * 1.0 + 0.7 * -0.5, 0.3 * -1.0 + 0.7 * 0.2]), (1.0, [1.0, -1.0])],
)
def test_blend_values(k, expected):
    supervisor, learner = np.array([1.0, -1.0]), np.array([-0.5, 0.2])
    np.testing.assert_allclose(blend(k, supervisor, learner), expected)
    np.testing.assert_allclose(blend(k, th.tensor(supervisor), th.tensor(learner)).numpy(), expected)


def test_imitation_loss_is_half_mean_squared_norm():
    learner = th.tensor([[1.0, 2.0], [0.0, 0.0]])
    supervisor = th.tensor([[0.0, 0.0], [3.0, 4.0]])
    # ||.||^2 = 5 and 25 -> 1/2 * mean = 7.5
    assert imitation_loss(learner, supervisor).item() == pytest.approx(7.5)


def test_pioneer_loss_by_hand():
    pioneer = th.tensor([[0.2, -0.4]])
    supervisor = th.tensor([[1.0, 0.0]])
    target = th.tensor([[0.5, 0.5]])
    k_next = 0.25
    combined = [0.25 * 1.0 + 0.75 * 0.2, 0.25 * 0.0 + 0.75 * -0.4]  # [0.4, -0.3]
    expected = 0.5 * ((combined[0] - 0.5) ** 2 + (combined[1] - 0.5) ** 2)
    assert pioneer_loss(pioneer, supervisor, target, k_next).item() == pytest.approx(expected)


@pytest.mark.parametrize("k, lam", [(0.0, 0.0), (0.3, 0.3), (0.7, 1.0), (1.0, 1.0)])
def test_actor_loss_and_gradient_on_a_linear_actor(k, lam):
    """Actor a = W s, critic Q(s, a) = w . a: the gradient is -(1-k) mean(w s^T) + lam mean((a - sup) s^T)."""
    rng = np.random.default_rng(0)
    obs = th.tensor(rng.normal(size=(5, 3)), dtype=th.float64)
    supervisor = th.tensor(rng.uniform(-1, 1, (5, 2)), dtype=th.float64)
    w = th.tensor([0.7, -1.3], dtype=th.float64)
    weight = th.tensor(rng.normal(size=(2, 3)), dtype=th.float64, requires_grad=True)
    learner = obs @ weight.T

    def q_value(_, action):
        return action @ w

    loss, imitation = supervised_actor_loss(q_value, obs, learner, supervisor, k, lam)
    loss.backward()

    a = (obs @ weight.T).detach()
    expected_loss = -(k * supervisor + (1 - k) * a) @ w
    expected_imitation = 0.5 * ((a - supervisor) ** 2).sum(1).mean()
    assert loss.item() == pytest.approx(expected_loss.mean().item() + lam * expected_imitation.item())
    assert imitation.item() == pytest.approx(expected_imitation.item())
    expected_grad = -(1 - k) * th.outer(w, obs.mean(0)) + lam * ((a - supervisor).T @ obs) / len(obs)
    np.testing.assert_allclose(weight.grad.numpy(), expected_grad.numpy(), rtol=1e-10, atol=1e-12)
