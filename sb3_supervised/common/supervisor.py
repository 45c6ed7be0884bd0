"""The supervisor ``mu_s``: a fixed, deterministic controller, whatever form the user has it in.

``load_supervisor`` turns any accepted spec into a :class:`Supervisor`, a callable from a batch of
raw environment observations to actions in the environment's action units, and checks it against
the environment before any training starts. Loading one never touches a random number generator
(a saved model is rebuilt from its policy alone), so the learner's seed is the only one in force.
"""

import copy
import inspect
import os
import pickle
import random
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Union

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecNormalize

from sb3_supervised.common.controllers import BUILTIN_ENVS, BUILTIN_MODELS, BUILTIN_SUPERVISORS

SupervisorSpec = Union["Supervisor", BaseAlgorithm, BasePolicy, Callable[[np.ndarray], np.ndarray], str]

BUILTIN_PREFIX = "builtin:"
ZOO_PREFIX = "zoo:"
ACCEPTED_FORMS = (
    "a callable on a batch of raw observations, an SB3 model or policy, a path to a saved SB3 .zip, "
    f"'{BUILTIN_PREFIX}<name>' (one of {sorted([*BUILTIN_SUPERVISORS, *BUILTIN_MODELS])}) "
    f"or '{ZOO_PREFIX}<rl_zoo3 run folder>'"
)

# a controller written for one observation at a time, as most hand-written ones are
PER_STATE_HINT = "for a controller of one observation at a time, pass lambda obs: np.stack([controller(o) for o in obs])"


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
    :param env_id: the environment the controller was written for, when known (built-ins), named in errors
    """

    def __init__(
        self,
        act: Callable[[np.ndarray], np.ndarray],
        spec: str | None = None,
        obs_normalizer: VecNormalize | None = None,
        observation_space: spaces.Space | None = None,
        env_id: str | None = None,
    ):
        self.act = act
        self.spec = spec
        self.obs_normalizer = obs_normalizer
        self.observation_space = observation_space
        self.env_id = env_id

    def __call__(self, observations: np.ndarray | dict[str, np.ndarray]) -> np.ndarray:
        obs = observations if isinstance(observations, dict) else np.asarray(observations)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)  # type: ignore[assignment]
        return np.asarray(self.act(obs), dtype=np.float32)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        return f"Supervisor({self.spec or self.act!r})"

    def describe(self) -> str:
        """The supervisor and, when known, the environment it was made for (for error messages)."""
        return f"{self!r}" + (f", made for {self.env_id}" if self.env_id else "")


@contextmanager
def rng_untouched() -> Iterator[None]:
    """Run a block without changing Python's, NumPy's or PyTorch's (CPU) global random state."""
    python_state, numpy_state = random.getstate(), np.random.get_state()
    with th.random.fork_rng(devices=[]):
        yield
    random.setstate(python_state)
    np.random.set_state(numpy_state)


def _from_model(
    model: BaseAlgorithm | BasePolicy, spec: str | None = None, obs_normalizer: VecNormalize | None = None
) -> Supervisor:
    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    return Supervisor(act, spec=spec, obs_normalizer=obs_normalizer, observation_space=model.observation_space)


def load_policy(path: str) -> BasePolicy:
    """
    The policy of a saved SB3 / sb3_contrib / sb3_supervised zip, rebuilt from the class and
    keywords stored in it: no algorithm is imported or constructed (SB3's ``Algorithm.load``
    re-seeds every global RNG with the saved model's seed), and the weight initialisation that
    the rebuild draws runs under :func:`rng_untouched`.
    """
    data, params, _ = load_from_zip_file(path, device="cpu", load_data=True)
    if not data or "policy_class" not in data or "policy" not in (params or {}):
        raise ValueError(f"{path} is not a saved SB3 model (it holds no policy)")
    policy_class = data["policy_class"]
    policy_kwargs = dict(data.get("policy_kwargs") or {})
    policy_kwargs.pop("device", None)
    if "use_sde" in inspect.signature(policy_class).parameters and "use_sde" not in policy_kwargs:
        policy_kwargs["use_sde"] = data.get("use_sde", False)  # on-policy algorithms pass it beside policy_kwargs
    with rng_untouched():
        policy = policy_class(data["observation_space"], data["action_space"], lambda _: 0.0, **policy_kwargs)
    policy.load_state_dict(params["policy"])  # type: ignore[index]
    policy.set_training_mode(False)
    return policy


def _from_path(path: str, spec: str, vec_normalize_path: str | None = None) -> Supervisor:
    if not os.path.exists(path) and os.path.exists(path + ".zip"):
        path += ".zip"
    if not os.path.isfile(path):
        prefix = re.match(r"^([A-Za-z_]\w+):", spec)
        if prefix:  # "bultin:..." rather than a file name with a colon
            raise ValueError(
                f"Unknown supervisor spec prefix {prefix.group(1) + ':'!r} in {spec!r}; accepted: {ACCEPTED_FORMS}"
            )
        raise FileNotFoundError(
            f"Supervisor file not found: {os.path.abspath(path)!r} (from supervisor spec {spec!r}; relative paths are "
            f"resolved from the working directory {os.getcwd()!r}). Accepted supervisors: {ACCEPTED_FORMS}"
        )
    obs_normalizer = None
    if vec_normalize_path is not None:
        with open(vec_normalize_path, "rb") as file:
            obs_normalizer = pickle.load(file)
        obs_normalizer.training = False
    return _from_model(load_policy(path), spec=spec, obs_normalizer=obs_normalizer)


def _from_string(spec: str) -> Supervisor:
    if spec.startswith(BUILTIN_PREFIX):
        name = spec[len(BUILTIN_PREFIX) :]
        if name not in BUILTIN_SUPERVISORS and name not in BUILTIN_MODELS:
            raise ValueError(f"Unknown built-in supervisor {name!r}; known: {sorted([*BUILTIN_SUPERVISORS, *BUILTIN_MODELS])}")
        env_id, obs_dim = BUILTIN_ENVS[name]
        if name in BUILTIN_MODELS:  # a saved model shipped as package data: the same path a user's zip takes
            supervisor = _from_path(BUILTIN_MODELS[name], spec)
        else:
            space: spaces.Space = (
                spaces.Dict({key: spaces.Box(-np.inf, np.inf, (dim,)) for key, dim in obs_dim.items()})
                if isinstance(obs_dim, dict)
                else spaces.Box(-np.inf, np.inf, (obs_dim,))
            )
            supervisor = Supervisor(BUILTIN_SUPERVISORS[name], spec=spec, observation_space=space)
        supervisor.env_id = env_id
        return supervisor
    if spec.startswith(ZOO_PREFIX):
        from sb3_supervised.zoo.folder import zoo_supervisor_files  # reads files only: no rl_zoo3, no algorithm

        model_path, vec_normalize_path = zoo_supervisor_files(spec[len(ZOO_PREFIX) :])
        return _from_path(model_path, spec, vec_normalize_path)
    return _from_path(spec, spec)


def load_supervisor(
    spec: SupervisorSpec,
    observation_space: Any = None,
    action_space: spaces.Space | None = None,
    n_checks: int = 16,
) -> Supervisor:
    """
    Resolve a supervisor spec and check it fits the environment.

    :param spec: a :class:`Supervisor`; a callable on a batch of observations; an SB3 model or
        policy; a path to a saved SB3 / sb3_contrib ``.zip``; ``"builtin:<name>"``; or
        ``"zoo:<run folder>"`` (a model trained by rl_zoo3, with its ``VecNormalize`` statistics)
    :param observation_space: the raw observation space the supervisor will see, or the env itself
        (a gymnasium env or an SB3 VecEnv: its spaces are used)
    :param action_space: the environment's action space (not needed when an env is given)
    :param n_checks: how many sampled observations the checks run on
    :return: the resolved supervisor
    """
    if action_space is None and hasattr(observation_space, "observation_space") and hasattr(observation_space, "action_space"):
        observation_space, action_space = observation_space.observation_space, observation_space.action_space
    if observation_space is not None and not isinstance(observation_space, spaces.Space):
        raise TypeError(
            f"load_supervisor(spec, env) or load_supervisor(spec, observation_space, action_space), not {observation_space!r}"
        )
    if isinstance(spec, Supervisor):
        supervisor = spec
    elif isinstance(spec, BaseAlgorithm):  # trained under VecNormalize: its statistics, frozen, before its policy
        vec_normalize = spec.get_vec_normalize_env()
        frozen = None
        if vec_normalize is not None:
            frozen = copy.deepcopy(vec_normalize)  # VecNormalize pickles without its env
            frozen.training = False
        supervisor = _from_model(spec, obs_normalizer=frozen)
    elif isinstance(spec, BasePolicy):
        supervisor = _from_model(spec)
    elif isinstance(spec, str):
        supervisor = _from_string(spec)
    elif callable(spec):
        supervisor = Supervisor(spec)
    else:
        raise TypeError(f"Cannot use {type(spec).__name__} as a supervisor; accepted: {ACCEPTED_FORMS}")
    if action_space is not None and not isinstance(action_space, spaces.Box):
        raise ValueError(f"Supervised RL blends continuous actions: the action space must be a Box, not {action_space}")
    own_space = supervisor.observation_space
    if observation_space is not None and own_space is not None and _shapes(own_space) != _shapes(observation_space):
        raise ValueError(
            f"Supervisor {supervisor.describe()} expects observations of shape {_shapes(own_space)}, "
            f"the env gives {_shapes(observation_space)}"
        )
    if observation_space is not None and action_space is not None:
        check_supervisor(supervisor, observation_space, action_space, n_checks)
    return supervisor


def load_supervisor_for_env(spec: SupervisorSpec, env: Any, n_checks: int = 16) -> Supervisor:
    """:func:`load_supervisor` with the spaces taken from a gymnasium env or an SB3 VecEnv."""
    return load_supervisor(spec, env, n_checks=n_checks)


def _shapes(space: spaces.Space) -> Any:
    """A Box's shape, or a Dict's shape per key: what a supervisor built for one space needs of another."""
    if isinstance(space, spaces.Dict):
        return {key: subspace.shape for key, subspace in space.spaces.items()}
    return space.shape


def _sample_observations(observation_space: spaces.Space, n: int) -> np.ndarray | dict[str, np.ndarray]:
    """
    Observations to probe the supervisor with, as a batch of raw observations: a Box's kept finite where it is
    unbounded; Discrete, MultiDiscrete and MultiBinary ones drawn by a seeded copy of the space (the env's own
    space and every global RNG are left untouched).
    """
    if isinstance(observation_space, spaces.Dict):
        return {key: _sample_observations(subspace, n) for key, subspace in observation_space.spaces.items()}  # type: ignore[misc]
    if not isinstance(observation_space, spaces.Box):
        space = copy.deepcopy(observation_space)
        space.seed(0)
        return np.stack([np.asarray(space.sample()) for _ in range(n)])
    low = np.where(np.isfinite(observation_space.low), observation_space.low, -1.0)
    high = np.where(np.isfinite(observation_space.high), observation_space.high, 1.0)
    rng = np.random.default_rng(0)
    return rng.uniform(low, high, size=(n, *observation_space.shape)).astype(observation_space.dtype)


def check_actions(supervisor: Supervisor, actions: np.ndarray, n: int, action_space: spaces.Box, when: str = "") -> None:
    """Raise a clear error unless ``actions`` are ``n`` finite actions of the action space's shape."""
    expected = (n, *action_space.shape)
    if actions.shape != expected:
        raise ValueError(
            f"Supervisor {supervisor.describe()} returned actions of shape {actions.shape} for {n} observations{when}; "
            f"the env needs {expected} (one action of shape {action_space.shape} per observation); {PER_STATE_HINT}"
        )
    if not np.all(np.isfinite(actions)):
        raise ValueError(f"Supervisor {supervisor.describe()} returned NaN or inf actions{when}")


def check_supervisor(supervisor: Supervisor, observation_space: spaces.Space, action_space: spaces.Space, n: int = 16) -> None:
    """
    Raise a clear error when the supervisor cannot drive this environment: non-Box spaces, wrong
    action shape, actions outside the action bounds, NaN or inf.
    """
    if not isinstance(action_space, spaces.Box):
        raise ValueError(f"Supervised RL blends continuous actions: the action space must be a Box, not {action_space}")
    try:
        actions = supervisor(_sample_observations(observation_space, n))
    except Exception as error:  # most often a controller written for one observation, called on a batch
        raise ValueError(
            f"Supervisor {supervisor.describe()} failed on a batch of {n} sampled observations ({error!r}). A supervisor "
            f"is called on a batch, shape (n, *obs_shape); {PER_STATE_HINT}"
        ) from error
    check_actions(supervisor, actions, n, action_space)
    tolerance = 1e-5 * np.maximum(1.0, action_space.high - action_space.low)
    if np.any(actions < action_space.low - tolerance) or np.any(actions > action_space.high + tolerance):
        raise ValueError(
            f"Supervisor {supervisor.describe()} returned actions in [{actions.min():.3g}, {actions.max():.3g}], outside the "
            f"action space [{action_space.low}, {action_space.high}]: clip them in the controller"
        )


def supervisor_spec_of(supervisor: Any) -> str | None:
    """The string to save in place of a supervisor: its spec, or that of the Supervisor built from one."""
    if isinstance(supervisor, str):
        return supervisor
    return supervisor.spec if isinstance(supervisor, Supervisor) else None
