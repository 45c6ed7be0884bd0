"""Dict observation spaces (MultiInputPolicy): the supervisor sees the raw dict batch; everything else as with a Box."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from sb3_supervised import CombinedPolicy, SupervisedDDPG, SupervisedTD3

SMALL = dict(policy_kwargs=dict(net_arch=[8]), learning_starts=20, batch_size=16, buffer_size=2_000, pioneer_batch_size=8)


class GoalEnv(gym.Env):
    """A point that moves by its action towards a goal: Dict observations ``{position, goal}``, 6-step episodes."""

    def __init__(self, offset: float = 0.0):
        self.offset = offset
        box = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.observation_space = spaces.Dict({"position": box, "goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self):
        return {"position": self.position.astype(np.float32) + self.offset, "goal": self.goal.astype(np.float32) + self.offset}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.goal, self.t = np.zeros(2), self.np_random.uniform(-1, 1, 2), 0
        return self._obs(), {}

    def step(self, action):
        self.position = self.position + 0.3 * np.asarray(action)
        self.t += 1
        reward = -float(np.linalg.norm(self.goal - self.position))
        return self._obs(), reward, False, self.t >= 6, {}


def towards_goal(obs: dict) -> np.ndarray:
    """The scripted controller: full speed towards the goal, on a batch of raw dict observations."""
    assert isinstance(obs, dict) and obs["goal"].ndim == 2
    return np.clip(3.0 * (obs["goal"] - obs["position"]), -1, 1).astype(np.float32)


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3])
def test_supervised_on_dict_observations(algo, tmp_path):
    model = algo("MultiInputPolicy", GoalEnv(), supervisor=towards_goal, k_decay=0.2, k_decay_every=2, seed=0, **SMALL)
    model.learn(60)  # 10 episodes: decays after 2, 5 and 8; 3, 6 and 9 are the default's checks (the supervisor alone)
    assert model.k == pytest.approx(0.8**3) and model.supervision_state.handovers == 3
    rb = model.replay_buffer
    obs = {key: value[:60, 0] for key, value in rb.observations.items()}
    np.testing.assert_allclose(rb.supervisor_actions[:60, 0], towards_goal(obs), atol=1e-6)  # Box [-1, 1]: scaled = raw
    assert len(model.pioneer_buffer) == 60 and isinstance(model.pioneer_buffer.episodes[0][0], dict)
    assert model.handover_jump(0.1) > 0
    single = GoalEnv().reset(seed=1)[0]
    assert CombinedPolicy(model).predict(single)[0].shape == (2,)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=GoalEnv(), supervisor=towards_goal)
    loaded.learn(12, reset_num_timesteps=False)
    assert loaded.supervision_state.episodes == 12


def test_dict_observations_under_vec_normalize_reach_the_supervisor_raw():
    seen = []

    def raw_only(obs):
        seen.append({key: value.copy() for key, value in obs.items()})
        return towards_goal({key: value - 100.0 for key, value in obs.items()})

    venv = VecNormalize(make_vec_env(lambda: GoalEnv(offset=100.0), n_envs=2), clip_obs=1e6)
    model = SupervisedDDPG("MultiInputPolicy", venv, supervisor=raw_only, seed=0, **SMALL)
    model.learn(24)
    for batch in seen[1:]:  # the first call is the spaces check on sampled observations
        assert batch["position"].min() > 90, "the supervisor saw a normalised observation"


@pytest.mark.parametrize("ours, theirs", [(SupervisedDDPG, DDPG), (SupervisedTD3, TD3)])
def test_dict_observations_at_k_zero_are_sb3(ours, theirs):
    common = dict(policy_kwargs=dict(net_arch=[8]), learning_starts=20, batch_size=16, buffer_size=2_000, seed=3)
    reference = theirs("MultiInputPolicy", GoalEnv(), **common).learn(60)
    model = ours(
        "MultiInputPolicy", GoalEnv(), supervisor=towards_goal, k=0.0, imitation_coef=0.0, use_pioneer=False, **common
    )
    model.learn(60)
    for name, value in reference.policy.state_dict().items():
        assert th.equal(value, model.policy.state_dict()[name]), name
