"""Benchmarks. ``python -m sb3_supervised.bench overhead`` times SupervisedDDPG against SB3's DDPG.

Both run the same env, network and hyperparameters in the same process, interleaved over repeats
(the machine is noisy: compare the ratio, not the absolute speeds). Prints a table and writes a plot.
"""

import argparse
import time
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.noise import NormalActionNoise

from sb3_supervised import SupervisedDDPG


def _time_per_step(algo: type, steps: int, seed: int, net: list[int], **kwargs) -> float:
    model = algo(
        "MlpPolicy",
        "LunarLanderContinuous-v3",
        policy_kwargs=dict(net_arch=net),
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
        learning_starts=100,
        seed=seed,
        **kwargs,
    )
    start = time.perf_counter()
    model.learn(steps)
    return (time.perf_counter() - start) / steps


def overhead(args: argparse.Namespace) -> None:
    th.set_num_threads(1)
    variants = {
        "DDPG (SB3)": (DDPG, {}),
        "SupervisedDDPG, pioneer on": (SupervisedDDPG, {"supervisor": "builtin:lunar_lander"}),
        "SupervisedDDPG, pioneer off": (SupervisedDDPG, {"supervisor": "builtin:lunar_lander", "pioneer": False}),
        "SupervisedDDPG, paper preset, pioneer on": (SupervisedDDPG, {"supervisor": "builtin:lunar_lander", "preset": "paper"}),
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    for repeat in range(args.repeats):
        for name, (algo, kwargs) in variants.items():
            times[name].append(_time_per_step(algo, args.steps, repeat, args.net, **kwargs))
    base = np.array(times["DDPG (SB3)"])
    print(f"LunarLanderContinuous-v3, net {args.net}, {args.steps} steps x {args.repeats} repeats, 1 torch thread")
    print(f"| variant | ms / env step (median) | ratio to DDPG (median of per-repeat ratios) |")
    print(f"| --- | --- | --- |")
    ratios = {}
    for name, values in times.items():
        ratios[name] = float(np.median(np.array(values) / base))
        print(f"| {name} | {1000 * np.median(values):.3f} | {ratios[name]:.3f} |")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3))
        ax.barh(list(ratios), list(ratios.values()), color=["grey", "tab:pink", "tab:blue", "tab:green"])
        ax.axvline(1.10, color="red", linestyle="--", label="target 1.10")
        ax.set_xlabel("wall time per env step / DDPG's")
        ax.legend()
        fig.tight_layout()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=100)
        print(f"plot: {args.plot}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("overhead", help="wall time per env step, SupervisedDDPG / DDPG")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--net", type=int, nargs="+", default=[256, 256])
    p.add_argument("--plot", default="results/bench_overhead.png")
    p.set_defaults(func=overhead)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
