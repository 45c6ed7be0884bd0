"""Several envs whose episodes end at different steps, and VecNormalize with a raw-observation supervisor."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_supervised import SupervisedDDPG

from .helpers import TINY, FixedLengthEnv, half_supervisor


def test_two_envs_count_episodes_together():
    env = DummyVecEnv([lambda: FixedLengthEnv(length=3), lambda: FixedLengthEnv(length=5)])
    model = SupervisedDDPG(
        "MlpPolicy", env, supervisor=half_supervisor, k_decay=0.1, k_decay_every=4, pioneer_batch_size=4, seed=0, **TINY
    )
    model.learn(30)  # 15 steps per env: 5 episodes of 3 + 3 episodes of 5
    assert model.supervision_state.episodes == 8
    assert model.k == pytest.approx(0.9**2)
    lengths = sorted(len(obs) for obs, _, _ in model.pioneer_buffer.episodes)
    assert lengths == [3] * 5 + [5] * 3
    for obs, _, _ in model.pioneer_buffer.episodes:  # each episode holds one env's own states, in order
        np.testing.assert_array_equal(obs[:, 0], np.arange(len(obs)))


OFFSET = 1000.0


class RawObservationSupervisor:
    """Fails loudly if it is ever handed a normalised observation (raw ones sit near OFFSET)."""

    def __init__(self):
        self.seen: list[np.ndarray] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if len(self.seen) > 0:  # the first call is the spaces check on sampled observations
            assert np.all(obs >= OFFSET - 1e-3), f"supervisor saw a normalised observation: {obs}"
        self.seen.append(obs.copy())
        return half_supervisor(obs)


def test_vec_normalize_supervisor_sees_raw_observations():
    supervisor = RawObservationSupervisor()
    venv = VecNormalize(make_vec_env(lambda: FixedLengthEnv(length=4, offset=OFFSET), n_envs=2), clip_obs=1e6)
    model = SupervisedDDPG("MlpPolicy", venv, supervisor=supervisor, pioneer_batch_size=4, seed=0, **TINY)
    model.learn(40)
    seen = np.concatenate(supervisor.seen[1:])
    assert len(seen) > 40
    # terminal observations (t = 4) reached the supervisor raw too
    np.testing.assert_allclose(np.unique(np.round(seen[:, 0] - OFFSET, 3)), [0, 1, 2, 3, 4])
    rb = model.replay_buffer
    n = rb.pos
    np.testing.assert_allclose(rb.next_observations[:n][rb.dones[:n] == 1][:, 0], OFFSET + 4, rtol=1e-6)


def test_handover_states_counts_states_not_rows():
    env = DummyVecEnv([lambda: FixedLengthEnv(length=3), lambda: FixedLengthEnv(length=5)])
    model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, handover_states=7, k_decay=0.0, seed=0, **TINY)
    model.learn(20)  # 10 rows of 2 states
    obs, supervisor_action = model.replay_buffer.recent(model.handover_states)
    assert len(obs) == len(supervisor_action) == 7
    # newest first: row 9 (both envs), row 8, row 7, then env 0 of row 6
    rows = model.replay_buffer.observations[[9, 9, 8, 8, 7, 7, 6], [0, 1, 0, 1, 0, 1, 0]]
    np.testing.assert_array_equal(obs, rows)
    assert model._recent_states()[0].shape == (7, 3)
