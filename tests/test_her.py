"""HER with a supervisor: relabelled samples carry the supervisor's action at the relabelled observation."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.buffers import SupervisedHerReplayBuffer

SMALL = dict(policy_kwargs=dict(net_arch=[8]), learning_starts=30, batch_size=16, buffer_size=2_000)
HER = dict(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"))


class PointGoalEnv(gym.Env):
    """A goal-conditioned point: ``{observation, achieved_goal, desired_goal}``, reward -1 until within 0.1, 8 steps."""

    def __init__(self):
        box = spaces.Box(-5.0, 5.0, (2,), np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self):
        return {"observation": self.position.copy(), "achieved_goal": self.position.copy(), "desired_goal": self.goal.copy()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = np.zeros(2, np.float32)
        self.goal = self.np_random.uniform(-2, 2, 2).astype(np.float32)
        self.t = 0
        return self._obs(), {}

    def compute_reward(self, achieved_goal, desired_goal, info):
        return -(np.linalg.norm(achieved_goal - desired_goal, axis=-1) > 0.1).astype(np.float32)

    def step(self, action):
        self.position = np.clip(self.position + 0.5 * np.asarray(action, np.float32), -5, 5)
        self.t += 1
        reward = float(self.compute_reward(self.position, self.goal, {}))
        return self._obs(), reward, reward == 0.0, self.t >= 8, {"is_success": reward == 0.0}


def to_goal(obs: dict) -> np.ndarray:
    """The scripted controller: towards the desired goal."""
    return np.clip(2.0 * (obs["desired_goal"] - obs["achieved_goal"]), -1, 1).astype(np.float32)


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_relabelled_samples_get_the_supervisor_at_the_relabelled_goal(algo, tmp_path):
    model = algo("MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, k_decay=0.2, k_decay_every=2, seed=0, **SMALL, **HER)
    assert isinstance(model.replay_buffer, SupervisedHerReplayBuffer)
    model.learn(80)
    data = model.replay_buffer.sample(64)
    obs = {key: value.numpy() for key, value in data.observations.items()}
    next_obs = {key: value.numpy() for key, value in data.next_observations.items()}
    stored_goals = model.replay_buffer.observations["desired_goal"][: model.replay_buffer.pos, 0]
    relabelled = ~(obs["desired_goal"][:, None, :] == stored_goals[None]).all(axis=2).any(axis=1)
    assert relabelled.sum() > 0  # 4 of 5 samples are relabelled (future strategy): their goal was never the env's
    np.testing.assert_allclose(data.supervisor_actions.numpy(), to_goal(obs), atol=1e-6)  # Box [-1, 1]: scaled = raw
    np.testing.assert_allclose(data.next_supervisor_actions.numpy(), to_goal(next_obs), atol=1e-6)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    loaded = algo.load(tmp_path / "model", env=PointGoalEnv(), supervisor=to_goal)
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.pos == 80
    loaded.learn(16, reset_num_timesteps=False)


@pytest.mark.parametrize("n_envs, normalize", [(1, False), (2, True)])
def test_a_cloning_batch_is_the_samples_states_and_supervisor_actions_at_half_the_supervisor_calls(n_envs, normalize):
    """``imitation_steps`` and ``pretrain_actor`` read a cut sample: the same draws, the supervisor at ``s`` only."""
    env = DummyVecEnv([PointGoalEnv] * n_envs)
    env = VecNormalize(env, norm_reward=False) if normalize else env
    rows: list[int] = []

    def counted(obs: dict) -> np.ndarray:
        rows.append(len(obs["desired_goal"]))
        return to_goal(obs)

    model = SupervisedTD3("MultiInputPolicy", env, supervisor=counted, seed=0, **SMALL, **HER)
    model.learn(80)
    buffer, vec_normalize = model.replay_buffer, model._vec_normalize_env
    assert (vec_normalize is not None) == normalize
    np.random.seed(3)
    full = buffer.sample(64, env=vec_normalize)
    after_full = np.random.random()
    np.random.seed(3)
    rows.clear()
    observations, supervisor_actions = buffer.sample_imitation(64, env=vec_normalize)
    assert rows == [64]  # the full sample calls the supervisor on 128 rows: s and s'
    assert np.random.random() == after_full  # the same draws: a run with cloning steps repeats as before
    assert observations.keys() == full.observations.keys()
    for key, value in full.observations.items():
        assert th.equal(observations[key], value), key
    assert th.equal(supervisor_actions, full.supervisor_actions)


@pytest.mark.parametrize("ratio, relabelled", [(None, 48), (0.5, 32), (0.0, 0)])
def test_a_cloning_batch_takes_its_share_of_relabelled_goals_from_imitation_her_ratio(ratio, relabelled, tmp_path):
    """``imitation_her_ratio``: that share of a cloning batch has relabelled goals (HER's 0.75 with 3 goals by default)."""
    kwargs = dict(n_sampled_goal=3, goal_selection_strategy="future", imitation_her_ratio=ratio)
    model = SupervisedTD3(
        "MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, seed=0, **SMALL, replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=kwargs,
    )  # fmt: skip
    model.learn(80)
    buffer = model.replay_buffer
    observations, supervisor_actions = buffer.sample_imitation(64)
    stored = np.concatenate([buffer.observations[key][: buffer.pos, 0] for key in observations], axis=1)  # (pos, 6)
    sampled = np.concatenate([value.numpy() for value in observations.values()], axis=1)
    as_stored = (sampled[:, None, :] == stored[None]).all(axis=2).any(axis=1)  # the row's state with its episode's goal
    # a relabelled goal is a reached position: the episode's own where the controller reached its goal exactly
    assert relabelled // 2 <= (~as_stored).sum() <= relabelled
    assert as_stored[: 64 - relabelled].all()  # SB3's order: the episodes' own goals, then the relabelled ones
    np.testing.assert_allclose(supervisor_actions.numpy(), to_goal({k: v.numpy() for k, v in observations.items()}), atol=1e-6)
    model.save(tmp_path / "model")
    assert (
        SupervisedTD3.load(tmp_path / "model", env=PointGoalEnv(), supervisor=to_goal).replay_buffer.imitation_her_ratio
        == ratio
    )


def test_imitation_her_ratio_outside_0_1_is_refused():
    her = dict(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4, imitation_her_ratio=1.5))
    with pytest.raises(ValueError, match=r"imitation_her_ratio=1.5.*in \[0, 1\]"):
        SupervisedTD3("MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, **SMALL, **her)


@pytest.mark.parametrize("ours, theirs", [(SupervisedDDPG, DDPG), (SupervisedTD3, TD3), (SupervisedSAC, SAC)])
def test_her_at_k_zero_is_sb3(ours, theirs):
    common = dict(**SMALL, **HER, seed=2)
    reference = theirs("MultiInputPolicy", PointGoalEnv(), **{**common, "policy_kwargs": dict(net_arch=[8])}).learn(
        80
    )  # SB3's SAC writes into it
    model = ours(
        "MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, k=0.0, imitation_coef=0.0, use_pioneer=False, **common
    )
    model.learn(80)
    for name, value in reference.policy.state_dict().items():
        assert th.equal(value, model.policy.state_dict()[name]), name


@pytest.mark.parametrize("algo", [SupervisedTD3, SupervisedSAC])
def test_prefill_and_pretrain_from_logged_dict_episodes(algo):
    """A robot-arm user's path: log the scripted controller's episodes, prefill the HER buffer, clone, then learn."""
    env, log = PointGoalEnv(), {key: [] for key in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")}
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            action = to_goal({key: value[None] for key, value in obs.items()})[0]
            next_obs, reward, terminated, truncated, _ = env.step(action)
            for key, value in zip(log, (obs, action, reward, next_obs, terminated, truncated), strict=True):
                log[key].append(value)
            obs, done = next_obs, terminated or truncated
    stacked = {key: np.stack([o[key] for o in log["obs"]]) for key in log["obs"][0]}
    next_stacked = {key: np.stack([o[key] for o in log["next_obs"]]) for key in log["next_obs"][0]}
    kwargs = {**SMALL, "policy_kwargs": dict(net_arch=[64, 64])}  # room enough to clone the controller
    model = algo("MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, seed=0, **kwargs, **HER)
    n = len(log["rewards"])
    model.prefill_replay_buffer(stacked, np.array(log["actions"]), np.array(log["rewards"]), next_stacked,
                                np.array(log["terminated"]), np.array(log["truncated"]))  # fmt: skip
    assert model.replay_buffer.pos == n
    np.testing.assert_allclose(model.replay_buffer.supervisor_actions[:n, 0], to_goal(stacked), atol=1e-6)

    def error() -> float:
        return float(np.abs(model.predict(stacked, deterministic=True)[0] - to_goal(stacked)).mean())

    before = error()
    model.pretrain_actor(300)
    after = error()
    assert after < 0.5 * before
    model.learn(40)


def test_prefill_with_several_envs_gives_each_column_whole_episodes():
    """4 logged episodes of 8 steps (a controller that never reaches the goal) over 2 env columns: HER can sample all."""
    env, log = PointGoalEnv(), {key: [] for key in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")}
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            next_obs, reward, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
            for key, value in zip(log, (obs, np.zeros(2), reward, next_obs, terminated, truncated), strict=True):
                log[key].append(value)
            obs, done = next_obs, terminated or truncated
    stacked = {key: np.stack([o[key] for o in log["obs"]]) for key in log["obs"][0]}
    next_stacked = {key: np.stack([o[key] for o in log["next_obs"]]) for key in log["next_obs"][0]}
    model = SupervisedTD3("MultiInputPolicy", DummyVecEnv([PointGoalEnv] * 2), supervisor=to_goal, seed=0, **SMALL, **HER)
    model.prefill_replay_buffer(stacked, np.array(log["actions"]), np.array(log["rewards"]), next_stacked,
                                np.array(log["terminated"]), np.array(log["truncated"]))  # fmt: skip
    rb = model.replay_buffer
    assert rb.pos == 16
    np.testing.assert_array_equal(rb.ep_length[:16], 8)  # every stored step belongs to a finished, samplable episode
    goals = rb.observations["desired_goal"][:16]
    for column in range(2):  # an episode's 8 steps share the episode's goal, and sit in one column
        for start in (0, 8):
            assert (goals[start : start + 8, column] == goals[start, column]).all()


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_her_with_n_steps_warns_as_sb3_does(algo):
    """SB3's HER trains 1-step returns whatever n_steps says, and warns that n_steps is ignored: so do we."""
    with pytest.warns(UserWarning, match="`n_steps=3` is ignored"):
        algo("MultiInputPolicy", PointGoalEnv(), supervisor=to_goal, n_steps=3, **SMALL, **HER)
