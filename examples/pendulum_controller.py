"""Your own controller as the supervisor: a hand-written swing-up and PD balance on Pendulum-v1.

A supervisor is any function from a batch of raw observations to actions in the env's units; this one pumps
energy into the swing until the pendulum is near the top, then holds it there with a PD law (about -140 per
episode alone). The learner starts behind it and takes over where the critics find it better. A training
episode counts as a failure when it scores below -400 (the pendulum never got up): pass your own rule the same way.

    python examples/pendulum_controller.py --episodes 100 --seed 0

Writes one row per episode to ``runs/pendulum/supervision.csv``; ``python -m sb3_supervised.plot runs/pendulum``
draws it.
"""

import argparse

import numpy as np
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_supervised import SupervisedTD3, SupervisionMonitor


def swing_up_pd(obs: np.ndarray, kp: float = 10.0, kd: float = 2.0) -> np.ndarray:
    """Pendulum-v1's obs ``(cos θ, sin θ, θ')`` (θ = 0 upright) to torques in [-2, 2], a batch at a time."""
    cos, sin, speed = obs[:, 0], obs[:, 1], obs[:, 2]
    angle = np.arctan2(sin, cos)
    energy = speed**2 / 6.0 + 5.0 * (cos - 1.0)  # 0 at rest upright (θ'' = 15 sin θ + 3 u)
    pump = np.where(np.abs(speed) > 1e-3, np.sign(speed), 1.0) * 2.0 * (energy < 0)  # dE/dt = u θ': push with the swing
    balance = -(kp * angle + kd * speed)
    return np.clip(np.where(cos > 0.85, balance, pump), -2.0, 2.0)[:, None].astype(np.float32)


def fell(episode_return: float, terminated: bool, info: dict) -> bool:
    """The failure rule: the pendulum never got up."""
    return episode_return < -400.0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=100, help="training episodes (200 steps each)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log", default="runs/pendulum", help="folder of supervision.csv")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    model = SupervisedTD3(
        "MlpPolicy", "Pendulum-v1", supervisor=swing_up_pd, failure=fell, policy_kwargs=dict(net_arch=[64, 64]), seed=args.seed
    )
    monitor = SupervisionMonitor(args.log)
    model.learn(200 * args.episodes, callback=monitor)
    rows = monitor.rows
    print(f"{len(rows)} training episodes: {sum(r['failure'] for r in rows)} failures, final k {model.k:.3f}")
    print(f"mean return of the last 10: {np.mean([r['return'] for r in rows[-10:]]):.1f}")
    learner, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=5, deterministic=True)  # the actor alone
    print(f"learner alone (k = 0), 5 episodes: {learner:.1f}; the controller alone scores about -140")


if __name__ == "__main__":
    main()
