"""Every script in examples/ runs, on a cut-down budget, as a user would start it."""

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_has_a_test():
    tested = set(re.findall(r'_load\("(\w+)"\)', Path(__file__).read_text()))
    assert {path.stem for path in EXAMPLES.glob("*.py")} <= tested


def test_the_pendulum_controller_swings_up_and_holds(capsys, tmp_path):
    import gymnasium as gym

    example = _load("pendulum_controller")
    env = gym.make("Pendulum-v1")
    returns = []
    for seed in range(5):  # the controller alone: the -140 its docstring promises
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(example.swing_up_pd(obs[None])[0])
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    assert -200 < np.mean(returns) and not any(example.fell(r, False, {}) for r in returns)
    example.main(["--episodes", "2", "--log", str(tmp_path)])
    out = capsys.readouterr().out
    assert "2 training episodes" in out and "learner alone" in out
    assert len((tmp_path / "supervision.csv").read_text().splitlines()) == 3


def test_the_lunar_lander_example(capsys):
    pytest.importorskip("Box2D")
    _load("lunar_lander").main(["--episodes", "10", "--net", "16"])
    assert re.search(r"episodes +10 +mean return", capsys.readouterr().out)


def test_the_panda_push_example(capsys, tmp_path):
    pytest.importorskip("panda_gym")
    # 4 episodes of at most 50 steps, training from step 60 (HER samples whole episodes only): the zoo entry trains
    _load("panda_push").main(["--episodes", "4", "--learning-starts", "60", "--log", str(tmp_path)])
    out = capsys.readouterr().out
    assert re.search(r"4 training episodes: \d pushes succeeded", out)
    updates = re.search(r"final k [01]\.\d{3}, (\d+) gradient steps", out)
    assert updates and int(updates.group(1)) > 0, out  # the 4 episodes reach past learning_starts


# SB3 settings the zoo entry and the example both set; the supervision keywords are compared all
SB3_SETTINGS = ("gamma", "learning_starts", "batch_size", "buffer_size", "gradient_steps", "policy_delay")


def test_the_panda_push_example_is_the_zoos_entry(tmp_path):
    """The example trains with ``hyperparams/supervised_ddpg.yml``'s PandaPush-v3 (on supervised_td3, policy_delay 1)."""
    pytest.importorskip("panda_gym")
    pytest.importorskip("rl_zoo3")
    from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
    from sb3_supervised.experiments.envs import CubeOffTable, SeededResets, make_panda_push
    from tests.test_zoo import zoo_model

    zoo, _ = zoo_model("supervised_td3", "PandaPush-v3", tmp_path, {"policy_delay": 1})  # the yml's comment: on TD3, add it
    env = make_panda_push()
    example = _load("panda_push").make_model(env)
    try:
        for name in (*SUPERVISION_KEYWORDS, *SB3_SETTINGS, "policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
            if name != "supervisor":
                assert getattr(example, name) == getattr(zoo, name), name
        assert example.supervisor_spec == zoo.supervisor_spec
        assert example.lr_schedule(1.0) == zoo.lr_schedule(1.0) == example.lr_schedule(0.0)  # the zoo's may be a schedule
        np.testing.assert_array_equal(example.action_noise._sigma, zoo.action_noise._sigma)
        assert type(example.action_noise) is type(zoo.action_noise)
        for wrapper in (CubeOffTable, SeededResets):
            assert zoo.env.env_is_wrapped(wrapper)[0] and example.env.env_is_wrapped(wrapper)[0]
        ours, theirs = example.get_vec_normalize_env(), zoo.get_vec_normalize_env()
        assert ours is not None and theirs is not None  # the learner's observations standardised, the rewards raw
        for name in ("norm_obs", "norm_reward", "gamma", "clip_obs", "epsilon", "training"):
            assert getattr(ours, name) == getattr(theirs, name), name
    finally:
        zoo.env.close()
        env.close()
