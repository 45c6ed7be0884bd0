"""The default's actor loss checked by value (normalised Q, lambda >= 1, the release), and the pioneer fitted at the
next k, on normalised observations under VecNormalize."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_supervised import SupervisedDDPG, SupervisedTD3

from .helpers import TINY, FixedLengthEnv, half_supervisor

DEFAULT = {**TINY, "preset": "adaptive"}


def obs_supervisor(obs: np.ndarray) -> np.ndarray:
    return np.clip(np.stack([np.sin(obs[:, 0]), -0.5 * np.cos(obs[:, 1])], axis=1) * 2, -2, 2).astype(np.float32)


@pytest.mark.parametrize("algo, extra", [(SupervisedDDPG, {}), (SupervisedTD3, {"policy_delay": 1})])
def test_actor_loss_of_the_default_by_hand(algo, extra):
    env = FixedLengthEnv(length=7)
    model = algo("MlpPolicy", env, supervisor=obs_supervisor, k=0.5, k_decay=0.0, use_pioneer=False, seed=3,
                 **{**DEFAULT, "learning_starts": 10_000}, **extra)  # fmt: skip
    assert model.preset == "adaptive" and model.imitation_lambda == 1.0  # lambda = max(k, 1) while k > 0
    model.learn(60)
    np.random.seed(123)
    th.manual_seed(7)
    data = model.replay_buffer.sample(16)
    with th.no_grad():
        learner = model.actor(data.observations)
        combined = 0.5 * data.supervisor_actions + 0.5 * learner
        q = model.critic.q1_forward(data.observations, combined)
        # imitate where the ensemble is not sure the learner is better: mean_i D_i - (2 trust - 1) std_i D_i <= 0
        advantage = th.cat(model.critic(data.observations, learner), 1) - th.cat(
            model.critic(data.observations, data.supervisor_actions), 1
        )
        margin = 2 * model.trust - 1
        mask = (advantage.mean(1) - margin * advantage.std(1, unbiased=False) <= 0).float()
        squared = ((learner - data.supervisor_actions) ** 2).sum(1)
        expected = (-q.mean() / q.abs().mean() + 1.0 * 0.5 * (mask * squared).mean()).item()
    # each mechanism must matter on this batch, or the check would not see it removed
    assert 0 < mask.sum() < 16, mask
    assert abs(q.abs().mean().item() - 1.0) > 0.05
    model.critic.optimizer.step = lambda *args, **kwargs: None
    np.random.seed(123)
    th.manual_seed(7)
    model.train(gradient_steps=1, batch_size=16)
    assert model.logger.name_to_value["train/actor_loss"] == pytest.approx(expected, rel=1e-5)


def test_pioneer_is_fitted_at_the_next_k():
    model = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, failure="negative_return", seed=0, **TINY
    )
    fitted_at = []
    refresh = model.refresh_pioneer

    def spy(k_next):
        fitted_at.append((model.k, k_next))
        return refresh(k_next)

    model.refresh_pioneer = spy
    model.learn(40)  # 8 episodes: decays after the 4th and the 8th (k_decay 0.06 every 4)
    assert fitted_at == [(1.0, pytest.approx(0.94)), (pytest.approx(0.94), pytest.approx(0.94**2))]
    assert model.k == pytest.approx(0.94**2)


def test_pioneer_sees_normalised_observations_under_vec_normalize():
    offset = 1000.0
    venv = VecNormalize(make_vec_env(lambda: FixedLengthEnv(length=4, offset=offset), n_envs=2), clip_obs=1e6)
    model = SupervisedDDPG("MlpPolicy", venv, supervisor=half_supervisor, failure="negative_return", pioneer_batch_size=8,
                           pioneer_gradient_steps=3, seed=0, **TINY)  # fmt: skip
    seen = []
    forward = model.pioneer.forward
    model.pioneer.forward = lambda obs: (seen.append(obs.detach().numpy().copy()), forward(obs))[1]
    model.learn(40)  # 20 episodes over 2 envs: decays after 4, 8, ...
    assert model.supervision_state.handovers >= 2 and len(seen) >= 6  # the schedule fitted it
    raw = np.concatenate([obs for obs, _, _ in model.pioneer_buffer.episodes])
    assert raw.min() >= offset  # R_p keeps raw observations
    seen.clear()
    model.refresh_pioneer(0.5)  # one more fit, under today's statistics
    normalised = venv.normalize_obs(raw)
    assert len(seen) == 3
    for batch in seen:
        assert np.abs(batch).max() < 10
        distances = np.abs(batch[:, None, :] - normalised[None, :, :]).max(axis=2).min(axis=1)
        np.testing.assert_allclose(distances, 0.0, atol=1e-5)
