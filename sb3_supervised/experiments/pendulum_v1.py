"""The README's quick start with a controller of our own, good and weak: does the default beat the controller alone?

The controller is ``examples/pendulum_controller.py``'s ``swing_up_pd`` on Pendulum-v1; its PD gains make it good
(``kp=10, kd=2``: about -145 per episode, no failure) or weak (``kp=8, kd=1``: the pole often swings through the top,
a failure in about 4 episodes of 10). A failure is the example's: a return below -400. Each run is the quick start as
a user writes it (``SupervisedTD3("MlpPolicy", "Pendulum-v1", supervisor=..., failure=fell)``, 64x64 nets, nothing
else), 100 episodes; then the learner alone (k = 0), 20 deterministic episodes.

    python -m sb3_supervised.experiments pendulum_v1 --kp 8 --kd 1 --seeds 0 1 2     # the default's runs
    python -m sb3_supervised.experiments pendulum_v1 --kp 8 --kd 1 --seeds 0 1 2 --alone  # the controller alone
    python -m sb3_supervised.experiments pendulum_v1 --kp 10 --kd 2 --option preset=choice  # one keyword set
    python -m sb3_supervised.experiments pendulum_v1 --kp 10 --kd 2 --blend 1 0.78 0.6 0.4  # k mu_s + (1 - k) 0
    python -m sb3_supervised.experiments pendulum_v1 --report                          # the table from the CSVs

Writes ``docs/results/pendulum_v1/kp<kp>_kd<kd>/seed<seed>/supervision.csv`` (one row per episode, written by
``SupervisionMonitor``) and ``seed<seed>.json``; ``--alone`` writes ``alone_seed<seed>.csv`` there (episode ``i``
from ``reset(seed=1000 seed + i)``); ``--option key=value`` writes into ``key-value/`` there.
"""

import argparse
import csv
import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
import yaml
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_supervised import SupervisedTD3, SupervisionMonitor
from sb3_supervised.experiments.supervisors import run_episodes

# the example's controller and failure rule, from the repository's examples/ (not a package)
_spec = importlib.util.spec_from_file_location(
    "pendulum_controller", Path(__file__).parents[2] / "examples" / "pendulum_controller.py"
)
_example = importlib.util.module_from_spec(_spec)  # type: ignore[arg-type]
_spec.loader.exec_module(_example)  # type: ignore[union-attr]
fell, swing_up_pd = _example.fell, _example.swing_up_pd

EPISODES = 100
OUT = Path("docs/results/pendulum_v1")


def _folder(kp: float, kd: float, option: str | None = None) -> Path:
    """The gains' folder; the runs with a keyword set (``option``, ``key=value``) in ``key-value/`` under it."""
    folder = OUT / f"kp{kp:g}_kd{kd:g}"
    return folder if option is None else folder / option.replace("=", "-", 1)


def parse_options(options: list[str] | None) -> dict[str, Any]:
    """``["key=value", ...]`` as keywords, each value read as YAML (``supervisor_checks=20``, ``preset=choice``)."""
    parsed = {}
    for option in options or []:
        key, sep, value = option.partition("=")
        if not sep:
            raise ValueError(f"an option takes key=value, e.g. supervisor_checks=20 (got {option!r})")
        parsed[key] = yaml.safe_load(value)
    return parsed


def train(kp: float, kd: float, seed: int, option: str | None = None, options: dict[str, Any] | None = None) -> dict:
    """
    One run of the quick start; returns its summary (also written as ``seed<seed>.json``).

    :param option: one supervision keyword set, ``key=value`` (the value read as YAML: ``supervisor_checks=20``,
        ``preset=choice``), whose runs go to ``key-value/``; no other keyword changes
    :param options: keywords set besides (the screen's), written where ``option`` says
    """
    th.set_num_threads(1)
    options = {**parse_options([option] if option else None), **(options or {})}
    model = SupervisedTD3(
        "MlpPolicy",
        "Pendulum-v1",
        supervisor=lambda obs: swing_up_pd(obs, kp=kp, kd=kd),
        failure=fell,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=seed,
        **options,
    )
    monitor = SupervisionMonitor(str(_folder(kp, kd, option) / f"seed{seed}"))
    model.learn(200 * EPISODES, callback=monitor)
    rows = monitor.rows
    env = model.get_env()
    assert env is not None
    learner, _ = evaluate_policy(model, env, n_eval_episodes=20, deterministic=True, return_episode_rewards=True)
    summary = {
        "kp": kp,
        "kd": kd,
        "seed": seed,
        "failures": int(sum(row["failure"] for row in rows)),
        "episodes": len(rows),
        "learner_mean": float(np.mean(learner)),
        "learner_fails": int(sum(fell(value, False, {}) for value in learner)),  # type: ignore[union-attr]
        "last10": float(np.mean([row["return"] for row in rows[-10:]])),
    }
    (_folder(kp, kd, option) / f"seed{seed}.json").write_text(json.dumps(summary))
    return summary


def _episodes(kp: float, kd: float, k: float, first_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Returns and failures (the example's ``fell``) of ``k mu_s(s)`` over ``EPISODES`` episodes from ``first_seed`` on."""
    return run_episodes(
        lambda obs: k * swing_up_pd(obs, kp=kp, kd=kd),
        "Pendulum-v1",
        EPISODES,
        lambda value: fell(value, False, {}),
        first_seed,
    )


def alone(kp: float, kd: float, seed: int) -> tuple[float, int]:
    """The controller alone over ``EPISODES`` episodes: mean return and failures (written as ``alone_seed<seed>.csv``)."""
    returns, failures = _episodes(kp, kd, 1.0, 1000 * seed)
    folder = _folder(kp, kd)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"alone_seed{seed}.csv", "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["episode", "return", "failure"])
        writer.writerows(
            [i + 1, f"{value:.4f}", int(failed)] for i, (value, failed) in enumerate(zip(returns, failures, strict=True))
        )
    return float(np.mean(returns)), int(failures.sum())


def blended(kp: float, kd: float, k: float) -> tuple[float, int]:
    """
    The controller blended with a learner that outputs 0, ``k mu_s(s)``, over ``EPISODES`` episodes (seeds 0 ..): what
    a hand-over at ``k`` does to the controller before the learner has learned anything. Mean return and failures.
    """
    returns, failures = _episodes(kp, kd, k, 0)
    return float(np.mean(returns)), int(failures.sum())


def report() -> str:
    """The markdown table of every controller's runs under ``OUT``, an option's runs below the default's."""
    lines = [
        "| controller | failures alone (100 ep.) | failures in training (100 ep.) | learner alone (20 ep.) | last 10 |",
        "| --- | --- | --- | --- | --- |",
    ]
    for folder in sorted(OUT.glob("kp*")):
        alone_csvs = sorted(folder.glob("alone_seed*.csv"))
        lone = ", ".join(str(sum(int(row["failure"]) for row in csv.DictReader(open(path)))) for path in alone_csvs)
        for runs_folder in [folder, *sorted(path for path in folder.iterdir() if path.is_dir() and "-" in path.name)]:
            runs = [json.loads(path.read_text()) for path in sorted(runs_folder.glob("seed*.json"))]

            def each(key: str, runs: list[dict] = runs) -> str:
                return ", ".join(f"{run[key]:.0f}" for run in runs)

            name = folder.name if runs_folder == folder else f"{folder.name}, {runs_folder.name.replace('-', '=', 1)}"
            lines.append(f"| {name} | {lone} | {each('failures')} | {each('learner_mean')} | {each('last10')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments pendulum_v1",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--kp", type=float, default=8.0)
    parser.add_argument("--kd", type=float, default=1.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--option", help="one supervision keyword set, key=value (e.g. preset=choice)")
    parser.add_argument("--alone", action="store_true", help="the controller alone instead of training")
    parser.add_argument("--blend", type=float, nargs="+", help="the controller blended with a zero learner at these k")
    parser.add_argument("--report", action="store_true", help="only print the table from the committed CSVs")
    args = parser.parse_args(argv)
    if args.option is not None and "=" not in args.option:
        parser.error(f"--option takes key=value, e.g. supervisor_checks=20 (got {args.option!r})")
    if args.blend:
        for k in args.blend:
            mean, failures = blended(args.kp, args.kd, k)
            print(f"kp {args.kp:g} kd {args.kd:g}, k {k:g}: {failures} failures in {EPISODES}, mean return {mean:.0f}")
        return
    if not args.report:
        for seed in args.seeds:
            print(alone(args.kp, args.kd, seed) if args.alone else train(args.kp, args.kd, seed, args.option))
    print(report())


if __name__ == "__main__":
    main()
