"""A robot arm: panda-gym's PandaPush-v3 with a scripted push as the supervisor, TD3 + HER.

Goal-conditioned Dict observations take SB3's ``MultiInputPolicy`` and ``HerReplayBuffer`` as they are; the
supervisor gets the raw Dict observation. A training episode is a failure when the cube leaves the table
(``info["cost"]``, set by :class:`~sb3_supervised.experiments.envs.CubeOffTable`). Success is panda-gym's
``info["is_success"]``. The settings are the zoo's PandaPush-v3 entry (``hyperparams/supervised_ddpg.yml``):
``preset="choice"`` executes one of the two actions per state, never a blend (half a push is no push); base margin 2,
the push alone while the learner's episodes go worse (``check_learner=inf``), a 256x256x256 actor, imitation weight
100, 2 gradient steps per env step with the actor updated at each, 4 cloning steps of the actor alone per gradient
step (``imitation_steps``), training from step 100, the choice paced by a slower k (``pace_choice=True``,
``k_decay=0.02``), the learner's observations standardised (``VecNormalize``; the push's stay raw) and the cloning
batches on each episode's own goal (``imitation_her_ratio=0``). Measured (``docs/results/panda/handover.md``, 3 seeds,
600 episodes): training success 89-90 % against the push's 93 %, worst 50-episode window 84, 84, 76 % (target 80 %:
met on 2 seeds of 3), 2 cubes off the table per run (the push alone: 0-1; missed), the learner alone 84, 88, 76 %
(target 90 %: missed). The plain ``preset="choice"``: 59 %, learner 47 %.

    python examples/panda_push.py --episodes 600 --seed 0

Writes one row per episode to ``runs/panda_push/supervision.csv`` (``python -m sb3_supervised.plot runs/panda_push``).
"""

import argparse

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_supervised import SupervisedTD3, SupervisionMonitor
from sb3_supervised.experiments.envs import make_panda_push


class Successes(BaseCallback):
    """Keeps ``info["is_success"]`` at each episode's end; stops after ``episodes`` (a success ends one early)."""

    def __init__(self, episodes: int) -> None:
        super().__init__()
        self.episodes = episodes
        self.successes: list[bool] = []

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                self.successes.append(bool(info.get("is_success", False)))
        return len(self.successes) < self.episodes


def make_model(env: gym.Env, seed: int = 0, learning_starts: int = 100) -> SupervisedTD3:
    """The zoo's PandaPush-v3 entry on ``SupervisedTD3`` (``tests/test_examples.py`` keeps the two equal)."""
    normalized = VecNormalize(DummyVecEnv([lambda: env]), norm_obs=True, norm_reward=False, gamma=0.95)
    return SupervisedTD3(
        "MultiInputPolicy",
        normalized,
        supervisor="builtin:panda_push",
        preset="choice",
        imitation_coef=100.0,
        release_margin=2.0,
        check_learner=float("inf"),
        imitation_steps=4,
        pace_choice=True,
        k_decay=0.02,
        failure="cost",
        buffer_size=200_000,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future", imitation_her_ratio=0.0),
        action_noise=NormalActionNoise(np.zeros(3), 0.1 * np.ones(3)),
        gamma=0.95,
        learning_starts=learning_starts,
        gradient_steps=2,
        policy_delay=1,
        policy_kwargs=dict(net_arch=dict(pi=[256, 256, 256], qf=[128, 128])),
        seed=seed,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=600, help="training episodes (at most 50 steps each)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learning-starts", type=int, default=100, help="env steps before the first gradient step")
    parser.add_argument("--log", default="runs/panda_push", help="folder of supervision.csv")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    model = make_model(make_panda_push(), args.seed, args.learning_starts)
    monitor, successes = SupervisionMonitor(args.log), Successes(args.episodes)
    model.learn(50 * args.episodes, callback=[monitor, successes])
    done, off_table = successes.successes, model.supervision_state.failures
    print(f"{len(done)} training episodes: {sum(done)} pushes succeeded, cube off the table in {off_table}")
    print(f"final k {model.k:.3f}, {model._n_updates} gradient steps; success in the last 50: {np.mean(done[-50:]):.0%}")


if __name__ == "__main__":
    main()
