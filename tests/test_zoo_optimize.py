"""Tuning through the zoo: the SupervisedDDPG sampler, the failure-aware objective, 2 optimize trials."""

import argparse

import numpy as np
import optuna
import pytest

pytest.importorskip("rl_zoo3")

from optuna.trial import TrialState

from sb3_supervised import SupervisedDDPG
from sb3_supervised.zoo import register
from sb3_supervised.zoo.optimize import failure_aware_value, make_storage, manager_class, objective_description
from sb3_supervised.zoo.sampler import (
    IMITATION_COEFS,
    SUPERVISION_PARAMS,
    convert_supervised_ddpg_params,
    sample_supervised_ddpg_params,
)
from tests.test_zoo import FAST, HYPERPARAMS_FILE, zoo

NO_HER = {"using_her_replay_buffer": False, "her_kwargs": {}}
# The zoo's DDPG space (its ``ddpg`` sampler)
DDPG_PARAMS = {
    "one_minus_gamma",
    "batch_size_pow",
    "learning_rate",
    "train_freq",
    "tau",
    "noise_type",
    "noise_std",
    "net_arch",
}


def sampled_trials(n: int = 20) -> list[tuple[optuna.trial.FrozenTrial, dict]]:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    out = []
    for _ in range(n):
        trial = study.ask()
        hyperparams = sample_supervised_ddpg_params(trial, 1, 1, NO_HER)
        study.tell(trial, 0.0)
        out.append((study.trials[-1], hyperparams))
    return out


def test_sampler_is_the_ddpg_space_plus_the_schedule():
    register()
    for frozen, hyperparams in sampled_trials():
        assert set(frozen.params) == DDPG_PARAMS | set(SUPERVISION_PARAMS)
        assert 0.01 <= hyperparams["k_decay"] <= 0.5 and 1 <= hyperparams["k_decay_every"] <= 20
        assert hyperparams["imitation_coef"] in IMITATION_COEFS
        assert 5 <= hyperparams["pioneer_gradient_steps"] <= 200
        assert hyperparams["gamma"] == pytest.approx(1 - frozen.params["one_minus_gamma"])
        assert hyperparams["batch_size"] == 2 ** frozen.params["batch_size_pow"]
        assert hyperparams["gradient_steps"] == hyperparams["train_freq"]
        assert "net_arch" in hyperparams["policy_kwargs"]
        assert ("action_noise" in hyperparams) == (frozen.params["noise_type"] is not None)


def test_td3_sampler_is_the_td3_space_plus_the_schedule():
    from sb3_supervised import SupervisedTD3
    from sb3_supervised.zoo.sampler import convert_supervised_td3_params, sample_supervised_td3_params

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    trial = study.ask()
    hyperparams = sample_supervised_td3_params(trial, 1, 1, NO_HER)
    assert set(trial.params) == DDPG_PARAMS | set(SUPERVISION_PARAMS)
    assert set(SUPERVISION_PARAMS) <= set(convert_supervised_td3_params(trial.params))
    model = SupervisedTD3(
        "MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", device="cpu", buffer_size=100, **hyperparams
    )
    assert model.policy_delay == 2 and model.k_decay == hyperparams["k_decay"]


def test_sampled_hyperparams_build_a_model():
    for _, hyperparams in sampled_trials(3):
        model = SupervisedDDPG(
            "MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", device="cpu", buffer_size=100, **hyperparams
        )
        assert (
            model.k_decay == hyperparams["k_decay"] and model.pioneer_gradient_steps == hyperparams["pioneer_gradient_steps"]
        )


def test_converter_gives_back_the_sampled_hyperparams():
    """``--trial-id`` re-trains a stored trial through the converter: same hyperparameters as sampled."""
    for frozen, hyperparams in sampled_trials():
        converted = convert_supervised_ddpg_params(frozen.params)
        expected = {key: value for key, value in hyperparams.items() if key != "action_noise"}
        noise = {key: converted.pop(key) for key in ("noise_type", "noise_std") if key in converted}
        assert converted == expected
        assert noise.get("noise_type") == frozen.params["noise_type"]  # None: both keys dropped


def test_failure_aware_value():
    assert failure_aware_value(-100.0, 3, 10.0) == -130.0
    assert failure_aware_value(250.0, 0, 10.0) == 250.0
    assert failure_aware_value(250.0, 7, 0.0) == 250.0  # penalty 0: the zoo's objective
    assert objective_description(2.0, False) == "maximize mean_reward - 2.0 * failures"
    assert "minimize failures" in objective_description(0.0, True)


def _manager(tmp_path, storage, failure_penalty=0.0, multi_objective=False):
    register()
    return manager_class(failure_penalty, multi_objective)(
        argparse.Namespace(),
        "supervised_ddpg",
        "Pendulum-v1",
        str(tmp_path / "logs"),
        optimize_hyperparameters=True,
        storage=storage,
        study_name="study",
        config=str(HYPERPARAMS_FILE),
        verbose=0,
    )


def test_workers_must_agree_on_the_objective(tmp_path):
    storage = str(tmp_path / "study.journal")  # any path that is not a URL: a journal file
    study = _manager(tmp_path, storage, failure_penalty=5.0).create_study()
    assert study.user_attrs["objective"] == objective_description(5.0, False)
    assert _manager(tmp_path, storage, failure_penalty=5.0).create_study().study_name == "study"  # joins
    with pytest.raises(ValueError, match="same --failure-penalty"):
        _manager(tmp_path, storage, failure_penalty=1.0).create_study()
    with pytest.raises(ValueError):
        _manager(tmp_path, storage, multi_objective=True).create_study()  # directions differ
    with pytest.raises(ValueError, match="exclude each other"):
        _manager(tmp_path, storage, failure_penalty=1.0, multi_objective=True)


def test_make_storage(tmp_path):
    assert make_storage(None) is None
    assert isinstance(make_storage(str(tmp_path / "a" / "b.log")), optuna.storages.JournalStorage)
    assert (tmp_path / "a").is_dir()
    assert isinstance(make_storage(f"sqlite:///{tmp_path / 'c.db'}"), optuna.storages.RDBStorage)


def test_two_optimize_trials_multi_objective(tmp_path):
    """2 trials of -optimize, objectives (mean_reward, failures); then --trial-id re-trains one."""
    journal = tmp_path / "study.log"
    output = zoo(
        "optimize", "--algo", "supervised_ddpg", "--env", "Pendulum-v1", "-n", "210", "-f", "logs",
        "--n-trials", "2", "--storage", str(journal), "--study-name", "pareto", "--multi-objective",
        "--sampler", "random", "--seed", "1", "--eval-episodes", "1", "--no-optim-plots",
        # learn little (10 gradient steps); every Pendulum episode has a negative return: one failure per episode
        "-params", "learning_starts:200", "failure:'negative_return'", *FAST, cwd=tmp_path,
    )  # fmt: skip
    assert "Pareto front (mean_reward, failures)" in output
    study = optuna.load_study(study_name="pareto", storage=make_storage(str(journal)))
    assert [d.name for d in study.directions] == ["MAXIMIZE", "MINIMIZE"]
    assert study.metric_names == ["mean_reward", "failures"]
    trials = study.get_trials(states=[TrialState.COMPLETE])
    assert len(trials) == 2
    for trial in trials:
        assert set(SUPERVISION_PARAMS) <= set(trial.params)
        assert trial.user_attrs["episodes"] == 1 and trial.user_attrs["failures"] == 1  # 210 steps, 200-step episodes
        assert trial.values == [pytest.approx(trial.user_attrs["mean_reward"]), 1.0]
        assert np.isfinite(trial.values[0]) and trial.values[0] < 0
    assert list((tmp_path / "logs" / "supervised_ddpg").glob("report_Pendulum-v1_2-trials-210-random-*.csv"))

    zoo("train", "--algo", "supervised_ddpg", "--env", "Pendulum-v1", "-n", "20", "-f", "logs", "--eval-freq", "-1",
        "--storage", str(journal), "--study-name", "pareto", "--trial-id", "1", *FAST, cwd=tmp_path)  # fmt: skip
    [folder] = [p for p in (tmp_path / "logs" / "supervised_ddpg").iterdir() if (p / "Pendulum-v1.zip").exists()]
    model = SupervisedDDPG.load(folder / "Pendulum-v1.zip", device="cpu")
    assert model.k_decay == pytest.approx(study.trials[1].params["k_decay"])
    assert model.pioneer_gradient_steps == study.trials[1].params["pioneer_gradient_steps"]


def test_supervised_sac_sampler_is_the_zoos_sac_space_plus_the_schedule():
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    from sb3_supervised.zoo.sampler import SAMPLERS, SUPERVISION_PARAMS

    ours = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    extra = {"using_her_replay_buffer": False, "her_kwargs": {}}
    params = SAMPLERS["supervised_sac"](ours, 1, 1, extra)
    theirs = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    zoo = HYPERPARAMS_SAMPLER["sac"](theirs, 1, 1, extra)
    assert set(params) == set(zoo) | set(SUPERVISION_PARAMS)
    assert {name: params[name] for name in zoo if name != "policy_kwargs"} == {
        name: zoo[name] for name in zoo if name != "policy_kwargs"
    }
