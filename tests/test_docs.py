"""What the docs say is what the code does and what the committed CSVs hold (review round 3, items 15-17 and 19)."""

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_supervised import SupervisedTD3, SupervisionMonitor
from sb3_supervised.common.arbitration import Verdict, state_weight
from sb3_supervised.common.presets import PRESETS, SETTINGS, preset_table

from .helpers import TINY, FixedLengthEnv, half_supervisor

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
README = (ROOT / "README.md").read_text()
RESULTS_MD = (ROOT / "docs" / "results.md").read_text()
GUIDE = (ROOT / "docs" / "guide.md").read_text()


def _flat(text: str) -> str:
    """Markdown prose as one line: the sentences below are searched across its line breaks."""
    return re.sub(r"\s+", " ", text)


def test_the_settings_docs_describe_the_rules_the_code_runs():
    """``learner_takes_states``, ``adaptive_trust`` and ``k_require_no_worse`` (preset settings since issue 46): the rule."""
    takes = SETTINGS["learner_takes_states"]
    assert "``k · max(trust, k)``" in takes and "w = 0" not in takes
    surely_better = Verdict(th.tensor([True, False]), th.tensor([False, False]), th.zeros(2))
    weight = state_weight(0.5, surely_better, takes_states=True, trust=0.2)
    assert weight.tolist() == pytest.approx([0.5 * max(0.2, 0.5), 0.5])  # k · max(trust, k) where surely better, else k
    trust_doc = SETTINGS["adaptive_trust"]
    assert "``2 trust - 1``" in trust_doc and "imitation floor" not in trust_doc
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **{**TINY, "preset": "adaptive"})
    assert model.imitation_lambda == 1.0 and model.release_threshold == pytest.approx(2 * model.trust - 1)
    gate = SETTINGS["k_require_no_worse"]
    assert "``supervisor_checks``" in gate and "Fisher" in gate and "half way back to 1" in gate
    assert "rate before the previous decay" not in gate  # the safe preset's baseline, retired


def test_the_guide_shows_what_each_preset_sets():
    """The guide's table of the presets is :func:`preset_table` (the code's PRESETS), one row per mechanism."""
    assert preset_table() in GUIDE
    table = preset_table().splitlines()
    assert len(table) == 2 + len(PRESETS["adaptive"])
    choice = next(line for line in table if line.startswith("| `k_decay_every` |"))
    assert choice.rstrip(" |").endswith("`2` | `2`")  # adaptive and choice: every 2 episodes, the paper's 4
    assert "adaptive: 10, 0 in the others" not in GUIDE and "adaptive: True, True; off in the others" not in GUIDE


def test_the_monitor_writes_where_path_says_before_the_loggers_folder(tmp_path):
    """The guide: ``path=`` first, then the logger's folder (``tensorboard_log``), else memory only."""
    assert "It writes where `path=` says" in _flat(GUIDE)
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, tensorboard_log=str(tmp_path / "tb"),
                          seed=0, **TINY)  # fmt: skip
    monitor = SupervisionMonitor(tmp_path / "chosen")
    model.learn(20, callback=monitor)
    assert monitor.log_path == tmp_path / "chosen" / "supervision.csv" and monitor.log_path.exists()
    assert not list((tmp_path / "tb").rglob("supervision.csv"))


def _failures(folder: str) -> list[int]:
    return [int(pd.read_csv(path)["failure"].sum()) for path in sorted((RESULTS / folder).glob("seed*.csv"))]


def _listed(values: list[int]) -> str:
    return f"{values[0]}, {values[1]}, {values[2]}"


def test_the_prose_counts_of_a_default_that_fails_more_than_its_supervisor_are_the_csvs():
    """Review item 19: results.md and the README say where the default fails more than the supervisor alone."""
    td3, ddpg, alone = _failures("lunar/adaptive_td3"), _failures("lunar/adaptive"), _failures("lunar/supervisor")
    assert sum(td3) > sum(alone) and sum(ddpg) > sum(alone)  # the claim "no row fails more" was false
    flat = _flat(RESULTS_MD)
    assert (
        f"the good heuristic, {sum(td3)} against its {sum(alone)} in 900 episodes, on TD3 ({_listed(td3)} against "
        f"{_listed(alone)}) and on DDPG ({_listed(ddpg)})" in flat
    )
    soft, soft_alone = _failures("lunar_check/adaptive_td3_weak"), _failures("lunar_check/weak_supervisor")
    worse = [seed for seed in range(3) if soft[seed] > soft_alone[seed]]
    assert worse == [1] and f"supervisor's seed 1, {soft[1]} against its {soft_alone[1]}" in flat
    assert "No row fails more than its supervisor alone" not in RESULTS_MD
    readme = _flat(README)
    assert f"crashed {td3[0]}, {td3[1]} and {td3[2]} times in 300 episodes against the controller's own {alone[0]}, " in readme
    assert f"({sum(td3)} against {sum(alone)})" in readme and "crashes as rarely as the controller alone" not in readme


def test_the_prose_first_100_episodes_learner_and_reacher_figures_are_the_csvs():
    with_checks = [
        int(pd.read_csv(p)["failure"][:100].sum()) for p in sorted((RESULTS / "pendulum/adaptive_td3_weak").glob("seed*.csv"))
    ]
    without = [
        int(pd.read_csv(p)["failure"][:100].sum())
        for p in sorted((RESULTS / "pendulum/adaptive_td3_weak_no_checks").glob("seed*.csv"))
    ]
    flat = _flat(RESULTS_MD)
    assert f"in the first 100 episodes {_listed(with_checks)} against {_listed(without)} (the same runs)" in flat
    ddpg = [json.loads(p.read_text())["learner_return"] for p in sorted((RESULTS / "lunar/adaptive").glob("seed*.json"))]
    assert max(ddpg) < 285 and f"(≥ 285 on no seed: {ddpg[1]:.1f} on seed 1)" in flat
    no_checks = json.loads((RESULTS / "lunar/adaptive_no_checks/seed1.json").read_text())["learner_return"]
    assert no_checks < 285 and f"(target ≥ 285: missed, {no_checks:.1f} on seed 1)" in flat
    reacher = np.mean([pd.read_csv(p)["return"].mean() for p in sorted((RESULTS / "reacher/supervisor").glob("seed*.csv"))])
    assert f"{reacher:.2f}".replace("-", "−") == "−5.62"
    assert "the controller's −5.62 in its committed runs" in _flat(README) and "supervisor's −5.38" not in flat
    assert "controller's −5.38" not in README
