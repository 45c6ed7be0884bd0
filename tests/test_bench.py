"""``bench overhead``'s markdown table, on hand-made timings (the benchmark itself is not run)."""

import argparse

from sb3_supervised import bench

# seconds per env step in three repeats; the ratios to DDPG's, repeat by repeat, are worked out by hand
TIMES = {
    "DDPG (SB3)": [0.010, 0.012, 0.011],  # median 11 ms
    "A": [0.011, 0.012, 0.0132],  # median 12 ms; ratios 1.1, 1.0, 1.2: median 1.1 (not 12 / 11 = 1.091)
    "B": [0.009, 0.0144, 0.0099],  # median 9.9 ms; ratios 0.9, 1.2, 0.9: median 0.9
}
TABLE = """LunarLanderContinuous-v3, net 256x256, 3000 steps x 3 repeats (interleaved), 1 torch thread

| variant | ms / env step (median) | ratio to DDPG (median of per-repeat ratios) |
| --- | --- | --- |
| DDPG (SB3) | 11.00 | 1.000 |
| A | 12.00 | 1.100 |
| B | 9.90 | 0.900 |"""


def test_overhead_table_by_hand():
    assert bench.overhead_table(TIMES, "LunarLanderContinuous-v3", [256, 256], 3000, 3) == TABLE


def test_overhead_prints_and_writes_the_same_table(tmp_path, monkeypatch, capsys):
    labels = list(bench.SUITES["default"])
    assert labels[0] == "DDPG (SB3)" and labels[2] == "SupervisedDDPG, default, pioneer off"
    seconds = {label: [0.010, 0.010] for label in labels}
    seconds["SupervisedDDPG, default, pioneer off"] = [0.012, 0.0124]
    calls = []

    def fake_time_per_step(algo: type, steps: int, seed: int, net: list[int], env_id: str, **kwargs) -> float:
        label = labels[len(calls) % len(labels)]  # the variants interleaved, in this order, in every repeat
        assert env_id == bench.ENV_ID
        calls.append((label, seed, kwargs))
        return seconds[label][seed]

    monkeypatch.setattr(bench, "_time_per_step", fake_time_per_step)
    markdown = tmp_path / "sub" / "overhead.md"
    bench.overhead(argparse.Namespace(steps=100, repeats=2, net=[64, 64], plot="", markdown=str(markdown)))
    expected = bench.overhead_table(seconds, bench.ENV_ID, [64, 64], 100, 2)
    assert capsys.readouterr().out == expected + "\n"
    assert markdown.read_text() == expected + "\n"
    assert [line.split(" | ")[0] for line in expected.splitlines()[4:]] == [f"| {label}" for label in labels]
    assert "| SupervisedDDPG, default, pioneer off | 12.20 | 1.220 |" in expected  # ratios 1.2 and 1.24
    assert [seed for _, seed, _ in calls] == [0] * len(labels) + [1] * len(labels)
    assert calls[2][2] == {"supervisor": "builtin:lunar_lander", "use_pioneer": False}


def test_her_suite_times_the_robot_arm_with_her(monkeypatch):
    from stable_baselines3 import HerReplayBuffer

    seen = []
    monkeypatch.setattr(bench, "_time_per_step", lambda _a, _s, _d, _n, env_id, **kw: seen.append((env_id, kw)) or 0.1)
    bench.overhead(argparse.Namespace(steps=10, repeats=1, net=[8], plot="", markdown="", suite="her"))
    assert [env for env, _ in seen] == ["PandaPush-v3"] * 5
    assert all(kw["replay_buffer_class"] is HerReplayBuffer for _, kw in seen)
    assert [kw.get("supervisor") for _, kw in seen] == [None] + ["builtin:panda_push"] * 4
    assert [kw.get("imitation_steps", 0) for _, kw in seen] == [0] * 4 + [4]  # the cost of the cloning steps
