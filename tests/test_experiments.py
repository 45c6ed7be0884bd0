"""The experiments runner on a tiny budget, and its metrics on a hand-made run."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.report import _fmt, run_metrics, table, write_report
from sb3_supervised.experiments.runner import run_one


def _run(returns: list[float], k: list[float]) -> pd.DataFrame:
    """A hand-made run as the runner writes it: ``k`` is the k *after* each episode."""
    n = len(returns)
    return pd.DataFrame(
        {
            "return": returns,
            "failure": [r < 0 for r in returns],
            "k": k,
            "handover_jump": [np.nan] * n,
            "timesteps": np.arange(1, n + 1) * 100,
            "fallbacks": np.zeros(n),
        }
    )


def test_metrics_by_hand():
    experiment = EXPERIMENTS["lunar"]
    returns = [250.0] * 20 + [-50.0, 100.0, 210.0] + [220.0] * 17
    # k after each episode: 1 after episodes 1-21, 0.9 ... 0.1 after 22-30, 0.05 after 31, 0.02 after 32-40
    k = [1.0] * 21 + [0.9 - 0.1 * i for i in range(9)] + [0.05] + [0.02] * 9
    df = _run(returns, k)
    df["handover_jump"] = [0.1, 0.3] + [np.nan] * 38
    df["fallbacks"] = np.arange(40) * 10
    m = run_metrics(df, {"learner_return": 180.0}, experiment)
    assert m["crashes"] == 1
    assert m["landed_pct"] == pytest.approx(100 * 38 / 40)
    assert m["episodes_to_target"] == 20  # the first 20 episodes average 250
    # Episode 22 (return 100) lowered k to 0.9 but was played at k = 1, as was episode 21 (-50): the decay's first
    # episode is 23 (210). k reaches 0.05 after episode 31, so the last episode of the decay is 32, the first played
    # at k <= 0.05. Episodes 23-32 are one 10-episode window: (210 + 9 * 220) / 10 = 219.
    assert m["worst10_during_decay"] == pytest.approx(219.0)
    assert m["handover_jump"] == pytest.approx(0.2)
    assert m["fallback_pct_last50"] == pytest.approx(10.0)  # 10 fallbacks per 100-step episode
    assert m["k_done_episode"] == 31 and m["learner_return"] == 180.0  # k <= 0.05 after episode 31


def test_decay_window_bounds_and_short_decay():
    experiment = EXPERIMENTS["lunar"]
    returns = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]  # each episode its own bit: the sum names the window
    # played at k = 1, 1, 1, 0.5, 0.05, 0, 0: the decay is episodes 4 and 5, fewer than 10, so their mean
    m = run_metrics(_run(returns, [1.0, 1.0, 0.5, 0.05, 0.0, 0.0, 0.0]), {}, experiment)
    assert m["worst10_during_decay"] == pytest.approx((8.0 + 16.0) / 2)
    # a decay that never reaches 0.05 lasts to the end: episodes 3-7
    m = run_metrics(_run(returns, [1.0, 0.5, 0.4, 0.3, 0.2, 0.1, 0.1]), {}, experiment)
    assert m["worst10_during_decay"] == pytest.approx((4.0 + 8.0 + 16.0 + 32.0 + 64.0) / 5)
    # no decay: k stays 1 (the supervisor alone) or 0 (plain DDPG, no schedule)
    for k in (1.0, 0.0):
        assert np.isnan(run_metrics(_run(returns, [k] * 7), {}, experiment)["worst10_during_decay"])


def test_fmt_shows_seeds_without_a_value():
    nan = float("nan")
    assert _fmt([nan, 198.0, nan]) == "198* (–, 198, –)"  # not "198", as if all three seeds had reached it
    assert _fmt([190.0, nan, 211.0]) == "200* (190, –, 211)"
    assert _fmt([190.0, 210.0]) == "200 (190, 210)"
    assert _fmt([0.0123], 3) == "0.012"
    assert _fmt([nan]) == "–"
    assert _fmt([nan, nan]) == "–"


def test_table_marks_partial_means_with_a_footnote(tmp_path):
    experiment = EXPERIMENTS["lunar"]
    folder = tmp_path / "lunar" / "paper"
    folder.mkdir(parents=True)
    for seed, returns in enumerate([[100.0] * 20, [250.0] * 20, [150.0] * 20]):  # only seed 1 reaches 200
        _run(returns, [1.0] * 20).to_csv(folder / f"seed{seed}.csv", index=False)
    markdown = table(experiment, ["paper"], tmp_path)
    assert "| paper: good supervisor + pioneer | 3 | 0 (0, 0, 0) | 33 (0, 100, 0) | 20* (–, 20, –) | – |" in markdown
    assert markdown.endswith("|\n\n\\* mean over the seeds that have a value, – : no value (e.g. the target never reached)")
    (folder / "seed0.csv").unlink()
    (folder / "seed2.csv").unlink()
    assert "*" not in table(experiment, ["paper"], tmp_path)


def test_flips_column_counts_episodes_below_the_bar_after_episode_50(tmp_path):
    cheetah = EXPERIMENTS["cheetah"]
    # 60 episodes: two below 2000 in the first 50 (not counted), then 1999 (counted), 2000 (not: below, not at) and 500
    returns = [4000.0] * 60
    returns[3], returns[40], returns[50], returns[51], returns[59] = 100.0, 1500.0, 1999.0, 2000.0, 500.0
    assert run_metrics(_run(returns, [1.0] * 60), {}, cheetah)["flips"] == 2
    assert np.isnan(run_metrics(_run(returns, [1.0] * 60), {}, EXPERIMENTS["lunar"])["flips"])
    folder = tmp_path / "cheetah" / "supervisor"
    folder.mkdir(parents=True)
    _run(returns, [1.0] * 60).to_csv(folder / "seed0.csv", index=False)
    header, rule, row = table(cheetah, ["supervisor"], tmp_path).split("\n")
    assert header.endswith("| episodes < 2000 after episode 50 |") and rule.count("---") == 14
    assert row.endswith("| 2 |")
    assert "episodes <" not in table(EXPERIMENTS["lunar"], [], tmp_path)


def test_tiny_run_writes_csv_summary_table_and_figures(tmp_path):
    for method in ("supervisor", "paper", "paper_no_pioneer"):
        summary = run_one("lunar", method, seed=0, episodes=2, out=str(tmp_path), progress_bar=False)
        assert summary["episodes"] == 2
    df = pd.read_csv(tmp_path / "lunar" / "paper" / "seed0.csv")
    assert list(df["episode"]) == [1, 2] and (df["k"] == 1.0).all()
    summary = json.loads((tmp_path / "lunar" / "paper" / "seed0.json").read_text())
    assert len(summary["learner_returns"]) == 20 and summary["learner_return"] == pytest.approx(
        np.mean(summary["learner_returns"])
    )
    model = SupervisedDDPG.load(tmp_path / "lunar" / "paper" / "seed0.zip")  # the learner is kept, its supervisor re-resolved
    assert model.supervisor_spec == "builtin:lunar_lander" and model.k == 1.0
    assert not (tmp_path / "lunar" / "supervisor" / "seed0.zip").exists()
    markdown = write_report(EXPERIMENTS["lunar"], ["supervisor", "paper", "paper_no_pioneer"], tmp_path)
    assert "| good supervisor alone | 1 |" in markdown
    assert (tmp_path / "lunar" / "returns.png").exists() and (tmp_path / "lunar" / "pioneer.png").exists()
    # no weak-supervisor run, so no good-vs-weak figure (it would show the paper's row alone)
    assert not (tmp_path / "lunar" / "good_vs_bad.png").exists()


def test_cheetah_labels_name_its_supervisor_weak():
    cheetah = EXPERIMENTS["cheetah"]
    assert cheetah.methods["supervisor"].label == "weak supervisor alone"
    assert cheetah.methods["adaptive_td3"].label == "default (adaptive), TD3: weak supervisor"
    assert cheetah.methods["supervisor"].supervisor == "builtin:half_cheetah_weak"
    assert EXPERIMENTS["lunar"].methods["paper"].label == "paper: good supervisor + pioneer"
    assert "adaptive_td3" in cheetah.default_methods and cheetah.methods["paper_no_pioneer"].kwargs["use_pioneer"] is False


# issue 46: the supervision keywords that stay (common/keywords.py), written out here: the tables must keep to them
KEPT_KEYWORDS = {
    "supervisor", "failure", "preset", "k", "k_decay", "k_decay_every", "k_target_return", "k_target_window",
    "imitation_coef", "use_pioneer", "pioneer_gradient_steps", "pioneer_batch_size", "pioneer_learning_rate",
    "pioneer_buffer_size", "pioneer_threshold", "ensemble_size", "supervisor_checks", "release_margin", "check_learner",
    "imitation_steps", "pace_choice", "learner_alone_every",
}  # fmt: skip
RETIRED_KEYWORDS = {
    "k_min", "pioneer_target", "handover_states", "imitation_floor", "imitation_release_k", "q_filter", "critic_burn_in",
    "k_require_no_failure", "k_require_no_worse", "k_critic_check", "fallback_threshold", "normalize_q", "arbitration",
    "arbitration_margin", "arbitration_default", "release_confident", "target_subset", "learner_takes_states",
    "adaptive_trust", "choose_action", "explore_supervisor", "k_step_back",
}  # fmt: skip
BASELINES = ("JSRLTD3", "ResidualTD3")  # the peers' own keywords are theirs (ResidualTD3's critic_burn_in)


def _sb3_keywords(algo: str) -> set[str]:
    """The constructor keywords of the SB3 class under ``algo`` (SupervisedTD3: TD3's), and a peer's own."""
    import inspect

    from stable_baselines3 import DDPG, SAC, TD3

    from sb3_supervised.experiments.runner import ALGOS

    base = {"DDPG": DDPG, "TD3": TD3, "SAC": SAC}.get(algo.removeprefix("Supervised"), TD3)  # the peers run on TD3
    own = set(inspect.signature(ALGOS[algo].__init__).parameters) if algo in BASELINES else set()
    return set(inspect.signature(base.__init__).parameters) | own


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_every_row_of_a_table_uses_only_the_kept_keywords(name):
    assert len(KEPT_KEYWORDS) == len(RETIRED_KEYWORDS) == 22 and not KEPT_KEYWORDS & RETIRED_KEYWORDS
    for row in EXPERIMENTS[name].methods.values():
        if row.algo is None:  # a supervisor alone: no model
            assert row.kwargs == {} and row.supervisor is not None
            continue
        keywords = set(row.kwargs)
        if row.algo.startswith("Supervised"):
            assert not keywords & RETIRED_KEYWORDS, (row.name, keywords & RETIRED_KEYWORDS)
            assert keywords <= KEPT_KEYWORDS | _sb3_keywords(row.algo), (row.name, keywords - KEPT_KEYWORDS)
            assert row.kwargs.get("preset", "adaptive") in ("paper", "adaptive", "choice"), row.name
            assert row.kwargs.get("pace_choice", False) in (True, False), row.name  # "blend" is retired
        else:  # SB3 from scratch or a peer: its own class's keywords only
            assert keywords <= _sb3_keywords(row.algo), (row.name, keywords)


@pytest.mark.parametrize("name", [name for name, e in sorted(EXPERIMENTS.items()) if not e.goal])
def test_every_row_of_a_table_builds_its_model(name):
    """What ``python -m sb3_supervised.experiments <name> --methods <row>`` builds, for every row (the arm: too slow)."""
    from sb3_supervised.experiments.__main__ import _methods
    from sb3_supervised.experiments.runner import make_model

    experiment = EXPERIMENTS[name]
    assert _methods(name, ["all"]) == list(experiment.methods)
    for row in experiment.methods.values():
        if row.algo is not None:
            model = make_model(experiment, row, seed=0)
            assert type(model).__name__ == row.algo and model.seed == 0
            model.env.close()


def test_supervisor_share_column_by_hand():
    from sb3_supervised.experiments.report import run_metrics as metrics

    df = pd.DataFrame({"return": [1.0] * 6, "failure": [0] * 6, "k": [1.0, 0.9, 0.5, 0.2, 0.1, 0.05],
                       "handover_jump": [np.nan] * 6, "timesteps": np.arange(1, 7) * 10, "fallbacks": [0] * 6,
                       "supervisor_share": [1.0, 0.95, 0.6, 0.04, 0.1, 0.03]})  # fmt: skip
    assert metrics(df, {}, EXPERIMENTS["lunar"])["share_done_episode"] == 4  # the first episode at or below 5 %
    assert np.isnan(metrics(df.drop(columns="supervisor_share"), {}, EXPERIMENTS["lunar"])["share_done_episode"])
    no_supervisor = df.assign(k=0.0, supervisor_share=0.0)  # plain DDPG / TD3: nothing was handed over
    assert np.isnan(metrics(no_supervisor, {}, EXPERIMENTS["lunar"])["share_done_episode"])


def test_figures_hold_at_most_six_lines_per_panel():
    from sb3_supervised.experiments.report import panels

    names = [f"m{i}" for i in range(11)]  # the old all-methods figure: 11 lines, repeated colours
    assert panels(names) == [names[:6], names[6:]]
    assert panels(names[:6]) == [names[:6]]
    assert panels(names[:7]) == [names[:4], names[4:7]]
    assert panels([]) == [[]]


def test_seed_band_is_the_mean_and_range_of_the_smoothed_seeds():
    from sb3_supervised.experiments.report import seed_band

    mean, low, high = seed_band([np.array([0.0, 2.0, 4.0]), np.array([2.0, 2.0, 2.0])], window=2)
    # seed 0 smoothed: 0, 1, 3; seed 1: 2, 2, 2
    np.testing.assert_allclose(mean, [1.0, 1.5, 2.5])
    np.testing.assert_allclose(low, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(high, [2.0, 2.0, 3.0])


class _CostlyEpisodes:
    """Episodes of 5 steps; every second episode reports cost 1 at its third step only (0 at its last)."""

    def __new__(cls):
        import gymnasium as gym
        from gymnasium import spaces

        class Env(gym.Env):
            observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
            action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
            episodes = 0

            def reset(self, *, seed=None, options=None):
                super().reset(seed=seed)
                self.t, Env.episodes = 0, Env.episodes + 1
                return np.zeros(2, np.float32), {}

            def step(self, action):
                self.t += 1
                cost = float(self.t == 3 and Env.episodes % 2 == 0)
                return np.zeros(2, np.float32), 0.0, self.t == 5, False, {"cost": cost}

        return Env()


def test_runner_sums_the_cost_of_each_episode(tmp_path, monkeypatch):
    """failure='cost' reads the episode's summed cost; the last step's alone (0 here) would count no failure."""
    import dataclasses

    from sb3_supervised.experiments.configs import Method

    experiment = dataclasses.replace(
        EXPERIMENTS["panda"],
        name="costly",
        make_env=_CostlyEpisodes,
        policy="MlpPolicy",
        hyperparams=dict(learning_starts=1_000, noise_std=0.1),
        methods={
            "td3": Method("td3", "TD3", "TD3"),
            "supervisor": Method("supervisor", "zero", None, lambda obs: obs[:, :1] * 0),  # type: ignore[arg-type]
        },
    )
    monkeypatch.setitem(EXPERIMENTS, "costly", experiment)
    for method in ("td3", "supervisor"):
        run_one("costly", method, seed=0, episodes=4, out=str(tmp_path), progress_bar=False)
        failures = pd.read_csv(tmp_path / "costly" / method / "seed0.csv")["failure"].tolist()
        assert sum(failures) == 2 and failures in ([0, 1, 0, 1], [1, 0, 1, 0]), (method, failures)


def test_cube_off_the_table_is_a_cost():
    pytest.importorskip("panda_gym")
    from sb3_supervised.experiments.envs import make_panda_push

    env = make_panda_push()
    env.reset(seed=0)
    assert env.step(np.zeros(3, np.float32))[4]["cost"] == 0.0
    env.unwrapped.sim.set_base_pose("object", np.array([0.0, 0.0, -0.3]), np.array([0.0, 0.0, 0.0, 1.0]))
    assert env.step(np.zeros(3, np.float32))[4]["cost"] == 1.0


def test_the_pick_reads_the_cube_height_after_the_fingers_width():
    pytest.importorskip("panda_gym")
    from sb3_supervised.experiments.envs import make_panda_pick_and_place

    env = make_panda_pick_and_place()
    env.reset(seed=1)  # the cube at y = -0.023: observation[8], the push's index, would read it as fallen
    assert env.step(np.zeros(4, np.float32))[4]["cost"] == 0.0
    env.unwrapped.sim.set_base_pose("object", np.array([0.0, 0.0, -0.3]), np.array([0.0, 0.0, 0.0, 1.0]))
    obs, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert obs["observation"][9] < 0 and info["cost"] == 1.0


def test_demonstrations_are_logged_supervisor_episodes_in_the_buffer_before_training(tmp_path, monkeypatch):
    import dataclasses

    from sb3_supervised.experiments import runner
    from sb3_supervised.experiments.configs import Method

    lunar = EXPERIMENTS["lunar"]
    method = Method(
        "demo", "demo", "SupervisedTD3", "builtin:lunar_lander", {"preset": "paper"}, demonstrations=2, pretrain_steps=5
    )
    model = runner.make_model(lunar, method, seed=0)
    env = runner.base_env(lunar)
    transitions, episodes = runner.supervisor_episodes(env, model.supervisor, 2, seed=20_000)
    n = sum(episode["length"] for episode in episodes)
    assert len(transitions["rewards"]) == n and transitions["terminated"][-1] | transitions["truncated"][-1]
    assert transitions["rewards"].sum() == pytest.approx(sum(episode["ret"] for episode in episodes), rel=1e-5)
    cloned = []
    monkeypatch.setattr(type(model), "pretrain_actor", lambda self, steps, batch_size=None: cloned.append(steps) or 0.0)
    runner.demonstrate(model, lunar, method, seed=0)  # the same seed: the same two episodes
    assert model.replay_buffer.pos == n and cloned == [5] and model.num_timesteps == 0
    np.testing.assert_allclose(model.replay_buffer.observations[:n, 0], transitions["observations"])
    # the runner calls it before learn(); the training episodes it records are the env's own
    experiment = dataclasses.replace(lunar, methods={**lunar.methods, "demo": method})
    monkeypatch.setitem(EXPERIMENTS, "lunar", experiment)
    calls = []
    monkeypatch.setattr(runner, "demonstrate", lambda *args: calls.append(args[2].name))
    runner.run_one("lunar", "demo", seed=0, episodes=1, out=str(tmp_path), progress_bar=False)
    assert calls == ["demo"] and len(pd.read_csv(tmp_path / "lunar" / "demo" / "seed0.csv")) == 1


def test_the_supervisor_alone_with_the_trainings_noise(monkeypatch):
    """``noise_std``: the action in the box scaled to [-1, 1] gets N(0, std) and is clipped, as NormalActionNoise acts."""
    import gymnasium as gym

    from sb3_supervised.experiments import runner

    class Recorder(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
        action_space = gym.spaces.Box(np.array([0.0, -4.0], dtype=np.float32), np.array([2.0, 4.0], dtype=np.float32))

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return np.zeros(1, dtype=np.float32), {}

        def step(self, action):
            self.actions.append(np.array(action))
            self.t += 1
            return np.zeros(1, dtype=np.float32), 0.0, False, self.t == 1000, {}

    env = Recorder()
    env.actions = []
    near_edge = lambda obs: np.tile([1.0, 3.6], (len(obs), 1))  # scaled: (0, 0.9)  # noqa: E731
    runner.supervisor_episodes(env, near_edge, 1, seed=0)
    np.testing.assert_array_equal(np.array(env.actions), np.tile([1.0, 3.6], (1000, 1)))  # no noise by default
    env.actions = []
    runner.supervisor_episodes(env, near_edge, 1, seed=0, noise_std=0.1)
    scaled = (np.array(env.actions) - [1.0, 0.0]) / [1.0, 4.0]
    assert scaled.min() >= -1.0 and scaled.max() == 1.0  # clipped: 0.9 + noise passes 1 in about 16 % of steps
    assert np.mean(scaled[:, 1] == 1.0) == pytest.approx(0.16, abs=0.04)
    assert np.std(scaled[:, 0]) == pytest.approx(0.1, rel=0.1) and np.mean(scaled[:, 0]) == pytest.approx(0.0, abs=0.02)
    # the arm's row with the training's noise: the supervisor alone with the experiment's noise_std; the plain row none
    called = []
    original = runner.supervisor_episodes
    monkeypatch.setattr(runner, "supervisor_episodes", lambda *args: called.append(args[4]) or original(*args))
    for name in ("supervisor_noise", "supervisor"):
        runner._run_supervisor_alone(EXPERIMENTS["panda"], EXPERIMENTS["panda"].methods[name], 0, 1, None)
    assert called == [EXPERIMENTS["panda"].hyperparams["noise_std"], 0.0] and called[0] > 0


def test_headline_table_by_hand(tmp_path):
    """Failures, their ratio to the same supervisor alone, the learner, the last 20, the share kept low after half."""
    from sb3_supervised.experiments.report import headline

    experiment = EXPERIMENTS["lunar"]  # 300 episodes: "after 150"
    alone, ours = tmp_path / "lunar" / "supervisor", tmp_path / "lunar" / "adaptive_td3"
    alone.mkdir(parents=True)
    ours.mkdir(parents=True)
    for seed, failures in enumerate([4, 6]):  # the supervisor alone: 4 and 6 failures, mean 5
        _run([-1.0] * failures + [100.0] * (300 - failures), [1.0] * 300).assign(supervisor_share=1.0).to_csv(
            alone / f"seed{seed}.csv", index=False
        )
    # ours: 1 and 2 failures (mean 1.5: 0.30x); share 0.5 to episode 200, then 0.01: 100 of the last 150 episodes low
    share = [0.5] * 200 + [0.01] * 100
    for seed, failures in enumerate([1, 2]):
        _run([-1.0] * failures + [200.0] * (280 - failures) + [250.0] * 20, [0.0] * 300).assign(
            k=list(np.linspace(1, 0, 300)), supervisor_share=share
        ).to_csv(ours / f"seed{seed}.csv", index=False)
        (ours / f"seed{seed}.json").write_text(json.dumps({"learner_return": 280.0 + seed}))
    markdown = headline(experiment, ["supervisor", "adaptive_td3"], tmp_path)
    assert "episodes after 150 with supervisor share ≤ 5 % (%)" in markdown
    assert "| good supervisor alone | 2 | 5 (4, 6) | – | – | 100 (100, 100) | 0 (0, 0) |" in markdown
    row = "| default (adaptive), TD3: good supervisor | 2 | 2 (1, 2) | 0.30 | 280 (280, 281) | 250 (250, 250) | 67 (67, 67) |"
    assert row in markdown
    (ours / "seed1.csv").unlink()  # one seed: the ratio is to that seed's own supervisor run, 1 / 4
    assert "| 1 | 1 | 0.25 | 280 |" in headline(experiment, ["supervisor", "adaptive_td3"], tmp_path)


def test_every_committed_report_is_rebuilt_from_its_csvs():
    """``python -m sb3_supervised.experiments.rebuild --check``: each table under docs/results is what its CSVs give."""
    from sb3_supervised.experiments.rebuild import REPORTS, differing

    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    assert differing(results) == []
    # the archive's reports (rows of retired mechanisms) are not rebuilt: their rows left the tables
    committed = {
        p.relative_to(results).as_posix() for p in results.glob("*/*.md") if p.parent.name not in ("bench", "archive")
    }
    assert {f"{r.experiment}/{r.name}.md" for r in REPORTS} == committed


def test_a_changed_csv_is_caught_by_the_rebuild_check(tmp_path):
    import shutil

    from sb3_supervised.experiments.rebuild import REPORTS, differing

    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    shutil.copytree(results / "reacher", tmp_path / "reacher", ignore=shutil.ignore_patterns("*.png"))
    report = [r for r in REPORTS if (r.experiment, r.name) == ("reacher", "default")]
    assert differing(tmp_path, report, with_overview=False) == []
    csv_path = tmp_path / "reacher" / "jsrl" / "seed0.csv"
    lines = csv_path.read_text().splitlines()
    fields = lines[-1].split(",")
    fields[2] = "0.0"  # the last episode's return
    csv_path.write_text("\n".join([*lines[:-1], ",".join(fields)]) + "\n")
    assert differing(tmp_path, report, with_overview=False) == ["reacher/default.md"]


def test_overview_cell_by_hand(tmp_path):
    """``failures / score``: mean failures over the seeds; the learner alone, or the supervisor's own mean return."""
    from sb3_supervised.experiments.report import _runs, overview_cell

    experiment = EXPERIMENTS["lunar"]
    alone, ours = tmp_path / "lunar" / "supervisor", tmp_path / "lunar" / "adaptive_td3"
    for folder in (alone, ours):
        folder.mkdir(parents=True)
    for seed, failures in enumerate([4, 6, 8]):  # failures 4, 6, 8: mean 6; returns: failures at -10, the rest 110
        _run([-10.0] * failures + [110.0] * (100 - failures), [1.0] * 100).to_csv(alone / f"seed{seed}.csv", index=False)
    assert (
        overview_cell(_runs(tmp_path, experiment, "supervisor"), alone=True)
        == f"6 / {np.mean([110 - 1.2 * f for f in (4, 6, 8)]):.0f}"
    )
    for seed in range(2):
        _run([-1.0] + [200.0] * 99, [0.0] * 100).to_csv(ours / f"seed{seed}.csv", index=False)
        (ours / f"seed{seed}.json").write_text(json.dumps({"learner_return": 250.0 + 10 * seed}))
    assert overview_cell(_runs(tmp_path, experiment, "adaptive_td3"), alone=False) == "1 / 255 (2 seeds)"
    assert overview_cell(_runs(tmp_path, experiment, "jsrl"), alone=False) == "not run"


def test_goal_table_and_success_windows_by_hand(tmp_path):
    """PandaPush (success: return > -49.5): success per 50-episode window, its worst window, failures, learner alone."""
    from sb3_supervised.experiments.report import goal_table, success_windows

    experiment = EXPERIMENTS["panda"]
    assert experiment.goal
    run = _run([-10.0] * 45 + [-50.0] * 5 + [-50.0] * 30 + [-20.0] * 20 + [-5.0] * 10, [0.5] * 110)
    np.testing.assert_allclose(success_windows(run, experiment), [90.0, 40.0])  # the last 10 episodes: no whole window
    alone, ours = tmp_path / "panda" / "supervisor", tmp_path / "panda" / "choice_td3"
    alone.mkdir(parents=True)
    ours.mkdir(parents=True)
    run.assign(failure=[False] * 108 + [True] * 2).to_csv(alone / "seed0.csv", index=False)
    run.assign(failure=[True] * 6 + [False] * 104).to_csv(ours / "seed0.csv", index=False)
    (ours / "seed0.json").write_text(json.dumps({"learner_returns": [-50.0, -3.0, -7.0, -50.0]}))
    markdown = goal_table(experiment, ["supervisor", "choice_td3"], tmp_path)
    assert "learner alone (k=0) success % of 4" in markdown
    # 45 + 20 + 10 of 110 episodes succeeded: 68 %; worst window 40 %; 2 failures alone, 6 ours (3.0x); learner 2 of 4
    assert "| scripted push alone | 1 | 68 | 40 | 2 | 1.0 | – |" in markdown
    assert "| 1 | 68 | 40 | 6 | 3.0 | 50 |" in markdown


def test_goal_report_draws_the_methods_it_is_told(tmp_path, monkeypatch):
    """A goal task's success figure draws ``drawn`` (with runs) when given, else the rows; the table keeps every row."""
    from sb3_supervised.experiments import report

    experiment = EXPERIMENTS["panda"]
    for method in ("supervisor", "jsrl", "choice_td3"):
        (tmp_path / "panda" / method).mkdir(parents=True)
        _run([-10.0] * 50, [0.5] * 50).to_csv(tmp_path / "panda" / method / "seed0.csv", index=False)
    drawn_calls: list[list[str]] = []
    monkeypatch.setattr(report, "_success_curves", lambda _e, methods, *_: drawn_calls.append(methods))
    rows = ["supervisor", "jsrl", "choice_td3"]
    markdown = report.write_report(experiment, rows, tmp_path, name="handover", drawn=("choice_td3", "residual", "supervisor"))
    assert drawn_calls == [["choice_td3", "supervisor"]]  # residual has no run
    assert markdown.count("| 1 | 100 |") == 3
    report.write_report(experiment, rows, tmp_path, name="handover")
    assert drawn_calls[-1] == rows


def test_a_method_gives_the_actor_its_own_layers_and_the_critics_keep_the_experiments():
    from sb3_supervised.experiments import runner
    from sb3_supervised.experiments.configs import Method

    lunar = EXPERIMENTS["lunar"]
    deep = Method("deep", "deep", "SupervisedTD3", "builtin:lunar_lander", {"preset": "adaptive"}, actor_net=(32, 16, 8))
    model = runner.make_model(lunar, deep, seed=0)
    actor_layers = [m.out_features for m in model.actor.mu if isinstance(m, th.nn.Linear)]
    assert actor_layers == [32, 16, 8, 2]  # LunarLanderContinuous: 2 actions
    assert [layer.weight.shape[-1] for layer in model.critic.layers] == [64, 64, 1]  # the experiment's 64 x 64, 5 members
    assert model.critic.layers[0].weight.shape[0] == 5
    plain = runner.make_model(lunar, lunar.methods["adaptive_td3"], seed=0)
    assert [m.out_features for m in plain.actor.mu if isinstance(m, th.nn.Linear)] == [64, 64, 2]


def test_a_methods_keywords_override_the_experiments_hyperparameters():
    from sb3_supervised.experiments import runner

    panda = EXPERIMENTS["panda"]
    assert panda.hyperparams["learning_starts"] == 1_000
    row = panda.methods["hold_deep_2steps_early"]
    model = runner.make_model(panda, row, seed=0)
    try:
        assert model.learning_starts == 100 and model.gradient_steps == 2  # the row's, over the experiment's 1 000 and 1
        assert model.gamma == panda.hyperparams["gamma"] == 0.95  # what the row does not set stays the experiment's
    finally:
        model.env.close()


def test_the_arm_evaluates_the_learner_alone_on_50_episodes_and_lunar_on_20(monkeypatch):
    from sb3_supervised.experiments import runner

    assert EXPERIMENTS["panda"].eval_episodes == EXPERIMENTS["panda_pick"].eval_episodes == 50
    assert EXPERIMENTS["lunar"].eval_episodes == 20
    asked = []
    monkeypatch.setattr(
        runner,
        "evaluate_policy",
        lambda model, env, n_eval_episodes, **kw: (asked.append(n_eval_episodes) or [0.0] * n_eval_episodes, None),
    )
    monkeypatch.setattr(runner, "make_env", lambda experiment, method: type("Env", (), {"reset": lambda self, seed: None})())
    assert len(runner.learner_returns(None, EXPERIMENTS["panda"], EXPERIMENTS["panda"].methods["td3_her"], 0)) == 50
    assert asked == [50]


def test_the_experiments_command_runs_its_tools(monkeypatch):
    """``python -m sb3_supervised.experiments <tool> ...``: the tool's ``main`` with the rest of the arguments."""
    from sb3_supervised.experiments import __main__ as command
    from sb3_supervised.experiments import supervisors

    called = []
    monkeypatch.setattr(supervisors, "main", lambda argv: called.append(argv))
    command.main(["supervisors", "-n", "3", "pendulum"])
    assert called == [["-n", "3", "pendulum"]]
    with pytest.raises(SystemExit):  # an experiment's own arguments still go to its parser
        command.main(["no_such_experiment"])


def test_clone_check_fits_the_actor_to_the_supervisor_alone(monkeypatch):
    from sb3_supervised.experiments import clone_check

    fitted = []
    real = SupervisedTD3.pretrain_actor

    def pretrain(self, steps, batch_size=None):
        fitted.append((steps, [m.out_features for m in self.actor.mu if isinstance(m, th.nn.Linear)], self.replay_buffer.pos))
        return real(self, steps, batch_size)

    monkeypatch.setattr(SupervisedTD3, "pretrain_actor", pretrain)
    score, loss, _ = clone_check.clone_success("lunar", (16,), demos=1, steps=3, episodes=1, seed=0)
    ((steps, layers, logged),) = fitted
    assert steps == 3 and layers == [16, 2] and logged > 0  # one logged heuristic episode in the buffer, then the fit
    assert np.isfinite(score) and loss >= 0


def test_clone_check_clones_a_saved_learner_further_and_scores_it_after_each_stage(monkeypatch, tmp_path):
    from sb3_supervised.experiments import clone_check

    from sb3_supervised.experiments import runner

    experiment = EXPERIMENTS["lunar"]
    model = runner.make_model(experiment, experiment.methods["adaptive_td3"], 0)
    model.save(tmp_path / "learner.zip")
    fitted = []
    real = SupervisedTD3.pretrain_actor

    def pretrain(self, steps, batch_size=None):
        fitted.append((steps, self.replay_buffer.pos))
        return real(self, steps, batch_size)

    monkeypatch.setattr(SupervisedTD3, "pretrain_actor", pretrain)
    rows = clone_check.clone_more("lunar", str(tmp_path / "learner.zip"), "adaptive_td3", 1, [3, 5], episodes=1, seed=0)
    assert [steps for steps, _, _ in rows] == [0, 3, 5]
    assert [steps for steps, _ in fitted] == [3, 2] and fitted[0][1] > 0  # cumulative stages, on the logged episode
    assert all(np.isfinite(score) for _, score, _ in rows) and np.isnan(rows[0][2]) and rows[2][2] >= 0


def test_imitation_check_measures_the_two_pulls_on_the_supervisors_states(tmp_path):
    """``imitation_check``: per state, |μ_a - μ_s|, λ w |μ_a - μ_s|, and |∂(Q_1 / mean|Q|)/∂μ_a| by differences."""
    from sb3_supervised.experiments import imitation_check as check

    from sb3_supervised.experiments import runner

    experiment = EXPERIMENTS["lunar"]
    model = runner.make_model(experiment, experiment.methods["adaptive_td3"], 0)
    model.k = 0.5  # the blend: Q_1(s, 0.5 μ_s + 0.5 μ_a), λ = max(k, the floor 1) = 1
    model.save(tmp_path / "learner.zip")
    found = check.pulls("lunar", "adaptive_td3", str(tmp_path / "learner.zip"), episodes=1, seed=3)
    assert found["k"] == 0.5 and found["imitation_lambda"] == 1.0

    transitions, _ = runner.supervisor_episodes(runner.base_env(experiment), model.supervisor, 1, 3)
    learner = model.policy.scale_action(model.predict(transitions["observations"], deterministic=True)[0])
    supervisor = model.policy.scale_action(transitions["actions"])
    distance = np.linalg.norm(learner - supervisor, axis=1)
    np.testing.assert_allclose(found["distance"], distance, atol=1e-5)
    kept = ~found["released"]
    np.testing.assert_allclose(found["imitation"], np.where(kept, distance, 0.0), atol=1e-5)

    obs = th.as_tensor(transitions["observations"], dtype=th.float32)
    mu_s, mu_a = th.as_tensor(supervisor, dtype=th.float32), th.as_tensor(learner, dtype=th.float32)
    with th.no_grad():
        scale = model.critic.q1_forward(obs, 0.5 * mu_s + 0.5 * mu_a).abs().mean()
        eps, rows = 1e-3, []
        for j in range(2):  # central differences in each action dimension of the learner's action
            step = th.zeros(2)
            step[j] = eps
            up = model.critic.q1_forward(obs, 0.5 * mu_s + 0.5 * (mu_a + step))
            down = model.critic.q1_forward(obs, 0.5 * mu_s + 0.5 * (mu_a - step))
            rows.append(((up - down) / (2 * eps) / scale).squeeze(-1))
    differences = th.stack(rows, dim=1).norm(dim=1).numpy()
    close = np.isclose(found["policy"], differences, rtol=2e-2, atol=1e-4)
    assert close.mean() > 0.95 and differences.max() > 0.1  # a few states sit on a ReLU's kink within eps


def test_a_normalised_row_trains_on_standardised_observations_and_is_evaluated_under_its_frozen_statistics(
    tmp_path, monkeypatch
):
    import dataclasses

    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_supervised.experiments import runner

    lunar = EXPERIMENTS["lunar"]
    raw_method = lunar.methods["adaptive_td3"]
    method = dataclasses.replace(
        raw_method, name="norm", normalize_obs=True, kwargs={**raw_method.kwargs, "learning_starts": 50}
    )
    model = runner.make_model(lunar, method, seed=0)
    env = model.get_vec_normalize_env()
    assert isinstance(env, VecNormalize) and env.norm_obs and not env.norm_reward
    model.learn(300)
    assert env.obs_rms.count > 300  # the statistics moved with the training's observations
    # the buffer keeps the raw observations, and the supervisor's actions stored are its actions at them
    stored = model.replay_buffer.observations[:300, 0]
    assert np.abs(stored).max() > 1.5 or np.abs(stored - env.obs_rms.mean).max() > 0.1  # not standardised ones
    expected = np.clip(model.policy.scale_action(model.supervisor(stored)), -1, 1)
    np.testing.assert_allclose(model.replay_buffer.supervisor_actions[:300, 0], expected, atol=1e-6)

    seen = {}

    def evaluate(model, env, n_eval_episodes, **kwargs):
        seen["env"], seen["first"] = env, env.reset()
        return [0.0] * n_eval_episodes, None

    monkeypatch.setattr(runner, "evaluate_policy", evaluate)
    runner.learner_returns(model, lunar, method, seed=3)
    evaluation = seen["env"]
    assert isinstance(evaluation, VecNormalize) and not evaluation.training  # frozen: evaluating moves nothing
    np.testing.assert_array_equal(evaluation.obs_rms.mean, env.obs_rms.mean)
    # the same episodes as a raw row's evaluation: one seeded reset, then evaluate_policy's own
    plain = runner.make_env(lunar, raw_method)
    plain.reset(seed=10_003)
    first_raw, _ = plain.reset()
    np.testing.assert_allclose(evaluation.get_original_obs()[0], first_raw)
    np.testing.assert_allclose(seen["first"][0], evaluation.normalize_obs(first_raw[None])[0], rtol=1e-5)


def test_logged_episodes_set_a_normalised_rows_statistics_before_cloning(monkeypatch):
    import dataclasses

    from sb3_supervised.experiments import runner

    lunar = EXPERIMENTS["lunar"]
    method = dataclasses.replace(lunar.methods["adaptive_td3"], name="norm", normalize_obs=True, demonstrations=2)
    model = runner.make_model(lunar, method, seed=0)
    logged = {}
    prefill = model.prefill_replay_buffer
    monkeypatch.setattr(model, "prefill_replay_buffer", lambda **t: logged.update(t) or prefill(**t))
    runner.demonstrate(model, lunar, method, seed=0)
    rms = model.get_vec_normalize_env().obs_rms
    observations = logged["observations"]
    assert rms.count == pytest.approx(len(observations) + 1e-4)  # RunningMeanStd starts at a count of 1e-4
    np.testing.assert_allclose(rms.mean, observations.mean(axis=0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(rms.var, observations.var(axis=0), rtol=1e-3, atol=1e-6)


def test_clone_check_standardises_and_keeps_the_real_goals_when_asked(monkeypatch):
    from sb3_supervised.experiments import clone_check

    seen = []
    real = SupervisedTD3.pretrain_actor

    def pretrain(self, steps, batch_size=None):
        seen.append((self.get_vec_normalize_env(), self.replay_buffer.her_ratio))
        return real(self, steps, batch_size)

    monkeypatch.setattr(SupervisedTD3, "pretrain_actor", pretrain)
    clone_check.clone_success("panda", (16,), demos=1, steps=1, episodes=1, seed=0, normalize=True, real_goals=True)
    clone_check.clone_success("panda", (16,), demos=1, steps=1, episodes=1, seed=0)
    (normalized, no_relabelling), (plain, relabelling) = seen
    assert normalized is not None and normalized.obs_rms["observation"].count > 1  # the logged episode's statistics
    assert plain is None
    assert no_relabelling == 0.0 and relabelling == pytest.approx(0.8)  # n_sampled_goal 0 against the experiment's 4
    with pytest.raises(ValueError, match="--real-goals needs an experiment with HER"):
        clone_check.clone_success("lunar", (16,), demos=1, steps=1, episodes=1, seed=0, real_goals=True)


# A Pendulum-v1 swing-up is chaotic: the last bits of numpy's sin/cos (the SIMD kernel a CPU gets) decide the fourth
# decimal of a return. The committed seed 1, episode 5 reads -833.1044; this kind of machine gives -833.1051 (7e-4).
# 0.01 is 14x that gap, and a gain 0.1 % off (kp 8.01) moves the same episode by 25 (a test below holds that).
ROLLOUT_TOLERANCE = 0.01


PENDULUM_V1 = Path(__file__).parents[1] / "docs" / "results" / "pendulum_v1"  # the committed runs of pendulum_v1


def _committed_alone(seed: int, episodes: int) -> np.ndarray:
    """The first ``episodes`` returns of the committed ``kp8_kd1/alone_seed<seed>.csv``."""
    lines = (PENDULUM_V1 / "kp8_kd1" / f"alone_seed{seed}.csv").read_text().splitlines()
    assert lines[0] == "episode,return,failure"
    return np.array([float(line.split(",")[1]) for line in lines[1 : episodes + 1]])


def _alone_returns(tmp_path, monkeypatch, kp: float, kd: float, seed: int, episodes: int):
    """The script's ``alone`` over ``episodes`` episodes into ``tmp_path``: (returns as written, mean, failures)."""
    from sb3_supervised.experiments import pendulum_v1 as check

    monkeypatch.setattr(check, "OUT", tmp_path)
    monkeypatch.setattr(check, "EPISODES", episodes)
    mean, failures = check.alone(kp, kd, seed=seed)
    written = (tmp_path / f"kp{kp:g}_kd{kd:g}" / f"alone_seed{seed}.csv").read_text().splitlines()
    assert written[0] == "episode,return,failure" and [line.split(",")[0] for line in written[1:]] == [
        str(i + 1) for i in range(episodes)
    ]
    returns = np.array([float(line.split(",")[1]) for line in written[1:]])
    assert [int(line.split(",")[2]) for line in written[1:]] == [int(value < -400) for value in returns]
    return returns, mean, failures


def test_pendulum_controller_check_reproduces_the_committed_controller_alone(tmp_path, monkeypatch):
    """The controller alone: episode ``i`` of seed ``s`` from ``reset(seed=1000 s + i)``, failure = return below -400."""
    returns, mean, failures = _alone_returns(tmp_path, monkeypatch, 8.0, 1.0, seed=1, episodes=6)
    np.testing.assert_allclose(returns, _committed_alone(1, 6), rtol=0, atol=ROLLOUT_TOLERANCE)
    assert failures == sum(value < -400 for value in returns) == 3  # the weak gains: some swing through
    assert mean == pytest.approx(np.mean(returns), abs=1e-3)


@pytest.mark.parametrize("kp, kd", [(8.01, 1.0), (8.0, 1.01)])
def test_the_rollout_tolerance_still_catches_another_gain(tmp_path, monkeypatch, kp, kd):
    """A controller 0.1 % off in one gain is not the committed one: its returns leave the tolerance."""
    returns, _, _ = _alone_returns(tmp_path, monkeypatch, kp, kd, seed=1, episodes=6)
    assert np.abs(returns - _committed_alone(1, 6)).max() > 10 * ROLLOUT_TOLERANCE


def test_results_md_shows_the_pendulum_controller_table_the_committed_csvs_give(monkeypatch):
    """results.md's table of ``pendulum_v1`` is pasted by hand: it must be ``--report``'s."""
    from sb3_supervised.experiments import pendulum_v1 as check

    monkeypatch.setattr(check, "OUT", PENDULUM_V1)  # the committed folder, whatever the working directory
    results = (Path(__file__).parents[1] / "docs" / "results.md").read_text()
    assert check.report() in results


def test_pendulum_controller_check_blend_at_k_1_is_the_controller_alone_and_scales_its_torque_below(monkeypatch):
    from sb3_supervised.experiments import pendulum_v1 as check

    returns = _committed_alone(0, 4)
    monkeypatch.setattr(check, "EPISODES", 4)
    mean, failures = check.blended(8.0, 1.0, 1.0)
    assert mean == pytest.approx(np.mean(returns), abs=ROLLOUT_TOLERANCE)
    assert failures == sum(value < -400 for value in returns)
    scaled = []
    monkeypatch.setattr(check, "run_episodes", lambda controller, *args: scaled.append(controller) or (np.ones(1), np.ones(1)))
    check.blended(8.0, 1.0, 0.5)
    upright = np.array([[1.0, 0.0, 0.5]])  # at the top, turning at 0.5: the PD's -8 * 0 - 1 * 0.5, unsaturated
    np.testing.assert_allclose(scaled[0](upright), [[0.5 * -0.5]])  # k mu_s + (1 - k) 0
