"""One run: a method on an experiment's env for N episodes and one seed, recorded per episode."""

import csv
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3, load_supervisor
from sb3_supervised.experiments.baselines import JSRLTD3, ResidualTD3, ResidualWrapper
from sb3_supervised.common.monitor import COLUMNS, SupervisionMonitor
from sb3_supervised.common.observations import stack
from sb3_supervised.common.safety import resolve_failure
from sb3_supervised.experiments.configs import EXPERIMENTS, Experiment, Method

# "ResidualTD3": TD3 on the env wrapped by ResidualWrapper (its deployed controller is supervisor + residual)
ENTROPY_EXPLORES = ("SAC", "SupervisedSAC")  # no action noise: SAC explores by its own entropy
ALGOS = {
    "DDPG": DDPG,
    "TD3": TD3,
    "SupervisedDDPG": SupervisedDDPG,
    "SupervisedTD3": SupervisedTD3,
    "SAC": SAC,
    "SupervisedSAC": SupervisedSAC,
    "JSRLTD3": JSRLTD3,
    "ResidualTD3": ResidualTD3,
}


class EpisodeRecorder(SupervisionMonitor):
    """The rows of :class:`~sb3_supervised.common.monitor.SupervisionMonitor`, in memory; stops after ``episodes``."""

    writes = False

    def __init__(self, episodes: int, failure: str, progress: Any = None):
        super().__init__(failure=resolve_failure(failure, None))
        self.episodes = episodes
        self.progress = progress

    def _add(self, row: dict[str, Any]) -> None:
        super()._add(row)
        if self.progress is not None:
            self.progress.update(1)
            self.progress.set_postfix(k=f"{row['k']:.3f}", crashes=sum(r["failure"] for r in self.rows))

    def _on_step(self) -> bool:
        super()._on_step()
        return len(self.rows) < self.episodes


def supervisor_episodes(
    env: gym.Env, supervisor: Any, episodes: int, seed: int, noise_std: float = 0.0
) -> tuple[dict[str, Any], list[dict]]:
    """
    The supervisor alone for ``episodes`` episodes (the env reset with ``seed`` once, then unseeded).

    :param noise_std: Gaussian noise of this standard deviation on each action in the box scaled to [-1, 1], then
        clipped, as the training's ``NormalActionNoise`` acts (drawn from a generator seeded with ``seed``)
    :return: the transitions as ``prefill_replay_buffer`` takes them (raw observations, env-unit actions),
        and per episode its return, length, summed cost, and whether it terminated, with its last info
    """
    steps: list[tuple] = []
    summaries = []
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high  # type: ignore[attr-defined]
    for _ in range(episodes):
        ret, cost, length, done = 0.0, 0.0, 0, False
        while not done:
            action = supervisor(stack([obs]))[0]
            if noise_std > 0:
                scaled = 2.0 * (action - low) / (high - low) - 1.0 + noise_std * rng.standard_normal(action.shape)
                action = low + 0.5 * (np.clip(scaled, -1.0, 1.0) + 1.0) * (high - low)
            next_obs, reward, terminated, truncated, info = env.step(action)
            steps.append((obs, action, float(reward), next_obs, terminated, truncated))
            ret, length, done, obs = ret + float(reward), length + 1, terminated or truncated, next_obs
            cost += float(info.get("cost", 0.0))
        summaries.append(dict(ret=ret, length=length, cost=cost, terminated=terminated, info=info))
        obs, _ = env.reset()
    columns = list(zip(*steps, strict=True))  # obs, action, reward, next obs, terminated, truncated
    transitions = dict(
        observations=stack(list(columns[0])),
        actions=np.array(columns[1]),
        rewards=np.array(columns[2], dtype=np.float32),
        next_observations=stack(list(columns[3])),
        terminated=np.array(columns[4]),
        truncated=np.array(columns[5]),
    )
    return transitions, summaries


def _run_supervisor_alone(
    experiment: Experiment, method: Method, seed: int, episodes: int, progress: Any
) -> list[dict[str, Any]]:
    env = base_env(experiment)
    supervisor = load_supervisor(method.supervisor, env.observation_space, env.action_space)  # type: ignore[arg-type]
    failure = resolve_failure(experiment.failure, experiment.env_id)
    rows, timesteps = [], 0
    noise_std = experiment.hyperparams["noise_std"] if method.noisy else 0.0
    for episode, summary in enumerate(supervisor_episodes(env, supervisor, episodes, seed, noise_std)[1], start=1):
        timesteps += summary["length"]
        info = {**summary["info"], "episode_cost": summary["cost"]} if "cost" in summary["info"] else summary["info"]
        rows.append(
            dict(
                episode=episode,
                timesteps=timesteps,
                length=summary["length"],
                failure=int(failure(summary["ret"], summary["terminated"], info)),
                k=1.0,
                handover_jump=float("nan"),
                fallbacks=0,
                supervisor_share=1.0,
                trust=float("nan"),
                **{"return": summary["ret"]},
            )
        )
        if progress is not None:
            progress.update(1)
    return rows


def demonstrate(model: Any, experiment: Experiment, method: Method, seed: int) -> float | None:
    """
    ``method.demonstrations`` logged supervisor episodes in the replay buffer, then ``method.pretrain_steps`` of cloning;
    returns the last cloning loss (None without cloning).
    """
    transitions, _ = supervisor_episodes(base_env(experiment), model.supervisor, method.demonstrations, 20_000 + seed)
    env = model.get_vec_normalize_env()
    if env is not None and env.norm_obs:  # the statistics as if the env had stepped through the logged episodes
        observations = transitions["observations"]
        for key, rms in env.obs_rms.items() if isinstance(env.obs_rms, dict) else [(None, env.obs_rms)]:
            rms.update(observations if key is None else observations[key])
    model.prefill_replay_buffer(**transitions)
    return model.pretrain_actor(method.pretrain_steps) if method.pretrain_steps else None


def base_env(experiment: Experiment) -> gym.Env:
    """The experiment's env as the supervisor alone runs it: no method's wrapper, no Monitor."""
    return experiment.make_env() if experiment.make_env is not None else gym.make(experiment.env_id)


def make_env(experiment: Experiment, method: Method) -> gym.Env:
    """The experiment's env, with residual RL's wrapper for ``ResidualTD3``, in a Monitor (the env's own returns)."""
    env = base_env(experiment)
    if method.algo == "ResidualTD3":
        env = ResidualWrapper(env, method.supervisor)  # type: ignore[arg-type]
    return Monitor(env)


def _net_arch(experiment: Experiment, method: Method) -> list[int] | dict[str, list[int]]:
    """The experiment's hidden layers for actor and critics, or the method's own actor with the experiment's critics."""
    if method.actor_net is None:
        return list(experiment.net)
    return dict(pi=list(method.actor_net), qf=list(experiment.net))


def normalized(experiment: Experiment, method: Method, training: bool = True) -> VecNormalize:
    """
    The method's env in SB3's ``VecNormalize``, observations only (``normalize_obs``): the learner's inputs standardised
    by running statistics, the rewards and the supervisor's observations raw. ``training=False``: frozen statistics.
    """
    return VecNormalize(
        DummyVecEnv([lambda: make_env(experiment, method)]),
        training=training,
        norm_obs=True,
        norm_reward=False,
        gamma=experiment.hyperparams["gamma"],
    )


def make_model(experiment: Experiment, method: Method, seed: int, tensorboard_log: str | None = None) -> Any:
    """The model of one run, with the experiment's hyperparameters."""
    params = dict(experiment.hyperparams)
    env = normalized(experiment, method) if method.normalize_obs else make_env(experiment, method)
    act_dim = env.action_space.shape[0]  # type: ignore[index]
    noise_std = params.pop("noise_std")
    noise = None if method.algo in ENTROPY_EXPLORES else NormalActionNoise(np.zeros(act_dim), noise_std * np.ones(act_dim))
    kwargs = dict(
        params,
        action_noise=noise,
        policy_kwargs=dict(net_arch=_net_arch(experiment, method)),
        seed=seed,
        tensorboard_log=tensorboard_log,
    )
    if method.algo == "JSRLTD3":
        kwargs.update(guide=method.supervisor, horizon=env.spec.max_episode_steps if env.spec else 1000)  # type: ignore[union-attr]
    elif method.supervisor is not None and method.algo != "ResidualTD3":
        kwargs.update(supervisor=method.supervisor, failure=experiment.failure)
    # a method's own keywords override the experiment's (a row's learning_starts)
    return ALGOS[method.algo](experiment.policy, env, **{**kwargs, **method.kwargs})  # type: ignore[index]


def learner_returns(model: Any, experiment: Experiment, method: Method, seed: int) -> list[float]:
    """The learner alone (k = 0; residual RL: its deployed controller), deterministic, on a separately seeded env."""
    env: Any
    if method.normalize_obs:  # the statistics the learner was trained under, frozen
        env = normalized(experiment, method, training=False)
        env.obs_rms = model.get_vec_normalize_env().obs_rms
        env.seed(10_000 + seed)
        env.reset()  # seeded, as the reset below; then evaluate_policy resets again, unseeded, in both
    else:
        env = make_env(experiment, method)
        env.reset(seed=10_000 + seed)
    episodes = experiment.eval_episodes
    returns, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=True, return_episode_rewards=True)
    return [float(r) for r in returns]  # type: ignore[union-attr]


def run_one(
    experiment_name: str,
    method_name: str,
    seed: int,
    episodes: int,
    out: str,
    slot: int = 0,
    progress_bar: bool = True,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """
    Run, write ``<out>/<experiment>/<method>/seed<seed>.csv`` and ``.json``; return the json summary.

    :param overrides: keywords over the row's own (the screen's ``--option``): the row as a variant would run it
    """
    th.set_num_threads(1)
    experiment = EXPERIMENTS[experiment_name]
    method = experiment.methods[method_name]
    if overrides:
        method = dataclasses.replace(method, kwargs={**method.kwargs, **overrides})
    folder = Path(out) / experiment_name / method_name
    folder.mkdir(parents=True, exist_ok=True)
    progress = None
    if progress_bar:
        from tqdm import tqdm

        progress = tqdm(total=episodes, desc=f"{method_name} seed {seed}", position=slot, leave=False, dynamic_ncols=True)
    start = time.time()
    if method.algo is None:
        rows, learner = _run_supervisor_alone(experiment, method, seed, episodes, progress), []
    else:
        model = make_model(experiment, method, seed)
        if method.demonstrations:
            demonstrate(model, experiment, method, seed)
        recorder = EpisodeRecorder(episodes, experiment.failure, progress)
        model.learn(total_timesteps=10**9, callback=recorder)
        model.save(folder / f"seed{seed}.zip")  # the trained learner, to replay or to use as a supervisor
        rows, learner = recorder.rows, learner_returns(model, experiment, method, seed)
    if progress is not None:
        progress.close()
    with open(folder / f"seed{seed}.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    summary = dict(
        experiment=experiment_name,
        method=method_name,
        seed=seed,
        episodes=len(rows),
        learner_return=float(np.mean(learner)) if learner else float("nan"),
        learner_returns=learner,
        wall_time_s=round(time.time() - start, 1),
        timesteps=rows[-1]["timesteps"] if rows else 0,
    )
    (folder / f"seed{seed}.json").write_text(json.dumps(summary))
    return summary
