"""The built-in supervisors: they resolve, fit their env, are deterministic, and score about what their
docstrings state (measured over 100 episodes by python -m sb3_supervised.experiments supervisors; checked here on a few)."""

import os

import gymnasium as gym
import numpy as np
import pytest
import torch

from sb3_supervised.common.controllers import BUILTIN_MODELS, BUILTIN_SUPERVISORS
from sb3_supervised.common.supervisor import load_supervisor, load_supervisor_for_env

ENVS = {
    "lunar_lander": "LunarLanderContinuous-v3",
    "lunar_lander_weak": "LunarLanderContinuous-v3",
    "pendulum": "Pendulum-v1",
    "inverted_pendulum": "InvertedPendulum-v5",
    "inverted_pendulum_weak": "InvertedPendulum-v5",
    "reacher": "Reacher-v5",
}

FUNCTIONS = ["lunar_lander_weak", "inverted_pendulum", "inverted_pendulum_weak", "reacher"]


def run_episodes(supervisor, env_id: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Returns and terminated flags of episodes reset with seeds 0 .. n-1."""
    env = gym.make(env_id)
    returns, terminated_flags = [], []
    for seed in range(n):
        obs, _ = env.reset(seed=seed)
        total, terminated, truncated = 0.0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, _ = env.step(supervisor(obs[None])[0])
            total += float(reward)
        returns.append(total)
        terminated_flags.append(terminated)
    env.close()
    return np.array(returns), np.array(terminated_flags)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_builtin_resolves_fits_and_is_deterministic(name):
    env = gym.make(ENVS[name])
    supervisor = load_supervisor_for_env(f"builtin:{name}", env)
    assert supervisor.act is BUILTIN_SUPERVISORS[name]
    rng = np.random.default_rng(1)
    obs = np.stack([env.reset(seed=i)[0] for i in range(4)]) + rng.normal(0, 0.3, (4, *env.observation_space.shape))
    actions = supervisor(obs)
    assert actions.shape == (4, *env.action_space.shape) and actions.dtype == np.float32
    assert np.all(actions >= env.action_space.low) and np.all(actions <= env.action_space.high)
    np.testing.assert_array_equal(actions, supervisor(obs.copy()))  # deterministic
    np.testing.assert_allclose(np.concatenate([supervisor(o[None]) for o in obs]), actions, rtol=1e-6)  # batched = row by row


def test_lunar_lander_weak_is_a_bad_supervisor():
    """100 episodes: 113.5, 25 % crashes; the first 20 (seeds 0..19): 137.5, 4 crashes."""
    returns, _ = run_episodes(load_supervisor("builtin:lunar_lander_weak"), "LunarLanderContinuous-v3", 20)
    assert 60 < returns.mean() < 200
    assert 1 <= (returns < 0).sum() <= 8
    good, _ = run_episodes(load_supervisor("builtin:lunar_lander"), "LunarLanderContinuous-v3", 5)
    assert good.mean() > returns.mean() + 50


def test_inverted_pendulum_balances():
    returns, terminated = run_episodes(load_supervisor("builtin:inverted_pendulum"), "InvertedPendulum-v5", 3)
    np.testing.assert_array_equal(returns, 1000.0)
    assert not terminated.any()


def test_inverted_pendulum_weak_falls_after_a_few_hundred_steps():
    returns, terminated = run_episodes(load_supervisor("builtin:inverted_pendulum_weak"), "InvertedPendulum-v5", 5)
    assert terminated.all()
    assert 180 < returns.mean() < 330


def test_reacher_reaches():
    returns, _ = run_episodes(load_supervisor("builtin:reacher"), "Reacher-v5", 10)
    assert -8.0 < returns.mean() < -3.0
    zero, _ = run_episodes(lambda obs: np.zeros((len(obs), 2), dtype=np.float32), "Reacher-v5", 3)
    assert returns[:3].mean() > zero.mean() + 2


@pytest.mark.skipif(not os.path.exists(BUILTIN_MODELS["half_cheetah_weak"]), reason="half_cheetah_weak.zip not built")
def test_half_cheetah_weak_loads_as_a_saved_model_and_runs():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # batch-1 inference of a small MLP: extra threads only contend
    try:
        _check_half_cheetah_weak()
    finally:
        torch.set_num_threads(threads)


def _check_half_cheetah_weak():
    env = gym.make("HalfCheetah-v5")
    supervisor = load_supervisor_for_env(BUILTIN_MODELS["half_cheetah_weak"], env)
    obs = env.reset(seed=0)[0][None]
    np.testing.assert_array_equal(supervisor(obs), supervisor(obs))
    returns, _ = run_episodes(supervisor, "HalfCheetah-v5", 1)
    assert returns[0] > 3000  # seed 0: 4359; 100 episodes: 4433
    by_name = load_supervisor_for_env("builtin:half_cheetah_weak", env)
    assert by_name.spec == "builtin:half_cheetah_weak"
    np.testing.assert_allclose(by_name(obs), supervisor(obs), rtol=1e-6)


@pytest.mark.parametrize(
    "name, low, high",
    [("lunar_lander_ddpg", 200.0, np.inf), ("lunar_lander_ddpg_weak", -np.inf, 200.0)],
)
def test_lunar_lander_ddpg_supervisors_are_the_saved_ddpg_policies(name, low, high):
    """The paper's network supervisors: the builtin name gives exactly SB3's DDPG.predict of the shipped zip,
    and the good one lands where the weak one does not (seeds 0..4: good 248 mean, weak -22, 2 crashes)."""
    from stable_baselines3 import DDPG

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = gym.make("LunarLanderContinuous-v3")
        supervisor = load_supervisor_for_env(f"builtin:{name}", env)
        assert supervisor.spec == f"builtin:{name}"
        policy = DDPG.load(BUILTIN_MODELS[name], device="cpu")
        obs = np.stack([env.reset(seed=seed)[0] for seed in range(4)])
        np.testing.assert_allclose(supervisor(obs), policy.predict(obs, deterministic=True)[0], rtol=1e-6)
        returns, _ = run_episodes(supervisor, "LunarLanderContinuous-v3", 5)
        assert low < returns.mean() < high
    finally:
        torch.set_num_threads(threads)
