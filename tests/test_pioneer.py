"""The pioneer buffer's return-threshold rule and the pioneer's fit."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.blend import blend
from sb3_supervised.common.pioneer import PioneerBuffer, mean_action, train_pioneer

from .helpers import TINY, FixedLengthEnv, half_supervisor


def episode(n, value=0.0):
    return np.full((n, 3), value), np.zeros((n, 2)), np.zeros((n, 2))


def test_threshold_rejects_low_returns():
    buffer = PioneerBuffer(capacity=100, threshold=50.0)
    assert not buffer.add_episode(49.9, *episode(10))
    assert buffer.add_episode(50.0, *episode(10))
    assert len(buffer) == 10 and buffer.threshold == 50.0


def test_full_buffer_keeps_the_best_episodes_and_raises_r_p():
    buffer = PioneerBuffer(capacity=30)
    for ret in (10.0, 40.0, 20.0):
        assert buffer.add_episode(ret, *episode(10))
    assert buffer.threshold == -np.inf  # not full yet
    assert buffer.add_episode(30.0, *episode(10))  # 40 transitions > 30: drop the 10-return episode
    assert sorted(buffer.returns) == [20.0, 30.0, 40.0] and buffer.threshold == 20.0
    assert not buffer.add_episode(15.0, *episode(10))  # below r_p
    assert buffer.add_episode(25.0, *episode(10))  # 40 transitions again: the 20-return episode goes
    assert sorted(buffer.returns) == [25.0, 30.0, 40.0] and buffer.threshold == 25.0
    # r_p never decreases
    history = [buffer.threshold]
    for ret in (26.0, 100.0, 27.0):
        buffer.add_episode(ret, *episode(10))
        history.append(buffer.threshold)
    assert history == sorted(history)


def test_an_episode_that_is_evicted_at_once_is_not_kept():
    buffer = PioneerBuffer(capacity=20)
    buffer.add_episode(50.0, *episode(10))
    buffer.add_episode(60.0, *episode(10))
    assert not buffer.add_episode(45.0, *episode(10))  # lowest of three: dropped at once
    assert sorted(buffer.returns) == [50.0, 60.0]


def test_pioneer_fits_the_next_blend():
    """After its fit, k' mu_s + (1 - k') mu_p reproduces the stored combined actions."""
    model = SupervisedDDPG(
        "MlpPolicy",
        FixedLengthEnv(),
        supervisor=half_supervisor,
        k_decay=0.0,
        pioneer_batch_size=16,
        pioneer_gradient_steps=0,
        seed=0,
        **TINY,
    )
    model.learn(40)
    obs, supervisor_action, target = (np.concatenate(c) for c in zip(*model.pioneer_buffer.episodes, strict=False))
    np.testing.assert_allclose(supervisor_action, 0.5)  # scaled half_supervisor
    k_next = 0.7

    def error():
        with th.no_grad():
            pioneer = model.pioneer(th.as_tensor(obs, dtype=th.float32))
        return (
            0.5 * ((blend(k_next, th.as_tensor(supervisor_action), pioneer) - th.as_tensor(target)) ** 2).sum(1).mean().item()
        )

    model.pioneer.load_state_dict(model.actor.state_dict())
    before = error()
    model.pioneer_gradient_steps = 300
    loss = model.refresh_pioneer(k_next)
    assert loss is not None
    assert error() < 0.2 * before


def noisy_model(**kwargs):
    from stable_baselines3.common.noise import NormalActionNoise

    noise = NormalActionNoise(np.zeros(2), 0.3 * np.ones(2))
    return SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.5, k_decay=0.0, action_noise=noise,
                          pioneer_batch_size=16, seed=0, **{**TINY, "learning_starts": 1000, **kwargs})  # fmt: skip


def test_pioneer_buffer_keeps_the_noise_free_blend():
    model = noisy_model()
    model.learn(20)  # 4 episodes of 5
    kept = np.concatenate([a for _, _, a in model.pioneer_buffer.episodes])
    executed = model.replay_buffer.actions[:20, 0]
    learner = model.policy.scale_action(model.predict(model.replay_buffer.observations[:20, 0], deterministic=True)[0])
    blend_without_noise = 0.5 * 0.5 + 0.5 * learner  # no training yet (learning_starts): the actor is the one that acted
    np.testing.assert_allclose(kept, blend_without_noise, atol=1e-6)
    assert not np.allclose(executed, blend_without_noise, atol=1e-3)  # the two differ by the noise


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedSAC])
def test_pioneer_learning_rate_is_its_own_or_the_actors(algo, tmp_path):
    def schedule(progress: float) -> float:
        return 1e-3 * progress  # the actor's rate falls as training goes

    kwargs = {**TINY, "learning_rate": schedule, "failure": "terminated", "k_decay": 0.0, "seed": 0}
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, pioneer_learning_rate=3e-5, **kwargs)
    model.learn(60)
    actor_lr = model.actor.optimizer.param_groups[0]["lr"]
    assert actor_lr < 1e-3 and model.pioneer.optimizer.param_groups[0]["lr"] == 3e-5
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=FixedLengthEnv(), supervisor=half_supervisor, pioneer_learning_rate=1e-5)
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.pioneer.optimizer.param_groups[0]["lr"] == 1e-5
    follows = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **kwargs)
    follows.learn(60)
    assert follows.pioneer.optimizer.param_groups[0]["lr"] == follows.actor.optimizer.param_groups[0]["lr"] < 1e-3


class LinearExtractor(BaseFeaturesExtractor):
    """A features extractor with weights, so that sharing it between actor and critic matters."""

    def __init__(self, observation_space, features_dim: int = 4):
        super().__init__(observation_space, features_dim)
        self.linear = th.nn.Linear(observation_space.shape[0], features_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.relu(self.linear(observations))


@pytest.mark.parametrize("algo", [SupervisedTD3, SupervisedSAC])
def test_a_hand_over_leaves_a_shared_features_extractor_and_the_critic_alone(algo):
    """share_features_extractor=True: the actor's extractor is the critic's; the pioneer fits its head only."""
    policy_kwargs = dict(net_arch=[8], features_extractor_class=LinearExtractor, share_features_extractor=True)
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay=0.0, seed=0,
                 pioneer_batch_size=16, **{**TINY, "policy_kwargs": policy_kwargs, "learning_starts": 10})  # fmt: skip
    assert model.critic.features_extractor is model.actor.features_extractor
    model.learn(60)
    obs = th.as_tensor(np.random.default_rng(0).normal(size=(32, 3)), dtype=th.float32)
    actions = th.zeros(32, 2)
    with th.no_grad():
        q_before = th.cat(model.critic(obs, actions), dim=1)
    assert model.refresh_pioneer(0.5) is not None  # fitted
    model.hand_over(0.5)
    with th.no_grad():
        th.testing.assert_close(th.cat(model.critic(obs, actions), dim=1), q_before, rtol=0, atol=0)
        th.testing.assert_close(mean_action(model.actor, obs), mean_action(model.pioneer, obs))  # the pioneer acts


def _zero(module: th.nn.Module) -> None:
    """Every weight and bias 0: the actor's tanh output is 0 in every state."""
    with th.no_grad():
        for parameter in module.parameters():
            parameter.zero_()


def _buffer(n: int, value: float, target: float) -> PioneerBuffer:
    """``R_p`` of n states ``(value, value, value)``, μ_s = 0.5 (scaled) and target ``target`` in both dimensions."""
    buffer = PioneerBuffer(capacity=n)
    buffer.add_episode(0.0, np.full((n, 3), value, dtype=np.float32), np.full((n, 2), 0.5), np.full((n, 2), target))
    return buffer


def test_the_papers_jump_and_pioneer_loss_by_hand():
    """
    The paper (w = k everywhere), μ_s = 0.5, μ_a = 0: at k 0.8 -> 0.5 with a pioneer at 0.2 the blend goes from
    0.8 · 0.5 = 0.4 to 0.5 · 0.5 + 0.5 · 0.2 = 0.35 in both dimensions, a jump of 0.05 · sqrt(2). The fit's first
    loss at k' = 0.8 towards a target of 0.3: ½ · 2 · (0.8 · 0.5 - 0.3)² = 0.01.
    """
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.8, k_decay=0.0, seed=0,
                           pioneer_batch_size=16, pioneer_gradient_steps=1, **TINY)  # fmt: skip
    model.learn(20)
    _zero(model.actor)
    _zero(model.pioneer)
    with th.no_grad():
        model.pioneer.mu[-2].bias.fill_(float(np.arctanh(0.2)))
    assert model.handover_jump(0.5) == pytest.approx(0.05 * np.sqrt(2), rel=1e-5)
    model.pioneer_buffer = _buffer(16, 0.0, 0.3)
    fit = model.refresh_pioneer(0.8)
    assert fit is not None and fit.first == pytest.approx(0.01, rel=1e-5)


def test_refresh_pioneer_fits_at_the_weights_that_will_act():
    """
    Under the arbitration the fit weighs each state with ``w'(s)``, the weight at k' of the ensemble's verdict on the
    current learner: here one that gives state 0 the weight 0.3 at k' = 0.8 (μ_s = 0.5, μ_p = μ_a = 0, target 0.3):
    ½ · 2 · (0.3 · 0.5 - 0.3)² = 0.0225 (the global k' gave 0.01), asked at k' with the learner's action.
    """
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, k=1.0, k_decay=0.0,
                          seed=0, pioneer_batch_size=16, pioneer_gradient_steps=1,
                          **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.learn(20)
    _zero(model.actor)
    asked = []

    def state_weight(obs, supervisor_action, learner_action, k, deterministic=False):
        asked.append((k, learner_action))
        return th.where(obs[:, 0] == 0, 0.3, 1.0), None

    model.state_weight = state_weight
    model.pioneer_buffer = _buffer(16, 0.0, 0.3)
    fit = model.refresh_pioneer(0.8)
    assert fit is not None and fit.first == pytest.approx(0.0225, rel=1e-5)
    assert asked and all(k == 0.8 and th.equal(action, th.zeros(16, 2)) for k, action in asked)


def test_the_pioneer_fits_a_per_state_weight_where_the_learner_has_a_share():
    """
    With ``w'(s)`` fixed per state (0.3, 0.6, 1, 0 at states 0-3), the fitted pioneer's ``w' μ_s + (1 - w') μ_p``
    reproduces each target ``w' μ_s + (1 - w') p`` where w' < 1; at w' = 1 (state 2) the pioneer has no say.
    """
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0,
                           **{**TINY, "policy_kwargs": dict(net_arch=[32, 32])})  # fmt: skip
    weight = th.tensor([0.3, 0.6, 1.0, 0.0])
    p = th.tensor([[0.2, -0.4], [-0.3, 0.1], [0.0, 0.0], [0.6, 0.4]])
    states = th.arange(4.0).repeat_interleave(8)
    supervisor = th.full((32, 2), 0.5)
    w = weight[states.long()].unsqueeze(1)
    target = w * supervisor + (1 - w) * p[states.long()]
    target[states == 2] = 0.9  # not the supervisor's: no pioneer reaches it at w' = 1
    buffer = PioneerBuffer(capacity=32)
    buffer.add_episode(0.0, states.unsqueeze(1).repeat(1, 3).numpy(), supervisor.numpy(), target.numpy())
    np.random.seed(0)
    fit = train_pioneer(model.pioneer, buffer, 0.5, 1500, 32, th.as_tensor, lambda obs: obs,
                        lambda obs, _: weight[obs[:, 0].long()].unsqueeze(1))  # fmt: skip
    with th.no_grad():
        reached = w * supervisor + (1 - w) * model.pioneer(states.unsqueeze(1).repeat(1, 3))
    error = (reached - target).norm(dim=1)
    assert fit is not None and fit.last < fit.first
    assert error[states != 2].max() < 0.02
    assert error[states == 2].min() == pytest.approx(np.sqrt(2) * 0.4, rel=1e-5)
