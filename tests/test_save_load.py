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
    model = SupervisedDDPG(
        "MlpPolicy",
        "Pendulum-v1",
        supervisor="builtin:pendulum",
        k_decay_every=1,
        supervisor_checks=0,
        failure="terminated",
        preset="adaptive",
        **small,
    )  # fmt: skip  (no failure: k drops each episode)
    assert (model.preset, model.normalize_q, model.imitation_floor, model.k_decay_every) == ("adaptive", True, 1.0, 1)
    model.learn(400)  # two episodes of 200
    model.save(tmp_path / "model")
    assert len(model.pioneer_buffer) == 400

    paper = SupervisedDDPG.load(tmp_path / "model", preset="paper")
    # the mechanisms and settings follow the new preset, except k_decay_every, which the user gave (the paper's: 4)
    assert (paper.preset, paper.normalize_q, paper.imitation_floor, paper.k_require_no_worse, paper.arbitration) == (
        "paper",
        False,
        0.0,
        False,
        False,
    )
    assert paper.k_decay_every == 1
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
        pioneer_gradient_steps=7,
    )
    assert (loaded.buffer_size, loaded.pioneer_gradient_steps, type(loaded)) == (100, 7, Tuned)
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
    warm = SupervisedTD3(  # the paper's preset keeps TD3's twin critics, which a plain TD3 zip holds
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, preset="paper", policy_kwargs=dict(net_arch=[8, 8]), seed=3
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


# what a model saved before issue 46 holds of the retired keywords when it ran what a kept preset runs
OLD_DEFAULTS = dict(
    k_min=0.0, pioneer_target="buffer", handover_states=1000, imitation_release_k=0.0, q_filter=False, critic_burn_in=0,
    k_require_no_failure=False, k_critic_check=False, fallback_threshold=None, arbitration_margin=1.0,
    arbitration_default="learner", explore_supervisor=True, k_step_back=0.5,
)  # fmt: skip


def _old_save(tmp_path, model, **retired):
    """A zip as a version before issue 46 wrote it: the retired keywords' attributes in its data, ``retired`` over them."""
    from stable_baselines3.common.save_util import load_from_zip_file, save_to_zip_file

    state = model.supervision_state
    state.holds, state.fallbacks, state.baseline_failure_rate = 0, 0, None  # its retired counters
    model.save(tmp_path / "new")
    data, params, variables = load_from_zip_file(tmp_path / "new.zip")
    data.update({**OLD_DEFAULTS, **retired})
    path = tmp_path / "old.zip"
    save_to_zip_file(path, data=data, params=params, pytorch_variables=variables)
    return path


@pytest.mark.parametrize(
    "preset, extra",
    [("adaptive", {}), ("choice", {}), ("paper", {"arbitration_default": "supervisor"}), ("adaptive", {"k": 0.0})],
    ids=["adaptive", "choice", "paper", "adaptive-from-k-0"],
)
def test_a_model_saved_before_issue_46_loads_where_it_ran_a_kept_preset(tmp_path, preset, extra):
    """Its retired attributes are dropped (the paper's unread arbitration_default too), and it acts as it did."""
    kwargs = {**TINY, "preset": preset, "k": extra.pop("k", 0.5), "k_decay": 0.0}
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **kwargs)
    model.learn(30)
    path = _old_save(tmp_path, model, **extra)
    loaded = SupervisedTD3.load(path, env=FixedLengthEnv(), supervisor=half_supervisor)
    assert not [name for name in OLD_DEFAULTS if name in loaded.__dict__]
    assert not hasattr(loaded.supervision_state, "holds") and not hasattr(loaded.supervision_state, "fallbacks")
    obs = np.linspace(-1, 1, 12, dtype=np.float32).reshape(4, 3)
    from sb3_supervised import CombinedPolicy

    np.testing.assert_array_equal(CombinedPolicy(loaded).predict(obs)[0], CombinedPolicy(model).predict(obs)[0])
    loaded.learn(20)


@pytest.mark.parametrize(
    "retired, named",
    [
        ({"q_filter": True}, "q_filter=True"),
        ({"fallback_threshold": 0.3}, "fallback_threshold=0.3"),
        ({"k_min": 0.1}, "k_min=0.1"),
        ({"adaptive_trust": "relative"}, "adaptive_trust='relative' \\(preset 'adaptive' runs True\\)"),
        ({"arbitration": False}, "arbitration=False \\(preset 'adaptive' runs True\\)"),
    ],
)
def test_a_model_saved_with_a_retired_mechanism_on_is_refused_naming_it(tmp_path, retired, named):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **{**TINY, "preset": "adaptive"})
    path = _old_save(tmp_path, model, **retired)
    with pytest.raises(ValueError, match=rf"saved with settings retired in issue 46, which no kept preset runs: {named}.*"
                                         r"preset='adaptive'.*commit 5459ed1"):  # fmt: skip
        SupervisedTD3.load(path, supervisor=half_supervisor)


def test_a_model_saved_with_the_retired_blend_pace_is_refused(tmp_path):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **{**TINY, "preset": "choice"})
    path = _old_save(tmp_path, model, pace_choice="blend")
    with pytest.raises(ValueError, match=r"saved with pace_choice='blend'.*retired in issue 46.*commit 5459ed1"):
        SupervisedTD3.load(path, supervisor=half_supervisor)


def test_a_model_saved_with_a_retired_preset_is_refused_with_what_to_do(tmp_path):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **TINY)
    path = _old_save(tmp_path, model, preset="safe", q_filter=True, normalize_q=True, imitation_floor=1.0)
    with pytest.raises(
        ValueError, match=r"saved with preset='safe', retired in issue 46.*train a new one with preset='adaptive'"
    ):
        SupervisedTD3.load(path, supervisor=half_supervisor)


def test_load_refuses_a_retired_keyword_by_name(tmp_path):
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, seed=0, **TINY)
    model.save(tmp_path / "model")
    with pytest.raises(TypeError, match=r"SupervisedTD3.load\(\) got keywords retired in issue 46.*'q_filter': removed"):
        SupervisedTD3.load(tmp_path / "model", q_filter=False)
    with pytest.raises(ValueError, match="preset 'arbitrated' was retired in issue 46"):
        SupervisedTD3.load(tmp_path / "model", supervisor=half_supervisor, preset="arbitrated")


def test_a_model_that_started_at_k_0_loads_with_a_keyword_on_its_own_critics(tmp_path):
    """Its ensemble was dropped (ensemble_size None, TD3's 2 critics): a keyword given to load kept it None, not the 5."""
    model = SupervisedTD3(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **{**TINY, "preset": "adaptive", "k": 0.0}
    )
    assert (model.ensemble_size, model.critic.n_critics, model.arbitration) == (None, 2, False)
    model.save(tmp_path / "model")
    loaded = SupervisedTD3.load(tmp_path / "model", env=FixedLengthEnv(), supervisor=half_supervisor)
    assert (loaded.ensemble_size, loaded.critic.n_critics, loaded.arbitration) == (None, 2, False)
