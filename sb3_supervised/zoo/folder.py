"""A supervisor from an RL Baselines3 Zoo run folder: ``supervisor="zoo:logs/td3/LunarLanderContinuous-v3_1"``.

rl_zoo3 saves a run as::

    logs/<algo>/<EnvName>_<id>/
        <EnvName>.zip              the final model
        best_model.zip             the best evaluated model (when evaluation was on)
        rl_model_<N>_steps.zip     checkpoints (with --save-freq)
        <EnvName>/args.yml         the command-line arguments: ``algo``, ``env``, ...
        <EnvName>/config.yml       the hyperparameters
        <EnvName>/vecnormalize.pkl the VecNormalize statistics (when ``normalize`` was on)

The spec may also name one zip inside such a folder (``zoo:logs/td3/Pendulum-v1_1/best_model.zip``).
Nothing here imports rl_zoo3 or an algorithm: a run folder copied from another machine is enough.
"""

import glob
import os
from dataclasses import dataclass, field
from typing import Any

import yaml


class _ArgsLoader(yaml.SafeLoader):
    """Reads rl_zoo3's ``args.yml`` (an ``OrderedDict`` dump) without ``yaml.UnsafeLoader``."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    # ``!!python/object/apply:collections.OrderedDict [[[key, value], ...]]``
    assert isinstance(node, yaml.SequenceNode)
    items = loader.construct_sequence(node.value[0], deep=True) if node.value else []
    return {key: value for key, value in items}


def _python_object(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> None:
    return None  # anything else rl_zoo3 may pickle into args.yml: not needed here


_ArgsLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)
_ArgsLoader.add_constructor(
    "tag:yaml.org,2002:python/tuple", lambda loader, node: tuple(loader.construct_sequence(node, deep=True))
)
_ArgsLoader.add_multi_constructor("tag:yaml.org,2002:python/", _python_object)


@dataclass
class ZooRun:
    """What a zoo run folder holds, as far as a supervisor needs it."""

    folder: str
    model_path: str
    vec_normalize_path: str | None
    algo: str | None = None
    env_id: str | None = None
    args: dict[str, Any] = field(default_factory=dict)


def _read_args(path: str) -> dict[str, Any]:
    with open(path) as file:
        args = yaml.load(file, Loader=_ArgsLoader)
    return args if isinstance(args, dict) else {}


def _latest_checkpoint(folder: str) -> str | None:
    def steps(path: str) -> int:
        return int(path.split("_")[-2])

    checkpoints = [
        path for path in glob.glob(os.path.join(glob.escape(folder), "rl_model_*_steps.zip")) if path.split("_")[-2].isdigit()
    ]
    return max(checkpoints, key=steps) if checkpoints else None


def zoo_run(spec: str) -> ZooRun:
    """
    Resolve a zoo run folder (or a zip inside one) to its model, ``VecNormalize`` statistics and algorithm.

    The model is ``<EnvName>.zip`` (the final one), else ``best_model.zip``, else the latest checkpoint.

    :param spec: the run folder (the part of the supervisor spec after ``zoo:``), or a ``.zip`` in it
    """
    path = os.path.expanduser(spec)
    model_path: str | None = None
    if path.endswith(".zip") or (not os.path.isdir(path) and os.path.isfile(path + ".zip")):
        model_path = path if path.endswith(".zip") else path + ".zip"
        if not os.path.isfile(model_path):
            raise FileNotFoundError(f"zoo supervisor: model {model_path!r} not found (from spec 'zoo:{spec}')")
        folder = os.path.dirname(model_path) or "."
    else:
        folder = path.rstrip("/") or "/"
        if not os.path.isdir(folder):
            raise FileNotFoundError(
                f"zoo supervisor: run folder {folder!r} not found (from spec 'zoo:{spec}'); expected an rl_zoo3 run "
                "folder such as logs/td3/LunarLanderContinuous-v3_1 (relative paths are resolved from the working directory)"
            )

    # The sub-folder with args.yml is named after the environment, like the final model
    params_dirs = sorted(os.path.dirname(p) for p in glob.glob(os.path.join(glob.escape(folder), "*", "args.yml")))
    if model_path is not None:
        stem = os.path.splitext(os.path.basename(model_path))[0]
        params_dirs = [d for d in params_dirs if os.path.basename(d) == stem] or params_dirs
    if len(params_dirs) > 1:
        raise ValueError(
            f"zoo supervisor: {folder!r} holds several runs ({[os.path.basename(d) for d in params_dirs]}); name the zip"
        )
    params_dir = params_dirs[0] if params_dirs else None

    if model_path is None:
        candidates = []
        if params_dir is not None:
            candidates.append(params_dir + ".zip")
        else:  # no args.yml: accept a single final model
            finals = [
                p
                for p in glob.glob(os.path.join(glob.escape(folder), "*.zip"))
                if not os.path.basename(p).startswith(("best_model", "rl_model_"))
            ]
            candidates += finals if len(finals) == 1 else []
        candidates += [os.path.join(folder, "best_model.zip"), _latest_checkpoint(folder)]  # type: ignore[list-item]
        model_path = next((c for c in candidates if c is not None and os.path.isfile(c)), None)
        if model_path is None:
            raise FileNotFoundError(
                f"zoo supervisor: no model in {folder!r} (looked for <EnvName>.zip, best_model.zip and "
                f"rl_model_<N>_steps.zip; from spec 'zoo:{spec}')"
            )
        if params_dir is None:
            stem = os.path.splitext(os.path.basename(model_path))[0]
            params_dir = os.path.join(folder, stem) if os.path.isdir(os.path.join(folder, stem)) else None

    args: dict[str, Any] = {}
    if params_dir is not None and os.path.isfile(os.path.join(params_dir, "args.yml")):
        args = _read_args(os.path.join(params_dir, "args.yml"))
    vec_normalize_path = None
    if params_dir is not None and os.path.isfile(os.path.join(params_dir, "vecnormalize.pkl")):
        vec_normalize_path = os.path.join(params_dir, "vecnormalize.pkl")
    return ZooRun(
        folder=folder,
        model_path=model_path,
        vec_normalize_path=vec_normalize_path,
        algo=args.get("algo"),
        env_id=args.get("env"),
        args=args,
    )


def zoo_supervisor_files(spec: str) -> tuple[str, str | None]:
    """
    ``(model_zip, vecnormalize_pkl or None)`` of a zoo run folder, for ``load_supervisor("zoo:<folder>")``.

    The policy is rebuilt from the class stored in the zip, so the algorithm named in ``args.yml``
    (``run.algo``) is informative only: an algorithm this install does not know loads all the same.
    """
    run = zoo_run(spec)
    return run.model_path, run.vec_normalize_path
