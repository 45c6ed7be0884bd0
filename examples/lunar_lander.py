"""LunarLanderContinuous-v3 with gymnasium's heuristic as supervisor.

Prints, every 10 episodes: mean return of those episodes, k, and training crashes (return < 0) so far.

    python examples/lunar_lander.py --episodes 300 --seed 0
"""

import argparse

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise

from sb3_supervised import SupervisedDDPG


class PrintEvery10Episodes(BaseCallback):
    """Stops after ``episodes`` episodes; prints a line per 10."""

    def __init__(self, episodes: int):
        super().__init__()
        self.episodes = episodes
        self.returns: list[float] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.returns.append(info["episode"]["r"])
                if len(self.returns) % 10 == 0:
                    state = self.model.supervision_state
                    print(
                        f"episodes {len(self.returns):4d}  mean return {np.mean(self.returns[-10:]):7.1f}  "
                        f"k {self.model.k:.3f}  crashes {state.failures}",
                        flush=True,
                    )
        return len(self.returns) < self.episodes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--net", type=int, nargs="+", default=[64, 64], help="hidden layers of actor and critic")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    model = SupervisedDDPG(
        "MlpPolicy",
        "LunarLanderContinuous-v3",
        supervisor="builtin:lunar_lander",
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
        policy_kwargs=dict(net_arch=args.net),
        seed=args.seed,
    )
    model.learn(10_000_000, callback=PrintEvery10Episodes(args.episodes))


if __name__ == "__main__":
    main()
