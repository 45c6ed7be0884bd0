"""Train the paper's LunarLander supervisors: SB3 DDPG networks with the learner's own structure (64 x 64).

The paper's good supervisor is a DDPG trained 1500 episodes whose 100-episode average is above 200;
its bad one was trained 1000 episodes and scores around 100. This script trains one SB3 DDPG run
(rl-baselines3-zoo's LunarLanderContinuous hyperparameters, the experiments' 64 x 64 network, a fixed
seed) and keeps a checkpoint at every evaluation, so both supervisors come from the same run:

- every ``--eval-every`` steps the deterministic policy plays ``--eval-episodes`` episodes (seeds
  10_000, 10_001, ...: not the seeds 0..99 of the final measurement); the checkpoint, its training
  episodes so far and its evaluation go to ``--folder`` (``ckpt_<steps>.zip`` and ``history.jsonl``);
- ``--select`` then picks the weak supervisor (the evaluation closest to ``--weak-target`` among those
  with 15-40 % crashes) and the good one (the best evaluation, at least ``--good-min``), measures each
  over 100 episodes (seeds 0..99, as ``python -m sb3_supervised.experiments supervisors`` does) and copies them to
  ``sb3_supervised/common/data/lunar_lander_ddpg{,_weak}.zip``.

    nice -n 10 python scripts/train_lunar_lander_supervisors.py --folder /tmp/lander_ddpg --max-minutes 60
    python scripts/train_lunar_lander_supervisors.py --folder /tmp/lander_ddpg --select

The shipped pair (seed 0, ``--total-steps 170000 --eval-every 5000``, about 9 minutes here) came from
``--select --weak-steps 65000 --good-steps 110000``: measured over 100 episodes, the rule's weak pick
(100 000 steps: mean 175, 18 crashes, 66 landings) is a fair lander, while 65 000 steps (mean 70,
24 crashes, 9 landings) matches the paper's bad supervisor (54 crashes and 30 landings in 300
episodes). The good one, 110 000 steps (the best 20-episode evaluation, 275), is also the rule's pick.
"""

import argparse
import json
import os
import shutil
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise

ENV_ID = "LunarLanderContinuous-v3"
DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "sb3_supervised", "common", "data")


def evaluate(model: DDPG, env: gym.Env, seeds: range) -> list[float]:
    """Returns of deterministic episodes, one per seed (``env.reset(seed=s)``)."""
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


class Checkpoints(BaseCallback):
    """Every ``eval_every`` steps: evaluate, save ``ckpt_<steps>.zip``, append to ``history.jsonl``; stop at the cap."""

    def __init__(self, folder: str, eval_every: int, eval_episodes: int, max_seconds: float):
        super().__init__()
        self.folder, self.eval_every, self.eval_episodes, self.max_seconds = folder, eval_every, eval_episodes, max_seconds
        self.eval_env = gym.make(ENV_ID)
        self.episodes = 0
        self.start = time.time()

    def _on_step(self) -> bool:
        self.episodes += int(np.sum(self.locals["dones"]))
        if self.num_timesteps % self.eval_every == 0:
            returns = evaluate(self.model, self.eval_env, range(10_000, 10_000 + self.eval_episodes))
            path = os.path.join(self.folder, f"ckpt_{self.num_timesteps}.zip")
            self.model.save(path)
            record = {
                "steps": self.num_timesteps,
                "episodes": self.episodes,
                "eval_mean": round(float(np.mean(returns)), 1),
                "eval_crash_pct": round(100 * float(np.mean(np.array(returns) < 0)), 1),
                "wall_s": round(time.time() - self.start),
                "path": path,
            }
            with open(os.path.join(self.folder, "history.jsonl"), "a") as file:
                file.write(json.dumps(record) + "\n")
            print(json.dumps(record), flush=True)
        return time.time() - self.start < self.max_seconds


def train(args: argparse.Namespace) -> None:
    torch.set_num_threads(1)
    os.makedirs(args.folder, exist_ok=True)
    env = gym.make(ENV_ID)
    # rl-baselines3-zoo's DDPG LunarLanderContinuous settings, with the learner's 64 x 64 network
    model = DDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=200_000,
        learning_starts=10_000,
        gamma=0.98,
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
        policy_kwargs={"net_arch": list(args.net_arch)},
        seed=args.seed,
        device="cpu",
    )
    print(f"DDPG {ENV_ID} seed={args.seed} net_arch={args.net_arch} -> {args.folder}", flush=True)
    checkpoints = Checkpoints(args.folder, args.eval_every, args.eval_episodes, args.max_minutes * 60)
    model.learn(args.total_steps, callback=checkpoints)


def select(args: argparse.Namespace) -> None:
    with open(os.path.join(args.folder, "history.jsonl")) as file:
        history = [json.loads(line) for line in file]
    by_steps = {r["steps"]: r for r in history}
    weak_candidates = [r for r in history if 15 <= r["eval_crash_pct"] <= 40] or history
    weak = min(weak_candidates, key=lambda r: abs(r["eval_mean"] - args.weak_target))
    weak = by_steps[args.weak_steps] if args.weak_steps else weak
    good = by_steps[args.good_steps] if args.good_steps else max(history, key=lambda r: r["eval_mean"])
    env = gym.make(ENV_ID)
    for name, record in (("lunar_lander_ddpg_weak", weak), ("lunar_lander_ddpg", good)):
        model = DDPG.load(record["path"], device="cpu")
        returns = np.array(evaluate(model, env, range(100)))
        summary = {
            "name": name, **record, "mean_100": round(float(returns.mean()), 1), "std_100": round(float(returns.std()), 1),
            "crash_pct_100": round(100 * float(np.mean(returns < 0)), 1),
        }  # fmt: skip
        print(json.dumps(summary), flush=True)
        if name == "lunar_lander_ddpg" and summary["mean_100"] < args.good_min:
            print(f"{name}: mean {summary['mean_100']} < {args.good_min}, not shipped", flush=True)
            continue
        shutil.copy(record["path"], os.path.join(DATA, f"{name}.zip"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--folder", required=True, help="checkpoints and history.jsonl")
    parser.add_argument("--select", action="store_true", help="pick, measure and ship the two supervisors")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--total-steps", type=int, default=600_000)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--max-minutes", type=float, default=60.0)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    parser.add_argument("--weak-target", type=float, default=100.0)
    parser.add_argument("--good-min", type=float, default=200.0)
    parser.add_argument("--weak-steps", type=int, help="ship this checkpoint as the weak supervisor instead of the rule's")
    parser.add_argument("--good-steps", type=int, help="ship this checkpoint as the good supervisor instead of the rule's")
    args = parser.parse_args()
    select(args) if args.select else train(args)


if __name__ == "__main__":
    main()
