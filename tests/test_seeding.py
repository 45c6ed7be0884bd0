"""A seeded run repeats, as SB3's do: the same seed gives the same weights, k and record, for every class and rule."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3


def pendulum_pd(obs: np.ndarray) -> np.ndarray:
    """A rough PD torque on Pendulum-v1 (obs: cos, sin, angular velocity), not one of the builtins."""
    return np.clip(-4.0 * obs[:, 1:2] - 1.0 * obs[:, 2:3], -2.0, 2.0).astype(np.float32)


def _run(algo: type, seed: int, **kwargs) -> tuple[np.ndarray, float, float]:
    model = algo(
        "MlpPolicy",
        gym.make("Pendulum-v1", max_episode_steps=50),
        supervisor=pendulum_pd,
        policy_kwargs=dict(net_arch=[16, 16]),
        learning_starts=50,
        batch_size=32,
        buffer_size=2_000,
        k_decay_every=1,
        seed=seed,
        **kwargs,
    )
    model.learn(160)  # three finished episodes: k lowered, the record and the trust moved
    weights = th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()
    return weights, model.k, model.trust


@pytest.mark.parametrize(
    ("algo", "kwargs"),
    [
        (SupervisedDDPG, {}),  # the default every user gets
        (SupervisedTD3, {}),
        (SupervisedSAC, {}),
        (SupervisedTD3, {"preset": "choice", "pace_choice": True}),  # the paced choice draws who acts
        (SupervisedTD3, {"preset": "paper"}),
    ],
)
def test_the_same_seed_repeats_a_run(algo, kwargs):
    first, second = _run(algo, 3, **kwargs), _run(algo, 3, **kwargs)
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1:] == second[1:]
    assert first[1] < 1.0  # k moved, so the repeat covers the hand-over, not only a supervisor acting


def test_another_seed_gives_another_run():
    assert not np.array_equal(_run(SupervisedDDPG, 3)[0], _run(SupervisedDDPG, 4)[0])
