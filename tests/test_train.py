"""One gradient step of the supervised train() against the critic target and actor loss computed by hand."""

import numpy as np
import pytest
import torch as th
from torch.nn import functional as F

from sb3_supervised import SupervisedDDPG, SupervisedTD3

from .helpers import TINY, FixedLengthEnv


def obs_supervisor(obs: np.ndarray) -> np.ndarray:
    """Depends on the observation, so mu_s(s) and mu_s(s') differ (and the terminal one matters)."""
    return np.clip(np.stack([obs[:, 0] * 0.3 - 1.0, -obs[:, 1] * 0.2], axis=1), -2, 2).astype(np.float32)


def scaled(action_env_units: np.ndarray) -> np.ndarray:
    return action_env_units / 2.0  # the test env's Box is [-2, 2]


def filled_model(algo, k=0.3, **kwargs):
    params = {**TINY, "learning_starts": 10_000}
    model = algo(
        "MlpPolicy",
        FixedLengthEnv(length=7),
        supervisor=obs_supervisor,
        k=k,
        k_decay=0.0,
        use_pioneer=False,
        seed=3,
        **params,
        **kwargs,
    )
    model.learn(60)  # below learning_starts: the buffer fills, nothing trains
    return model


def test_buffer_stores_supervisor_actions_at_s_and_terminal_s_prime():
    model = filled_model(SupervisedDDPG)
    rb = model.replay_buffer
    n = rb.pos
    obs, next_obs = rb.observations[:n, 0], rb.next_observations[:n, 0]
    np.testing.assert_allclose(rb.supervisor_actions[:n, 0], scaled(obs_supervisor(obs)), atol=1e-6)
    np.testing.assert_allclose(rb.next_supervisor_actions[:n, 0], scaled(obs_supervisor(next_obs)), atol=1e-6)
    # terminal transitions: s' is the terminal observation (t = 7), not the reset one (t = 0)
    terminal = rb.dones[:n, 0] == 1
    assert terminal.sum() >= 8
    np.testing.assert_allclose(next_obs[terminal, 0], 7.0)


@pytest.mark.parametrize("algo, extra", [(SupervisedDDPG, {}), (SupervisedTD3, {"policy_delay": 1})])
@pytest.mark.parametrize("k, imitation_coef", [(0.3, "k"), (0.6, 2.0)])
def test_one_step_matches_hand_computed_target_and_actor_loss(algo, extra, k, imitation_coef):
    model = filled_model(algo, k=k, imitation_coef=imitation_coef, **extra)
    lam = k if imitation_coef == "k" else imitation_coef
    np.random.seed(123)
    th.manual_seed(7)
    data = model.replay_buffer.sample(16)
    with th.no_grad():
        noise = (
            data.actions.clone().normal_(0, model.target_policy_noise).clamp(-model.target_noise_clip, model.target_noise_clip)
        )
        next_action = (k * data.next_supervisor_actions + (1 - k) * model.actor_target(data.next_observations) + noise).clamp(
            -1, 1
        )
        next_q = th.min(th.cat(model.critic_target(data.next_observations, next_action), dim=1), dim=1, keepdim=True)[0]
        target = data.rewards + (1 - data.dones) * model.gamma * next_q
        expected_critic_loss = sum(F.mse_loss(q, target) for q in model.critic(data.observations, data.actions)).item()
        learner = model.actor(data.observations)
        combined = k * data.supervisor_actions + (1 - k) * learner
        imitation = 0.5 * ((learner - data.supervisor_actions) ** 2).sum(1).mean()
        expected_actor_loss = (-model.critic.q1_forward(data.observations, combined).mean() + lam * imitation).item()

    model.critic.optimizer.step = lambda *args, **kwargs: None  # keep the critic fixed for the actor check
    np.random.seed(123)
    th.manual_seed(7)
    model.train(gradient_steps=1, batch_size=16)
    logged = model.logger.name_to_value
    assert logged["train/critic_loss"] == pytest.approx(expected_critic_loss, rel=1e-5)
    assert logged["train/actor_loss"] == pytest.approx(expected_actor_loss, rel=1e-5)
    assert logged["train/imitation_loss"] == pytest.approx(imitation.item(), rel=1e-5)


def test_train_never_calls_the_supervisor():
    model = filled_model(SupervisedDDPG)

    def forbidden(obs):
        raise AssertionError("train() called the supervisor")

    model.supervisor.act = forbidden
    model.train(gradient_steps=3, batch_size=16)


def test_n_step_bootstraps_at_the_nth_next_state_with_its_supervisor_action():
    model = filled_model(SupervisedTD3, k=0.3, n_steps=3, gamma=0.9)
    model.learn(3, reset_num_timesteps=False)  # 63 steps: the buffer ends with an episode (SB3 cuts returns at its end)
    data = model.replay_buffer.sample(64)
    obs, next_obs = data.observations[:, 0].numpy(), data.next_observations[:, 0].numpy()
    steps = np.minimum(3, 7 - obs)  # FixedLengthEnv(length=7): s = t, the episode ends at t = 7
    np.testing.assert_allclose(next_obs, obs + steps)
    np.testing.assert_allclose(data.discounts[:, 0].numpy(), 0.9**steps, rtol=1e-6)
    np.testing.assert_allclose(data.rewards[:, 0].numpy(), (1 - 0.9**steps) / (1 - 0.9), rtol=1e-5)  # reward 1 per step
    np.testing.assert_allclose(
        data.next_supervisor_actions.numpy(), scaled(obs_supervisor(data.next_observations.numpy())), atol=1e-6
    )
    np.testing.assert_allclose(data.supervisor_actions.numpy(), scaled(obs_supervisor(data.observations.numpy())), atol=1e-6)
