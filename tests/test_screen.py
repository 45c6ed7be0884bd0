"""``python -m sb3_supervised.experiments screen``: one seed per kind of controller, and how far it can be trusted."""

import json

import pandas as pd
import pytest

from sb3_supervised.experiments import runner, screen
from sb3_supervised.experiments.screen import Kind


def _write(path, failures: list[int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"episode": range(1, len(failures) + 1), "failure": failures}).to_csv(path, index=False)


def test_the_check_compares_the_screens_order_with_the_full_tables(tmp_path, monkeypatch):
    """Full: 3 seeds, every episode; screen: the first ``episodes`` of seed 0, then of seeds 0 and 1."""
    # row a fails late (episodes 3-4) on seed 0, b early: the screen's 2 episodes see b worse, the full table a worse
    for seed, (a, b) in enumerate([([0, 0, 1, 1], [1, 0, 0, 0]), ([1, 1, 1, 1], [0, 0, 0, 0]), ([1, 0, 0, 0], [0, 0, 0, 0])]):
        _write(tmp_path / "x" / "a" / f"seed{seed}.csv", a)
        _write(tmp_path / "x" / "b" / f"seed{seed}.csv", b)
    monkeypatch.setattr(screen, "CHECK_PAIRS", (("a or b", "x/a", "x/b", 2),))
    table = screen.check(tmp_path).splitlines()
    # full: a 2 + 4 + 1 = 7, b 1; seed 0's first 2: a 0, b 1 (disagrees); seeds 0-1: a 0 + 2, b 1 + 0 (agrees)
    assert table[2] == "| a or b | 7 vs 1 | 7.00 | 0 vs 1 | no | 2 vs 1 | yes |"
    assert table[-1] == "The screen orders 0 of 1 pairs as the full table does on seed 0, 1 of 1 on seeds 0-1."


def test_the_committed_check_says_what_the_docstring_says():
    """The screen's module docstring quotes the check on the committed CSVs: 6 of 12 on seed 0, 9 of 12 on two."""
    last = screen.check().splitlines()[-1]
    assert last == "The screen orders 6 of 12 pairs as the full table does on seed 0, 9 of 12 on seeds 0-1."
    assert "on seed 0, 6 of 12" in " ".join(screen.__doc__.split()) and "on seeds 0 and 1, 9 of 12" in " ".join(
        screen.__doc__.split()
    )


def test_a_screen_run_puts_its_options_over_the_default_row_and_the_report_reads_it(tmp_path, monkeypatch):
    seen = []

    def fake_run_one(experiment, method, seed, episodes, out, progress_bar=True, overrides=None):
        seen.append((experiment, method, seed, episodes, overrides))
        _write(screen.Path(out) / experiment / method / f"seed{seed}.csv", [1, 0, 1, 1])  # 2 failures in the first 3
        return {"learner_return": 12.5}

    monkeypatch.setattr(screen, "run_one", fake_run_one)
    kind = Kind("tiny", "lunar", "adaptive_td3", "supervisor", 3)
    results = tmp_path / "results"
    _write(results / "lunar" / "supervisor" / "seed0.csv", [0, 1, 0, 1])  # alone: 1 in the first 3
    monkeypatch.setattr(screen, "KINDS", (kind,))
    monkeypatch.setattr(screen, "RESULTS", results)
    assert screen.run_kind(kind, 0, {"pace_choice": True}, tmp_path / "screens" / "paced") == {
        "kind": "tiny",
        "seed": 0,
        "learner": 12.5,
    }
    assert seen == [("lunar", "adaptive_td3", 0, 3, {"pace_choice": True})]
    folder = tmp_path / "screens" / "paced"
    (folder / "options.json").write_text(json.dumps({"options": {"pace_choice": True}, "seeds": [0]}))
    (folder / "learners.json").write_text(json.dumps({"tiny/0": 12.5}))
    table = screen.report(tmp_path / "screens", results).splitlines()
    assert table[0] == "| controller | episodes | alone | paced |"
    assert table[2] == "| tiny | 3 | 1 | 2 (12) |"
    assert table[-1].endswith("paced: {'pace_choice': True}")


def test_the_runner_applies_a_screens_overrides_over_the_rows_keywords(tmp_path, monkeypatch):
    built = []

    def fake_make_model(experiment, method, seed, tensorboard_log=None):
        built.append(method.kwargs)
        raise RuntimeError("built")  # stop before training

    monkeypatch.setattr(runner, "make_model", fake_make_model)
    with pytest.raises(RuntimeError, match="built"):
        runner.run_one("lunar", "adaptive_td3_no_checks", 0, 1, str(tmp_path), progress_bar=False, overrides={"k_decay": 0.1})
    assert built == [{"supervisor_checks": 0, "k_decay": 0.1}]
    with pytest.raises(RuntimeError, match="built"):
        runner.run_one("lunar", "adaptive_td3_no_checks", 0, 1, str(tmp_path), progress_bar=False)
    assert built[-1] == {"supervisor_checks": 0}


def test_every_kind_has_its_controllers_committed_runs_alone():
    """The screen compares with the controller alone over the same episodes: those CSVs must be committed."""
    for kind in screen.KINDS:
        assert screen.alone_csv(kind).exists()
    arm = screen.KINDS[-1]
    assert screen.outcome(screen.alone_csv(arm), arm) == "0 / 94%"  # the push alone: no cube off, 94 of its first 100
    assert [kind.experiment for kind in screen.KINDS] == ["lunar", "pendulum_v1", "lunar", "lunar_check", "pendulum", "panda"]


def test_a_second_seed_of_a_screen_joins_the_first_and_other_options_need_another_name(tmp_path, monkeypatch):
    from concurrent.futures import ThreadPoolExecutor

    kind = Kind("tiny", "lunar", "adaptive_td3", "supervisor", 2)
    results = tmp_path / "results"
    for seed in (0, 1):
        _write(results / "lunar" / "supervisor" / f"seed{seed}.csv", [0, 0])

    def fake_run_kind(kind, seed, options, out):
        _write(screen.row_csv(kind, out, seed), [seed, 0])
        return {"kind": kind.name, "seed": seed, "learner": 1.0}

    monkeypatch.setattr(screen, "KINDS", (kind,))
    monkeypatch.setattr(screen, "RESULTS", results)
    monkeypatch.setattr(screen, "run_kind", fake_run_kind)
    monkeypatch.setattr(screen, "ProcessPoolExecutor", ThreadPoolExecutor)
    out = str(tmp_path / "screens")
    screen.main(["--name", "x", "--option", "k_decay=0.1", "--seeds", "0", "--out", out])
    screen.main(["--name", "x", "--option", "k_decay=0.1", "--seeds", "1", "--out", out])
    recorded = json.loads((tmp_path / "screens" / "x" / "options.json").read_text())
    assert recorded == {"options": {"k_decay": 0.1}, "seeds": [0, 1]}
    assert json.loads((tmp_path / "screens" / "x" / "learners.json").read_text()) == {"tiny/0": 1.0, "tiny/1": 1.0}
    assert screen.report(tmp_path / "screens", results).splitlines()[2] == "| tiny | 2 | 0, 0 | 0, 1 (1, 1) |"
    with pytest.raises(SystemExit, match="another --name"):
        screen.main(["--name", "x", "--option", "k_decay=0.2", "--out", out])
    other = tmp_path / "screens" / "y"  # a screen of seed 0 only, beside one of seeds 0 and 1: "–" for the seed not run
    _write(screen.row_csv(kind, other, 0), [1, 1])
    (other / "options.json").write_text(json.dumps({"options": {}, "seeds": [0]}))
    assert screen.report(tmp_path / "screens", results).splitlines()[2] == "| tiny | 2 | 0, 0 | 0, 1 (1, 1) | 2, – |"


def test_results_md_shows_the_committed_screens_as_the_report_gives_them():
    """docs/results.md's screen table is ``screen --report`` on docs/results/screen/, not pasted by hand."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    table = screen.report(root / "docs" / "results" / "screen", root / "docs" / "results")
    assert table in (root / "docs" / "results.md").read_text()
