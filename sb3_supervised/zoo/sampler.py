"""Optuna search space of SupervisedDDPG / SupervisedTD3 / SupervisedSAC for rl_zoo3's ``-optimize``.

The zoo's own DDPG (TD3, SAC) space, plus the supervision schedule: how fast ``k`` decays
(``k_decay``), how often (``k_decay_every``), the imitation weight ``imitation_coef`` and the
pioneer's gradient steps per episode (``pioneer_gradient_steps``). :func:`register_samplers` puts
them in ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` (and the matching converters, used by
``--trial-id`` to re-train a trial, in ``HYPERPARAMS_CONVERTER``).
"""

from typing import Any

import optuna

# ``"k"``: the paper's lambda = k (the imitation term fades with the supervisor); floats: a fixed lambda. A sampled value
# is used as is, the preset's floor does not override it (docs/design.md, "The imitation weight")
IMITATION_COEFS: tuple[str | float, ...] = ("k", 0.0, 0.1, 0.5, 1.0)
SUPERVISION_PARAMS = ("k_decay", "k_decay_every", "imitation_coef", "pioneer_gradient_steps")


def sample_supervision_params(trial: optuna.Trial) -> dict[str, Any]:
    """The supervision schedule's part of the space (keyword arguments of SupervisedDDPG as they are)."""
    return {
        "k_decay": trial.suggest_float("k_decay", 0.01, 0.5, log=True),
        "k_decay_every": trial.suggest_int("k_decay_every", 1, 20, log=True),
        "imitation_coef": trial.suggest_categorical("imitation_coef", IMITATION_COEFS),
        "pioneer_gradient_steps": trial.suggest_int("pioneer_gradient_steps", 5, 200, log=True),
    }


def _zoo_tables() -> tuple[dict[str, Any], dict[str, Any]]:
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    return HYPERPARAMS_SAMPLER, HYPERPARAMS_CONVERTER


def _sample(base: str, trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    samplers, _ = _zoo_tables()
    hyperparams = samplers[base](trial, n_actions, n_envs, additional_args)
    hyperparams.update(sample_supervision_params(trial))
    return hyperparams


def sample_supervised_ddpg_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """SupervisedDDPG: the zoo's ``ddpg`` space plus :func:`sample_supervision_params`."""
    return _sample("ddpg", trial, n_actions, n_envs, additional_args)


def sample_supervised_td3_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """SupervisedTD3: the zoo's ``td3`` space plus :func:`sample_supervision_params`."""
    return _sample("td3", trial, n_actions, n_envs, additional_args)


def _convert(base: str, params: dict[str, Any]) -> dict[str, Any]:
    _, converters = _zoo_tables()
    hyperparams = converters[base](dict(params))  # the supervision keys pass through unchanged
    if hyperparams.get("noise_type", "missing") is None:  # the zoo's noise keys: None means no noise
        del hyperparams["noise_type"]
        hyperparams.pop("noise_std", None)
    return hyperparams


def convert_supervised_ddpg_params(params: dict[str, Any]) -> dict[str, Any]:
    """A stored trial's params -> SupervisedDDPG hyperparameters (``--trial-id``)."""
    return _convert("ddpg", params)


def convert_supervised_td3_params(params: dict[str, Any]) -> dict[str, Any]:
    """A stored trial's params -> SupervisedTD3 hyperparameters (``--trial-id``)."""
    return _convert("td3", params)


def sample_supervised_sac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """SupervisedSAC: the zoo's ``sac`` space plus :func:`sample_supervision_params`."""
    return _sample("sac", trial, n_actions, n_envs, additional_args)


def convert_supervised_sac_params(params: dict[str, Any]) -> dict[str, Any]:
    """A stored trial's params -> SupervisedSAC hyperparameters (``--trial-id``)."""
    return _convert("sac", params)


SAMPLERS = {
    "supervised_ddpg": sample_supervised_ddpg_params,
    "supervised_td3": sample_supervised_td3_params,
    "supervised_sac": sample_supervised_sac_params,
}
CONVERTERS = {
    "supervised_ddpg": convert_supervised_ddpg_params,
    "supervised_td3": convert_supervised_td3_params,
    "supervised_sac": convert_supervised_sac_params,
}


def register_samplers() -> None:
    """Add the samplers and converters to rl_zoo3's tables (idempotent)."""
    samplers, converters = _zoo_tables()
    samplers.update(SAMPLERS)
    converters.update(CONVERTERS)
