"""Measure the built-in supervisors: mean return, std and failure rate over seeded episodes.

Episode ``i`` starts from ``env.reset(seed=i)``, ``i = 0 .. n-1``; the supervisor acts on the raw
observation, deterministically. A failure is a return below 0 on LunarLander (a crash), a
termination before the time limit on MuJoCo (the pole fell; Reacher and HalfCheetah never terminate),
and an episode that ends without ``info["is_success"]`` on PandaPush (the goal missed).

    python -m sb3_supervised.experiments supervisors                      # all, 100 episodes each
    python -m sb3_supervised.experiments supervisors -n 20 lunar_lander_weak reacher
"""

import argparse
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from sb3_supervised.common.controllers import BUILTIN_MODELS, BUILTIN_SUPERVISORS
from sb3_supervised.common.observations import stack
from sb3_supervised.common.supervisor import load_supervisor
from sb3_supervised.experiments.envs import make

# name -> (env id, failure kind)
SUPERVISOR_ENVS: dict[str, tuple[str, str]] = {
    "lunar_lander": ("LunarLanderContinuous-v3", "negative_return"),
    "lunar_lander_weak": ("LunarLanderContinuous-v3", "negative_return"),
    "lunar_lander_soft": ("LunarLanderContinuous-v3", "negative_return"),
    "lunar_lander_partial": ("LunarLanderContinuous-v3", "negative_return"),
    "pendulum": ("Pendulum-v1", "terminated"),
    "inverted_pendulum": ("InvertedPendulum-v5", "terminated"),
    "inverted_pendulum_weak": ("InvertedPendulum-v5", "terminated"),
    "reacher": ("Reacher-v5", "terminated"),
    "half_cheetah_weak": ("HalfCheetah-v5", "terminated"),
    "lunar_lander_ddpg": ("LunarLanderContinuous-v3", "negative_return"),
    "lunar_lander_ddpg_weak": ("LunarLanderContinuous-v3", "negative_return"),
    "panda_push": ("PandaPush-v3", "not_success"),
}


def resolve(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """The supervisor registered under ``name``: a controller, or a saved model loaded like a user's zip."""
    if name in BUILTIN_MODELS:
        return load_supervisor(BUILTIN_MODELS[name])
    return load_supervisor(f"builtin:{name}")


def run_episodes(
    controller: Callable[[np.ndarray], np.ndarray],
    env_id: str,
    n_episodes: int,
    failure: str | Callable[[float], bool],
    first_seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Returns and failure flags of ``n_episodes`` episodes, episode ``i`` reset with ``seed=first_seed + i``.

    :param failure: a kind of :data:`SUPERVISOR_ENVS`, or a rule on the episode's return (a user's own, such as
        ``examples/pendulum_controller.py``'s return below -400)
    """
    env = make(env_id)
    returns, failures = [], []
    for i in range(first_seed, first_seed + n_episodes):
        obs, _ = env.reset(seed=i)
        total, terminated, truncated = 0.0, False, False
        info: dict[str, Any] = {}
        while not (terminated or truncated):
            action = np.asarray(controller(stack([obs])))[0]  # type: ignore[arg-type]
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
        returns.append(total)
        if callable(failure):
            failures.append(failure(total))
        elif failure == "negative_return":
            failures.append(total < 0)
        else:
            failures.append(not info.get("is_success", False) if failure == "not_success" else terminated)
    env.close()
    return np.array(returns), np.array(failures)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments supervisors",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("names", nargs="*", help="supervisors to measure (default: all)")
    parser.add_argument("-n", "--episodes", type=int, default=100)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # the saved-model supervisors: one thread is fastest for batch-1 inference
    names = args.names or [
        n for n in SUPERVISOR_ENVS if n in BUILTIN_SUPERVISORS or (n in BUILTIN_MODELS and os.path.exists(BUILTIN_MODELS[n]))
    ]
    print(f"{'supervisor':<24} {'env':<26} {'episodes':>8} {'mean':>9} {'std':>8} {'min':>9} {'failures':>9} {'time':>7}")
    for name in names:
        env_id, failure = SUPERVISOR_ENVS[name]
        start = time.time()
        returns, failures = run_episodes(resolve(name), env_id, args.episodes, failure)
        print(
            f"{name:<24} {env_id:<26} {args.episodes:>8} {returns.mean():>9.1f} {returns.std():>8.1f} {returns.min():>9.1f} "
            f"{100 * failures.mean():>8.0f}% {time.time() - start:>6.0f}s",
            flush=True,
        )


if __name__ == "__main__":
    main()
