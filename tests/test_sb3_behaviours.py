"""Behaviours SB3's own tests check of DDPG, TD3 and SAC, for our three classes with a supervisor.

Ported as behaviours, not code: float64 action spaces, Dict spaces of several kinds, HER with several
envs, replay-buffer save/load after ``extend``. Each supervisor is a function of the observation, so
the stored supervisor actions can be checked against it by value.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.buffers import SupervisedNStepReplayBuffer, SupervisedReplayBuffer

from .test_her import HER, PointGoalEnv, to_goal

ALGOS = [SupervisedDDPG, SupervisedTD3, SupervisedSAC]
SMALL = dict(policy_kwargs=dict(net_arch=[8]), learning_starts=20, batch_size=16, buffer_size=2_000, pioneer_batch_size=8)


class Float64Env(gym.Env):
    """float64 observations and actions on [-2, 2]; 8-step episodes."""

    observation_space = spaces.Box(-10.0, 10.0, (3,), np.float64)
    action_space = spaces.Box(-2.0, 2.0, (2,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.full(3, 0.1, np.float64), {}

    def step(self, action):
        assert np.all(np.abs(action) <= 2.0)
        self.t += 1
        return np.full(3, 0.1 * self.t, np.float64), -float(np.sum(np.square(action - 1.0))), False, self.t >= 8, {}


def towards_one(obs: np.ndarray) -> np.ndarray:
    """1 - s_0 on both dimensions, in env units (a [-2, 2] box), float64 like the env."""
    return np.clip(np.repeat(1.0 - obs[:, :1], 2, axis=1), -2, 2)


@pytest.mark.parametrize("algo", ALGOS)
def test_float64_action_space(algo):
    env = Float64Env()
    model = algo("MlpPolicy", env, supervisor=towards_one, k_decay=0.2, k_decay_every=2, seed=0, **SMALL)
    model.learn(64)
    obs, _ = env.reset()
    action, _ = model.predict(obs, deterministic=False)
    assert action.dtype == np.float64 and action.shape == (2,)  # SB3's test: the env's dtype back
    rb = model.replay_buffer
    np.testing.assert_allclose(rb.supervisor_actions[:64, 0], towards_one(rb.observations[:64, 0]) / 2.0, atol=1e-6)
    assert model.k == pytest.approx(0.8**3)  # 8 episodes: decays after 2, 5, 8 (3 and 6: the default's checks)


class SeveralKindsEnv(gym.Env):
    """A Dict of a vector, a matrix (not an image: flattened by SB3) and a one-element box; 5-step episodes."""

    observation_space = spaces.Dict(
        {
            "vec": spaces.Box(-1.0, 1.0, (3,), np.float32),
            "matrix": spaces.Box(-1.0, 1.0, (2, 4), np.float32),
            "scalar": spaces.Box(-1.0, 1.0, (1,), np.float32),
        }
    )
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self):
        return {
            "vec": np.full(3, 0.1 * self.t, np.float32),
            "matrix": np.full((2, 4), -0.05 * self.t, np.float32),
            "scalar": np.array([0.5], np.float32),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, False, self.t >= 5, {}


def from_all_keys(obs: dict) -> np.ndarray:
    """Uses every key with its own shape: (vec[0] + matrix[0, 0]) / 2, and the scalar, clipped to the box."""
    first = 0.5 * (obs["vec"][:, 0] + obs["matrix"][:, 0, 0])
    return np.clip(np.stack([first, obs["scalar"][:, 0]], axis=1), -1, 1).astype(np.float32)


@pytest.mark.parametrize("algo", ALGOS)
def test_dict_of_several_kinds(algo):
    model = algo("MultiInputPolicy", SeveralKindsEnv(), supervisor=from_all_keys, seed=0, **SMALL)
    model.learn(40)
    rb = model.replay_buffer
    obs = {key: value[:40, 0] for key, value in rb.observations.items()}
    assert obs["matrix"].shape == (40, 2, 4)
    stored = rb.supervisor_actions[:40, 0]
    np.testing.assert_allclose(stored, from_all_keys(obs), atol=1e-6)
    t = np.tile(np.arange(5), 8)  # the step within each 5-step episode
    np.testing.assert_allclose(stored[:, 0], 0.5 * (0.1 - 0.05) * t, atol=1e-6)  # at s, not s' (that is t + 1)
    np.testing.assert_allclose(rb.next_supervisor_actions[:40, 0, 0], 0.5 * (0.1 - 0.05) * (t + 1), atol=1e-6)
    np.testing.assert_allclose(stored[:, 1], 0.5)


@pytest.mark.parametrize("algo", ALGOS)
def test_her_with_several_envs(algo, tmp_path):
    env = make_vec_env(PointGoalEnv, n_envs=2)
    model = algo("MultiInputPolicy", env, supervisor=to_goal, seed=0, **SMALL, **HER)
    assert isinstance(model.replay_buffer, HerReplayBuffer)
    model.learn(80)  # 40 steps of each env
    data = model.replay_buffer.sample(64)
    obs = {key: value.numpy() for key, value in data.observations.items()}
    np.testing.assert_allclose(data.supervisor_actions.numpy(), to_goal(obs), atol=1e-6)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = algo.load(tmp_path / "model", env=make_vec_env(PointGoalEnv, n_envs=2), supervisor=to_goal)
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.n_envs == 2 and loaded.replay_buffer.pos == 40
    loaded.learn(16, reset_num_timesteps=False)


@pytest.mark.parametrize("algo", ALGOS)
def test_replay_buffer_save_load_after_extend(algo, tmp_path):
    env = Float64Env()
    model = algo("MlpPolicy", env, supervisor=towards_one, seed=0, **SMALL)
    obs = np.linspace(-1, 1, 30).reshape(10, 1, 3)
    model.replay_buffer.extend(obs, obs + 0.1, np.zeros((10, 1, 2)), np.ones((10, 1)), np.zeros((10, 1)), [[{}]] * 10)
    model.save_replay_buffer(tmp_path / "buffer")
    other = algo("MlpPolicy", Float64Env(), supervisor=towards_one, seed=1, **SMALL)
    other.load_replay_buffer(tmp_path / "buffer")
    assert other.replay_buffer.pos == 10
    np.testing.assert_allclose(other.replay_buffer.supervisor_actions[:10, 0], towards_one(obs[:, 0]) / 2.0, atol=1e-6)
    next_actions = other.replay_buffer.next_supervisor_actions[:10, 0]
    np.testing.assert_allclose(next_actions, towards_one(obs[:, 0] + 0.1) / 2.0, atol=1e-6)
    other.learn(30)  # trains on the loaded transitions and keeps adding its own
    assert other.replay_buffer.pos == 40


@pytest.mark.parametrize("algo", ALGOS)
def test_sb3_buffer_classes_get_their_supervised_counterparts(algo):
    """SB3's ``test_n_steps_custom_class_no_warnings``: n-step asked for through the class and its keywords."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = algo("MlpPolicy", Float64Env(), supervisor=towards_one, replay_buffer_class=NStepReplayBuffer,
                     replay_buffer_kwargs={"n_steps": 4, "gamma": 0.95}, **SMALL)  # fmt: skip
        assert isinstance(model.replay_buffer, SupervisedNStepReplayBuffer)
        assert (model.replay_buffer.n_steps, model.replay_buffer.gamma) == (4, 0.95)
        plain = algo("MlpPolicy", Float64Env(), supervisor=towards_one, replay_buffer_class=ReplayBuffer, **SMALL)
    plain.learn(24)
    assert type(plain.replay_buffer) is SupervisedReplayBuffer
    rb = plain.replay_buffer
    np.testing.assert_allclose(rb.supervisor_actions[:24, 0], towards_one(rb.observations[:24, 0]) / 2.0, atol=1e-6)
    # the class alone: SB3's default n (3), bootstrapping with the model's gamma
    model = algo("MlpPolicy", Float64Env(), supervisor=towards_one, replay_buffer_class=NStepReplayBuffer, gamma=0.9, **SMALL)
    assert (model.replay_buffer.n_steps, model.replay_buffer.gamma) == (3, 0.9)


@pytest.mark.parametrize("given", [None, ReplayBuffer, SupervisedReplayBuffer])
def test_n_steps_with_a_buffer_class_given_is_sb3s_rule(given, tmp_path):
    """SB3 ignores ``n_steps`` with a class given, and warns; a reloaded model gets the buffer it was trained with."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = SupervisedTD3("MlpPolicy", Float64Env(), supervisor=towards_one, n_steps=3, replay_buffer_class=given, **SMALL)
    expected = 3 if given is None else 1
    assert getattr(model.replay_buffer, "n_steps", 1) == expected
    assert any("n_steps=3" in str(w.message) for w in caught) == (given is not None)
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model", env=Float64Env(), supervisor=towards_one)
    assert getattr(loaded.replay_buffer, "n_steps", 1) == expected


def test_n_steps_with_dict_observations_fail_as_in_sb3():
    with pytest.raises(AssertionError, match="Dict observation spaces"):
        SupervisedTD3("MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, n_steps=3, **SMALL)


def test_a_buffer_class_sb3_does_not_ship_is_refused_with_the_fix():
    class Custom(ReplayBuffer):
        pass

    with pytest.raises(ValueError, match="leave replay_buffer_class unset or give one of SB3's"):
        SupervisedTD3("MlpPolicy", Float64Env(), supervisor=towards_one, replay_buffer_class=Custom, **SMALL)
