"""Tuning SupervisedDDPG with rl_zoo3 for return *and* safety, on one machine or many.

:class:`SupervisedExperimentManager` is rl_zoo3's ``ExperimentManager`` with, for the supervised
algorithms (anything else is left to the zoo as it is):

* an objective that counts training failures (crashes while learning,
  ``model.supervision_state.failures``): either the evaluation return penalised per crash,
  ``mean_reward - failure_penalty * failures`` (``--failure-penalty``; 0 is the zoo's objective),
  or two objectives, ``(mean_reward, failures)`` maximised / minimised on a Pareto front
  (``--multi-objective``; optuna cannot prune multi-objective trials, so pruning is off there);
* every trial's ``failures``, ``episodes``, ``failure_rate``, ``mean_reward``, ``final_k`` and
  ``worker`` (host:pid) as trial user attributes, whatever the objective;
* ``--storage`` as a journal file for any path (not only ``*.log``: several processes on one
  machine share it through file locks) or an RDB URL (``postgresql+psycopg2://...``: several
  machines share one study), with retries around the concurrent first creation of the schema
  and the study, and a check that all workers of a study use the same objective.

``python -m sb3_supervised.zoo`` puts this class in place of the zoo's before handing over to
``rl_zoo3.train``.
"""

import json
import os
import pickle
import socket
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from pprint import pprint
from typing import Any, TypeVar

import numpy as np
import optuna
from optuna.pruners import NopPruner
from optuna.storages import BaseStorage
from optuna.study import MaxTrialsCallback
from optuna.trial import TrialState
from rl_zoo3.callbacks import TrialEvalCallback
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS, get_callback_list
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_supervised.common.supervised import SupervisedMixin

T = TypeVar("T")

DIRECTIONS_SINGLE = ["maximize"]
DIRECTIONS_MULTI = ["maximize", "minimize"]
METRIC_NAMES_MULTI = ["mean_reward", "failures"]


def is_url(storage: str) -> bool:
    """An RDB URL (``sqlite:///...``, ``postgresql+psycopg2://...``) rather than a journal file path."""
    return "://" in storage


def _retry(make: Callable[[], T], what: str, attempts: int = 5, delay: float = 0.5) -> T:
    """Workers starting together race to create the schema / the study: try again a few times."""
    from sqlalchemy import exc as sqlalchemy_exc

    for attempt in range(attempts):
        try:
            return make()
        except (sqlalchemy_exc.SQLAlchemyError, optuna.exceptions.StorageInternalError) as error:
            if attempt == attempts - 1:
                raise
            warnings.warn(f"{what} failed ({type(error).__name__}: {str(error).splitlines()[0]}), retrying", stacklevel=2)
            time.sleep(delay * (attempt + 1) * (1 + np.random.rand()))
    raise AssertionError("unreachable")


def make_storage(storage: str | None) -> BaseStorage | None:
    """
    The optuna storage of ``--storage``: None (in memory, one process), an RDB URL, or else a
    journal file path (its folder is created).
    """
    if storage is None:
        return None
    if is_url(storage):

        def connect() -> BaseStorage:
            with warnings.catch_warnings():  # heartbeats: a crashed worker's running trial is failed after the grace period
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    storage, engine_kwargs={"pool_pre_ping": True}, heartbeat_interval=60, grace_period=600
                )

        return _retry(connect, f"Connecting to {storage}")
    path = Path(storage).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))  # type: ignore[attr-defined]


def failure_aware_value(mean_reward: float, failures: int, failure_penalty: float) -> float:
    """The single objective: the evaluation return minus ``failure_penalty`` per training failure."""
    return float(mean_reward) - float(failure_penalty) * int(failures)


def objective_description(failure_penalty: float, multi_objective: bool) -> str:
    """Stored as the study's ``objective`` user attribute, so every worker is checked to agree."""
    if multi_objective:
        return "maximize mean_reward, minimize failures"
    return f"maximize mean_reward - {float(failure_penalty)!r} * failures"


class FailureAwareTrialEvalCallback(TrialEvalCallback):
    """
    The zoo's trial evaluation, reporting ``mean_reward - failure_penalty * failures so far`` to
    the pruner; with ``report=False`` (multi-objective) it only evaluates.
    """

    def __init__(
        self, eval_env: VecEnv, trial: optuna.Trial, failure_penalty: float = 0.0, report: bool = True, **kwargs: Any
    ):
        super().__init__(eval_env, trial, **kwargs)
        self.failure_penalty = failure_penalty
        self.report = report

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            continue_training = EvalCallback._on_step(self)
            self.eval_idx += 1
            if self.report:
                failures = self.model.supervision_state.failures  # type: ignore[attr-defined]
                self.trial.report(failure_aware_value(self.last_mean_reward, failures, self.failure_penalty), self.eval_idx)
                if self.trial.should_prune():
                    self.is_pruned = True
                    return False
            return continue_training
        return True


def record_trial_safety(trial: optuna.Trial, model: SupervisedMixin, mean_reward: float) -> None:
    """The trial's training failures and schedule as user attributes (JSON-safe)."""
    state = model.supervision_state
    trial.set_user_attr("failures", int(state.failures))
    trial.set_user_attr("episodes", int(state.episodes))
    trial.set_user_attr("failure_rate", state.failures / state.episodes if state.episodes else None)
    trial.set_user_attr("final_k", float(state.k))
    trial.set_user_attr("handovers", int(state.handovers))
    trial.set_user_attr("mean_reward", float(mean_reward) if np.isfinite(mean_reward) else None)


class SupervisedExperimentManager(ExperimentManager):
    """
    rl_zoo3's ExperimentManager with the failure-aware objective and the storages above for the
    supervised algorithms; subclass it (or use :func:`manager_class`) to set the objective.
    """

    #: evaluation return minus this, per training failure (single objective)
    failure_penalty: float = 0.0
    #: optimise ``(mean_reward, failures)`` as two objectives instead
    multi_objective: bool = False

    def __init__(self, args: Any, *positional: Any, **kwargs: Any):
        super().__init__(args, *positional, **kwargs)
        if self.multi_objective and self.failure_penalty:
            raise ValueError("--failure-penalty and --multi-objective exclude each other: failures are the second objective")
        # Saved with the run's args.yml, next to the zoo's own arguments
        args.failure_penalty = self.failure_penalty
        args.multi_objective = self.multi_objective

    @property
    def supervised(self) -> bool:
        """Whether the algorithm is one of ours (it keeps a supervision state with failure counts)."""
        algo = ALGOS.get(self.algo)
        return isinstance(algo, type) and issubclass(algo, SupervisedMixin)

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> Any:
        """``-i model.zip``: the saved ``k`` continues the schedule, unless ``-params k:...`` sets it."""
        if self.supervised and "k" not in (self.custom_hyperparams or {}):
            hyperparams = {key: value for key, value in hyperparams.items() if key != "k"}
        return super()._load_pretrained_agent(hyperparams, env)

    # -- storage ----------------------------------------------------------------------------

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        if not self.supervised:
            return super().load_trial(storage, study_name, trial_id, convert)
        study = optuna.load_study(storage=make_storage(storage), study_name=study_name)  # type: ignore[arg-type]
        if trial_id is not None:
            params = study.trials[trial_id].params
        elif len(study.directions) > 1:
            raise ValueError(f"Study {study_name!r} is multi-objective: pick a trial of its Pareto front with --trial-id")
        else:
            params = study.best_trial.params
        return HYPERPARAMS_CONVERTER[self.algo](params) if convert else params

    def create_study(self) -> optuna.Study:
        """Create or join the study (``load_if_exists``), with this manager's objective."""
        sampler = self._create_sampler(self.sampler)
        pruner = NopPruner() if self.multi_objective else self._create_pruner(self.pruner)
        storage = make_storage(self.storage)
        directions = DIRECTIONS_MULTI if self.multi_objective else DIRECTIONS_SINGLE
        study = _retry(
            lambda: optuna.create_study(
                sampler=sampler,
                pruner=pruner,
                storage=storage,
                study_name=self.study_name,
                load_if_exists=True,
                directions=directions,  # type: ignore[arg-type]
            ),
            f"Creating study {self.study_name!r}",
        )
        description = objective_description(self.failure_penalty, self.multi_objective)
        existing = study.user_attrs.get("objective")
        if existing is None:
            study.set_user_attr("objective", description)
            if self.multi_objective:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                    study.set_metric_names(METRIC_NAMES_MULTI)
        elif existing != description:
            raise ValueError(
                f"Study {study.study_name!r} optimises {existing!r}, this worker {description!r}: "
                "start every worker with the same --failure-penalty / --multi-objective"
            )
        return study

    # -- objective --------------------------------------------------------------------------

    def objective(self, trial: optuna.Trial) -> float | tuple[float, float]:  # type: ignore[override]
        if not self.supervised:
            return super().objective(trial)
        kwargs = self._hyperparams.copy()
        additional_args = {
            "using_her_replay_buffer": kwargs.get("replay_buffer_class") == HerReplayBuffer,
            "her_kwargs": kwargs.get("replay_buffer_kwargs", {}),
        }
        sampled_hyperparams = HYPERPARAMS_SAMPLER[self.algo](trial, self.n_actions, self.n_envs, additional_args)
        kwargs.update(sampled_hyperparams)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")

        env = self.create_envs(self.n_envs, no_log=True)
        model = ALGOS[self.algo](
            env=env,
            tensorboard_log=None,
            seed=None,  # trials are not seeded (as in the zoo)
            verbose=self.verbose if self.verbose >= 2 else 0,
            device=self.device,
            **kwargs,
        )
        eval_env = self.create_envs(n_envs=self.n_eval_envs, eval_env=True)
        eval_freq = max(int(self.n_timesteps / self.n_evaluations) // self.n_envs, 1)
        path = None
        if self.optimization_log_path is not None:
            path = os.path.join(self.optimization_log_path, f"trial_{trial.number!s}")
        callbacks = get_callback_list({"callback": self.specified_callbacks})
        eval_callback = FailureAwareTrialEvalCallback(
            eval_env,
            trial,
            failure_penalty=self.failure_penalty,
            report=not self.multi_objective,
            best_model_save_path=path,
            log_path=path,
            n_eval_episodes=self.n_eval_episodes,
            eval_freq=eval_freq,
            deterministic=self.deterministic_eval,
        )
        callbacks.append(eval_callback)
        try:
            model.learn(self.n_timesteps, callback=callbacks)
        except (AssertionError, ValueError) as error:
            # As in the zoo: hyperparameters that make training diverge (NaN, ...) are pruned
            print(error)
            print("============")
            print("Sampled hyperparams:")
            pprint(sampled_hyperparams)
            record_trial_safety(trial, model, eval_callback.last_mean_reward)  # type: ignore[arg-type]
            raise optuna.exceptions.TrialPruned() from error
        finally:
            assert model.env is not None
            model.env.close()
            eval_env.close()
        mean_reward = float(eval_callback.last_mean_reward)
        record_trial_safety(trial, model, mean_reward)  # type: ignore[arg-type]
        failures = int(model.supervision_state.failures)  # type: ignore[attr-defined]
        is_pruned = eval_callback.is_pruned
        del model.env, eval_env, model
        if is_pruned:
            raise optuna.exceptions.TrialPruned()
        if self.multi_objective:
            return mean_reward, float(failures)
        return failure_aware_value(mean_reward, failures, self.failure_penalty)

    # -- the optimisation loop --------------------------------------------------------------

    def hyperparameters_optimization(self) -> None:  # noqa: C901 (the zoo's own, with our storages and objective)
        if not self.supervised:
            return super().hyperparameters_optimization()
        if self.verbose > 0:
            print("Optimizing hyperparameters")
            print(f"Objective: {objective_description(self.failure_penalty, self.multi_objective)}")
        if self.storage is not None and self.study_name is None:
            warnings.warn(
                f"You passed a storage: {self.storage} but no `--study-name`: optuna generates one; pass the same "
                "--study-name to every worker to share a study",
                stacklevel=2,
            )
        if self.tensorboard_log is not None:
            warnings.warn("Tensorboard log is deactivated when running hyperparameter optimization", stacklevel=2)
            self.tensorboard_log = None
        if self.verbose > 0:
            pruner = "none (multi-objective)" if self.multi_objective else self.pruner
            print(f"Sampler: {self.sampler} - Pruner: {pruner}")

        study = self.create_study()
        if "command" not in study.user_attrs:
            study.set_user_attr("command", " ".join(sys.orig_argv))
            for key in sorted(self._hyperparams):
                study.set_user_attr(key, str(self._hyperparams[key]))

        try:
            if self.max_total_trials is not None:
                # Running trials of other workers count too, so the total is not exceeded
                counted_states = [TrialState.COMPLETE, TrialState.RUNNING, TrialState.PRUNED]
                if len(study.get_trials(states=counted_states)) < self.max_total_trials:
                    study.optimize(
                        self.objective,
                        n_jobs=self.n_jobs,
                        callbacks=[MaxTrialsCallback(self.max_total_trials, states=counted_states)],
                        gc_after_trial=True,
                    )
            else:
                study.optimize(self.objective, n_jobs=self.n_jobs, n_trials=self.n_trials, gc_after_trial=True)
        except KeyboardInterrupt:
            pass

        self._print_results(study)
        report_name = (
            f"report_{self.env_name}_{self.n_trials}-trials-{self.n_timesteps}"
            f"-{self.sampler}-{self.pruner}_{int(time.time())}_{os.getpid()}"
        )
        log_path = os.path.join(self.log_folder, self.algo, report_name)
        if self.verbose:
            print(f"Writing report to {log_path}")
        os.makedirs(os.path.dirname(log_path), exist_ok=True)
        study.trials_dataframe().to_csv(f"{log_path}.csv")
        with open(f"{log_path}.pkl", "wb+") as file:
            pickle.dump(study, file)

        if self.no_optim_plots:
            return
        try:
            from optuna.visualization import plot_optimization_history, plot_param_importances, plot_pareto_front

            if self.multi_objective:
                figures = [plot_pareto_front(study)]
            else:
                figures = [plot_optimization_history(study), plot_param_importances(study)]
            for figure in figures:
                figure.show()
        except (ValueError, ImportError, RuntimeError):
            pass

    def _print_results(self, study: optuna.Study) -> None:
        print("Number of finished trials: ", len(study.trials))
        complete = study.get_trials(deepcopy=False, states=[TrialState.COMPLETE])
        if not complete:
            print("No trial completed")
            return
        best_trials = study.best_trials if self.multi_objective else [study.best_trial]
        print("Pareto front (mean_reward, failures):" if self.multi_objective else "Best trial:")
        for trial in best_trials:
            print(
                f"Trial {trial.number} - Value{'s' if self.multi_objective else ''}: ",
                trial.values if self.multi_objective else trial.value,
            )
            print("Params: ")
            for key, value in trial.params.items():
                print(f"    {key}: {value}")
            print("User Attributes: ")
            for key, value in trial.user_attrs.items():
                print(f"    {key}: {json.dumps(value) if isinstance(value, (dict, list)) else value}")


def manager_class(failure_penalty: float = 0.0, multi_objective: bool = False) -> type[SupervisedExperimentManager]:
    """A :class:`SupervisedExperimentManager` subclass with this objective (what ``rl_zoo3.train`` builds)."""
    return type(
        "SupervisedExperimentManager",
        (SupervisedExperimentManager,),
        {"failure_penalty": float(failure_penalty), "multi_objective": bool(multi_objective), "__module__": __name__},
    )
