"""Bad input fails before any training, with an error that says what is wrong."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_supervised import SupervisedDDPG, load_supervisor

from .helpers import TINY, FixedLengthEnv, half_supervisor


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
    other = SupervisedDDPG("MlpPolicy", FixedLengthEnv(obs_dim=5), supervisor=lambda o: np.zeros((len(o), 2), np.float32), **TINY)
    other.save(tmp_path / "other")
    with pytest.raises(ValueError, match=r"expects observations of shape \(5,\)"):
        make(supervisor=str(tmp_path / "other.zip"))


def test_discrete_action_space():
    with pytest.raises((AssertionError, ValueError), match="Box"):
        SupervisedDDPG("MlpPolicy", "CartPole-v1", supervisor=lambda obs: np.zeros(len(obs)))
    with pytest.raises(ValueError, match="must be a Box"):
        env = gym.make("CartPole-v1")
        load_supervisor(lambda obs: np.zeros(len(obs)), env.observation_space, env.action_space)


@pytest.mark.parametrize("kwargs, name", [({"k": 1.5}, "k"), ({"k": -0.1}, "k"), ({"k_decay": 2.0}, "k_decay"), ({"k_min": -1}, "k_min")])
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
