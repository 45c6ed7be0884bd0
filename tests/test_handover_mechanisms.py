"""Each hand-over mechanism of the kept presets, against a value computed by hand."""

import numpy as np
import pytest
import torch as th

from sb3_supervised import SupervisedDDPG, SupervisedTD3
from sb3_supervised.common.blend import imitation_loss, supervised_actor_loss
from sb3_supervised.common.presets import PRESETS, resolve_preset

from .helpers import TINY, FixedLengthEnv, half_supervisor
from .test_arbitration import FakeEnsemble
from .test_choice import LEARNER3, OBS3, FixedActor


def make(**kwargs):
    return SupervisedDDPG("MlpPolicy", FixedLengthEnv(), **{**TINY, "supervisor": half_supervisor, "seed": 0, **kwargs})


def test_presets_and_overrides():
    assert resolve_preset("paper") == PRESETS["paper"]
    assert resolve_preset("adaptive", supervisor_checks=3)["supervisor_checks"] == 3
    assert resolve_preset("adaptive", supervisor_checks=None)["supervisor_checks"] == 10
    with pytest.raises(ValueError, match="Unknown preset 'fast'"):
        make(preset="fast")
    with pytest.raises(TypeError, match="Not a keyword a preset sets: \\['q_filter'\\]"):
        resolve_preset("adaptive", q_filter=True)
    paper = make(preset="paper")
    assert paper.imitation_floor == 0.0 and not (paper.k_require_no_worse or paper.normalize_q or paper.arbitration)
    assert SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor).preset == "adaptive"


def test_weighted_imitation_loss_by_hand():
    learner = th.tensor([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    supervisor = th.zeros(3, 2)
    weights = th.tensor([1.0, 0.0, 1.0])
    assert imitation_loss(learner, supervisor, weights).item() == pytest.approx(0.5 * (1.0 + 0.0 + 2.0) / 3)


def test_normalized_q_term_by_hand():
    obs = th.zeros(4, 3)
    learner = th.tensor([[0.1, 0.2], [0.3, 0.4], [-0.1, 0.0], [0.5, -0.5]], requires_grad=True)
    supervisor = th.zeros(4, 2)

    def q_value(_, action):
        return -100.0 + 10.0 * action.sum(dim=1, keepdim=True)

    loss, imitation = supervised_actor_loss(q_value, obs, learner, supervisor, 0.5, 1.0, normalize_q=True)
    q = q_value(obs, 0.5 * learner.detach())
    expected = -q.mean() / q.abs().mean() + imitation.item()
    assert loss.item() == pytest.approx(expected.item())
    loss.backward()
    # d/da of -Q/mean|Q| is -(0.5 * 10) / (4 * mean|Q|) per element (the scale is a constant), plus imitation's a / 4
    np.testing.assert_allclose(learner.grad.numpy(), (-5.0 / (4 * q.abs().mean()) + learner.detach() / 4).numpy(), rtol=1e-5)


@pytest.mark.parametrize("preset", ["adaptive", "choice", "paper"])
def test_imitation_lambda_at_each_k(preset):
    """The preset supplies lambda's rule (the floor 1 while k > 0 but in the paper's); a given imitation_coef is used as is."""
    floored = (1.0, 1.0, 0.0)
    cases = {  # imitation_coef given -> lambda at k = 0.5, 0.01, 0
        None: {"adaptive": floored, "choice": floored, "paper": (0.5, 0.01, 0.0)},
        0.0: dict.fromkeys(("adaptive", "choice", "paper"), (0.0, 0.0, 0.0)),
        0.5: dict.fromkeys(("adaptive", "choice", "paper"), (0.5, 0.5, 0.5)),
        "k": dict.fromkeys(("adaptive", "choice", "paper"), (0.5, 0.01, 0.0)),
    }
    for coef, expected in cases.items():
        model = make(preset=preset, imitation_coef=coef)
        lambdas = []
        for k in (0.5, 0.01, 0.0):
            model.k = k
            lambdas.append(model.imitation_lambda)
        assert tuple(lambdas) == pytest.approx(expected[preset]), coef


def test_imitation_coef_changes_training_under_the_default_preset():
    actors = []
    for coef in (0.0, 0.5):
        env = FixedLengthEnv()
        model = SupervisedDDPG("MlpPolicy", env, supervisor=half_supervisor, imitation_coef=coef, k_decay=0.0, seed=0,
                               **TINY)  # fmt: skip
        model.learn(60)
        actors.append(model.actor.state_dict())
    assert any(not th.equal(actors[0][name], actors[1][name]) for name in actors[0])


def test_the_jump_measures_the_arbitrations_weights():
    """
    The default's arbitration at k 0.25 -> 0.2, no pioneer, full trust: ``w = k`` where the learner may act (states 0
    and 1, where the supervisor is not surely better; ``k · max(trust, k) = k`` at state 0), 1 elsewhere, so only those
    states move, each by 0.05 · ||μ_s - μ_a|| = 0.05 · sqrt(0.41); the global blend moved all three (0.032).
    """
    model = SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, ensemble_size=3, k=0.25,
                          k_decay=0.0, use_pioneer=False, seed=0, **{**TINY, "preset": "adaptive"})  # fmt: skip
    model.critic = FakeEnsemble()
    model.actor = FixedActor(LEARNER3)
    model._recent_states = lambda: (th.as_tensor(OBS3), th.full((3, 2), 0.5))
    assert model.handover_jump(0.2) == pytest.approx(2 * 0.05 * np.sqrt(0.41) / 3, rel=1e-5)
