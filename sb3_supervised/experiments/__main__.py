"""``python -m sb3_supervised.experiments <experiment> [--methods ...] [--seeds ...] [--jobs N]``

Runs every (method, seed) of an experiment (``configs.py``: lunar, lunar_net, lunar_check, pendulum, cheetah, reacher,
panda, panda_pick) in parallel processes, writes per-episode CSVs under ``--out``, then the markdown tables and PNG
figures (``--report-only`` redoes just those from the CSVs).

The experiments' tools, ``python -m sb3_supervised.experiments <tool> --help``:

- ``supervisors``: the built-in supervisors' return and failure rate over seeded episodes (docs/guide.md's table);
- ``pendulum_v1``: the quick start with a controller of our own on Pendulum-v1 (docs/results/pendulum_v1/);
- ``clone_check``: behaviour cloning alone per actor net, or a saved learner cloned further (bench/clone_check.md);
- ``imitation_check``: the policy term's and the imitation term's pull on a saved learner (bench/imitation_check.md);
- ``screen``: one seed of each kind of controller at a short budget, to decide a rule with before the full table.
"""

import argparse
import importlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.report import write_report
from sb3_supervised.experiments.runner import run_one


def _methods(experiment_name: str, names: list[str] | None) -> list[str]:
    experiment = EXPERIMENTS[experiment_name]
    if not names:
        return experiment.default_methods
    chosen: list[str] = []
    for name in names:
        expanded = experiment.groups.get(name, [name])
        for method in expanded:
            if method not in experiment.methods:
                raise SystemExit(
                    f"Unknown method {method!r} for {experiment_name}; known: {', '.join(experiment.methods)}, "
                    f"groups: {', '.join(experiment.groups)}"
                )
            if method not in chosen:
                chosen.append(method)
    return chosen


TOOLS = (
    "supervisors",
    "pendulum_v1",
    "clone_check",
    "imitation_check",
    "screen",
)  # modules of this package, each with main(argv)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in TOOLS:
        importlib.import_module(f"sb3_supervised.experiments.{argv[0]}").main(argv[1:])
        return
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument(
        "--methods",
        nargs="+",
        help="method names or groups (reproduce: the paper's rows, default: the default's, peers, all); default: default",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, help="training episodes per run (default: the paper's budget)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes")
    parser.add_argument("--out", default="results")
    parser.add_argument("--report-only", action="store_true", help="only rebuild tables and figures from the CSVs in --out")
    parser.add_argument("--report-name", default="results", help="name of the markdown report (and prefix of its figures)")
    parser.add_argument("--compact", action="store_true", help="the headline table (failures, ratio, learner, share)")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--skip-existing", action="store_true", help="skip runs whose CSV is already in --out")
    args = parser.parse_args(argv)
    experiment = EXPERIMENTS[args.experiment]
    methods = _methods(args.experiment, args.methods)
    episodes = args.episodes or experiment.episodes
    if not args.report_only:
        start = time.time()
        runs = [(m, s) for s in args.seeds for m in methods]  # seed-major: every method gets seed 0 first
        if args.skip_existing:
            runs = [(m, s) for m, s in runs if not (Path(args.out) / args.experiment / m / f"seed{s}.csv").exists()]
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {
                pool.submit(run_one, args.experiment, m, s, episodes, args.out, i % args.jobs, not args.no_progress): (m, s)
                for i, (m, s) in enumerate(runs)
            }
            for future in as_completed(futures):
                summary = future.result()
                print(
                    f"done {summary['method']} seed {summary['seed']}: {summary['episodes']} episodes, "
                    f"{summary['timesteps']} steps, {summary['wall_time_s']} s",
                    flush=True,
                )
        print(f"all runs: {time.time() - start:.0f} s wall, {args.jobs} jobs")
    print(write_report(experiment, methods, Path(args.out), args.report_name, args.compact))


if __name__ == "__main__":
    main()
