"""SupervisionMonitor (one CSV row per episode) and the plot command that draws it."""

import csv
import math

import numpy as np
import pytest
from stable_baselines3 import TD3
from stable_baselines3.common.env_util import make_vec_env

from sb3_supervised import SupervisedTD3, SupervisionMonitor
from sb3_supervised.common.callbacks import SupervisionCallback
from sb3_supervised.common.monitor import COLUMNS
from sb3_supervised.common.schedule import SupervisionState
from sb3_supervised.plot import find_logs, main, moving_mean, read_log

from .helpers import TINY, ActionRewardEnv, FixedLengthEnv, half_supervisor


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


class MiddleCostEnv(FixedLengthEnv):
    """Episodes of 5 steps whose third step reports ``info["cost"] = 1`` and no other step a cost (the key only there)."""

    def step(self, action):
        obs, reward, terminated, truncated, _ = super().step(action)
        return obs, reward, terminated, truncated, {"cost": 1.0} if self.t == 3 else {}


class FirstEpisodeCostEnv(FixedLengthEnv):
    """Every step reports ``info["cost"]``: 1 on the second step of the env's first episode, 0 everywhere else."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.resets = 0

    def reset(self, *, seed=None, options=None):
        self.resets += 1
        return super().reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, _ = super().step(action)
        return obs, reward, terminated, truncated, {"cost": float(self.resets == 1 and self.t == 2)}


def test_envs_that_end_at_the_same_step_each_get_their_own_episodes_update(monkeypatch):
    """
    Three envs of 4 steps end together and each end halves k and hands over: the rows hold k after their own episode
    (0.5, 0.25, 0.125, then 0.0625, ...), not the last env's, and each its own hand-over's jump and trust.
    """
    after = []  # (jump, trust) right after each episode's update, as the schedule ran them
    end_episode = SupervisionCallback._end_episode

    def recorded(self, env_idx, info):
        handovers = self.model.supervision_state.handovers
        end_episode(self, env_idx, info)
        state = self.model.supervision_state
        after.append((state.last_handover_jump if state.handovers > handovers else math.nan, self.model.trust))

    monkeypatch.setattr(SupervisionCallback, "_end_episode", recorded)
    env = make_vec_env(FixedLengthEnv, n_envs=3, env_kwargs=dict(length=4))
    model = SupervisedTD3(
        "MlpPolicy",
        env,
        supervisor=half_supervisor,
        k_decay=0.5,
        k_decay_every=1,
        seed=0,
        failure=lambda ret, terminated, info: False,
        supervisor_checks=0,
        **{**TINY, "preset": "adaptive"},
    )  # fmt: skip  (the supervisor's record: a trust per row)
    monitor = SupervisionMonitor()
    with pytest.warns(UserWarning, match="no folder to write to"):
        model.learn(24, callback=monitor)  # 8 steps per env: 2 episodes each, 3 ending at steps 12 and 24
    assert [row["timesteps"] for row in monitor.rows] == [12, 12, 12, 24, 24, 24]
    assert [row["k"] for row in monitor.rows] == [0.5**n for n in range(1, 7)]
    assert len(after) == 6 and all(not math.isnan(jump) for jump, _ in after)  # a hand-over at every episode
    np.testing.assert_array_equal([row["handover_jump"] for row in monitor.rows], [jump for jump, _ in after])
    np.testing.assert_array_equal([row["trust"] for row in monitor.rows], [trust for _, trust in after])


def test_a_cost_on_a_middle_step_is_a_failure_as_the_schedule_counts_it(tmp_path):
    """The cost is on the third of five steps, the last step's info has none: the schedule counts 5 of 5, so must the CSV."""
    model = SupervisedTD3("MlpPolicy", make_vec_env(MiddleCostEnv, n_envs=1), supervisor=half_supervisor, k_decay=0.0,
                          seed=0, failure="cost", **TINY)  # fmt: skip
    model.learn(25, callback=SupervisionMonitor(tmp_path))
    assert model.supervision_state.failures == 5
    assert [int(row["failure"]) for row in _rows(tmp_path / "supervision.csv")] == [1] * 5
    plain = TD3("MlpPolicy", make_vec_env(MiddleCostEnv, n_envs=2), learning_starts=10, policy_kwargs=dict(net_arch=[8]),
                seed=0)  # fmt: skip
    monitor = SupervisionMonitor(tmp_path / "plain.csv", failure="cost")  # no schedule: the monitor's own count
    plain.learn(10, callback=monitor)  # 5 steps per env
    assert [row["failure"] for row in monitor.rows] == [1, 1]


def test_a_fresh_monitor_writes_no_hand_over_where_none_happened(tmp_path):
    """Hand-overs in a first run; the reloaded model with k_decay = 0 hands over no more: no jump on any row."""
    env = make_vec_env(ActionRewardEnv, n_envs=1)
    model = SupervisedTD3("MlpPolicy", env, supervisor=half_supervisor, k_decay_every=1, seed=0, failure="terminated",
                          **TINY)  # fmt: skip
    model.learn(25)
    assert model.supervision_state.handovers == 5 and not math.isnan(model.supervision_state.last_handover_jump)
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model", env=env, supervisor=half_supervisor, k_decay=0.0)
    monitor = SupervisionMonitor(tmp_path)
    loaded.learn(10, callback=monitor)
    model.k_decay = 0.0
    again = SupervisionMonitor(tmp_path / "again.csv")
    model.learn(10, callback=again)  # a second learn() of the same model
    assert len(monitor.rows) == len(again.rows) == 2
    assert all(math.isnan(row["handover_jump"]) for row in monitor.rows + again.rows)
    assert [row["k"] for row in monitor.rows + again.rows] == pytest.approx([0.94**5] * 4)


def test_a_new_run_on_an_existing_csv_starts_it_afresh(tmp_path):
    """Two seeds, one path: the file holds the second run alone (episodes 1 to 5), not ten episodes of two runs."""
    monitor = SupervisionMonitor(tmp_path)
    for seed in (0, 1):
        model = SupervisedTD3("MlpPolicy", make_vec_env(ActionRewardEnv, n_envs=1), supervisor=half_supervisor,
                              k_decay=0.0, seed=seed, failure="terminated", **TINY)  # fmt: skip
        model.learn(25, callback=SupervisionMonitor(tmp_path))
    rows = _rows(tmp_path / "supervision.csv")
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4, 5] and int(rows[-1]["timesteps"]) == 25
    model.learn(10, callback=monitor)  # a reused monitor, a new run of the model (reset_num_timesteps=True)
    assert [row["episode"] for row in monitor.rows] == [1, 2] and len(_rows(tmp_path / "supervision.csv")) == 2
    model.learn(10, callback=monitor, reset_num_timesteps=False)  # continued: appended
    assert [row["episode"] for row in monitor.rows] == [1, 2, 3, 4]
    assert [int(r["timesteps"]) for r in _rows(tmp_path / "supervision.csv")] == [5, 10, 15, 20]


def test_a_reused_monitor_forgets_the_cost_of_an_episode_learn_cut_off():
    """
    The first learn() stops after the cost of the env's first episode; the next restarts the env: no cost, no failure.
    A learn() that continues the episode (reset_num_timesteps=False) keeps its cost.
    """
    model = TD3("MlpPolicy", make_vec_env(FirstEpisodeCostEnv, n_envs=1), learning_starts=10,
                policy_kwargs=dict(net_arch=[8]), seed=0)  # fmt: skip
    monitor = SupervisionMonitor(failure="cost")
    with pytest.warns(UserWarning, match="no folder to write to"):
        model.learn(3, callback=monitor)  # the first episode cut off after its cost
        model.learn(5, callback=monitor)  # SB3 resets the env: a second episode, without a cost
        assert [row["failure"] for row in monitor.rows] == [0]
        model = TD3("MlpPolicy", make_vec_env(FirstEpisodeCostEnv, n_envs=1), learning_starts=10,
                    policy_kwargs=dict(net_arch=[8]), seed=0)  # fmt: skip
        model.learn(3, callback=monitor)
        model.learn(2, callback=monitor, reset_num_timesteps=False)  # the same episode goes on: its cost counts
    assert [row["failure"] for row in monitor.rows] == [1]


def test_a_state_saved_before_the_verdicts_loads_with_none():
    saved = SupervisionState(k=0.5).__dict__.copy()
    del saved["verdicts"]
    state = SupervisionState.__new__(SupervisionState)
    state.__setstate__(saved)
    assert state.verdicts == []
