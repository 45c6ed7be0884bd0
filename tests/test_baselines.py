"""The comparison methods (JSRL, residual RL) against values computed by hand, and in the runner."""

import gymnasium as gym
import json

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_supervised.experiments.baselines import JSRLTD3, ResidualTD3, ResidualWrapper
from sb3_supervised.experiments.runner import run_one

from .helpers import FixedLengthEnv, half_supervisor

SMALL = dict(policy_kwargs=dict(net_arch=[8]), learning_starts=1000, batch_size=16, buffer_size=2_000, seed=0)


class RecordingEnv(FixedLengthEnv):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.executed: list[np.ndarray] = []

    def step(self, action):
        self.executed.append(np.asarray(action).copy())
        return super().step(action)


def test_residual_executes_the_supervisor_plus_the_correction():
    env = RecordingEnv()  # Box [-2, 2]: half_supervisor's action 1.0 is 0.5 scaled
    wrapped = ResidualWrapper(env, half_supervisor, residual_scale=0.5)
    assert wrapped.action_space.low.tolist() == [-1, -1] and wrapped.action_space.high.tolist() == [1, 1]
    wrapped.reset(seed=0)
    for residual, expected in (([0.0, 0.0], [1.0, 1.0]), ([1.0, -1.0], [2.0, 0.0]), ([1.0, 1.0], [2.0, 2.0])):
        wrapped.step(np.array(residual, dtype=np.float32))
        # scaled: 0.5 + 0.5 * residual, clipped to [-1, 1], then back to [-2, 2]
        np.testing.assert_allclose(env.executed[-1], expected, atol=1e-6)


class DictRecordingEnv(RecordingEnv):
    """RecordingEnv with goal-style Dict observations (what HER tasks such as PandaPush give)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        box = self.observation_space
        self.observation_space = gym.spaces.Dict({"observation": box, "desired_goal": box})

    def _obs(self):
        return {"observation": np.full(3, self.t, dtype=np.float32), "desired_goal": np.full(3, 2.0, dtype=np.float32)}


def test_residual_on_dict_observations_asks_the_supervisor_with_a_batch_of_one():
    seen = []

    def goal_supervisor(obs):  # the goal's first entry, as the action: 2.0 is 1.0 scaled on [-2, 2]
        seen.append(obs)
        return np.repeat(obs["desired_goal"][:, :1], 2, axis=1)

    env = DictRecordingEnv()
    wrapped = ResidualWrapper(env, goal_supervisor, residual_scale=0.5)
    wrapped.reset(seed=0)
    wrapped.step(np.array([-1.0, 0.0], dtype=np.float32))
    assert seen[-1]["desired_goal"].shape == (1, 3) and seen[-1]["observation"].shape == (1, 3)
    np.testing.assert_allclose(env.executed[-1], [1.0, 2.0], atol=1e-6)  # scaled 1 - 0.5 = 0.5 -> 1.0; 1 -> 2.0


def test_jsrl_guide_acts_for_the_first_h_steps():
    env = RecordingEnv(length=5)
    model = JSRLTD3("MlpPolicy", env, guide=half_supervisor, horizon=5, stages=5, window=1000, **SMALL)
    model.stage = 3  # h = 5 * (1 - 3/5) = 2
    assert model.guide_steps == 2 and model.k == pytest.approx(0.4)
    model.learn(15)  # 3 episodes
    executed = np.array(env.executed).reshape(3, 5, 2)
    np.testing.assert_allclose(executed[:, :2], 1.0)  # the guide's action
    assert not np.allclose(executed[:, 2:], 1.0)  # the learner's (random before learning_starts)
    stored = model.replay_buffer.actions[:15, 0].reshape(3, 5, 2)
    np.testing.assert_allclose(stored[:, :2], 0.5)  # stored as executed, in the scaled space


def test_jsrl_curriculum_by_hand():
    model = JSRLTD3(
        "MlpPolicy", FixedLengthEnv(), guide=half_supervisor, horizon=100, stages=4, window=2, tolerance=0.1, **SMALL
    )
    for ret in (10.0, 10.0):  # stage 0 (the guide alone): its window mean, 10, is the reference
        model._end_episode(ret)
    assert model.stage == 1 and model.guide_steps == 75 and model.best_window_mean == 10.0
    for ret in (5.0, 8.0):  # 6.5 < 10 - 1
        model._end_episode(ret)
    assert model.stage == 1
    model._end_episode(12.0)  # last two: 8, 12 -> 10 >= 9
    assert model.stage == 2 and model.best_window_mean == 10.0 and model.stage_returns == []


@pytest.mark.parametrize("method", ["jsrl", "residual", "residual_start"])
def test_runner_rows(tmp_path, method):
    summary = run_one("lunar", method, seed=0, episodes=2, out=str(tmp_path), progress_bar=False)
    df = pd.read_csv(tmp_path / "lunar" / method / "seed0.csv")
    assert summary["episodes"] == 2 and len(df) == 2
    assert len(json.loads((tmp_path / "lunar" / method / "seed0.json").read_text())["learner_returns"]) == 20
    if method == "jsrl":
        assert (df["k"] == 1.0).all()  # the first stage: the guide flies whole episodes
        assert (df["failure"] == 0).all()  # and it is the good heuristic


def test_jsrl_supervisor_share_is_the_guides_share_of_the_episodes_steps():
    """h = 4 of a horizon of 10 in episodes of 5 steps: the guide takes 4 of 5 steps (0.8), while h / horizon is 0.4."""
    from stable_baselines3.common.monitor import Monitor

    from sb3_supervised.experiments.runner import EpisodeRecorder

    model = JSRLTD3("MlpPolicy", Monitor(FixedLengthEnv(length=5)), guide=half_supervisor, horizon=10, stages=10,
                    window=1000, **SMALL)  # fmt: skip
    model.stage = 6
    recorder = EpisodeRecorder(episodes=3, failure="negative_return")
    model.learn(10**6, callback=recorder)
    assert [row["supervisor_share"] for row in recorder.rows] == pytest.approx([0.8] * 3)
    assert [row["k"] for row in recorder.rows] == pytest.approx([0.4] * 3)


def residual_model(**kwargs):
    env = ResidualWrapper(RecordingEnv(), half_supervisor, residual_scale=0.5)
    return ResidualTD3("MlpPolicy", env, **{**SMALL, "learning_starts": 20, **kwargs}), env.env


def test_residual_td3_with_its_defaults_is_sb3s_td3():
    from stable_baselines3 import TD3

    ours, _ = residual_model()
    ours.learn(60)  # each model built and trained before the next: the seed resets the global generators at construction
    theirs = TD3(
        "MlpPolicy", ResidualWrapper(RecordingEnv(), half_supervisor, residual_scale=0.5), **{**SMALL, "learning_starts": 20}
    )
    theirs.learn(60)
    for a, b in zip(ours.policy.parameters(), theirs.policy.parameters(), strict=True):
        assert th.equal(a, b)


def test_residual_start_acts_as_the_supervisor_then_trains_the_critic_alone():
    """Zero correction, warm-up from the policy (no noise here: exactly the supervisor), the actor still for 30 steps."""
    model, env = residual_model(zero_init=True, zero_warmup=True, critic_burn_in=30)
    actor = [p.detach().clone() for p in model.actor.parameters()]
    critic = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(20 + 30)  # 20 warm-up steps, then 30 gradient steps (one per env step) of the critic alone
    np.testing.assert_allclose(np.array(env.executed), 1.0, atol=1e-6)  # half_supervisor's 1.0, corrected by 0
    assert model._n_updates == 30
    assert all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters(), strict=True))
    assert not all(th.equal(a, b) for a, b in zip(critic, model.critic.parameters(), strict=True))
    model.learn(5, reset_num_timesteps=False)  # burn-in over: the actor learns
    assert not all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters(), strict=True))


def test_residual_td3s_warm_up_is_uniform_without_zero_warmup():
    model, env = residual_model(zero_init=True)
    model.learn(20)
    executed = np.array(env.executed)
    assert np.abs(executed - 1.0).max() > 0.1  # TD3's uniform corrections of up to 0.5 (scaled) around the supervisor
