"""Logged supervisor transitions in the replay buffer from outside the algorithm, and behaviour cloning from them."""

import numpy as np
import pytest
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_supervised import SupervisedDDPG, SupervisedSAC
from sb3_supervised.common.demonstrations import episode_columns

from .helpers import TINY, FixedLengthEnv


class CountingSupervisor:
    """``mu_s(s) = clip(0.3 s_0 - 1, -2, 2)`` on both dimensions; counts its calls and their batch sizes."""

    def __init__(self):
        self.batches: list[int] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.batches.append(len(obs))
        return np.clip(np.repeat(0.3 * obs[:, :1] - 1.0, 2, axis=1), -2, 2).astype(np.float32)


def logged_episodes(episodes: int = 3, length: int = 5) -> dict[str, np.ndarray]:
    """What running a controller in FixedLengthEnv logs: s = t, s' = t + 1, terminal at t + 1 = length."""
    t = np.tile(np.arange(length, dtype=np.float32), episodes)
    return dict(
        observations=np.repeat(t[:, None], 3, axis=1),
        actions=np.full((len(t), 2), 0.5, dtype=np.float32),
        rewards=np.ones(len(t), dtype=np.float32),
        next_observations=np.repeat(t[:, None] + 1, 3, axis=1),
        terminated=(t + 1) == length,
    )


def test_prefill_stores_the_supervisors_actions_in_one_call():
    supervisor = CountingSupervisor()
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=supervisor, seed=0, **TINY)
    supervisor.batches.clear()
    data = logged_episodes()
    model.prefill_replay_buffer(**data)
    rb = model.replay_buffer
    assert rb.pos == 15 and supervisor.batches == [30]  # s and s' of 15 transitions, batched
    t = data["observations"][:, 0]
    np.testing.assert_allclose(rb.supervisor_actions[:15, 0, 0], (0.3 * t - 1) / 2, atol=1e-6)  # scaled: Box [-2, 2]
    np.testing.assert_allclose(rb.next_supervisor_actions[:15, 0, 0], (0.3 * (t + 1) - 1) / 2, atol=1e-6)
    np.testing.assert_allclose(rb.actions[:15, 0], 0.25)
    np.testing.assert_array_equal(rb.dones[:15, 0], data["terminated"])


def test_sb3_add_and_extend_from_outside():
    supervisor = CountingSupervisor()
    env = DummyVecEnv([FixedLengthEnv, FixedLengthEnv])
    model = SupervisedDDPG("MlpPolicy", env, supervisor=supervisor, seed=0, **TINY)
    obs = np.full((2, 3), 4.0, dtype=np.float32)
    model.replay_buffer.add(obs, obs + 1, np.zeros((2, 2)), np.ones(2), np.zeros(2), [{}, {}])
    np.testing.assert_allclose(model.replay_buffer.supervisor_actions[0], (0.3 * 4 - 1) / 2, atol=1e-6)
    supervisor.batches.clear()
    batch = np.full((6, 2, 3), 2.0, dtype=np.float32)
    model.replay_buffer.extend(batch, batch + 1, np.zeros((6, 2, 2)), np.ones((6, 2)), np.zeros((6, 2)), [[{}, {}]] * 6)
    assert supervisor.batches == [24] and model.replay_buffer.pos == 7
    np.testing.assert_allclose(model.replay_buffer.next_supervisor_actions[1:7], (0.3 * 3 - 1) / 2, atol=1e-6)


def test_pretrain_actor_clones_the_supervisor():
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=CountingSupervisor(), seed=0, learning_rate=3e-3, **TINY)
    model.prefill_replay_buffer(**logged_episodes(episodes=8))
    obs = logged_episodes(episodes=1)["observations"]
    target = np.clip(0.3 * obs[:, :1] - 1.0, -2, 2).repeat(2, axis=1)

    def error() -> float:
        return float(np.abs(model.predict(obs, deterministic=True)[0] - target).mean())

    before = error()
    loss = model.pretrain_actor(gradient_steps=400)
    assert error() < 0.2 * before and loss < 0.01
    for name, value in model.actor.state_dict().items():
        assert (value == model.actor_target.state_dict()[name]).all()


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedSAC])
def test_imitation_steps_fit_the_actor_alone_after_each_train_while_k_is_above_0(algo):
    """``imitation_steps=n``: n cloning steps of the actor alone per gradient step (critic untouched), only at k > 0."""
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=CountingSupervisor(), seed=0, learning_rate=3e-3, **TINY)
    model.imitation_steps = 100
    model.set_logger(configure(None, []))
    model.prefill_replay_buffer(**logged_episodes(episodes=8))
    obs = logged_episodes(episodes=1)["observations"]
    target = np.clip(0.3 * obs[:, :1] - 1.0, -2, 2).repeat(2, axis=1)
    steps = {"actor": 0, "critic": 0}

    def count(name: str) -> None:
        optimizer = getattr(model, name).optimizer
        step = optimizer.step

        def counted(*args, **kwargs):
            steps[name] += 1
            return step(*args, **kwargs)

        optimizer.step = counted

    for name in steps:
        count(name)

    def error() -> float:
        return float(np.abs(model.predict(obs, deterministic=True)[0] - target).mean())

    before = error()
    model.train(gradient_steps=2, batch_size=16)
    assert steps == {"actor": 2 + 2 * 100, "critic": 2}  # the paper's update at each gradient step, then 200 cloning steps
    assert error() < 0.3 * before  # toward mu_s (the paper's preset imitates with lambda = k = 1 only twice)
    model.k = 0.0
    model.train(gradient_steps=2, batch_size=16)
    assert steps == {"actor": 204, "critic": 4}  # k = 0: plain DDPG / SAC


def test_imitation_steps_must_be_a_count():
    with pytest.raises(ValueError, match=r"imitation_steps must be an int >= 0"):
        SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=CountingSupervisor(), imitation_steps=-1, **TINY)


def test_prefill_refuses_episodes_that_cannot_fill_the_env_columns_evenly():
    model = SupervisedDDPG("MlpPolicy", DummyVecEnv([FixedLengthEnv, FixedLengthEnv]), supervisor=CountingSupervisor(), **TINY)
    with pytest.raises(ValueError, match=r"lengths \[5, 5, 5\] fill them to \[10, 5\].*prefill a model built on one env"):
        model.prefill_replay_buffer(**logged_episodes(episodes=3))


def test_episode_columns_keep_each_episode_whole_and_in_order():
    done = np.zeros(14, dtype=bool)
    done[[2, 9, 12]] = True  # episodes [0, 3), [3, 10), [10, 13), and [13, 14) unfinished
    columns = episode_columns(done, 2)
    np.testing.assert_array_equal(columns[:, 0], [0, 1, 2, 10, 11, 12, 13])
    np.testing.assert_array_equal(columns[:, 1], [3, 4, 5, 6, 7, 8, 9])


@pytest.mark.parametrize("n_envs", [1, 2, 3])
def test_prefill_with_several_envs_gives_the_n_step_returns_of_one_env(n_envs):
    """Logged episodes of 5 steps, reward s_0 + 1 at state s: each sampled n-step return is the hand-computed one."""
    env = DummyVecEnv([FixedLengthEnv] * n_envs)
    gamma, n = 0.9, 3
    model = SupervisedDDPG("MlpPolicy", env, supervisor=CountingSupervisor(), n_steps=n, gamma=gamma, seed=0, **TINY)
    data = logged_episodes(episodes=6)
    data["rewards"] = data["observations"][:, 0] + 1.0
    model.prefill_replay_buffer(**data)
    assert model.replay_buffer.pos == 30 // n_envs
    sample = model.replay_buffer.sample(400)
    s = sample.observations[:, 0].numpy()
    steps = np.minimum(n, 5 - s)  # the episode ends at s = 5
    expected = np.array([sum(gamma**i * (t + i + 1) for i in range(int(m))) for t, m in zip(s, steps, strict=True)])
    np.testing.assert_allclose(sample.rewards[:, 0].numpy(), expected, rtol=1e-5)
    np.testing.assert_allclose(sample.next_observations[:, 0].numpy(), s + steps)
    np.testing.assert_allclose(sample.dones[:, 0].numpy(), (s + n >= 5).astype(np.float32))
    np.testing.assert_allclose(sample.discounts[:, 0].numpy(), gamma**steps, rtol=1e-5)
    np.testing.assert_allclose(sample.next_supervisor_actions[:, 0].numpy(), (0.3 * (s + steps) - 1) / 2, atol=1e-6)


def test_buffer_saved_without_the_supervisor_and_reattached(tmp_path):
    supervisor = CountingSupervisor()
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=supervisor, seed=0, **TINY)
    model.prefill_replay_buffer(**logged_episodes())
    model.save_replay_buffer(tmp_path / "buffer")
    other = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=supervisor, seed=0, **TINY)
    other.load_replay_buffer(tmp_path / "buffer")
    assert other.replay_buffer.pos == 15 and other.replay_buffer.supervise is not None
    obs = np.zeros((1, 3), np.float32)
    other.replay_buffer.add(obs, obs, np.zeros((1, 2)), np.ones(1), np.zeros(1), [{}])
    assert other.replay_buffer.pos == 16
