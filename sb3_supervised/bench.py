"""Benchmarks. ``python -m sb3_supervised.bench overhead`` times SupervisedDDPG against SB3's DDPG.

Both run the same env, network and hyperparameters in the same process, interleaved over repeats
(the machine is noisy: compare the ratio, not the absolute speeds). Prints a markdown table, writes the
same to ``--markdown`` (for the README to paste verbatim) and a plot to ``--plot``.
"""

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DDPG, TD3, HerReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.experiments.envs import make

ENV_ID = "LunarLanderContinuous-v3"
BASELINE = "DDPG (SB3)"


def _time_per_step(algo: type, steps: int, seed: int, net: list[int], env_id: str = ENV_ID, **kwargs) -> float:
    """Wall time per env step of ``steps`` steps of ``learn`` on ``env_id``, construction excluded."""
    env = make(env_id)
    act_dim = env.action_space.shape[0]  # type: ignore[index]
    model = algo(
        "MultiInputPolicy" if isinstance(env.observation_space, gym.spaces.Dict) else "MlpPolicy",
        env,
        policy_kwargs={"net_arch": net},
        action_noise=NormalActionNoise(np.zeros(act_dim), 0.1 * np.ones(act_dim)),
        learning_starts=100,
        seed=seed,
        **kwargs,
    )
    start = time.perf_counter()
    model.learn(steps)
    return (time.perf_counter() - start) / steps


SUPERVISOR = {"supervisor": "builtin:lunar_lander"}
PUSH = {"supervisor": "builtin:panda_push"}
HER = {
    "replay_buffer_class": HerReplayBuffer,
    "replay_buffer_kwargs": {"n_sampled_goal": 4, "goal_selection_strategy": "future"},
}
# the choice with base margin 2 and the hold (the push alone while the learner's episodes go worse), as the zoo's entry
HOLD = {**HER, **PUSH, "preset": "choice", "release_margin": 2.0, "check_learner": float("inf")}
# suite -> variant label -> (algorithm, keywords); the first row is the baseline the ratios divide by
SUITES: dict[str, dict[str, tuple[type, dict]]] = {
    # the default (preset "adaptive": 5 critics for the decision, DDPG's actor update) against SB3's DDPG (at most 1.25x)
    "default": {
        BASELINE: (DDPG, {}),
        "SupervisedDDPG, default (adaptive, pioneer on)": (SupervisedDDPG, SUPERVISOR),
        "SupervisedDDPG, default, pioneer off": (SupervisedDDPG, {**SUPERVISOR, "use_pioneer": False}),
        "SupervisedDDPG, paper preset, pioneer on": (SupervisedDDPG, {**SUPERVISOR, "preset": "paper"}),
        # what a smaller ensemble would save (not the default: its rows are measured with 5)
        "SupervisedDDPG, default with 3 critics": (SupervisedDDPG, {**SUPERVISOR, "ensemble_size": 3}),
    },
    "td3": {
        "TD3 (SB3)": (TD3, {}),
        "SupervisedTD3, default (adaptive, pioneer on)": (SupervisedTD3, SUPERVISOR),
        "SupervisedTD3, default, pioneer off": (SupervisedTD3, {**SUPERVISOR, "use_pioneer": False}),
    },
    # the default's arbitration by an ensemble against SB3's TD3 (issue "safe and better": at most 1.3x), N critics
    "arbitration": {
        "TD3 (SB3)": (TD3, {}),
        "SupervisedTD3, paper preset (no ensemble)": (SupervisedTD3, {**SUPERVISOR, "preset": "paper"}),
        **{f"SupervisedTD3, default, {n} critics": (SupervisedTD3, {**SUPERVISOR, "ensemble_size": n}) for n in (2, 5, 10)},
    },
    # HER on a robot arm: the supervisor is called again on every relabelled minibatch (issue: at most 1.10x)
    "her": {
        "TD3 + HER (SB3)": (TD3, HER),
        "SupervisedTD3 + HER, default (adaptive)": (SupervisedTD3, {**HER, **PUSH}),
        "SupervisedTD3 + HER, choice": (SupervisedTD3, {**HER, **PUSH, "preset": "choice"}),
        "SupervisedTD3 + HER, choice, margin 2, hold (the zoo's)": (SupervisedTD3, HOLD),
        # the cost of imitation_steps: 4 cloning steps of the actor alone per gradient step, against the row above
        "SupervisedTD3 + HER, choice, margin 2, hold, 4 cloning steps per gradient step": (
            SupervisedTD3,
            {**HOLD, "imitation_steps": 4},
        ),
    },
}
SUITE_ENVS = {"default": ENV_ID, "td3": ENV_ID, "arbitration": ENV_ID, "her": "PandaPush-v3"}


def overhead_table(times: dict[str, list[float]], env_id: str, net: list[int], steps: int, repeats: int) -> str:
    """The markdown that ``bench overhead`` prints and writes: a line naming the setup, then one row per variant.

    :param times: variant label -> seconds per env step in each repeat, in the order of the rows;
        the ratios divide by the first row's repeat by repeat
    :param env_id: the env timed
    :param net: the hidden layers of actor and critic
    :param steps: env steps per repeat
    :param repeats: repeats per variant
    :return: the markdown, without a final newline
    """
    baseline = next(iter(times))
    base = np.array(times[baseline])
    lines = [
        f"{env_id}, net {'x'.join(map(str, net))}, {steps} steps x {repeats} repeats (interleaved), 1 torch thread",
        "",
        f"| variant | ms / env step (median) | ratio to {baseline.split(' ')[0]} (median of per-repeat ratios) |",
        "| --- | --- | --- |",
    ]
    for name, values in times.items():
        lines.append(f"| {name} | {1000 * np.median(values):.2f} | {np.median(np.array(values) / base):.3f} |")
    return "\n".join(lines)


def overhead(args: argparse.Namespace) -> None:
    """Time the variants interleaved over ``args.repeats``; print the table, write it to ``args.markdown``, plot it."""
    th.set_num_threads(1)
    suite = getattr(args, "suite", "default")
    variants, env_id = SUITES[suite], SUITE_ENVS[suite]
    times: dict[str, list[float]] = {name: [] for name in variants}
    for repeat in range(args.repeats):
        for name, (algo, kwargs) in variants.items():
            times[name].append(_time_per_step(algo, args.steps, repeat, args.net, env_id, **kwargs))  # type: ignore[arg-type]
    markdown = overhead_table(times, env_id, args.net, args.steps, args.repeats)
    print(markdown)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(markdown + "\n")
        print(f"markdown: {args.markdown}", file=sys.stderr)
    base = np.array(next(iter(times.values())))
    ratios = {name: float(np.median(np.array(values) / base)) for name, values in times.items()}
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3))
        ax.barh(
            list(ratios),
            list(ratios.values()),
            color=["grey", "tab:pink", "tab:blue", "tab:green", "tab:orange"][: len(ratios)],
        )
        target = {"default": 1.25, "td3": 1.25, "arbitration": 1.3}.get(suite, 1.10)  # the issues' targets
        ax.axvline(target, color="red", linestyle="--", label=f"target {target:.2f}")
        ax.set_xlabel(f"wall time per env step / {next(iter(ratios))}'s")
        ax.legend()
        fig.tight_layout()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=100)
        print(f"plot: {args.plot}", file=sys.stderr)


def threads(args: argparse.Namespace) -> None:
    """Env steps per second of the default SupervisedDDPG with 1 torch thread and with PyTorch's default, interleaved."""
    default = th.get_num_threads()
    speeds: dict[int, list[float]] = {1: [], default: []}
    for repeat in range(args.repeats):
        for n in speeds:
            th.set_num_threads(n)
            speeds[n].append(
                1.0 / _time_per_step(SupervisedDDPG, args.steps, repeat, args.net, supervisor="builtin:lunar_lander")
            )
    print(f"LunarLanderContinuous-v3, SupervisedDDPG default, net {args.net}, {args.steps} steps x {args.repeats} repeats\n")
    print("| torch threads | env steps / s (median) |\n| --- | --- |")
    for n, values in speeds.items():
        print(f"| {n}{' (default)' if n == default else ''} | {np.median(values):.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("overhead", help="wall time per env step, SupervisedDDPG / DDPG")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--net", type=int, nargs="+", default=[256, 256])
    p.add_argument("--plot", default="results/bench_overhead.png", help="'' for none")
    p.add_argument("--markdown", default="results/bench_overhead.md", help="the printed table, for the README; '' for none")
    p.add_argument(
        "--suite",
        choices=sorted(SUITES),
        default="default",
        help="default: DDPG variants; arbitration: TD3 + ensemble; her: TD3 + HER on PandaPush-v3",
    )
    p.set_defaults(func=overhead)
    p = sub.add_parser("threads", help="env steps per second with 1 torch thread and with the default")
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--net", type=int, nargs="+", default=[400, 300])
    p.set_defaults(func=threads)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
