"""SupervisionMonitor (one CSV row per episode) and the plot command that draws it."""

import csv
import math

import numpy as np
import pytest
from stable_baselines3 import TD3
from stable_baselines3.common.env_util import make_vec_env

from sb3_supervised import SupervisedTD3, SupervisionMonitor
from sb3_supervised.common.monitor import COLUMNS
from sb3_supervised.plot import find_logs, main, moving_mean, read_log

from .helpers import TINY, ActionRewardEnv, half_supervisor


def _rows(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


def test_a_row_per_episode_with_what_the_hand_over_did(tmp_path):
    """k = 1 without decay: the supervisor (action 1) acts alone, so every return is exactly 0 and its share 1."""
    env = make_vec_env(ActionRewardEnv, n_envs=1)
    model = SupervisedTD3("MlpPolicy", env, supervisor=half_supervisor, k_decay=0.0, seed=0, failure="terminated", **TINY)
    monitor = SupervisionMonitor(tmp_path)
    model.learn(30, callback=monitor)  # 6 episodes of 5 steps
    rows = _rows(tmp_path / "supervision.csv")
    assert list(rows[0]) == COLUMNS and len(rows) == len(monitor.rows) == 6
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4, 5, 6]
    assert [int(r["timesteps"]) for r in rows] == [5, 10, 15, 20, 25, 30]
    assert all(float(r["return"]) == 0.0 and int(r["length"]) == 5 for r in rows)
    assert all(int(r["failure"]) == 1 for r in rows)  # failure="terminated": each episode ends by termination
    assert all(float(r["k"]) == 1.0 and float(r["supervisor_share"]) == pytest.approx(1.0) for r in rows)
    model.learn(10, callback=SupervisionMonitor(tmp_path), reset_num_timesteps=False)  # a continued run appends
    rows = _rows(tmp_path / "supervision.csv")
    assert [int(r["episode"]) for r in rows] == list(range(1, 9)) and int(rows[-1]["timesteps"]) == 40


def test_k_and_the_share_follow_the_schedule():
    env = make_vec_env(ActionRewardEnv, n_envs=1)
    model = SupervisedTD3("MlpPolicy", env, supervisor=half_supervisor, k_decay=0.5, k_decay_every=1, seed=0,
                          failure="terminated", **TINY)  # fmt: skip
    monitor = SupervisionMonitor()
    with pytest.warns(UserWarning, match="no folder to write to"):
        model.learn(20, callback=monitor)
    assert [row["k"] for row in monitor.rows] == [0.5, 0.25, 0.125, 0.0625]  # k after each episode
    assert [row["supervisor_share"] for row in monitor.rows] == pytest.approx([1.0, 0.5, 0.25, 0.125])  # k while it ran
    assert all(row["return"] < 0 for row in monitor.rows[1:])  # the learner's part of the action moves it off 1


def test_a_plain_sb3_model_logs_into_its_logger_folder(tmp_path):
    model = TD3("MlpPolicy", make_vec_env(ActionRewardEnv, n_envs=2), learning_starts=10, policy_kwargs=dict(net_arch=[8]),
                tensorboard_log=str(tmp_path), seed=0)  # fmt: skip
    model.learn(20, callback=SupervisionMonitor(failure="terminated"))  # 10 steps per env: 2 episodes each
    (log,) = tmp_path.rglob("supervision.csv")
    rows = _rows(log)
    assert len(rows) == 4 and all(float(r["k"]) == 0.0 and float(r["supervisor_share"]) == 0.0 for r in rows)
    assert all(math.isnan(float(r["trust"])) for r in rows)
    returns = np.array([float(r["return"]) for r in rows])
    np.testing.assert_allclose(sorted(returns), sorted(model.ep_info_buffer[i]["r"] for i in range(4)), rtol=1e-5)


def test_the_plot_draws_every_log_it_finds(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    for seed in (0, 1):
        folder = tmp_path / "runs" / "adaptive" / f"seed{seed}"
        model = SupervisedTD3("MlpPolicy", make_vec_env(ActionRewardEnv, n_envs=1), supervisor=half_supervisor,
                              k_decay_every=1, seed=seed, failure="terminated", **TINY)  # fmt: skip
        model.learn(25, callback=SupervisionMonitor(folder))
    logs = find_logs([str(tmp_path / "runs")])
    assert [log.parent.name for log in logs] == ["seed0", "seed1"]
    assert read_log(logs[0])["k"] == pytest.approx([0.94, 0.94**2, 0.94**3, 0.94**4, 0.94**5])
    main([str(tmp_path / "runs"), "--out", str(tmp_path / "picture.png")])
    assert (tmp_path / "picture.png").stat().st_size > 10_000
    assert "2 run(s) drawn" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match=r"no supervision\.csv"):
        find_logs([str(tmp_path / "empty")])


def test_moving_mean_by_hand():
    assert moving_mean([1.0, 3.0, 5.0, 7.0], window=2) == [1.0, 2.0, 4.0, 6.0]


def test_the_zoo_builds_the_monitor_from_a_yml_entry(tmp_path):
    """docs/guide.md's yml entry: rl_zoo3 turns it into the callback with its path."""
    zoo = pytest.importorskip("rl_zoo3.utils")
    (monitor,) = zoo.get_callback_list({"callback": [{"sb3_supervised.SupervisionMonitor": {"path": str(tmp_path)}}]})
    assert isinstance(monitor, SupervisionMonitor) and monitor.path == tmp_path
