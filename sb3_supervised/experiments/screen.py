"""A screen: one seed of each kind of controller at a short budget, to decide a rule with before the full table.

The full table (3 seeds, 250-350 episodes per row, about 10 CPU-hours) is run once, for the rule chosen. A rule is
chosen with this screen: seed 0 of each kind of controller the issue "never worse than the controller" names, over
the episodes where the hand-over happens (its first 100, 60 on the swing-up), the default's row with the screen's
``--option`` keywords over it. About 50 CPU-minutes a seed, under 30 minutes with ``--jobs 2``.

    python -m sb3_supervised.experiments screen --name default                         # today's default
    python -m sb3_supervised.experiments screen --name paced --option pace_choice=true # a variant: keywords over it
    python -m sb3_supervised.experiments screen --report                               # every screen run so far
    python -m sb3_supervised.experiments screen --check                                # how far a screen can be trusted

``--check`` reads the committed CSVs only: for pairs of rows that have both the full table's three seeds and the
screen's seeds, whether the screen orders the pair as the full table does: on seed 0, 6 of 12 (every pair whose full
rows differ 1.5x or more, 3 of 3; of the closer ones, 3 of 9); on seeds 0 and 1, 9 of 12. One seed tells large
differences only; decide a close call on two seeds, and the full table has the last word.
"""

import argparse
import json
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from sb3_supervised.experiments import pendulum_v1
from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.runner import run_one

RESULTS = Path("docs/results")


@dataclass(frozen=True)
class Kind:
    """One kind of controller: where its runs are (an experiment's rows, or the Pendulum-v1 swing-up's gains)."""

    name: str
    experiment: str  # an experiment of configs.py, or "pendulum_v1" (the quick start's swing-up)
    row: str  # the default's row in it (for pendulum_v1: the gains' folder, kp<kp>_kd<kd>)
    alone: str  # the controller alone: its row (pendulum_v1: alone_seed0.csv in the gains' folder)
    episodes: int


KINDS = (
    Kind("good (LunarLander heuristic)", "lunar", "adaptive_td3", "supervisor", 100),
    Kind("good at its limits (swing-up, kp 10 kd 2)", "pendulum_v1", "kp10_kd2", "alone", 60),
    Kind("weak (LunarLander heuristic, weak)", "lunar", "adaptive_td3_weak", "weak_supervisor", 100),
    Kind("partly wrong (LunarLander)", "lunar_check", "adaptive_td3", "supervisor", 100),
    Kind("fails every episode (InvertedPendulum PD)", "pendulum", "adaptive_td3_weak", "weak_supervisor", 100),
    Kind("phase-switching (PandaPush)", "panda", "adaptive_td3", "supervisor", 100),
)


def _csv(folder: Path, seed: int = 0) -> Path:
    """A run's per-episode CSV: the experiments' ``seed<N>.csv`` or the monitor's ``seed<N>/supervision.csv``."""
    flat = folder / f"seed{seed}.csv"
    return flat if flat.exists() else folder / f"seed{seed}" / "supervision.csv"


def failures(path: Path, episodes: int | None = None) -> int:
    """Failed episodes among the first ``episodes`` of a per-episode CSV (all without)."""
    frame = pd.read_csv(path)
    return int(frame["failure"][:episodes].sum())


def outcome(path: Path, kind: Kind) -> str:
    """A run's failures in the screen's episodes; on a goal task (the arm) also its success rate there."""
    text = str(failures(path, kind.episodes))
    experiment = EXPERIMENTS.get(kind.experiment)
    if experiment is not None and experiment.goal:
        returns = pd.read_csv(path)["return"][: kind.episodes]
        text += f" / {(returns > experiment.success).mean():.0%}"
    return text


def alone_csv(kind: Kind, seed: int = 0, results: Path = RESULTS) -> Path:
    """The controller alone over the screen's episodes of ``seed``: its committed CSV."""
    if kind.experiment == "pendulum_v1":
        return results / "pendulum_v1" / kind.row / f"alone_seed{seed}.csv"
    return _csv(results / kind.experiment / kind.alone, seed)


def run_kind(kind: Kind, seed: int, options: dict[str, Any], out: Path) -> dict[str, Any]:
    """One screen run of ``kind`` with ``options`` over its default row; its CSV under ``out``."""
    if kind.experiment == "pendulum_v1":
        kp, kd = (float(part[2:]) for part in kind.row.split("_"))
        pendulum_v1.OUT, pendulum_v1.EPISODES = out / "pendulum_v1", kind.episodes  # a process of its own (the pool)
        summary = pendulum_v1.train(kp, kd, seed, options=options)
        learner = summary["learner_mean"]
    else:
        summary = run_one(kind.experiment, kind.row, seed, kind.episodes, str(out), progress_bar=False, overrides=options)
        learner = summary["learner_return"]
    return {"kind": kind.name, "seed": seed, "learner": learner}


def row_csv(kind: Kind, out: Path, seed: int = 0) -> Path:
    """Where a screen run of ``kind`` writes its per-episode CSV under ``out``."""
    return _csv(out / kind.experiment / kind.row, seed)


def report(screens: Path, results: Path = RESULTS) -> str:
    """The markdown table of every screen under ``screens`` (a folder per ``--name``): failures against alone."""
    names = sorted(folder.name for folder in screens.iterdir() if (folder / "options.json").exists())
    lines = [
        "| controller | episodes | alone | " + " | ".join(names) + " |",
        "| --- | --- | --- |" + " --- |" * len(names),
    ]
    seeds = sorted({seed for name in names for seed in json.loads((screens / name / "options.json").read_text())["seeds"]})
    for kind in KINDS:
        cells = []
        for name in names:
            learners = screens / name / "learners.json"
            means = json.loads(learners.read_text()) if learners.exists() else {}
            runs = [(seed, row_csv(kind, screens / name, seed)) for seed in seeds]
            if not any(path.exists() for _, path in runs):
                cells.append("–")
                continue
            each = ", ".join(outcome(path, kind) if path.exists() else "–" for _, path in runs)  # "–": a seed not run
            learner = [means.get(f"{kind.name}/{seed}") for seed, _ in runs]
            shown = ", ".join("–" if value is None else f"{value:.0f}" for value in learner)
            cells.append(each + (f" ({shown})" if any(value is not None for value in learner) else ""))
        alone = ", ".join(outcome(alone_csv(kind, seed, results), kind) for seed in seeds)
        lines.append(f"| {kind.name} | {kind.episodes} | {alone} | " + " | ".join(cells) + " |")
    options = {name: json.loads((screens / name / "options.json").read_text())["options"] for name in names}
    lines.append("")
    lines.append(
        f"Failures in the screen's episodes, seeds {', '.join(map(str, seeds))} (the arm: failures / success); the learner "
        "alone at the end in brackets. Options: " + "; ".join(f"{name}: {options[name] or 'none'}" for name in names)
    )
    return "\n".join(lines)


# pairs with the full table's 3 seeds and the screen's seed 0 committed: (label, row, rejected row, screen episodes)
CHECK_PAIRS = (
    ("good heuristic: checks or not", "lunar/adaptive_td3", "lunar/adaptive_td3_no_checks", 100),
    ("weak heuristic: checks or not", "lunar/adaptive_td3_weak", "lunar/adaptive_td3_weak_no_checks", 100),
    ("weak heuristic, DDPG: checks or not", "lunar/adaptive_weak", "lunar/adaptive_weak_no_checks", 100),
    ("weak heuristic: paced choice", "lunar/adaptive_td3_weak", "lunar/paced_choice_td3_weak", 100),
    ("partly wrong: checks or not", "lunar_check/adaptive_td3", "lunar_check/adaptive_td3_no_checks", 100),
    ("partly wrong: paced choice", "lunar_check/adaptive_td3", "lunar_check/paced_choice_td3", 100),
    ("soft: checks or not", "lunar_check/adaptive_td3_weak", "lunar_check/adaptive_td3_weak_no_checks", 100),
    ("weak network: checks or not", "lunar_net/adaptive_td3_weak", "lunar_net/adaptive_td3_weak_no_checks", 100),
    ("weak PD: checks or not", "pendulum/adaptive_td3_weak", "pendulum/adaptive_td3_weak_no_checks", 100),
    ("swing-up, good gains: choice", "pendulum_v1/kp10_kd2", "pendulum_v1/kp10_kd2/preset-choice", 60),
    ("swing-up, good gains: 20 checks", "pendulum_v1/kp10_kd2", "pendulum_v1/kp10_kd2/supervisor_checks-20", 60),
    ("swing-up, weak gains: 20 checks", "pendulum_v1/kp8_kd1", "pendulum_v1/kp8_kd1/supervisor_checks-20", 60),
)


def _sign(pair: list[int]) -> int:
    return (pair[0] > pair[1]) - (pair[0] < pair[1])


def check(results: Path = RESULTS) -> str:
    """Whether the screen (seed 0, or seeds 0 and 1, its episodes) orders committed pairs as the full table does."""
    lines = [
        "| pair | full table (3 seeds) | ratio | screen, seed 0 | agrees | screen, seeds 0 and 1 | agrees |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    agreed = [0, 0]
    for label, row, rejected, episodes in CHECK_PAIRS:
        full = [sum(failures(_csv(results / folder, seed)) for seed in range(3)) for folder in (row, rejected)]
        cells = []
        for i, seeds in enumerate(((0,), (0, 1))):
            screen = [sum(failures(_csv(results / folder, seed), episodes) for seed in seeds) for folder in (row, rejected)]
            agrees = _sign(screen) == _sign(full)
            agreed[i] += agrees
            cells.append(f"{screen[0]} vs {screen[1]} | {'yes' if agrees else 'no'}")
        ratio = max(full) / max(min(full), 1)
        lines.append(f"| {label} | {full[0]} vs {full[1]} | {ratio:.2f} | " + " | ".join(cells) + " |")
    n = len(CHECK_PAIRS)
    lines.append(
        f"\nThe screen orders {agreed[0]} of {n} pairs as the full table does on seed 0, {agreed[1]} of {n} on seeds 0-1."
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments screen",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--name", default="default", help="the screen's folder under --out (a name for its options)")
    parser.add_argument("--option", action="append", help="a keyword over every row, key=value (repeatable)")
    parser.add_argument("--kinds", type=int, nargs="+", help="only these kinds (their indices in KINDS, from 0)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seed 0: the screen; 0 1: twice the time")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="results/screen")
    parser.add_argument("--report", action="store_true", help="only print the table of the screens under --out")
    parser.add_argument("--check", action="store_true", help="only print how the screen orders committed pairs")
    args = parser.parse_args(argv)
    if args.check:
        print(check())
        return
    out = Path(args.out)
    if not args.report:
        options = pendulum_v1.parse_options(args.option)
        folder = out / args.name
        folder.mkdir(parents=True, exist_ok=True)
        recorded = folder / "options.json"
        seeds = set(args.seeds)
        if recorded.exists():  # another seed of the same screen: its options must be these
            earlier = json.loads(recorded.read_text())
            if earlier["options"] != options:
                raise SystemExit(f"{folder} holds a screen with options {earlier['options']}: give this one another --name")
            seeds |= set(earlier["seeds"])
        recorded.write_text(json.dumps({"options": options, "seeds": sorted(seeds)}))
        kinds = [KINDS[i] for i in args.kinds] if args.kinds else list(KINDS)
        learners_path = folder / "learners.json"
        learners = json.loads(learners_path.read_text()) if learners_path.exists() else {}
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(run_kind, kind, seed, options, folder) for seed in args.seeds for kind in kinds]
            for future in as_completed(futures):
                result = future.result()
                learners[f"{result['kind']}/{result['seed']}"] = result["learner"]
                learners_path.write_text(json.dumps(learners))
                print(f"done: {result['kind']}, seed {result['seed']}", flush=True)
    print(report(out))


if __name__ == "__main__":
    main()
