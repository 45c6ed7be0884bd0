"""Every observation space SB3 supports: the networks get SB3's preprocessing (one-hot), the supervisor the raw observation."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3

SPACES = {
    "Discrete": spaces.Discrete(4),
    "MultiDiscrete": spaces.MultiDiscrete([4, 3]),
    "MultiBinary": spaces.MultiBinary(5),
    "MultiBinary2d": spaces.MultiBinary((3, 2)),
    "Dict": spaces.Dict(
        {"position": spaces.Box(-1, 1, (2,), np.float32), "mode": spaces.Discrete(3), "flags": spaces.MultiBinary(2)}
    ),
}


class SpaceEnv(gym.Env):
    """Observations drawn from ``space``; reward ``-|a - target(obs)|``; 10 steps an episode."""

    def __init__(self, space: spaces.Space):
        self.observation_space = space
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.observation_space.seed(seed)
        self.t, self.obs = 0, self.observation_space.sample()
        return self.obs, {}

    def step(self, action):
        reward = -float(np.abs(action[0] - target(self.obs)))
        self.t += 1
        self.obs = self.observation_space.sample()
        return self.obs, reward, False, self.t >= 10, {}


def target(obs) -> float:
    values = obs["mode"] if isinstance(obs, dict) else obs
    return float(np.clip(np.sum(values) / 5.0 - 0.5, -1, 1))


class RawSupervisor:
    """Acts on the raw observations (integers, not one-hot) and records what it was given."""

    def __init__(self):
        self.seen: list = []

    def __call__(self, obs) -> np.ndarray:
        self.seen.append(obs)
        if isinstance(obs, dict):
            batch = np.asarray(obs["mode"]).reshape(len(obs["mode"]), -1)
        else:
            batch = np.asarray(obs).reshape(len(obs), -1)
        return np.clip(batch.sum(axis=1, keepdims=True) / 5.0 - 0.5, -1, 1).astype(np.float32)


@pytest.mark.parametrize("name", list(SPACES))
@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
def test_learns_with_every_observation_space_sb3_supports(algo, name):
    supervisor = RawSupervisor()
    policy = "MultiInputPolicy" if name == "Dict" else "MlpPolicy"
    model = algo(policy, SpaceEnv(SPACES[name]), supervisor=supervisor, k_decay=0.3, k_decay_every=1, seed=0,
                 policy_kwargs=dict(net_arch=[8]), learning_starts=10, batch_size=8, pioneer_batch_size=8)  # fmt: skip
    model.learn(60)
    assert model.supervision_state.handovers >= 3 and model.k < 1
    seen = supervisor.seen[-1]
    raw = seen["mode"] if isinstance(seen, dict) else seen
    assert np.issubdtype(np.asarray(raw).dtype, np.integer)  # SB3's one-hot is for the networks only
    obs, _ = SpaceEnv(SPACES[name]).reset(seed=1)
    assert model.predict(obs, deterministic=True)[0].shape == (1,)


@pytest.mark.parametrize("name", ["Discrete", "Dict"])
def test_arbitration_with_discrete_observations(name):
    policy = "MultiInputPolicy" if name == "Dict" else "MlpPolicy"
    model = SupervisedTD3(policy, SpaceEnv(SPACES[name]), supervisor=RawSupervisor(), preset="adaptive", k=0.5, seed=0,
                          policy_kwargs=dict(net_arch=[8]), learning_starts=10, batch_size=8)  # fmt: skip
    model.learn(40)
    assert model.k**2 <= model.supervision_state.last_supervisor_share <= 1.0  # w(s) >= k max(trust, k) >= k²
