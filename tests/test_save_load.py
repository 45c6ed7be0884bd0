"""A saved model reloads with its k, pioneer, optimiser and schedule state, and keeps training from there."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3

from .helpers import TINY, FixedLengthEnv, half_supervisor


def state_dicts_equal(a, b) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[key], b[key]) for key in a)


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3])
def test_round_trip_mid_training(tmp_path, algo):
    model = algo(
        "MlpPolicy",
        FixedLengthEnv(),
        supervisor=half_supervisor,
        k_decay=0.1,
        k_decay_every=2,
        pioneer_batch_size=8,
        seed=0,
        **TINY,
    )
    model.learn(42)  # 8 episodes and 2 steps into the 9th
    assert model.supervision_state.handovers == 4
    model.save(tmp_path / "model")

    loaded = algo.load(tmp_path / "model", env=FixedLengthEnv(), supervisor=half_supervisor)
    assert loaded.k == pytest.approx(0.9**4)
    assert loaded.supervision_state == model.supervision_state
    assert state_dicts_equal(loaded.pioneer.state_dict(), model.pioneer.state_dict())
    assert state_dicts_equal(loaded.policy.state_dict(), model.policy.state_dict())
    opt_a, opt_b = loaded.pioneer.optimizer.state_dict(), model.pioneer.optimizer.state_dict()
    assert opt_a["state"].keys() == opt_b["state"].keys() and len(opt_a["state"]) > 0
    for key in opt_a["state"]:
        assert th.equal(opt_a["state"][key]["exp_avg"], opt_b["state"][key]["exp_avg"])
    assert len(loaded.pioneer_buffer) == len(model.pioneer_buffer) > 0
    assert loaded.pioneer_buffer.threshold == model.pioneer_buffer.threshold
    assert loaded.num_timesteps == 42

    # the schedule continues: 4 more episodes (the env restarts on learn) -> 2 more decays
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.num_timesteps == 62
    assert loaded.supervision_state.episodes == 8 + 4
    assert loaded.k == pytest.approx(0.9**6)


def test_string_supervisor_is_stored_and_resolved_again(tmp_path):
    model = SupervisedDDPG("MlpPolicy", "LunarLanderContinuous-v3", supervisor="builtin:lunar_lander", seed=0, **TINY)
    model.save(tmp_path / "lander")
    loaded = SupervisedDDPG.load(tmp_path / "lander")
    assert loaded.supervisor_spec == "builtin:lunar_lander"
    obs = np.zeros((1, 8), dtype=np.float32)
    np.testing.assert_array_equal(loaded.supervisor(obs), model.supervisor(obs))


def test_supervisor_object_is_never_pickled(tmp_path):
    calls = []

    def supervisor(obs):
        calls.append(1)
        return half_supervisor(obs)

    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=supervisor, seed=0, **TINY)
    model.save(tmp_path / "model")
    loaded = SupervisedDDPG.load(tmp_path / "model", env=FixedLengthEnv())
    assert loaded.supervisor is None
    assert loaded.predict(np.zeros(3, dtype=np.float32))[0].shape == (2,)  # predict needs no supervisor
    with pytest.raises(ValueError, match="needs a supervisor"):
        loaded.learn(10)


def test_resume_mid_episode_sees_whole_episodes():
    """learn(); learn(reset_num_timesteps=False) mid-episode: the schedule records 5, 5, 5 as Monitor does (not 5, 3, 5)."""
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(FixedLengthEnv(length=5))
    model = SupervisedDDPG(
        "MlpPolicy", env, supervisor=half_supervisor, k_decay=0.0, k_target_window=10, pioneer_batch_size=4, seed=0, **TINY
    )
    model.learn(7)  # one episode and 2 steps into the second
    model.learn(8, reset_num_timesteps=False)  # the second episode goes on: 3 more steps, then a third of 5
    assert env.get_episode_rewards() == [5.0, 5.0, 5.0]
    assert model.supervision_state.recent_returns == [5.0, 5.0, 5.0]
    assert sorted(model.pioneer_buffer.returns) == [5.0, 5.0, 5.0]
    assert [len(obs) for obs, _, _ in model.pioneer_buffer.episodes] == [5, 5, 5]  # no partial episode in R_p


def test_checkpoint_mid_episode_keeps_the_episode(tmp_path):
    """Saved mid-episode and reloaded onto the same running env (force_reset=False), the episode goes on whole."""
    model = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(length=5), supervisor=half_supervisor, k_decay=0.0, pioneer_batch_size=4, seed=0, **TINY
    )
    model.learn(7)
    model.save(tmp_path / "checkpoint")
    loaded = SupervisedDDPG.load(tmp_path / "checkpoint", env=model.get_env(), supervisor=half_supervisor, force_reset=False)
    loaded.learn(3, reset_num_timesteps=False)
    assert loaded.supervision_state.recent_returns == [5.0, 5.0]
    assert [len(obs) for obs, _, _ in loaded.pioneer_buffer.episodes] == [5, 5]
    # with the default force_reset=True the env restarts, and so does the episode the schedule sees
    restarted = SupervisedDDPG.load(tmp_path / "checkpoint", env=FixedLengthEnv(length=5), supervisor=half_supervisor)
    restarted.learn(5, reset_num_timesteps=False)
    assert restarted.supervision_state.recent_returns == [5.0, 5.0]


def test_load_keywords_take_effect_as_in_the_constructor(tmp_path):
    small = dict(
        policy_kwargs=dict(net_arch=[8]), learning_starts=20, batch_size=16, buffer_size=2_000, seed=0, pioneer_batch_size=8
    )
    model = SupervisedDDPG("MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", q_filter=False, k_decay_every=1,
                           preset="safe", **small)  # fmt: skip
    assert (model.preset, model.normalize_q, model.imitation_floor, model.q_filter) == ("safe", True, 1.0, False)
    model.learn(400)  # two episodes of 200
    model.save(tmp_path / "model")
    assert len(model.pioneer_buffer) == 400

    paper = SupervisedDDPG.load(tmp_path / "model", preset="paper")
    # the mechanisms follow the new preset, except q_filter, which the user gave
    assert (paper.preset, paper.normalize_q, paper.imitation_floor, paper.k_require_no_worse, paper.q_filter) == (
        "paper",
        False,
        0.0,
        False,
        False,
    )
    assert paper.imitation_lambda == pytest.approx(paper.k)

    no_pioneer = SupervisedDDPG.load(tmp_path / "model", env=gym.make("Pendulum-v1"), use_pioneer=False)
    assert no_pioneer.use_pioneer is False and no_pioneer.pioneer is None
    no_pioneer.learn(200, reset_num_timesteps=False)
    assert no_pioneer.supervision_state.handovers == 3
    no_pioneer.save(tmp_path / "no_pioneer")
    again = SupervisedDDPG.load(tmp_path / "no_pioneer", use_pioneer=True)  # a pioneer added: it starts as the actor
    assert state_dicts_equal(again.pioneer.state_dict(), again.actor.state_dict())

    small = SupervisedDDPG.load(tmp_path / "model", pioneer_buffer_size=250, k=0.3)
    assert small.pioneer_buffer_size == 250 and small.pioneer_buffer.capacity == 250
    assert len(small.pioneer_buffer) == 200 and small.k == 0.3

    with pytest.raises(TypeError, match=r"'pioneer' \(did you mean 'use_pioneer'\?\)"):
        SupervisedDDPG.load(tmp_path / "model", pioneer=False)
    with pytest.raises(ValueError, match="k_decay must be in"):
        SupervisedDDPG.load(tmp_path / "model", k_decay=3.0)


def test_supervisor_object_built_from_a_spec_is_saved_as_its_spec(tmp_path):
    from sb3_supervised import load_supervisor

    supervisor = load_supervisor("builtin:pendulum")
    model = SupervisedDDPG("MlpPolicy", "Pendulum-v1", supervisor=supervisor, seed=0, **TINY)
    assert model.supervisor_spec == "builtin:pendulum"
    model.save(tmp_path / "model")
    loaded = SupervisedDDPG.load(tmp_path / "model")
    assert loaded.supervisor is not None and loaded.supervisor.spec == "builtin:pendulum"


def test_load_of_a_subclass_with_kwargs_takes_every_keyword_of_the_algorithm(tmp_path):
    """A user's subclass whose ``__init__`` passes ``**kwargs`` on (SB3's test_save_load_env_cnn does this)."""

    class Tuned(SupervisedDDPG):
        def __init__(self, policy, env, **kwargs):
            kwargs.setdefault("k_decay", 0.5)
            super().__init__(policy, env, **kwargs)

    model = Tuned("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **TINY)
    assert model.k_decay == 0.5
    model.save(tmp_path / "model")
    loaded = Tuned.load(
        tmp_path / "model",
        supervisor=half_supervisor,
        policy_kwargs=dict(net_arch=[8, 8], n_critics=1),
        buffer_size=100,
        k_min=0.2,
    )
    assert (loaded.buffer_size, loaded.k_min, type(loaded)) == (100, 0.2, Tuned)
    with pytest.raises(TypeError, match=r"'k_decy' \(did you mean 'k_decay'\?\)"):
        Tuned.load(tmp_path / "model", k_decy=0.1)


def test_set_parameters_warm_starts_from_zips_with_and_without_a_pioneer(tmp_path):
    """SB3's warm start ``set_parameters(path)``: a model without a pioneer from a zip with one, and the reverse."""
    from stable_baselines3 import TD3

    from sb3_supervised import SupervisedTD3

    kwargs = dict(policy_kwargs=dict(net_arch=[8, 8]), seed=1)
    with_pioneer = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **kwargs)
    with_pioneer.save(tmp_path / "with_pioneer")
    without = SupervisedTD3(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, use_pioneer=False, **{**kwargs, "seed": 2}
    )
    without.set_parameters(str(tmp_path / "with_pioneer.zip"))
    assert state_dicts_equal(without.actor.state_dict(), with_pioneer.actor.state_dict())

    plain = TD3("MlpPolicy", FixedLengthEnv(), **kwargs)
    plain.save(tmp_path / "plain_td3")
    warm = SupervisedTD3(  # the safe preset keeps TD3's twin critics, which a plain TD3 zip holds
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, preset="safe", policy_kwargs=dict(net_arch=[8, 8]), seed=3
    )
    warm.set_parameters(str(tmp_path / "plain_td3.zip"))
    assert state_dicts_equal(warm.actor.state_dict(), plain.actor.state_dict())
    assert state_dicts_equal(warm.critic.state_dict(), plain.critic.state_dict())
    assert state_dicts_equal(warm.pioneer.state_dict(), plain.actor.state_dict())  # the pioneer starts as the loaded actor
    warm.learn(30)  # and trains on


def test_a_model_saved_before_a_mechanism_existed_loads_with_its_presets_value(tmp_path):
    """The zip of an older version has no ``choose_action`` / ``check_learner``: load gives the preset's, and it trains."""
    from stable_baselines3.common.save_util import load_from_zip_file, save_to_zip_file

    model = SupervisedTD3("MlpPolicy", "Pendulum-v1", supervisor="builtin:pendulum", seed=0,
                          **{**TINY, "preset": "adaptive", "k": 0.5})  # fmt: skip
    model.save(tmp_path / "model")
    data, params, variables = load_from_zip_file(tmp_path / "model.zip")
    for name in ("choose_action", "check_learner"):
        del data[name]
    save_to_zip_file(tmp_path / "old.zip", data=data, params=params, pytorch_variables=variables)
    loaded = SupervisedTD3.load(tmp_path / "old.zip", env=gym.make("Pendulum-v1"))
    assert loaded.choose_action is False and loaded.check_learner is False and loaded.arbitration
    loaded.learn(60)  # the per-state weight reads both while k is in (0, 1)
