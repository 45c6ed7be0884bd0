"""Asymmetric action bounds: the blend is taken in SB3's scaled space and the env gets its own units, for every class."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_supervised import CombinedPolicy, SupervisedDDPG, SupervisedSAC, SupervisedTD3

LOW, HIGH = np.array([0.0, -4.0], np.float32), np.array([2.0, 1.0], np.float32)  # neither centred nor of equal width
SUPERVISOR = np.array([1.5, -3.0], np.float32)  # scaled: 2 (a - low) / (high - low) - 1 = [0.5, -0.6]
SMALL = dict(policy_kwargs=dict(net_arch=[8, 8]), learning_starts=10, batch_size=8, buffer_size=500, seed=0)


class RecordingEnv(gym.Env):
    """Records every action it is given; 6-step episodes, observation = the step count."""

    def __init__(self):
        self.observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.action_space = spaces.Box(LOW, HIGH, dtype=np.float32)
        self.actions: list[np.ndarray] = []
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        return np.full(3, self.t, np.float32), 0.0, self.t >= 6, False, {}


def constant(obs: np.ndarray) -> np.ndarray:
    return np.tile(SUPERVISOR, (len(obs), 1))


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_the_default_at_k_one_executes_the_supervisors_action_in_the_envs_units(algo):
    env = RecordingEnv()
    model = algo("MlpPolicy", env, supervisor=constant, k_decay=0.0, **SMALL)  # the default preset, k held at 1
    model.learn(30)  # the warm-up, then 20 steps with training
    np.testing.assert_allclose(np.array(env.actions), np.tile(SUPERVISOR, (30, 1)), atol=1e-5)
    np.testing.assert_allclose(model.replay_buffer.actions[:30, 0], np.tile([0.5, -0.6], (30, 1)), atol=1e-6)
    np.testing.assert_allclose(CombinedPolicy(model).predict(np.zeros(3, np.float32))[0], SUPERVISOR, atol=1e-5)


def test_the_paper_blend_with_asymmetric_bounds_by_hand():
    env = RecordingEnv()
    k = 0.3
    model = SupervisedDDPG("MlpPolicy", env, supervisor=constant, k=k, k_decay=0.0, preset="paper", **SMALL)
    model.learn(8)  # before learning_starts: the actor does not move
    observations = np.stack([np.full(3, t % 6, np.float32) for t in range(8)])
    learner = model.predict(observations, deterministic=True)[0]  # env units
    scaled_learner = 2 * (learner - LOW) / (HIGH - LOW) - 1
    blend = k * np.array([0.5, -0.6]) + (1 - k) * scaled_learner
    np.testing.assert_allclose(np.array(env.actions), LOW + (blend + 1) / 2 * (HIGH - LOW), atol=1e-5)
