"""Measure what the pioneer does at each hand-over (issue: "find out why the pioneer fails").

Trains SupervisedDDPG (the paper preset, LunarLander, the experiments' ``lunar_net`` settings) and at every
hand-over records, before the learner is replaced:

- ``rp_mean_k``: the k at which R_p's transitions were played (weighted by episode length), and
  ``rp_age``: how many episodes ago, on average; R_p keeps the highest returns, so both tell whether
  the pioneer is fitted on old, supervisor-led behaviour;
- ``fit_first`` / ``fit_last``: the pioneer loss at the first and last step of its fit on its own
  target (does it converge in ``pioneer_gradient_steps``?);
- ``jump``: mean ``||mu_c(s) - mu_c'(s)||`` over the last 1000 replay states, with the pioneer as
  the successor (what the hand-over changes where the policy acts now), and ``jump_no_pioneer``:
  the same with the learner itself as the successor (the paper's "without pioneer").

    python scripts/diagnose_pioneer.py --episodes 120 --target buffer --out /tmp/pioneer_buffer.csv
    python scripts/diagnose_pioneer.py --episodes 120 --target current_blend --out /tmp/pioneer_distill.csv
"""

import argparse
import csv
import dataclasses

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_supervised.common.blend import blend
from sb3_supervised.common.pioneer import mean_action
from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.runner import make_model


class HandoverProbe(BaseCallback):
    """Tags R_p's episodes with the k and episode they were played at; stops after ``episodes``."""

    def __init__(self, episodes: int):
        super().__init__()
        self.episodes, self.played = episodes, 0
        self.tags: dict[int, tuple[float, int]] = {}  # id(episode's observations) -> (k, episode index)

    def _on_step(self) -> bool:
        self.played += int(np.sum(self.locals["dones"]))
        for obs, _, _ in self.model.pioneer_buffer.episodes:
            self.tags.setdefault(id(obs), (self.model.k, self.played))
        return self.played < self.episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=120)
    parser.add_argument("--target", default="buffer", choices=["buffer", "executed", "current_blend"])
    parser.add_argument("--gradient-steps", type=int, default=50, help="pioneer_gradient_steps")
    parser.add_argument("--pioneer-lr", type=float, default=None, help="pioneer_learning_rate (default: the actor's)")
    parser.add_argument("--supervisor", default="builtin:lunar_lander_ddpg")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="pioneer_handovers.csv")
    args = parser.parse_args()
    th.set_num_threads(1)
    experiment = EXPERIMENTS["lunar_net"]  # the experiments' settings: 64 x 64, the zoo's DDPG values, 6 % every 4
    paper = experiment.methods["paper"]
    kwargs = {
        **paper.kwargs,
        "pioneer_target": args.target,
        "pioneer_gradient_steps": args.gradient_steps,
        "pioneer_learning_rate": args.pioneer_lr,
    }
    model = make_model(experiment, dataclasses.replace(paper, supervisor=args.supervisor, kwargs=kwargs), args.seed)
    probe = HandoverProbe(args.episodes)
    rows: list[dict[str, float]] = []
    refresh, hand_over = model.refresh_pioneer, model.hand_over
    fits: list = []

    def refresh_and_keep(k_next: float):
        fits.append(refresh(k_next))
        return fits[-1]

    def probe_and_hand_over(k_next: float) -> float:
        recent = model._recent_states()
        buffer = model.pioneer_buffer
        lengths = np.array([len(obs) for obs, _, _ in buffer.episodes], dtype=float)
        tags = np.array([probe.tags.get(id(obs), (model.k, probe.played)) for obs, _, _ in buffer.episodes])
        no_pioneer = float("nan")
        if recent is not None:
            obs, sup = recent
            with th.no_grad():
                action = mean_action(model.actor, obs)
                change = blend(model.k, sup, action) - blend(k_next, sup, action)
                no_pioneer = float(th.linalg.vector_norm(change, dim=1).mean())
        jump = hand_over(k_next)
        fit = fits[-1] if fits else None
        rows.append(
            dict(
                episode=probe.played,
                k=round(model.k / 1.0, 4),
                rp_transitions=int(lengths.sum()),
                rp_mean_k=float(np.average(tags[:, 0], weights=lengths)) if len(lengths) else float("nan"),
                rp_age=float(probe.played - np.average(tags[:, 1], weights=lengths)) if len(lengths) else float("nan"),
                fit_first=fit.first if fit else float("nan"),
                fit_last=fit.last if fit else float("nan"),
                jump=jump,
                jump_no_pioneer=no_pioneer,
            )
        )
        return jump

    model.refresh_pioneer = refresh_and_keep  # type: ignore[method-assign]
    model.hand_over = probe_and_hand_over  # type: ignore[method-assign]
    model.learn(10**9, callback=probe)
    with open(args.out, "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(
        f"target={args.target} gradient_steps={args.gradient_steps} pioneer_lr={args.pioneer_lr} "
        f"supervisor={args.supervisor} seed={args.seed}"
    )
    print(
        "| episode | k after | R_p transitions | R_p mean k | R_p age (episodes) | fit loss first | last | jump "
        "| jump without pioneer |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for row in rows[:: max(1, len(rows) // 10)]:
        print(
            f"| {row['episode']} | {row['k']:.3f} | {row['rp_transitions']} | {row['rp_mean_k']:.2f} | {row['rp_age']:.0f} | "
            f"{row['fit_first']:.4f} | {row['fit_last']:.4f} | {row['jump']:.3f} | {row['jump_no_pioneer']:.3f} |"
        )
    means = {key: np.nanmean([row[key] for row in rows]) for key in ("fit_first", "fit_last", "jump", "jump_no_pioneer")}
    print("mean over hand-overs: " + ", ".join(f"{key} {value:.4f}" for key, value in means.items()))


if __name__ == "__main__":
    main()
