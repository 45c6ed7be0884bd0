"""A supervisor from a zoo run folder: a TD3 trained by plain rl_zoo3 (with VecNormalize) supervises SupervisedDDPG."""

import pickle
import shutil

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("rl_zoo3")

from stable_baselines3 import TD3

from sb3_supervised import SupervisedDDPG, load_supervisor
from sb3_supervised.zoo.folder import zoo_run, zoo_supervisor_files
from tests.test_zoo import FAST, run_folder, run_module, zoo


@pytest.fixture(scope="module")
def td3_run(tmp_path_factory):
    """``python -m rl_zoo3.train --algo td3`` on Pendulum-v1, 300 steps, observations normalised."""
    root = tmp_path_factory.mktemp("zoo_td3")
    run_module(
        "rl_zoo3.train", "--algo", "td3", "--env", "Pendulum-v1", "-n", "300", "-f", "logs", "--seed", "0",
        "--eval-freq", "-1", "-params", "learning_starts:100", "normalize:True", "policy_kwargs:dict(net_arch=[16, 16])",
        *FAST, cwd=root,
    )  # fmt: skip
    return run_folder(root, algo="td3")


def observations(n: int = 32) -> np.ndarray:
    space = gym.make("Pendulum-v1").observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)])


def expected_actions(folder, obs: np.ndarray, normalize: bool = True) -> np.ndarray:
    model = TD3.load(folder / "Pendulum-v1.zip", device="cpu")
    if normalize:
        with open(folder / "Pendulum-v1" / "vecnormalize.pkl", "rb") as file:
            obs = pickle.load(file).normalize_obs(obs)
    return model.predict(obs, deterministic=True)[0]


def test_zoo_folder_resolves_to_model_and_vecnormalize(td3_run):
    model_path, vec_normalize_path = zoo_supervisor_files(str(td3_run))
    assert model_path == str(td3_run / "Pendulum-v1.zip")
    assert vec_normalize_path == str(td3_run / "Pendulum-v1" / "vecnormalize.pkl")
    run = zoo_run(str(td3_run) + "/")
    assert run.algo == "td3" and run.env_id == "Pendulum-v1" and run.args["seed"] == 0


def test_zoo_supervisor_applies_vecnormalize_to_raw_observations(td3_run):
    env = gym.make("Pendulum-v1")
    supervisor = load_supervisor(f"zoo:{td3_run}", env.observation_space, env.action_space)
    assert supervisor.obs_normalizer is not None and not supervisor.obs_normalizer.training
    obs = observations()
    np.testing.assert_allclose(supervisor(obs), expected_actions(td3_run, obs), atol=1e-6)
    # the statistics matter: without them the actions differ
    assert not np.allclose(expected_actions(td3_run, obs, normalize=False), expected_actions(td3_run, obs))


def test_zoo_folder_without_vecnormalize(td3_run, tmp_path):
    folder = tmp_path / "Pendulum-v1_1"
    shutil.copytree(td3_run, folder)
    (folder / "Pendulum-v1" / "vecnormalize.pkl").unlink()
    assert zoo_supervisor_files(str(folder))[1] is None
    supervisor = load_supervisor(f"zoo:{folder}")
    assert supervisor.obs_normalizer is None
    obs = observations()
    np.testing.assert_allclose(supervisor(obs), expected_actions(folder, obs, normalize=False), atol=1e-6)


def test_zoo_folder_model_fallbacks_and_zip_spec(td3_run, tmp_path):
    folder = tmp_path / "Pendulum-v1_1"
    shutil.copytree(td3_run, folder)
    (folder / "Pendulum-v1.zip").rename(folder / "best_model.zip")  # no final model: the best one
    assert zoo_supervisor_files(str(folder)) == (
        str(folder / "best_model.zip"),
        str(folder / "Pendulum-v1" / "vecnormalize.pkl"),
    )
    (folder / "best_model.zip").rename(folder / "rl_model_300_steps.zip")
    shutil.copy(folder / "rl_model_300_steps.zip", folder / "rl_model_100_steps.zip")
    assert zoo_supervisor_files(str(folder))[0] == str(folder / "rl_model_300_steps.zip")  # the latest checkpoint
    # a zip named in the folder, statistics still found
    assert zoo_supervisor_files(str(folder / "rl_model_100_steps.zip")) == (
        str(folder / "rl_model_100_steps.zip"),
        str(folder / "Pendulum-v1" / "vecnormalize.pkl"),
    )


def test_zoo_folder_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="run folder"):
        load_supervisor(f"zoo:{tmp_path / 'nope'}")
    (tmp_path / "empty" / "Pendulum-v1").mkdir(parents=True)
    (tmp_path / "empty" / "Pendulum-v1" / "args.yml").write_text("algo: td3\nenv: Pendulum-v1\n")
    with pytest.raises(FileNotFoundError, match="no model"):
        load_supervisor(f"zoo:{tmp_path / 'empty'}")


def test_zoo_supervisor_drives_supervised_ddpg(td3_run):
    model = SupervisedDDPG("MlpPolicy", "Pendulum-v1", supervisor=f"zoo:{td3_run}", learning_starts=10, batch_size=16,
                           policy_kwargs=dict(net_arch=[8]), device="cpu", seed=0)  # fmt: skip
    model.learn(30)
    obs = observations(4)
    np.testing.assert_allclose(model.supervisor(obs), expected_actions(td3_run, obs), atol=1e-6)


def test_zoo_supervisor_through_the_zoo_entry(td3_run, tmp_path):
    """``train --algo supervised_ddpg -params supervisor:'zoo:<folder>'``: saved with the spec, re-resolved on load."""
    spec = f"zoo:{td3_run}"
    zoo("train", "--algo", "supervised_ddpg", "--env", "Pendulum-v1", "-n", "210", "-f", "logs", "--eval-freq", "-1",
        "-params", f"supervisor:{spec!r}", *FAST, cwd=tmp_path)  # fmt: skip
    model = SupervisedDDPG.load(run_folder(tmp_path) / "Pendulum-v1.zip", device="cpu")
    assert model.supervisor_spec == spec and model.supervisor.obs_normalizer is not None
    assert model.supervision_state.episodes == 1
    obs = observations(4)
    np.testing.assert_allclose(model.supervisor(obs), expected_actions(td3_run, obs), atol=1e-6)


def test_args_yml_algorithm_is_informative_only(td3_run, tmp_path):
    """The policy is rebuilt from the class in the zip: whatever args.yml names, the same controller loads."""
    folder = tmp_path / "Pendulum-v1_1"
    shutil.copytree(td3_run, folder)
    args = folder / "Pendulum-v1" / "args.yml"
    text = args.read_text()
    assert "- td3\n" in text
    obs = observations(4)
    for algo in ("ddpg", "my_algo"):
        args.write_text(text.replace("- td3\n", f"- {algo}\n", 1))
        assert zoo_run(str(folder)).algo == algo
        np.testing.assert_allclose(load_supervisor(f"zoo:{folder}")(obs), expected_actions(folder, obs), atol=1e-6)
