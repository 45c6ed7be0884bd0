"""Several envs whose episodes end at different steps, and VecNormalize with a raw-observation supervisor."""

import csv

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_supervised import SupervisedDDPG, SupervisionMonitor
from sb3_supervised.common.schedule import SupervisionState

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


def test_the_recent_states_are_counted_in_states_not_rows():
    env = DummyVecEnv([lambda: FixedLengthEnv(length=3), lambda: FixedLengthEnv(length=5)])
    model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, k_decay=0.0, seed=0, **TINY)
    model.learn(20)  # 10 rows of 2 states
    obs, supervisor_action = model.replay_buffer.recent(7)
    assert len(obs) == len(supervisor_action) == 7
    # newest first: row 9 (both envs), row 8, row 7, then env 0 of row 6
    rows = model.replay_buffer.observations[[9, 9, 8, 8, 7, 7, 6], [0, 1, 0, 1, 0, 1, 0]]
    np.testing.assert_array_equal(obs, rows)
    assert model._recent_states()[0].shape == (20, 3)  # the hand-over's 1000 recent states: all 20 so far


def test_each_envs_episode_is_tallied_with_its_own_steps():
    """Env 0 executes w = 0.25, env 1 w = 1: each episode's share is its own env's, whichever ends first."""
    state = SupervisionState()
    for _ in range(3):
        state.record_steps([0.25, 1.0], overrides=[True, False], disagreements=[0.5, 0.1], takebacks=[False, True])
    assert state.close_steps(1) == pytest.approx(
        {"supervisor_share": 1.0, "override_rate": 0.0, "takeback_rate": 1.0, "disagreement": 0.1}
    )
    state.record_steps([0.25, 0.5])  # env 1's next episode starts afresh, env 0's goes on
    assert state.close_steps(0) == pytest.approx(
        {"supervisor_share": 0.25, "override_rate": 0.75, "takeback_rate": 0.0, "disagreement": 0.375}
    )
    assert state.finished_shares == [0.25, 1.0]
    assert state.close_steps(1)["supervisor_share"] == 0.5


def test_episodes_that_end_at_the_same_step_all_reach_the_record_and_the_monitor(tmp_path):
    """
    Two envs of 4 steps end together. Tallied over both envs, the first end took every step and the second got none:
    half the episodes never reached the supervisor's record, and the monitor wrote nan for both rows.
    """
    env = make_vec_env(FixedLengthEnv, n_envs=2, env_kwargs=dict(length=4))  # with Monitor: the episodes' info
    model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, k=0.5, k_decay=0.0, seed=0, **TINY)
    model.learn(24, callback=SupervisionMonitor(tmp_path))  # 12 steps per env: 3 episodes each
    state = model.supervision_state
    assert state.episodes == state.record.episodes == len(state.learner_record.shares) == 6
    assert state.record.acted == pytest.approx(6 * 0.5)  # each episode counted with its share, k = 0.5
    with open(tmp_path / "supervision.csv", newline="") as file:
        shares = [float(row["supervisor_share"]) for row in csv.DictReader(file)]
    assert shares == pytest.approx([0.5] * 6)


def test_a_restart_forgets_the_steps_of_the_episodes_it_cut_off():
    """Two steps at k = 1, then learn() restarts the env at k = 0.5: the next episode's share is its own 0.5, not 4/6."""
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(length=4), supervisor=half_supervisor, k_decay=0.0, seed=0, **TINY)
    model.learn(2)
    model.k = 0.5
    model.learn(4)  # reset_num_timesteps=True: SB3 resets the env
    assert model.supervision_state.last_supervisor_share == pytest.approx(0.5)


def test_a_state_saved_with_one_tally_for_all_envs_loads_it_as_the_first_envs():
    """States saved before the per-env tallies (exact for one env)."""
    saved = {**SupervisionState(k=0.5).__dict__, "step_count": 4, "share_sum": 2.0, "override_count": 1, "takeback_count": 0}
    saved["disagreement_sum"] = 0.4
    del saved["tallies"], saved["finished_shares"]
    state = SupervisionState.__new__(SupervisionState)
    state.__setstate__(saved)
    assert state.close_steps(0) == pytest.approx(
        {"supervisor_share": 0.5, "override_rate": 0.25, "takeback_rate": 0.0, "disagreement": 0.1}
    )
