"""Can the actor represent the supervisor? Behaviour cloning alone, per actor net, before any hand-over.

A learner that cannot copy its supervisor cannot take over from it: the hand-over ends at what the net can clone. This
logs ``--demos`` of the supervisor's own episodes on an experiment's env (``sb3_supervised/experiments/configs.py``),
fits the actor to them for ``--steps`` (``pretrain_actor``, no RL), and evaluates the clone alone (k = 0,
deterministic) on ``--eval`` seeded episodes, for each ``--nets``. Prints a markdown table::

    python -m sb3_supervised.experiments clone_check panda --nets 128,128 256,256,256 --demos 600 --steps 20000 --seeds 0

``--normalize``: the actor reads observations standardised by the logged episodes' mean and deviation (``VecNormalize``);
``--real-goals``: it clones on the episodes' own goals only (HER's buffer with ``n_sampled_goal=0``), no relabelled ones.

With ``--model``, the same for a learner saved by a run (``<out>/<experiment>/<method>/seed<seed>.zip``): it is
evaluated alone as saved, then after each of ``--more`` further cloning steps (cumulative), on the run's logged episodes
and seeds. A learner that gains much from more cloning was under-fitted by its run, not limited by its net::

    python -m sb3_supervised.experiments clone_check panda_pick --method hold_imitation100 --seeds 1 --model seed1.zip
"""

import argparse
import dataclasses
import time
from typing import Any

import numpy as np
import torch as th

from sb3_supervised.experiments.configs import EXPERIMENTS, Experiment, Method
from sb3_supervised.experiments.runner import ALGOS, demonstrate, learner_returns, make_env, make_model


def alone(model: Any, experiment: Experiment, method: Method, seed: int) -> float:
    """The learner alone through the runner's evaluation: its success % on a goal task, else its mean return."""
    returns = np.asarray(learner_returns(model, experiment, method, seed))
    return 100.0 * float(np.mean(returns > experiment.success)) if experiment.goal else float(np.mean(returns))


def clone_success(
    experiment_name: str,
    net: tuple[int, ...],
    demos: int,
    steps: int,
    episodes: int,
    seed: int,
    normalize: bool = False,
    real_goals: bool = False,
) -> tuple:
    """
    ``(success % or mean return of the clone alone, the last cloning loss, seconds)`` for one net and seed;
    ``normalize``: the actor on observations standardised by the logged episodes' statistics (``VecNormalize``);
    ``real_goals``: HER's buffer without relabelled goals (``n_sampled_goal=0``), the episodes' own goals only.
    """
    experiment = dataclasses.replace(EXPERIMENTS[experiment_name], eval_episodes=episodes)
    supervisor = next(m.supervisor for m in experiment.methods.values() if m.algo is None)
    her = experiment.hyperparams.get("replay_buffer_kwargs")
    if real_goals and her is None:
        raise ValueError(f"--real-goals needs an experiment with HER's buffer (panda, panda_pick), not {experiment_name}")
    method = Method(
        "clone",
        "clone",
        "SupervisedTD3",
        supervisor,
        # the paper preset builds the same nets as the safe one the committed clones ran with (TD3, twin critics)
        {"preset": "paper", **({"replay_buffer_kwargs": {**(her or {}), "n_sampled_goal": 0}} if real_goals else {})},
        demonstrations=demos,
        pretrain_steps=steps,
        actor_net=net,
        normalize_obs=normalize,
    )
    start = time.time()
    model = make_model(experiment, method, seed)
    loss = demonstrate(model, experiment, method, seed)  # the runner's logged episodes and cloning, its seeds
    return alone(model, experiment, method, seed), loss, time.time() - start


def clone_more(
    experiment_name: str, path: str, method_name: str, demos: int, more: list[int], episodes: int, seed: int
) -> list[tuple[int, float, float]]:
    """``[(cloning steps added, success % or mean return of the learner alone, last cloning loss)]``, from 0 steps."""
    experiment = dataclasses.replace(EXPERIMENTS[experiment_name], eval_episodes=episodes)
    method = dataclasses.replace(experiment.methods[method_name], demonstrations=demos, pretrain_steps=0)
    model = ALGOS[method.algo].load(path, env=make_env(experiment, method))  # type: ignore[index, attr-defined]
    rows = [(0, alone(model, experiment, method, seed), float("nan"))]
    demonstrate(model, experiment, method, seed)  # the runner's logged episodes of this seed, no cloning yet
    for steps in more:
        loss = model.pretrain_actor(steps - rows[-1][0])
        rows.append((steps, alone(model, experiment, method, seed), loss))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments clone_check",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument("--nets", nargs="+", default=["128,128", "256,256,256"], help="actor hidden layers, comma-separated")
    parser.add_argument("--demos", type=int, default=600, help="logged supervisor episodes")
    parser.add_argument("--steps", type=int, default=20_000, help="cloning gradient steps")
    parser.add_argument("--eval", type=int, default=50, help="evaluation episodes of the clone alone")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--normalize", action="store_true", help="standardised observations (VecNormalize)")
    parser.add_argument("--real-goals", action="store_true", help="HER without relabelled goals: the episodes' own only")
    parser.add_argument("--model", help="a saved learner to clone further instead of a fresh actor (its run's seed first)")
    parser.add_argument("--method", help="with --model: the experiment's method that saved it")
    parser.add_argument("--more", type=int, nargs="+", default=[2_000, 7_000, 20_000], help="with --model: cloning steps")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    measure = "success %" if EXPERIMENTS[args.experiment].goal else "mean return"
    if args.model:
        print(f"{args.model}: {args.eval} evaluation episodes\n")
        print(f"| cloning steps added | learner alone, {measure} | last cloning loss |\n| --- | --- | --- |")
        for steps, score, loss in clone_more(
            args.experiment, args.model, args.method, args.demos, args.more, args.eval, args.seeds[0]
        ):
            print(f"| {steps} | {score:.1f} | {loss:.4f} |", flush=True)
        return
    inputs = (", standardised observations" if args.normalize else "") + (", real goals only" if args.real_goals else "")
    print(
        f"{args.experiment}: {args.demos} logged episodes, {args.steps} cloning steps, {args.eval} evaluation episodes{inputs}"
    )
    print()
    print(f"| actor net | seed | clone alone, {measure} | last cloning loss | seconds |\n| --- | --- | --- | --- | --- |")
    for net in args.nets:
        layers = tuple(int(size) for size in net.split(","))
        for seed in args.seeds:
            score, loss, seconds = clone_success(
                args.experiment, layers, args.demos, args.steps, args.eval, seed, args.normalize, args.real_goals
            )
            print(f"| {'x'.join(map(str, layers))} | {seed} | {score:.1f} | {loss:.4f} | {seconds:.0f} |", flush=True)


if __name__ == "__main__":
    main()
