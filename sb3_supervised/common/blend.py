"""The combination factor ``k`` and the three losses of the method, as pure functions.

Everything here works in the policy's *scaled* action space ``[-1, 1]`` (docs/design.md):
the supervisor's action is scaled once, when it is collected, and blended with the actor's
tanh output there.
"""

from typing import TypeVar

import numpy as np
import torch as th

ArrayT = TypeVar("ArrayT", np.ndarray, th.Tensor)


def blend(k: float | np.ndarray | th.Tensor, supervisor_action: ArrayT, learner_action: ArrayT) -> ArrayT:
    """
    The combined policy ``mu_c = k * mu_s + (1 - k) * mu_a`` (noise-free).

    :param k: combination factor in [0, 1], the supervisor's weight (or one per state, shape ``(batch, 1)``)
    :param supervisor_action: scaled supervisor action(s)
    :param learner_action: scaled learner (or pioneer) action(s)
    :return: the combined action(s)
    """
    return k * supervisor_action + (1 - k) * learner_action  # type: ignore[return-value]


def imitation_loss(learner_action: th.Tensor, supervisor_action: th.Tensor, weights: th.Tensor | None = None) -> th.Tensor:
    """
    ``1/2 mean ||mu_a(s) - mu_s(s)||^2``: squared norm over action dimensions, mean over the batch.

    :param weights: optional per-sample weights (the release's 0/1 mask); the mean stays over the whole batch
    """
    squared = ((learner_action - supervisor_action) ** 2).sum(dim=-1)
    if weights is not None:
        squared = squared * weights
    return 0.5 * squared.mean()


def supervised_actor_loss(
    q_value_fn,
    observations: th.Tensor,
    learner_action: th.Tensor,
    supervisor_action: th.Tensor,
    k: float | th.Tensor,
    imitation_coef: float,
    normalize_q: bool = False,
    imitation_weights: th.Tensor | None = None,
    entropy: th.Tensor | None = None,
    imitation_action: th.Tensor | None = None,
) -> tuple[th.Tensor, th.Tensor]:
    """
    Actor loss: ``(mean [α log π(a|s)] - mean Q(s, mu_c(s))) / c + lambda * 1/2 mean w(s) ||mu_a(s) - mu_s(s)||^2``.

    DDPG / TD3 have no entropy term; SAC's ``a`` is its sampled action and ``mu_a`` its deterministic one. The paper's
    ``(1 - k)`` factor on the policy gradient comes out of autograd through :func:`blend`; it must not be multiplied in again.

    :param q_value_fn: ``(obs, action) -> Q`` (TD3: the first critic; SAC: the min over its critics)
    :param observations: batch of (normalised) observations
    :param learner_action: the actor's action in the Q term, with gradient (SAC: sampled)
    :param supervisor_action: scaled ``mu_s(s)``, a constant
    :param k: combination factor (or one per state, ``(batch, 1)``)
    :param imitation_coef: lambda, the weight of the imitation term
    :param normalize_q: divide the policy objective (entropy term included, so that α keeps its meaning) by the
        batch's mean ``|Q|`` (a constant), as TD3+BC does, so that lambda weighs imitation against a policy
        gradient of scale 1 whatever the reward scale
    :param imitation_weights: a per-sample 0/1 mask of the imitation term (the arbitration's
        release: 0 where the ensemble is confident the learner beats the supervisor)
    :param entropy: SAC's ``α log π(a|s)`` per sample, ``(batch, 1)``; None for DDPG / TD3
    :param imitation_action: ``mu_a(s)`` of the imitation term when it is not ``learner_action`` (SAC's deterministic action)
    :return: the scalar loss and its imitation term (before lambda)
    """
    imitated = learner_action if imitation_action is None else imitation_action
    q_values = q_value_fn(observations, blend(k, supervisor_action, learner_action))
    imitation = imitation_loss(imitated, supervisor_action, imitation_weights)
    scale = q_values.abs().mean().detach().clamp_min(1e-6) if normalize_q else 1.0
    loss = (-q_values.mean() if entropy is None else (entropy - q_values).mean()) / scale
    if imitation_coef != 0.0:
        loss = loss + imitation_coef * imitation
    return loss, imitation


def pioneer_loss(
    pioneer_action: th.Tensor,
    supervisor_action: th.Tensor,
    target_action: th.Tensor,
    k_next: float | th.Tensor,
) -> th.Tensor:
    """
    Pioneer loss ``1/2 mean ||k' mu_s(s) + (1 - k') mu_p(s) - a||^2``.

    ``a`` is what the combined policy did at ``s`` (at the old ``k``); ``k'`` is the ``k`` the
    schedule sets next, so the pioneer learns to make the *next* blend behave like the current one.
    Under the arbitration ``k_next`` is the weight ``w'(s)`` per state that will act, ``(batch, 1)``.
    """
    return 0.5 * ((blend(k_next, supervisor_action, pioneer_action) - target_action) ** 2).sum(dim=-1).mean()
