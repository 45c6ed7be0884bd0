"""The supervisor ``mu_s``: a fixed, deterministic controller, whatever form the user has it in.

``load_supervisor`` turns any accepted spec into a :class:`Supervisor`, a callable from a batch of
raw environment observations to actions in the environment's action units, and checks it against
the environment before any training starts.
"""

import os
import pickle
from collections.abc import Callable
from typing import Any, Union

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecNormalize

from sb3_supervised.common.controllers import BUILTIN_MODELS, BUILTIN_SUPERVISORS

SupervisorSpec = Union["Supervisor", BaseAlgorithm, BasePolicy, Callable[[np.ndarray], np.ndarray], str]

BUILTIN_PREFIX = "builtin:"


class Supervisor:
    """
    A fixed controller ``mu_s``: raw observations ``(n, *obs_shape)`` -> actions ``(n, act_dim)``
    in the environment's action units.

    :param act: the controller, called on a batch of observations
    :param spec: the string it was resolved from, if any (stored in checkpoints instead of the object)
    :param obs_normalizer: statistics the controller was trained under (a saved model's
        ``VecNormalize``); applied to the raw observation before ``act``
    :param observation_space: the observation space the controller was built for, when known
        (a saved model's), to reject an environment it does not fit
    """

    def __init__(
        self,
        act: Callable[[np.ndarray], np.ndarray],
        spec: str | None = None,
        obs_normalizer: VecNormalize | None = None,
        observation_space: spaces.Space | None = None,
    ):
        self.act = act
        self.spec = spec
        self.obs_normalizer = obs_normalizer
        self.observation_space = observation_space

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        return np.asarray(self.act(obs), dtype=np.float32)

    def __repr__(self) -> str:
        return f"Supervisor({self.spec or self.act!r})"


def _from_model(model: BaseAlgorithm | BasePolicy, spec: str | None = None, obs_normalizer: VecNormalize | None = None) -> Supervisor:
    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    return Supervisor(act, spec=spec, obs_normalizer=obs_normalizer, observation_space=model.observation_space)


def _algorithm_classes() -> list[type[BaseAlgorithm]]:
    import stable_baselines3 as sb3

    classes = [getattr(sb3, name) for name in ("TD3", "DDPG", "SAC", "PPO", "A2C", "DQN")]
    try:
        import sb3_contrib

        classes += [getattr(sb3_contrib, name) for name in sb3_contrib.__all__ if hasattr(getattr(sb3_contrib, name), "load")]
    except ImportError:
        pass
    from sb3_supervised.ddpg import SupervisedDDPG
    from sb3_supervised.td3 import SupervisedTD3

    return [SupervisedDDPG, SupervisedTD3, *classes]


def detect_algorithm(path: str) -> type[BaseAlgorithm]:
    """
    Which SB3 / sb3_contrib / sb3_supervised class saved this zip.

    The zip stores its policy class; DDPG and TD3 share one (told apart by ``policy_delay``), and
    our own models carry ``supervisor_spec``.
    """
    data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
    assert data is not None, f"{path} holds no SB3 data"
    policy_class = data["policy_class"]
    candidates = [cls for cls in _algorithm_classes() if policy_class in cls.policy_aliases.values()]
    if not candidates:
        raise ValueError(f"Cannot tell which algorithm saved {path} (policy class {policy_class})")
    supervised = "supervision_state" in data
    td3_like = [c for c in candidates if c.__module__.startswith("sb3_supervised") == supervised]
    if td3_like:
        candidates = td3_like
    if len(candidates) > 1 and "policy_delay" in data:
        ddpg_like = data["policy_delay"] == 1 and data.get("target_noise_clip", 0.0) == 0.0
        candidates = [c for c in candidates if ("DDPG" in c.__name__) == ddpg_like] or candidates
    return candidates[0]


def _from_path(path: str, spec: str, vec_normalize_path: str | None = None, algo: type[BaseAlgorithm] | None = None) -> Supervisor:
    if not os.path.exists(path) and os.path.exists(path + ".zip"):
        path += ".zip"
    if not os.path.isfile(path):
        raise FileNotFoundError(f"Supervisor file not found: {path!r} (from supervisor spec {spec!r})")
    algo = algo or detect_algorithm(path)
    load_kwargs: dict[str, Any] = {"device": "cpu"}
    model = algo.load(path, **load_kwargs)
    obs_normalizer = None
    if vec_normalize_path is not None:
        with open(vec_normalize_path, "rb") as file:
            obs_normalizer = pickle.load(file)
        obs_normalizer.training = False
    return _from_model(model, spec=spec, obs_normalizer=obs_normalizer)


def _from_string(spec: str) -> Supervisor:
    if spec.startswith(BUILTIN_PREFIX):
        name = spec[len(BUILTIN_PREFIX) :]
        if name in BUILTIN_MODELS:  # a saved model shipped as package data: the same path a user's zip takes
            return _from_path(BUILTIN_MODELS[name], spec)
        if name not in BUILTIN_SUPERVISORS:
            raise ValueError(f"Unknown built-in supervisor {name!r}; known: {sorted([*BUILTIN_SUPERVISORS, *BUILTIN_MODELS])}")
        return Supervisor(BUILTIN_SUPERVISORS[name], spec=spec)
    if spec.startswith("zoo:"):
        from sb3_supervised.zoo.folder import zoo_supervisor_algorithm, zoo_supervisor_files

        folder = spec[len("zoo:") :]
        model_path, vec_normalize_path = zoo_supervisor_files(folder)
        try:
            algo = zoo_supervisor_algorithm(folder)
        except ValueError:  # an algorithm rl_zoo3 does not know: zoo_supervisor_files warned, read it from the zip
            algo = None
        return _from_path(model_path, spec, vec_normalize_path, algo=algo)
    return _from_path(spec, spec)


def load_supervisor(
    spec: SupervisorSpec,
    observation_space: spaces.Space | None = None,
    action_space: spaces.Space | None = None,
    n_checks: int = 16,
) -> Supervisor:
    """
    Resolve a supervisor spec and check it fits the environment.

    :param spec: a :class:`Supervisor`; a callable on a batch of observations; an SB3 model or
        policy; a path to a saved SB3 / sb3_contrib ``.zip``; ``"builtin:<name>"``; or
        ``"zoo:<run folder>"`` (a model trained by rl_zoo3, with its ``VecNormalize`` statistics)
    :param observation_space: the raw observation space the supervisor will see
        (pass the env instead with :func:`load_supervisor_for_env`)
    :param action_space: the environment's action space
    :param n_checks: how many sampled observations the checks run on
    :return: the resolved supervisor
    """
    if isinstance(spec, Supervisor):
        supervisor = spec
    elif isinstance(spec, (BaseAlgorithm, BasePolicy)):
        supervisor = _from_model(spec)
    elif isinstance(spec, str):
        supervisor = _from_string(spec)
    elif callable(spec):
        supervisor = Supervisor(spec)
    else:
        raise TypeError(f"Cannot use {type(spec).__name__} as a supervisor: pass a callable, an SB3 model or policy, or a string spec")
    own_space = supervisor.observation_space
    if observation_space is not None and own_space is not None and own_space.shape != observation_space.shape:
        raise ValueError(f"Supervisor {supervisor} expects observations of shape {own_space.shape}, the env gives {observation_space.shape}")
    if observation_space is not None and action_space is not None:
        check_supervisor(supervisor, observation_space, action_space, n_checks)
    return supervisor


def load_supervisor_for_env(spec: SupervisorSpec, env: Any, n_checks: int = 16) -> Supervisor:
    """:func:`load_supervisor` with the spaces taken from a gymnasium env or an SB3 VecEnv."""
    return load_supervisor(spec, env.observation_space, env.action_space, n_checks)


def _sample_observations(observation_space: spaces.Space, n: int) -> np.ndarray:
    """Observations to probe the supervisor with: samples, kept finite where the space is unbounded."""
    assert isinstance(observation_space, spaces.Box)
    low = np.where(np.isfinite(observation_space.low), observation_space.low, -1.0)
    high = np.where(np.isfinite(observation_space.high), observation_space.high, 1.0)
    rng = np.random.default_rng(0)
    return rng.uniform(low, high, size=(n, *observation_space.shape)).astype(observation_space.dtype)


def check_supervisor(supervisor: Supervisor, observation_space: spaces.Space, action_space: spaces.Space, n: int = 16) -> None:
    """
    Raise a clear error when the supervisor cannot drive this environment: non-Box spaces, wrong
    action shape, actions outside the action bounds, NaN or inf.
    """
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"Supervised RL blends continuous actions: the action space must be a Box, not {action_space}")
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(f"Only Box observation spaces are supported, not {observation_space}")
    actions = supervisor(_sample_observations(observation_space, n))
    expected = (n, *action_space.shape)
    if actions.shape != expected:
        raise ValueError(f"Supervisor {supervisor} returned actions of shape {actions.shape} for {n} observations; the env needs {expected}")
    if not np.all(np.isfinite(actions)):
        raise ValueError(f"Supervisor {supervisor} returned NaN or inf actions")
    tolerance = 1e-5 * np.maximum(1.0, action_space.high - action_space.low)
    if np.any(actions < action_space.low - tolerance) or np.any(actions > action_space.high + tolerance):
        raise ValueError(
            f"Supervisor {supervisor} returned actions in [{actions.min():.3g}, {actions.max():.3g}], outside the "
            f"action space [{action_space.low}, {action_space.high}]: clip them in the controller"
        )
