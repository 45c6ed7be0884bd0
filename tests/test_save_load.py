"""A saved model reloads with its k, pioneer, optimiser and schedule state, and keeps training from there."""

import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3

from .helpers import TINY, FixedLengthEnv, half_supervisor


def state_dicts_equal(a, b) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[key], b[key]) for key in a)


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3])
def test_round_trip_mid_training(tmp_path, algo):
    model = algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay=0.1, k_decay_every=2, pioneer_batch_size=8, seed=0, **TINY)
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
