"""RL Baselines3 Zoo entry point: ``python -m sb3_supervised.zoo train|enjoy|optimize [zoo flags]``.

It registers ``supervised_ddpg`` (:class:`~sb3_supervised.SupervisedDDPG`), ``supervised_td3`` and
``supervised_sac`` in rl_zoo3's algorithm table (``rl_zoo3.utils.ALGOS``) and sampler tables
(``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``), then hands over to
rl_zoo3's own ``train`` / ``enjoy`` with the flags users know (``--algo``, ``--env``, ``-n``,
``-conf``, ``-f``, ``--seed``, ``-optimize``, ``--n-trials``, ``--storage``, ``--study-name``, ...).
Runs land in the zoo's ``logs/<algo>/<env>_<id>/`` layout.

What it adds:

* ``-conf`` defaults to this repository's ``hyperparams/<algo>.yml`` for the supervised algorithms
  (``supervised_sac.yml`` for SAC; TD3 reads ``supervised_ddpg.yml``; the zoo would look in its own package);
* ``optimize`` is ``train -optimize``; with ``--study-name`` and no ``--storage`` the study goes to
  the journal file ``<log folder>/<algo>/<study name>.log``, so more workers started with the same
  command share it;
* two flags of its own, taken out before the zoo parses the rest: ``--failure-penalty P``
  (objective ``mean_reward - P * training failures``) and ``--multi-objective`` (objectives
  ``(mean_reward, failures)``), see :mod:`sb3_supervised.zoo.optimize`.

The same is installed as the console script ``sb3-supervised-zoo``.
"""

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

COMMANDS = ("train", "enjoy", "optimize")
SUPERVISED_ALGOS = ("supervised_ddpg", "supervised_td3", "supervised_sac")
HYPERPARAMS_DIR = Path(__file__).resolve().parents[2] / "hyperparams"

USAGE = f"""usage: python -m sb3_supervised.zoo {{{",".join(COMMANDS)}}} [rl_zoo3 flags]

  train     rl_zoo3.train        e.g. train --algo supervised_ddpg --env Pendulum-v1 -f logs
  enjoy     rl_zoo3.enjoy        e.g. enjoy --algo supervised_ddpg --env Pendulum-v1 -f logs --no-render
  optimize  rl_zoo3.train -optimize
            e.g. optimize --algo supervised_ddpg --env Pendulum-v1 --n-trials 20 --storage study.log --study-name s

Flags of this entry (train / optimize):
  --failure-penalty P   tune for mean_reward - P * training failures (default 0: the zoo's objective)
  --multi-objective     tune (mean_reward, failures) as two objectives (maximize, minimize)

Without -conf, supervised algorithms read {HYPERPARAMS_DIR}/<algo>.yml (supervised_td3: supervised_ddpg.yml).
"""


def register() -> None:
    """Make the supervised algorithms and their samplers known to rl_zoo3 (idempotent)."""
    from rl_zoo3.utils import ALGOS

    from sb3_supervised.ddpg import SupervisedDDPG
    from sb3_supervised.sac import SupervisedSAC
    from sb3_supervised.td3 import SupervisedTD3
    from sb3_supervised.zoo.sampler import register_samplers

    ALGOS.update({"supervised_ddpg": SupervisedDDPG, "supervised_td3": SupervisedTD3, "supervised_sac": SupervisedSAC})
    register_samplers()


def default_hyperparams_file(algo: str) -> Path | None:
    """``hyperparams/<algo>.yml`` of this repository, else ``supervised_ddpg.yml`` (TD3: the same keys as DDPG)."""
    for name in (algo, "supervised_ddpg"):
        path = HYPERPARAMS_DIR / f"{name}.yml"
        if path.is_file():
            return path
    return None


def _option_value(argv: Sequence[str], names: Sequence[str]) -> str | None:
    """The last value given to one of ``names`` (``--name value`` or ``--name=value``)."""
    value = None
    for i, token in enumerate(argv):
        name, eq, inline = token.partition("=")
        if name in names:
            value = inline if eq else (argv[i + 1] if i + 1 < len(argv) else None)
    return value


def _has_option(argv: Sequence[str], names: Sequence[str], prefix: str | None = None) -> bool:
    for token in argv:
        name = token.partition("=")[0]
        if name in names or (prefix is not None and name.startswith(prefix)):
            return True
    return False


def parse_own_flags(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    """Take this entry's flags out; the rest goes to rl_zoo3 untouched."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--failure-penalty", type=float, default=0.0)
    parser.add_argument("--multi-objective", action="store_true", default=False)
    options, rest = parser.parse_known_args(list(argv))
    if options.failure_penalty < 0:
        parser.error("--failure-penalty must be >= 0")
    if options.multi_objective and options.failure_penalty:
        parser.error("--failure-penalty and --multi-objective exclude each other: failures are the second objective")
    return options, rest


def prepare_train_argv(argv: Sequence[str], optimize: bool = False) -> tuple[list[str], argparse.Namespace]:
    """
    The argv rl_zoo3's ``train`` gets, and this entry's own options.

    Adds ``--conf-file`` for the supervised algorithms when none is given, ``-optimize`` for
    ``optimize``, and the default journal storage for ``optimize --study-name`` without ``--storage``.
    """
    options, argv = parse_own_flags(argv)
    algo = _option_value(argv, ["--algo"]) or "ppo"
    if algo in SUPERVISED_ALGOS and not _has_option(argv, ["-conf"], prefix="--conf"):
        path = default_hyperparams_file(algo)
        if path is None:
            raise SystemExit(
                f"No hyperparams/{algo}.yml next to the sb3_supervised package: pass -conf path/to/supervised_ddpg.yml"
            )
        argv += ["--conf-file", str(path)]
    if optimize:
        if not _has_option(argv, ["-optimize", "--optimize-hyperparameters"]):
            argv.append("-optimize")
        study_name = _option_value(argv, ["--study-name"])
        if study_name is not None and not _has_option(argv, ["--storage"]):
            log_folder = _option_value(argv, ["-f", "--log-folder"]) or "logs"
            argv += ["--storage", str(Path(log_folder) / algo / f"{study_name}.log")]
    return argv, options


def train(argv: Sequence[str], optimize: bool = False) -> None:
    """rl_zoo3's ``train`` with the supervised algorithms and the failure-aware manager."""
    import rl_zoo3.train

    from sb3_supervised.zoo.optimize import manager_class

    argv, options = prepare_train_argv(argv, optimize)
    register()
    original_manager, original_argv = rl_zoo3.train.ExperimentManager, sys.argv
    rl_zoo3.train.ExperimentManager = manager_class(options.failure_penalty, options.multi_objective)  # type: ignore[misc]
    sys.argv = ["sb3_supervised.zoo " + ("optimize" if optimize else "train"), *argv]
    try:
        rl_zoo3.train.train()
    finally:
        rl_zoo3.train.ExperimentManager, sys.argv = original_manager, original_argv  # type: ignore[misc]


def enjoy(argv: Sequence[str]) -> None:
    """rl_zoo3's ``enjoy`` with the supervised algorithms registered (it loads them with ``SupervisedDDPG.load``)."""
    import rl_zoo3.enjoy

    register()
    original_argv = sys.argv
    sys.argv = ["sb3_supervised.zoo enjoy", *argv]
    try:
        rl_zoo3.enjoy.enjoy()
    finally:
        sys.argv = original_argv


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"Unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
        return 2
    if command != "enjoy" and ("-h" in rest or "--help" in rest):
        print(USAGE)
    if command == "enjoy":
        enjoy(rest)
    else:
        train(rest, optimize=command == "optimize")
    return 0


if __name__ == "__main__":
    sys.exit(main())
