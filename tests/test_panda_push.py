"""The robot-arm workload: panda-gym's PandaPush-v3 (Dict observations, HER) with the scripted push."""

import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer

from sb3_supervised import SupervisedTD3
from sb3_supervised.common.controllers import panda_pick_and_place, panda_push
from sb3_supervised.common.supervisor import load_supervisor

gym = pytest.importorskip("gymnasium")
pytest.importorskip("panda_gym")


def _episode_success(env, seed: int, controller) -> bool:
    obs, _ = env.reset(seed=seed)
    for _ in range(50):
        obs, _, terminated, truncated, info = env.step(controller({key: value[None] for key, value in obs.items()})[0])
        if terminated or truncated:
            break
    return bool(info["is_success"])


def test_scripted_push_moves_the_cube_to_the_goal():
    env = gym.make("PandaPush-v3")
    supervisor = load_supervisor("builtin:panda_push", env)
    assert supervisor.env_id == "PandaPush-v3"
    successes = [_episode_success(env, seed, supervisor) for seed in range(10)]
    zero = [_episode_success(env, seed, lambda obs: np.zeros((1, 3), np.float32)) for seed in range(10)]
    assert sum(successes) >= 8  # 100 episodes (seeds 0..99): 92 %, python -m sb3_supervised.experiments supervisors
    assert sum(zero) <= 2  # a goal can start within 5 cm of the cube


def test_scripted_push_by_hand():
    # cube at the origin, goal 10 cm along +x: the point behind the cube is (-4.5 cm, 0)
    obs = {
        "observation": np.zeros((3, 18)),
        "desired_goal": np.tile([0.1, 0.0, 0.02], (3, 1)),
        "achieved_goal": np.zeros((3, 3)),
    }
    obs["observation"][:, 6:9] = [0.0, 0.0, 0.02]
    obs["observation"][0, 0:3] = [0.0, 0.05, 0.1]  # beside the cube, high: go behind it, high (z 0.07)
    obs["observation"][1, 0:3] = [-0.045, 0.0, 0.06]  # above the point behind it: descend to the cube's centre height
    obs["observation"][2, 0:3] = [-0.03, 0.0, 0.02]  # behind it, low: push along +x through the cube, 3 cm ahead
    actions = panda_push(obs)
    np.testing.assert_allclose(actions[0], np.clip(10 * np.array([-0.045, -0.05, -0.03]), -1, 1), atol=1e-6)
    np.testing.assert_allclose(actions[1], [0.0, 0.0, -0.4], atol=1e-6)
    np.testing.assert_allclose(actions[2], [0.6, 0.0, 0.0], atol=1e-6)


def test_push_on_another_env_names_the_env_it_is_for():
    with pytest.raises(ValueError, match="PandaPush-v3"):
        load_supervisor("builtin:panda_push", gym.make("LunarLanderContinuous-v3"))


def test_supervised_td3_with_her_on_panda_push():
    env = gym.make("PandaPush-v3")
    model = SupervisedTD3(
        "MultiInputPolicy",
        env,
        supervisor="builtin:panda_push",
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=100,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    model.learn(300)
    samples = model.replay_buffer.sample(64)
    # every sample's supervisor action is the push on its (mostly relabelled) observation; actions in [-1, 1]: scaled = raw
    expected = panda_push({key: value.cpu().numpy() for key, value in samples.observations.items()})
    np.testing.assert_allclose(samples.supervisor_actions.cpu().numpy(), expected, atol=1e-5)
    assert model.supervisor_spec == "builtin:panda_push"


def test_scripted_pick_and_place_puts_the_cube_on_the_goal():
    from sb3_supervised.experiments.envs import make_panda_pick_and_place

    env = make_panda_pick_and_place()
    supervisor = load_supervisor("builtin:panda_pick_and_place", env)
    assert supervisor.env_id == "PandaPickAndPlace-v3"
    successes = [_episode_success(env, seed, supervisor) for seed in range(10)]
    zero = [_episode_success(env, seed, lambda obs: np.zeros((1, 4), np.float32)) for seed in range(10)]
    assert sum(successes) >= 9  # 200 episodes (seeds 0..199): 100 %
    assert sum(zero) <= 2


def test_scripted_pick_by_hand():
    # cube at (0, 0, 0.02), goal in the air at (0.1, 0, 0.12); observation: gripper 0:3, its velocity 3:6, width 6, cube 7:10
    obs = {
        "observation": np.zeros((5, 19)),
        "desired_goal": np.tile([0.1, 0.0, 0.12], (5, 1)),
        "achieved_goal": np.zeros((5, 3)),
    }
    obs["observation"][:, 7:10] = [0.0, 0.0, 0.02]
    obs["observation"][0, 0:3], obs["observation"][0, 6] = [0.05, 0.0, 0.1], 0.0  # beside, closed: over it, 5 cm up, open
    obs["observation"][1, 0:3], obs["observation"][1, 6] = [0.0, 0.0, 0.1], 0.08  # over it, open: down to its centre
    obs["observation"][2, 0:3], obs["observation"][2, 6] = [0.0, 0.0, 0.1], 0.01  # over it, closed: open, no lower
    obs["observation"][3, 0:3], obs["observation"][3, 6] = [0.0, 0.0, 0.03], 0.08  # at it, open: stay and close
    obs["observation"][4, 0:3], obs["observation"][4, 6] = [0.0, 0.0, 0.03], 0.04  # closed on it: carry it to the goal
    actions = panda_pick_and_place(obs)
    np.testing.assert_allclose(actions[0], [-0.5, 0.0, -0.3, 1.0], atol=1e-6)
    np.testing.assert_allclose(actions[1], [0.0, 0.0, -0.8, 1.0], atol=1e-6)
    np.testing.assert_allclose(actions[2], [0.0, 0.0, -0.3, 1.0], atol=1e-6)
    np.testing.assert_allclose(actions[3], [0.0, 0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(actions[4], [1.0, 0.0, 0.9, -1.0], atol=1e-6)


def _goals(env, episodes: int = 4) -> np.ndarray:
    goals = [env.reset(seed=3)[0]["desired_goal"]]
    return np.array(goals + [env.reset()[0]["desired_goal"] for _ in range(episodes - 1)])


@pytest.mark.parametrize("make_env", ["make_panda_push", "make_panda_pick_and_place"])
def test_seeded_arm_envs_repeat_every_episode_not_only_the_first(make_env):
    # panda-gym re-seeds the task from the OS on each unseeded reset (its issue #94): without SeededResets the goals
    # after the first differ between two envs seeded alike, and no arm run repeats
    from sb3_supervised.experiments import envs

    first, second = _goals(getattr(envs, make_env)()), _goals(getattr(envs, make_env)())
    np.testing.assert_array_equal(first, second)
    assert len({tuple(goal) for goal in first}) == len(first)  # still a new goal every episode


def test_seeded_resets_leave_an_env_never_seeded_unseeded():
    from sb3_supervised.experiments.envs import SeededResets

    seeds = []

    class Recorder(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))

        def reset(self, *, seed=None, options=None):
            seeds.append(seed)
            return np.zeros(1, np.float32), {}

    env = SeededResets(Recorder())
    env.reset()
    env.reset()
    env.reset(seed=7)
    env.reset()
    env.reset(seed=7)
    env.reset()
    assert seeds[:3] == [None, None, 7] and seeds[3] is not None and seeds[3] == seeds[5]  # a seed restarts the stream
