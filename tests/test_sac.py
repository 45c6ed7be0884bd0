"""SupervisedSAC: SB3's SAC bit for bit at k = 0, one gradient step by hand, the schedule and save/load."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from torch.nn import functional as F

from sb3_supervised import CombinedPolicy, SupervisedSAC

from .helpers import TINY, FixedLengthEnv, half_supervisor


def pendulum_supervisor(obs: np.ndarray) -> np.ndarray:
    return np.clip(-2.0 * obs[:, 2:3], -2, 2).astype(np.float32)


@pytest.mark.parametrize(
    "settings",
    [dict(n_steps=1), dict(n_steps=3), dict(use_sde=True, use_sde_at_warmup=True)],
    ids=["1-step", "3-step", "gSDE"],
)
def test_same_parameters_as_sb3_sac_at_k_zero(settings):
    """gSDE at warm-up: SB3 samples from the policy, not uniformly, during learning_starts."""
    common = dict(policy_kwargs=dict(net_arch=[16, 16]), learning_starts=50, batch_size=32, seed=5, **settings)
    reference = SAC("MlpPolicy", "Pendulum-v1", **common).learn(300)
    model = SupervisedSAC(
        "MlpPolicy", "Pendulum-v1", supervisor=pendulum_supervisor, k=0.0, imitation_coef=0.0, use_pioneer=False, **common
    )
    model.learn(300)
    for name, value in reference.policy.state_dict().items():
        assert th.equal(value, model.policy.state_dict()[name]), name
    np.testing.assert_array_equal(model.replay_buffer.actions[:300], reference.replay_buffer.actions[:300])


def obs_supervisor(obs: np.ndarray) -> np.ndarray:
    return np.clip(np.stack([obs[:, 0] * 0.3 - 1.0, -obs[:, 1] * 0.2], axis=1), -2, 2).astype(np.float32)


@pytest.mark.parametrize("normalize_q", [False, True])
def test_one_step_by_hand(normalize_q):
    """With normalize_q (the default's setting) the entropy term is divided by mean |Q| too: α weighs entropy against Q."""
    k = 0.4
    params = {**TINY, "learning_starts": 10_000}
    model = SupervisedSAC(
        "MlpPolicy",
        FixedLengthEnv(length=7),
        supervisor=obs_supervisor,
        k=k,
        k_decay=0.0,
        use_pioneer=False,
        ent_coef=0.1,
        seed=3,
        **params,
    )
    model.normalize_q = normalize_q  # the paper's lambda = k, with or without the default's normalised Q term
    model.learn(60)
    # train()'s draws, in its order: the minibatch, the actor's action at s, then at s'
    th.manual_seed(7), np.random.seed(123)
    data = model.replay_buffer.sample(16)
    a, logp = model.actor.action_log_prob(data.observations)
    with th.no_grad():
        next_a, next_logp = model.actor.action_log_prob(data.next_observations)
        next_combined = k * data.next_supervisor_actions + (1 - k) * next_a
        next_q = th.min(th.cat(model.critic_target(data.next_observations, next_combined), 1), 1, keepdim=True)[0]
        target = data.rewards + (1 - data.dones) * model.gamma * (next_q - 0.1 * next_logp.reshape(-1, 1))
        expected_critic = 0.5 * sum(F.mse_loss(q, target) for q in model.critic(data.observations, data.actions)).item()
        q_pi = th.min(th.cat(model.critic(data.observations, k * data.supervisor_actions + (1 - k) * a), 1), 1, keepdim=True)[
            0
        ]
        mean = model.actor(data.observations, deterministic=True)
        imitation = 0.5 * ((mean - data.supervisor_actions) ** 2).sum(1).mean()
        scale = q_pi.abs().mean() if normalize_q else 1.0
        expected_actor = ((0.1 * logp.reshape(-1, 1) - q_pi).mean() / scale + k * imitation).item()  # paper: lambda = k
    model.critic.optimizer.step = lambda *args, **kwargs: None  # the critic stays as it was for the actor check
    th.manual_seed(7), np.random.seed(123)
    model.train(gradient_steps=1, batch_size=16)
    logged = model.logger.name_to_value
    assert logged["train/critic_loss"] == pytest.approx(expected_critic, rel=1e-5)
    assert logged["train/actor_loss"] == pytest.approx(expected_actor, rel=1e-5)
    assert logged["train/imitation_loss"] == pytest.approx(imitation.item(), rel=1e-5)


def test_schedule_pioneer_and_save_load(tmp_path):
    model = SupervisedSAC("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay=0.1, k_decay_every=2,
                          pioneer_batch_size=8, seed=0, **TINY)  # fmt: skip
    model.learn(42)
    assert model.supervision_state.handovers == 4 and model.k == pytest.approx(0.9**4)
    assert CombinedPolicy(model).predict(np.zeros(3, np.float32))[0].shape == (2,)
    model.save(tmp_path / "sac")
    loaded = SupervisedSAC.load(tmp_path / "sac", env=FixedLengthEnv(), supervisor=half_supervisor)
    assert loaded.k == model.k and loaded.supervision_state == model.supervision_state
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.supervision_state.handovers == 6
