"""The executed action is the blend from the first step; predict() is the learner; the combined controller evaluates."""

import numpy as np
import torch as th
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import ActionNoise

from sb3_supervised import CombinedPolicy, SupervisedDDPG

from .helpers import TINY, ActionRewardEnv, FixedLengthEnv, half_supervisor


def test_warm_up_executes_the_supervisor_at_k_one():
    model = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay=0.0, seed=0, **{**TINY, "learning_starts": 1000}
    )
    model.learn(50)
    np.testing.assert_array_equal(model.replay_buffer.actions[:50, 0], 0.5)  # never a uniform random action


def _held_blend(k: float, **kwargs) -> SupervisedDDPG:
    """SupervisedDDPG with the half supervisor at a fixed ``k`` (no decay), on the tiny settings."""
    return SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=k, k_decay=0.0, seed=0, **{**TINY, **kwargs}
    )


def test_executed_action_is_the_blend():
    k = 0.3
    model = _held_blend(k, learning_starts=1000)
    model.learn(20)
    rb = model.replay_buffer
    learner = model.policy.scale_action(model.predict(rb.observations[:20, 0], deterministic=True)[0])
    np.testing.assert_allclose(rb.actions[:20, 0], k * 0.5 + (1 - k) * learner, atol=1e-6)


def test_predict_is_the_learner_and_combined_policy_the_blend():
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.4, k_decay=0.0, seed=0, **TINY)
    obs = np.arange(3, dtype=np.float32)
    learner = model.predict(obs, deterministic=True)[0]
    expected = model.policy.unscale_action(0.4 * 0.5 + 0.6 * model.policy.scale_action(learner))
    np.testing.assert_allclose(CombinedPolicy(model).predict(obs)[0], expected, atol=1e-6)
    np.testing.assert_allclose(CombinedPolicy(model, k=1.0).predict(obs[None])[0], [[1.0, 1.0]], atol=1e-6)
    # the env pays -|a - 1| per dimension: only the supervisor (action 1) scores 0
    supervisor_return, _ = evaluate_policy(CombinedPolicy(model, k=1.0), ActionRewardEnv(), n_eval_episodes=2)
    assert supervisor_return == pytest.approx(0.0, abs=1e-5)
    learner_return, _ = evaluate_policy(model, ActionRewardEnv(), n_eval_episodes=2)
    assert learner_return < -0.5


def test_combined_policy_without_the_supervisor_raises(tmp_path):
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.4, **TINY)
    model.save(tmp_path / "model")
    loaded = SupervisedDDPG.load(tmp_path / "model")  # a callable supervisor is not saved
    with pytest.raises(ValueError, match=r"needs the model's supervisor.*load\(path, supervisor=\.\.\.\)"):
        CombinedPolicy(loaded)
    CombinedPolicy(loaded, k=0.0).predict(np.zeros(3, dtype=np.float32))  # the learner alone needs none
    again = SupervisedDDPG.load(tmp_path / "model", supervisor=half_supervisor)
    np.testing.assert_allclose(
        CombinedPolicy(again).predict(np.zeros(3, np.float32))[0], CombinedPolicy(model).predict(np.zeros(3, np.float32))[0]
    )


def test_logged_keys(tmp_path):
    model = SupervisedDDPG(
        "MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay_every=2, pioneer_batch_size=8, seed=0, **TINY
    )
    model.set_logger(configure(str(tmp_path), ["csv", "tensorboard"]))
    model.learn(40, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "supervision/k",
        "supervision/r_p",
        "supervision/pioneer_loss",
        "supervision/pioneer_buffer_size",
        "supervision/handover_jump",
        "safety/failures",
        "safety/failure_rate",
        "train/imitation_loss",
    ):
        assert key in header, key
    assert any(p.name.startswith("events.out.tfevents") for p in tmp_path.iterdir())


def test_user_callbacks_and_progress_bar_run_beside_the_schedule():
    seen = []

    def callback(locals_, globals_):
        seen.append(locals_["self"].k)
        return True

    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k_decay_every=1, seed=0, **TINY)
    model.learn(10, callback=callback, progress_bar=True)
    assert len(seen) == 10 and seen[-1] < 1.0


@pytest.mark.parametrize("preset", ["adaptive", "choice"])
def test_combined_policy_is_the_executed_action_without_noise(preset):
    """Per-state weights (the arbitration) and whole actions (the choice) act in training: CombinedPolicy predicts the same."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_supervised import SupervisedTD3

    env = DummyVecEnv([lambda offset=offset: FixedLengthEnv(offset=offset) for offset in (-3.0, -1.0, 1.0, 3.0)])
    model = SupervisedTD3(
        "MlpPolicy", env, supervisor=half_supervisor, k=0.5, k_decay=0.0, seed=0, **{**TINY, "preset": preset}
    )
    if model.arbitration:  # the ensemble's verdict, by hand: the learner's advantage is s_0, with no spread
        model.advantage_stats = lambda obs, sup, learner: (obs[:, 0], th.zeros(len(obs)))
    model._last_obs = env.reset()
    unscaled, _ = model._sample_action(learning_starts=0, action_noise=None, n_envs=4)
    predicted, _ = CombinedPolicy(model).predict(model._last_obs)
    np.testing.assert_allclose(predicted, unscaled, atol=1e-6)
    learner = model.policy.scale_action(model.predict(model._last_obs, deterministic=True)[0])
    plain = model.policy.unscale_action(0.5 * 0.5 + 0.5 * learner)
    assert not np.allclose(predicted, plain, atol=1e-3)  # what the global-k blend would have predicted


class _ConstantNoise(ActionNoise):
    """Exploration noise of a fixed value, so the executed action can be computed by hand."""

    def __init__(self, value: np.ndarray):
        super().__init__()
        self.value = value

    def __call__(self) -> np.ndarray:
        return self.value.copy()


def test_exploration_noise_perturbs_the_whole_blend():
    """The paper: ``k mu_s + (1 - k) mu_a + eps``, the supervisor's share perturbed too."""
    k, eps = 0.3, np.array([0.2, -0.1], dtype=np.float32)
    model = _held_blend(k)
    model._last_obs = model.env.reset()
    _, executed = model._sample_action(learning_starts=0, action_noise=_ConstantNoise(eps), n_envs=1)
    learner = model.policy.scale_action(model.predict(model._last_obs, deterministic=True)[0])
    np.testing.assert_allclose(executed, k * 0.5 + (1 - k) * learner + eps, atol=1e-6)
