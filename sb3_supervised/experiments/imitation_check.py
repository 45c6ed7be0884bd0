"""Why is a saved learner off its supervisor? The two pulls of the actor loss on the supervisor's own states.

A learner that alone does worse than a clone of its supervisor is either pulled off it by the policy gradient (the critic
prefers other actions) or has not fitted the imitation term (more cloning would close the gap). This runs the
supervisor alone for ``--episodes`` seeded episodes of an experiment's env (``sb3_supervised/experiments/configs.py``),
and on those states compares, per state, the two terms' gradients with respect to the learner's action in the actor loss
of ``common/blend.py``: the policy term ``∂Q_1(s, μ_c)/∂μ_a / mean|Q|`` (``normalize_q``; without it, ``mean|Q|`` is 1),
and the imitation term ``λ w(s) (μ_a - μ_s)`` (``w``: 0 where the imitation is released). Prints a markdown table::

    python -m sb3_supervised.experiments imitation_check panda --method hold_deep_4steps --model <its seed0.zip>

Where the imitation's pull is far larger than the policy term's in nearly every state, the distance left is under-fitting
(more gradient steps on the imitation close it, ``python -m sb3_supervised.experiments clone_check --model``), not the critic.
"""

import argparse

import numpy as np
import torch as th

from sb3_supervised.common.blend import blend
from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.runner import ALGOS, base_env, make_env, supervisor_episodes


def pulls(experiment_name: str, method_name: str, path: str, episodes: int, seed: int) -> dict[str, np.ndarray | float]:
    """Per state of the supervisor's episodes: ``|μ_a - μ_s|``, the released mask, and the two terms' gradient norms."""
    experiment = EXPERIMENTS[experiment_name]
    method = experiment.methods[method_name]
    model = ALGOS[method.algo].load(path, env=make_env(experiment, method))  # type: ignore[index, attr-defined]
    transitions, _ = supervisor_episodes(base_env(experiment), model.supervisor, episodes, seed)
    obs, _ = model.policy.obs_to_tensor(transitions["observations"])
    supervisor_action = th.as_tensor(model.policy.scale_action(transitions["actions"]), dtype=th.float32)
    k = model.k
    with th.no_grad():
        learner_action = model.actor(obs)
        released = th.zeros(len(learner_action), dtype=th.bool)
        if model.releases(k):
            released = model.learner_surely_better(obs, supervisor_action, learner_action)
    action = learner_action.clone().requires_grad_(True)
    q_values = model.critic.q1_forward(obs, blend(0.0 if model.chooses(k) else k, supervisor_action, action))
    scale = q_values.abs().mean().detach() if model.normalize_q else th.tensor(1.0)
    (q_values.sum() / scale).backward()
    distance = (learner_action - supervisor_action).norm(dim=1)
    return dict(
        distance=distance.numpy(),
        released=released.numpy(),
        policy=action.grad.norm(dim=1).numpy(),  # type: ignore[union-attr]
        imitation=(model.imitation_lambda * (~released).float() * distance).numpy(),
        k=k,
        imitation_lambda=model.imitation_lambda,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        "python -m sb3_supervised.experiments imitation_check",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument("--method", required=True, help="the experiment's method that saved the model")
    parser.add_argument("--model", required=True, help="a saved learner (<out>/<experiment>/<method>/seed<N>.zip)")
    parser.add_argument("--episodes", type=int, default=60, help="the supervisor's episodes whose states are checked")
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    found = pulls(args.experiment, args.method, args.model, args.episodes, args.seed)
    released, distance = found["released"], found["distance"]
    policy, imitation = found["policy"], found["imitation"]
    assert isinstance(released, np.ndarray) and isinstance(distance, np.ndarray)
    assert isinstance(policy, np.ndarray) and isinstance(imitation, np.ndarray)
    print(
        f"{args.model}: {len(distance)} states of {args.episodes} supervisor episodes, k = {found['k']:.2g}, "
        f"λ = {found['imitation_lambda']:g}, imitation released on {100 * released.mean():.0f} %\n"
    )
    print("| per state | median | 90 % | 99 % |\n| --- | --- | --- | --- |")
    for name, values in (
        ("\\|μ_a - μ_s\\|", distance),
        ("policy term's pull", policy),
        ("imitation term's pull", imitation),
    ):
        print(f"| {name} | " + " | ".join(f"{value:.3g}" for value in np.quantile(values, [0.5, 0.9, 0.99])) + " |")
    imitated = ~released
    print(
        f"\nwhere the imitation acts ({100 * imitated.mean():.0f} % of the states), the policy term pulls harder in "
        f"{100 * np.mean(policy[imitated] > imitation[imitated]):.1f} %"
    )


if __name__ == "__main__":
    main()
