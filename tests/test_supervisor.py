"""Every supervisor form resolves to the same controller; a saved zip loads as its policy alone, touching no RNG."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic
from sb3_contrib import TQC
from stable_baselines3 import DDPG, PPO, SAC, TD3

from sb3_supervised import SupervisedDDPG, Supervisor, load_supervisor
from sb3_supervised.common.controllers import lunar_lander
import random

import torch as th

from sb3_supervised.common.supervisor import load_policy


def test_builtin_lunar_lander_matches_gymnasium_heuristic():
    env = gym.make("LunarLanderContinuous-v3")
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.5, 1.5, (200, 8)).astype(np.float32)
    states[:, 6:] = rng.integers(0, 2, (200, 2))
    expected = np.stack([heuristic(env, s) for s in states])
    np.testing.assert_allclose(lunar_lander(states), expected, atol=1e-6)
    supervisor = load_supervisor("builtin:lunar_lander", env.observation_space, env.action_space)
    np.testing.assert_allclose(supervisor(states), expected, atol=1e-6)


def test_builtin_lunar_lander_lands():
    env = gym.make("LunarLanderContinuous-v3")
    returns = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(lunar_lander(obs[None])[0])
            total += reward
            done = terminated or truncated
        returns.append(total)
    assert min(returns) > 200, returns


@pytest.fixture(scope="module")
def pendulum_models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    paths = {}
    for algo in (TD3, DDPG, SAC, TQC):
        model = algo("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]), learning_starts=10, seed=0)
        model.learn(20)
        paths[algo] = (model, str(folder / algo.__name__))
        model.save(paths[algo][1])
    return paths


@pytest.mark.parametrize("algo", [TD3, DDPG, SAC, TQC])
def test_saved_zip_is_loaded_as_its_policy(pendulum_models, algo):
    model, path = pendulum_models[algo]
    assert type(load_policy(path + ".zip")) is type(model.policy)
    env = gym.make("Pendulum-v1")
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 3)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    for spec in (path, path + ".zip"):
        supervisor = load_supervisor(spec, env.observation_space, env.action_space)
        assert supervisor.spec == spec
        np.testing.assert_allclose(supervisor(obs), expected, atol=1e-6)


@pytest.mark.parametrize("use_sde", [False, True])
def test_an_on_policy_zip_supervises_the_default(tmp_path, use_sde):
    """A PPO policy trained last year (its Gaussian's mean, clipped to the bounds, as PPO's predict gives it)."""
    ppo = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=32, n_epochs=1, use_sde=use_sde, seed=0)
    ppo.learn(64)
    ppo.save(tmp_path / "ppo")
    model = SupervisedDDPG("MlpPolicy", "Pendulum-v1", supervisor=str(tmp_path / "ppo.zip"), learning_starts=20, seed=0)
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 3)).astype(np.float32)
    np.testing.assert_allclose(model.supervisor(obs), ppo.predict(obs, deterministic=True)[0], atol=1e-6)
    model.learn(40)  # the default with it: warm-up, then training
    assert model.num_timesteps == 40


def test_model_policy_and_callable_forms(pendulum_models):
    model, _ = pendulum_models[TD3]
    env = gym.make("Pendulum-v1")
    obs = np.random.default_rng(1).uniform(-1, 1, (4, 3)).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    for spec in (
        model,
        model.policy,
        lambda o: model.predict(o, deterministic=True)[0],
        Supervisor(lambda o: model.predict(o, deterministic=True)[0]),
    ):
        np.testing.assert_allclose(load_supervisor(spec, env.observation_space, env.action_space)(obs), expected, atol=1e-6)


def test_supervised_model_as_the_next_supervisor(tmp_path):
    """The paper: a learned policy can in turn supervise the next one."""
    first = SupervisedDDPG(
        "MlpPolicy",
        "Pendulum-v1",
        supervisor=lambda o: np.zeros((len(o), 1), np.float32),
        policy_kwargs=dict(net_arch=[8]),
        learning_starts=10,
    )
    first.learn(20)
    first.save(tmp_path / "first")
    second = SupervisedDDPG(
        "MlpPolicy", "Pendulum-v1", supervisor=str(tmp_path / "first.zip"), policy_kwargs=dict(net_arch=[8])
    )
    obs = np.zeros((1, 3), np.float32)
    np.testing.assert_allclose(second.supervisor(obs), first.predict(obs, deterministic=True)[0], atol=1e-6)


def test_not_a_supervisor():
    with pytest.raises(TypeError, match="Cannot use int as a supervisor"):
        load_supervisor(3)


def global_rng_draws() -> tuple:
    return random.random(), np.random.rand(), th.rand(1).item()


@pytest.mark.parametrize("algo", [TD3, SAC])
def test_loading_a_zip_touches_no_rng(pendulum_models, algo):
    """SB3's ``Algorithm.load`` re-seeds the global RNGs with the saved seed (0 here): a supervisor must not."""
    _, path = pendulum_models[algo]
    random.seed(123), np.random.seed(123), th.manual_seed(123)
    expected = global_rng_draws()
    random.seed(123), np.random.seed(123), th.manual_seed(123)
    load_supervisor(path)
    assert global_rng_draws() == expected


def test_an_in_memory_model_trained_under_vec_normalize_gets_its_statistics():
    """A model passed as supervisor= acts on raw observations normalised by its own VecNormalize, frozen."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), norm_reward=False)
    trained = TD3("MlpPolicy", venv, policy_kwargs=dict(net_arch=[8]), learning_starts=10, seed=0).learn(60)
    assert np.abs(venv.obs_rms.mean).max() > 0.05  # statistics far from the identity
    supervisor = load_supervisor(trained, gym.make("Pendulum-v1"))
    raw = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -2.0]], dtype=np.float32)
    expected, _ = trained.predict(venv.normalize_obs(raw), deterministic=True)
    np.testing.assert_allclose(supervisor(raw), expected, atol=1e-6)
    mean_before = venv.obs_rms.mean.copy()
    trained.learn(50)  # the supervisor is fixed: its statistics do not follow the model's further training
    assert not np.allclose(venv.obs_rms.mean, mean_before)
    np.testing.assert_allclose(supervisor.obs_normalizer.obs_rms.mean, mean_before)
