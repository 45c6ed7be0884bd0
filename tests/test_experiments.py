"""The experiments runner on a tiny budget, and its metrics on a hand-made run."""

import json

import numpy as np
import pandas as pd
import pytest

from sb3_supervised import SupervisedDDPG
from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.report import run_metrics, write_report
from sb3_supervised.experiments.runner import run_one


def test_metrics_by_hand():
    experiment = EXPERIMENTS["lunar"]
    returns = [250.0] * 20 + [-50.0, 100.0, 210.0] + [220.0] * 17
    k = [1.0] * 4 + list(np.linspace(0.9, 0.01, 36))
    df = pd.DataFrame({"return": returns, "failure": [r < 0 for r in returns], "k": k, "handover_jump": [0.1, 0.3] + [np.nan] * 38,
                       "timesteps": np.arange(1, 41) * 100, "fallbacks": np.arange(40) * 10})
    m = run_metrics(df, {"learner_return": 180.0}, experiment)
    assert m["crashes"] == 1
    assert m["landed_pct"] == pytest.approx(100 * 38 / 40)
    assert m["episodes_to_target"] == 20  # the first 20 episodes average 250
    # worst 10-episode window during the decay (k < 1 from episode 5): episodes 14-23 or later
    windows = pd.Series(returns).rolling(10).mean()
    assert m["worst10_during_decay"] == pytest.approx(windows[13:].min())
    assert m["handover_jump"] == pytest.approx(0.2)
    assert m["fallback_pct_last50"] == pytest.approx(10.0)  # 10 fallbacks per 100-step episode
    assert m["k_done_episode"] == 39 and m["learner_return"] == 180.0  # linspace reaches 0.05 at its 35th value


def test_tiny_run_writes_csv_summary_table_and_figures(tmp_path):
    for method in ("supervisor", "paper", "safe"):
        summary = run_one("lunar", method, seed=0, episodes=2, out=str(tmp_path), progress_bar=False)
        assert summary["episodes"] == 2
    df = pd.read_csv(tmp_path / "lunar" / "paper" / "seed0.csv")
    assert list(df["episode"]) == [1, 2] and (df["k"] == 1.0).all()
    summary = json.loads((tmp_path / "lunar" / "paper" / "seed0.json").read_text())
    assert len(summary["learner_returns"]) == 20 and summary["learner_return"] == pytest.approx(np.mean(summary["learner_returns"]))
    model = SupervisedDDPG.load(tmp_path / "lunar" / "paper" / "seed0.zip")  # the learner is kept, its supervisor re-resolved
    assert model.supervisor_spec == "builtin:lunar_lander" and model.k == 1.0
    assert not (tmp_path / "lunar" / "supervisor" / "seed0.zip").exists()
    markdown = write_report(EXPERIMENTS["lunar"], ["supervisor", "paper", "safe"], tmp_path)
    assert "| good supervisor alone | 1 |" in markdown
    assert (tmp_path / "lunar" / "returns.png").exists() and (tmp_path / "lunar" / "safe_vs_paper.png").exists()
    # no weak-supervisor run, so no good-vs-weak figure (it would only repeat paper vs safe)
    assert not (tmp_path / "lunar" / "good_vs_bad.png").exists()


def test_cheetah_labels_name_its_supervisor_weak():
    cheetah = EXPERIMENTS["cheetah"]
    assert cheetah.methods["supervisor"].label == "weak supervisor alone"
    assert cheetah.methods["safe"].label == "safe default: weak supervisor"
    assert cheetah.methods["supervisor"].supervisor == "builtin:half_cheetah_weak"
    assert EXPERIMENTS["lunar"].methods["paper"].label == "paper: good supervisor + pioneer"
    assert "safe_no_pioneer" in cheetah.default_methods and cheetah.methods["safe_no_pioneer"].kwargs["pioneer"] is False
