"""The pioneer buffer's return-threshold rule and the pioneer's fit."""

import numpy as np
import torch as th

from sb3_supervised import SupervisedDDPG
from sb3_supervised.common.blend import blend
from sb3_supervised.common.pioneer import PioneerBuffer

from .helpers import TINY, FixedLengthEnv, half_supervisor


def episode(n, value=0.0):
    return np.full((n, 3), value), np.zeros((n, 2)), np.zeros((n, 2))


def test_threshold_rejects_low_returns():
    buffer = PioneerBuffer(capacity=100, threshold=50.0)
    assert not buffer.add_episode(49.9, *episode(10))
    assert buffer.add_episode(50.0, *episode(10))
    assert len(buffer) == 10 and buffer.threshold == 50.0


def test_full_buffer_keeps_the_best_episodes_and_raises_r_p():
    buffer = PioneerBuffer(capacity=30)
    for ret in (10.0, 40.0, 20.0):
        assert buffer.add_episode(ret, *episode(10))
    assert buffer.threshold == -np.inf  # not full yet
    assert buffer.add_episode(30.0, *episode(10))  # 40 transitions > 30: drop the 10-return episode
    assert sorted(buffer.returns) == [20.0, 30.0, 40.0] and buffer.threshold == 20.0
    assert not buffer.add_episode(15.0, *episode(10))  # below r_p
    assert buffer.add_episode(25.0, *episode(10))  # 40 transitions again: the 20-return episode goes
    assert sorted(buffer.returns) == [25.0, 30.0, 40.0] and buffer.threshold == 25.0
    # r_p never decreases
    history = [buffer.threshold]
    for ret in (26.0, 100.0, 27.0):
        buffer.add_episode(ret, *episode(10))
        history.append(buffer.threshold)
    assert history == sorted(history)


def test_an_episode_that_is_evicted_at_once_is_not_kept():
    buffer = PioneerBuffer(capacity=20)
    buffer.add_episode(50.0, *episode(10))
    buffer.add_episode(60.0, *episode(10))
    assert not buffer.add_episode(45.0, *episode(10))  # lowest of three: dropped at once
    assert sorted(buffer.returns) == [50.0, 60.0]


def test_pioneer_fits_the_next_blend():
    """After its fit, k' mu_s + (1 - k') mu_p reproduces the stored combined actions."""
    model = SupervisedDDPG(
        "MlpPolicy",
        FixedLengthEnv(),
        supervisor=half_supervisor,
        k_decay=0.0,
        pioneer_batch_size=16,
        pioneer_gradient_steps=0,
        seed=0,
        **TINY,
    )
    model.learn(40)
    obs, supervisor_action, target = (np.concatenate(c) for c in zip(*model.pioneer_buffer.episodes, strict=False))
    np.testing.assert_allclose(supervisor_action, 0.5)  # scaled half_supervisor
    k_next = 0.7

    def error():
        with th.no_grad():
            pioneer = model.pioneer(th.as_tensor(obs, dtype=th.float32))
        return (
            0.5 * ((blend(k_next, th.as_tensor(supervisor_action), pioneer) - th.as_tensor(target)) ** 2).sum(1).mean().item()
        )

    model.pioneer.load_state_dict(model.actor.state_dict())
    before = error()
    model.pioneer_gradient_steps = 300
    loss = model.refresh_pioneer(k_next)
    assert loss is not None
    assert error() < 0.2 * before
