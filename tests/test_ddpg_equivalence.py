"""With k = 0, imitation_coef = 0 and no pioneer, SupervisedDDPG is SB3's DDPG, bit for bit."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.noise import NormalActionNoise

from sb3_supervised import SupervisedDDPG, SupervisedTD3


def pendulum_supervisor(obs: np.ndarray) -> np.ndarray:
    return np.clip(-2.0 * obs[:, 2:3], -2, 2).astype(np.float32)


@pytest.fixture(scope="module")
def zip_supervisor(tmp_path_factory) -> str:
    """A saved TD3 (seed 0): loading it through SB3's ``TD3.load`` would re-seed every RNG with 0."""
    path = tmp_path_factory.mktemp("supervisor") / "td3.zip"
    TD3("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]), seed=0).save(path)
    return str(path)


@pytest.mark.parametrize("ours, theirs", [(SupervisedDDPG, DDPG), (SupervisedTD3, TD3)])
@pytest.mark.parametrize("supervisor", ["callable", "zip"])
def test_same_parameters_as_sb3_after_the_same_steps(ours, theirs, supervisor, zip_supervisor):
    common = dict(
        policy_kwargs=dict(net_arch=[16, 16]),
        learning_starts=50,
        batch_size=32,
        seed=5,
        action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
    )
    # one after the other: construction seeds the global RNGs that learn() then draws from
    reference = theirs("MlpPolicy", "Pendulum-v1", **common).learn(450)  # 2 episodes of 200 steps and part of a third
    common["action_noise"] = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    spec = pendulum_supervisor if supervisor == "callable" else zip_supervisor
    model = ours("MlpPolicy", "Pendulum-v1", supervisor=spec, k=0.0, imitation_coef=0.0, use_pioneer=False, **common)
    model.learn(450)
    assert model.num_timesteps == reference.num_timesteps == 450
    ref_params, params = reference.policy.state_dict(), model.policy.state_dict()
    assert ref_params.keys() == params.keys()
    for name in ref_params:
        assert th.equal(ref_params[name], params[name]), name
    np.testing.assert_array_equal(model.replay_buffer.actions[:450], reference.replay_buffer.actions[:450])


@pytest.mark.parametrize("ours, theirs", [(SupervisedDDPG, DDPG), (SupervisedTD3, TD3)])
def test_n_step_returns_as_sb3_at_k_zero(ours, theirs):
    common = dict(policy_kwargs=dict(net_arch=[16, 16]), learning_starts=50, batch_size=32, seed=5, n_steps=3)
    reference = theirs("MlpPolicy", "Pendulum-v1", **common).learn(300)
    model = ours(
        "MlpPolicy", "Pendulum-v1", supervisor=pendulum_supervisor, k=0.0, imitation_coef=0.0, use_pioneer=False, **common
    )
    model.learn(300)
    assert type(reference.replay_buffer).__name__ == "NStepReplayBuffer"
    assert model.replay_buffer.n_steps == 3 and model.replay_buffer.gamma == model.gamma
    for name, value in reference.policy.state_dict().items():
        assert th.equal(value, model.policy.state_dict()[name]), name
