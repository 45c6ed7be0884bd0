"""Train the ``half_cheetah_weak`` built-in supervisor: a TD3 policy on HalfCheetah-v5 that returns about 4300.

The paper's HalfCheetah supervisor is a partly trained policy (about 4300 per episode). No hand-written
controller gets there, so this script trains SB3's TD3 with a fixed seed and a small network and keeps
the checkpoint whose evaluation mean is closest to the target once training passes ``--stop-at``.

Every ``--eval-every`` steps the deterministic policy is run for ``--eval-episodes`` episodes (seeds
0, 1, ...). Whenever an evaluation is the closest to ``--target`` so far, the model is written to
``--out`` (so a run killed by a wall-clock cap still leaves its best checkpoint behind). Training stops
at the first evaluation whose mean reaches ``--stop-at``, or after ``--max-minutes``.

    nice -n 15 timeout 2700 python scripts/train_half_cheetah_supervisor.py > /tmp/half_cheetah_train.log 2>&1
"""

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise

DEFAULT_OUT = os.path.join(os.path.dirname(__file__), "..", "sb3_supervised", "common", "data", "half_cheetah_weak.zip")


def evaluate(model: TD3, env: gym.Env, n_episodes: int) -> list[float]:
    """Returns of ``n_episodes`` deterministic episodes, episode ``i`` reset with ``seed=i``."""
    returns = []
    for i in range(n_episodes):
        obs, _ = env.reset(seed=i)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


class KeepClosest(BaseCallback):
    """Evaluate every ``eval_every`` steps; save the checkpoint closest to ``target``; stop past ``stop_at``."""

    def __init__(self, out: str, target: float, stop_at: float, eval_every: int, eval_episodes: int, max_seconds: float):
        super().__init__()
        self.out, self.target, self.stop_at = out, target, stop_at
        self.eval_every, self.eval_episodes, self.max_seconds = eval_every, eval_episodes, max_seconds
        self.eval_env = gym.make("HalfCheetah-v5")
        self.best_gap = np.inf
        self.history: list[dict] = []
        self.start = time.time()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.eval_every != 0:
            if time.time() - self.start > self.max_seconds:
                print(
                    f"wall-clock cap of {self.max_seconds:.0f} s reached at {self.num_timesteps} steps: stopping", flush=True
                )
                return False
            return True
        returns = evaluate(self.model, self.eval_env, self.eval_episodes)
        mean, std = float(np.mean(returns)), float(np.std(returns))
        elapsed = time.time() - self.start
        gap = abs(mean - self.target)
        saved = gap < self.best_gap
        if saved:
            self.best_gap = gap
            tmp = self.out[: -len(".zip")] + ".part.zip" if self.out.endswith(".zip") else self.out + ".part"
            self.model.save(tmp)
            os.replace(tmp, self.out if self.out.endswith(".zip") else self.out + ".zip")  # never a half-written zip
        record = {
            "steps": self.num_timesteps,
            "eval_mean": round(mean, 1),
            "eval_std": round(std, 1),
            "wall_s": round(elapsed),
            "saved": saved,
        }
        self.history.append(record)
        print(json.dumps(record), flush=True)
        if mean >= self.stop_at:
            print(f"eval mean {mean:.1f} >= {self.stop_at}: stopping", flush=True)
            return False
        if elapsed > self.max_seconds:
            print(f"wall-clock cap of {self.max_seconds:.0f} s reached: stopping", flush=True)
            return False
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=DEFAULT_OUT)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--target", type=float, default=4300.0)
    parser.add_argument("--stop-at", type=float, default=4000.0)
    parser.add_argument("--total-steps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--max-minutes", type=float, default=44.0)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[128, 128])
    args = parser.parse_args()

    torch.set_num_threads(1)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    env = gym.make("HalfCheetah-v5")
    n_actions = env.action_space.shape[0]
    # rl-baselines3-zoo's TD3 HalfCheetah hyperparameters, with a smaller network
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=1_000_000,
        learning_starts=10_000,
        batch_size=256,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(n_actions), 0.1 * np.ones(n_actions)),
        policy_kwargs={"net_arch": list(args.net_arch)},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    callback = KeepClosest(args.out, args.target, args.stop_at, args.eval_every, args.eval_episodes, args.max_minutes * 60)
    print(f"TD3 HalfCheetah-v5 seed={args.seed} net_arch={args.net_arch} -> {args.out}", flush=True)
    model.learn(args.total_steps, callback=callback)
    best = min(callback.history, key=lambda r: abs(r["eval_mean"] - args.target)) if callback.history else None
    print(
        f"done after {model.num_timesteps} steps, {time.time() - callback.start:.0f} s; saved checkpoint: {best}", flush=True
    )


if __name__ == "__main__":
    main()
