"""Bad input fails before any training, with an error that says what is wrong."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3, load_supervisor

from .helpers import TINY, FixedLengthEnv, half_supervisor
from .test_her import HER, SMALL, PointGoalEnv, to_goal


def make(**kwargs):
    return SupervisedDDPG("MlpPolicy", FixedLengthEnv(), **{**TINY, "supervisor": half_supervisor, **kwargs})


def test_missing_supervisor_path():
    with pytest.raises(FileNotFoundError, match="no/such/model"):
        make(supervisor="no/such/model.zip")


def test_unknown_builtin():
    with pytest.raises(ValueError, match="Unknown built-in supervisor 'nope'"):
        make(supervisor="builtin:nope")


def test_wrong_action_shape():
    with pytest.raises(ValueError, match=r"shape \(16, 3\).*\(16, 2\)"):
        make(supervisor=lambda obs: np.zeros((len(obs), 3), dtype=np.float32))


def per_state_controller(obs):
    """A controller written for one observation, as hand-written ones often are: fails on a batch."""
    assert obs.ndim == 1, "one observation at a time"
    return np.clip(obs[:2], -1.0, 1.0).astype(np.float32)


def test_a_per_state_controller_is_named_with_the_wrapping_that_fixes_it():
    with pytest.raises(ValueError, match=r"failed on a batch of 16 .*one observation at a time.*np\.stack") as error:
        make(supervisor=per_state_controller)
    assert isinstance(error.value.__cause__, AssertionError)  # the controller's own error is kept as the cause
    # the wrapping the message gives works: the model builds and the supervisor acts per observation
    model = make(supervisor=lambda obs: np.stack([per_state_controller(o) for o in obs]))
    obs = np.array([[0.5, -3.0, 7.0], [0.1, 0.2, 0.3]], dtype=np.float32)
    np.testing.assert_allclose(model.supervisor(obs), [[0.5, -1.0], [0.1, 0.2]])


def test_action_out_of_range():
    with pytest.raises(ValueError, match="outside the action space"):
        make(supervisor=lambda obs: np.full((len(obs), 2), 5.0, dtype=np.float32))


def test_nan_supervisor():
    with pytest.raises(ValueError, match="NaN"):
        make(supervisor=lambda obs: np.full((len(obs), 2), np.nan, dtype=np.float32))


def test_nan_during_training_is_caught():
    calls = []

    def late_nan(obs):
        calls.append(1)
        value = np.nan if len(calls) > 5 else 0.0
        return np.full((len(obs), 2), value, dtype=np.float32)

    model = make(supervisor=late_nan)
    with pytest.raises(ValueError, match="NaN"):
        model.learn(20)


def test_saved_model_for_another_observation_space(tmp_path):
    other = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(obs_dim=5), supervisor=lambda o: np.zeros((len(o), 2), np.float32), **TINY
    )
    other.save(tmp_path / "other")
    with pytest.raises(ValueError, match=r"expects observations of shape \(5,\)"):
        make(supervisor=str(tmp_path / "other.zip"))


def test_discrete_action_space():
    with pytest.raises(ValueError, match="must be a gymnasium Box"):
        SupervisedDDPG("MlpPolicy", "CartPole-v1", supervisor=lambda obs: np.zeros(len(obs)))
    with pytest.raises(ValueError, match="must be a Box"):
        env = gym.make("CartPole-v1")
        load_supervisor(lambda obs: np.zeros(len(obs)), env.observation_space, env.action_space)


@pytest.mark.parametrize(
    "kwargs, name", [({"k": 1.5}, "k"), ({"k": -0.1}, "k"), ({"k_decay": 2.0}, "k_decay"), ({"k_decay": -0.5}, "k_decay")]
)
def test_factors_outside_unit_interval(kwargs, name):
    with pytest.raises(ValueError, match=rf"{name} must be in \[0, 1\]"):
        make(**kwargs)


def test_setting_k_outside_unit_interval():
    model = make()
    with pytest.raises(ValueError, match="k must be in"):
        model.k = 1.2


def test_bad_imitation_coef_and_schedule():
    with pytest.raises(ValueError, match="imitation_coef"):
        make(imitation_coef="lots")
    with pytest.raises(ValueError, match="k_decay_every"):
        make(k_decay_every=0)


def test_no_supervisor_with_k_above_zero():
    model = make(supervisor=None)
    with pytest.raises(ValueError, match="needs a supervisor"):
        model.learn(10)


def test_sb3_positional_order():
    """(policy, env, learning_rate, buffer_size, ...) as in SB3: the third positional is the learning rate."""
    from sb3_supervised import SupervisedTD3

    for algo in (SupervisedDDPG, SupervisedTD3):
        model = algo("MlpPolicy", FixedLengthEnv(), 3e-4, 5_000, supervisor=half_supervisor)
        assert model.learning_rate == 3e-4 and model.buffer_size == 5_000 and model.supervisor is not None


def test_load_supervisor_takes_an_env():
    env = gym.make("LunarLanderContinuous-v3")
    supervisor = load_supervisor("builtin:lunar_lander", env)
    assert supervisor(np.zeros((3, 8), np.float32)).shape == (3, 2)
    from stable_baselines3.common.env_util import make_vec_env

    load_supervisor("builtin:lunar_lander", make_vec_env("LunarLanderContinuous-v3", n_envs=2))


def test_builtin_on_the_wrong_env_names_its_env():
    with pytest.raises(ValueError, match=r"builtin:lunar_lander.*made for LunarLanderContinuous-v3.*shape \(8,\).*\(3,\)"):
        make(supervisor="builtin:lunar_lander")


def test_misspelt_prefix_lists_the_accepted_forms():
    with pytest.raises(ValueError, match="Unknown supervisor spec prefix 'bultin:'") as error:
        make(supervisor="bultin:lunar_lander")
    for form in ("'builtin:<name>'", "'zoo:<rl_zoo3 run folder>'", ".zip", "a callable", "an SB3 model", "'lunar_lander'"):
        assert form in str(error.value), form


def test_missing_relative_path_shows_the_absolute_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "models" / "nope.zip")):
        make(supervisor="models/nope.zip")


def test_discrete_action_space_gets_this_packages_message():
    with pytest.raises(ValueError, match=r"must be a gymnasium Box, not Discrete\(2\).*continuous version"):
        SupervisedDDPG("MlpPolicy", gym.make("CartPole-v1"), supervisor=lambda obs: np.zeros(len(obs)))
    with pytest.raises(AssertionError):  # what SB3's DDPG raises there, and its test_action_spaces expects
        SupervisedDDPG("MlpPolicy", "CartPole-v1")


def test_supervisor_whose_output_shape_changes_is_named():
    calls = []

    def shifty(obs):
        calls.append(1)
        return np.zeros((len(obs), 2 if len(calls) < 4 else 3), dtype=np.float32)

    model = make(supervisor=shifty)
    with pytest.raises(
        ValueError, match=r"Supervisor .*shifty.* returned actions of shape \(1, 3\) for 1 observations at step \d+"
    ):
        model.learn(20)


class NaNEnv(FixedLengthEnv):
    """Episodes of 5 steps; the observation step ``nan_at`` returns (counted over all episodes; 0: the first reset) is NaN."""

    def __init__(self, nan_at: int):
        super().__init__()
        self.nan_at, self.steps = nan_at, 0

    def _with_nan(self, obs: np.ndarray) -> np.ndarray:
        obs[1] = np.nan if self.steps == self.nan_at else obs[1]
        return obs

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return self._with_nan(obs) if self.steps == 0 else obs, info

    def step(self, action):
        self.steps += 1
        obs, *rest = super().step(action)
        return self._with_nan(obs), *rest


def nothing_nan_learned(model) -> bool:
    """The networks' parameters are finite and the replay buffer holds no NaN (nothing of the refused step was learned)."""
    buffer = model.replay_buffer
    columns = [buffer.supervisor_actions, buffer.next_supervisor_actions, buffer.rewards, buffer.actions]
    for column in (buffer.observations, buffer.next_observations):
        columns += list(column.values()) if isinstance(column, dict) else [column]
    return all(th.isfinite(p).all() for p in model.policy.parameters()) and all(np.isfinite(c).all() for c in columns)


@pytest.mark.parametrize(
    "nan_at, what",
    [(33, "the observation"), (35, "the terminal observation"), (0, "the observation")],  # mid-episode, last step, reset
)
@pytest.mark.parametrize("preset", ["paper", "adaptive"])
def test_a_nan_observation_from_the_env_is_refused_and_nothing_is_learned_from_it(nan_at, what, preset):
    """The networks train from step 20 (``learning_starts``) on: at step 33 one NaN stored would make them NaN."""
    settings = {**TINY, "preset": preset, "failure": "terminated", "seed": 0}
    model = SupervisedTD3("MlpPolicy", NaNEnv(nan_at), supervisor=half_supervisor, **settings)
    message = rf"{what} of env 0 at step {nan_at} \(num_timesteps\) holds NaN or inf.*VecCheckNan"
    with pytest.raises(ValueError, match=message):
        model.learn(100)
    assert model.num_timesteps == nan_at and nothing_nan_learned(model)
    assert model.replay_buffer.size() == max(nan_at - 1, 0)  # the steps before it, all of them


class NaNGoalEnv(PointGoalEnv):
    """PointGoalEnv whose ``observation`` after step 45 (counted over all episodes) is NaN; ``to_goal`` never reads it."""

    steps = 0

    def _obs(self):
        obs = super()._obs()
        if self.steps == 45:
            obs["observation"] = np.full(2, np.nan, np.float32)
        return obs

    def step(self, action):
        self.steps += 1
        return super().step(action)


def test_a_nan_in_a_dict_observation_is_refused_with_its_key():
    model = SupervisedTD3("MultiInputPolicy", NaNGoalEnv(), supervisor=to_goal, seed=0, **SMALL, **HER)
    message = r"observation of env 0 at step 45 \(num_timesteps\) holds NaN or inf \(in 'observation'\)"
    with pytest.raises(ValueError, match=message):
        model.learn(100)
    assert nothing_nan_learned(model)
