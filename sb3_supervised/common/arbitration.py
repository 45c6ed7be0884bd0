"""Per-state arbitration between the supervisor and the learner, by an ensemble of critics.

One global ``k`` cannot be right for every state: the supervisor is worth following where it is
good and the learner is unsure, and worth overriding where the critic has learned that it is bad.
Under the arbitration (presets ``"adaptive"`` and ``"choice"``) the executed blend weight of the supervisor is, per state,

    w(s) = 1   where the ensemble is confident that the supervisor's action is better,
    w(s) = k   elsewhere,

so ``k`` stays the cap on how much the learner may take over (the paper's schedule still applies)
and the ensemble decides where it may (``learner_takes_states`` lowers ``w`` further where the learner is surely
better). "Confident" is a lower confidence bound on the advantage, over the ensemble's members ``Q_i`` (IBRL
proposes between the two actions by Q; CHEQ sets the weight from the ensemble's disagreement):

    LB(s) = mean_i D_i(s) - margin * std_i D_i(s) > 0,   D_i(s) = Q_i(s, mu_a(s)) - Q_i(s, mu_s(s)).

The imitation term is released where the learner is confidently better (``release_confident``, with
``release_margin`` for its own margin), whoever acts where the ensemble is unsure; the critic target
takes the min over a random subset of the ensemble (REDQ's ``target_subset``).
"""

from typing import NamedTuple

import torch as th

ARBITRATION_MARGIN = 1.0  # standard deviations of the ensemble's disagreement that "confident" clears


def advantage_lower_bound(q_learner: th.Tensor, q_supervisor: th.Tensor, margin: float) -> tuple[th.Tensor, th.Tensor]:
    """
    ``LB = mean_i D_i - margin * std_i D_i`` and the ensemble's disagreement ``std_i D_i``.

    :param q_learner: ``Q_i(s, mu_a(s))``, shape ``(n_critics, batch)``
    :param q_supervisor: ``Q_i(s, mu_s(s))``, same shape
    :param margin: how many standard deviations of disagreement the mean advantage must clear
    :return: ``(LB, disagreement)``, each of shape ``(batch,)``
    """
    advantage = q_learner - q_supervisor
    disagreement = advantage.std(dim=0, unbiased=False)
    return advantage.mean(dim=0) - margin * disagreement, disagreement


class Verdict(NamedTuple):
    """The ensemble's verdict per state on the learner's action against the supervisor's."""

    learner_better: th.Tensor  # LB = mean_i D_i - margin * std_i D_i > 0: surely better
    supervisor_better: th.Tensor  # UB = mean_i D_i + margin * std_i D_i < 0: surely worse
    disagreement: th.Tensor  # std_i D_i


def verdict(mean: th.Tensor, disagreement: th.Tensor, margin: float) -> Verdict:
    """From the ensemble's mean advantage of the learner ``mean_i D_i`` and its spread ``std_i D_i``, per state."""
    return Verdict(mean - margin * disagreement > 0, mean + margin * disagreement < 0, disagreement)


def state_weight(
    k: float,
    verdict: Verdict,
    takes_states: bool = False,
    trust: float = 0.0,
    choose: bool = False,
    pace: bool | str = False,
    deterministic: bool = False,
) -> th.Tensor:
    """
    ``w(s)``, the supervisor's weight per state, ``(batch,)``. Without ``choose``, the blend's weight:

    - ``k · max(trust, k)`` where the learner is surely better and ``takes_states``: k is no cap there (with no
      trust left in the supervisor, ``k²``: ``trust`` of :mod:`~sb3_supervised.common.trust`), while k, the schedule's
      clock, still paces how early the critics' verdicts are believed: early ones are often wrong;
    - ``k`` where the learner may act: anywhere the supervisor is not surely better;
    - 1 where the supervisor is surely better (it acts).

    With ``choose`` (``choose_action``) one of the two acts, 0 or 1, never a blend. Unpaced: 0 where the learner is
    surely better, 1 elsewhere, whatever ``k`` (IBRL's choice, under a lower confidence bound). ``pace`` (``pace_choice``,
    ``True`` or ``"sure"``) draws the whole action where the learner is surely better, with the blend's weight there as
    the supervisor's chance; the unsure states stay the supervisor's. ``deterministic`` (a deployed
    :class:`~sb3_supervised.CombinedPolicy`) draws nothing and gives the learner the states where its chance is at least ½.
    """
    if choose and not pace:
        return (~verdict.learner_better).float()
    paced = k * max(trust, k) if takes_states else k
    weight = th.where(~verdict.supervisor_better, th.as_tensor(k, dtype=th.float32), th.ones(()))
    if takes_states:
        weight = th.where(verdict.learner_better, th.as_tensor(paced, dtype=th.float32), weight)
    if not choose:
        return weight.float()
    # the supervisor's chance to act, per state: the blend's weight where the learner is surely better, else 1
    chance = th.where(verdict.learner_better, weight, th.ones(()))
    if deterministic:
        return (chance > 0.5).float()
    return (th.rand(chance.shape, device=chance.device) < chance).float()


def ensemble_q(critic: th.nn.Module, observations: th.Tensor | dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
    """Every member's ``Q_i(s, a)``, stacked: ``(n_critics, batch)``."""
    if hasattr(critic, "all_q"):  # common/ensemble.py's batched ensemble: one pass for all members
        return critic.all_q(observations, actions)  # type: ignore[operator]
    return th.cat(critic(observations, actions), dim=1).T


def subset_min(q_values: th.Tensor, subset: int | None) -> th.Tensor:
    """
    The critic target's ``min``: over every member (TD3), or over ``subset`` members drawn at random (REDQ).

    :param q_values: ``(batch, n_critics)``
    :return: ``(batch, 1)``
    """
    if subset is not None and subset < q_values.shape[1]:
        q_values = q_values[:, th.randperm(q_values.shape[1], device=q_values.device)[:subset]]
    return th.min(q_values, dim=1, keepdim=True)[0]


def chosen_target(
    critic_target: th.nn.Module,
    next_observations: th.Tensor | dict[str, th.Tensor],
    next_learner: th.Tensor,
    next_supervisor: th.Tensor,
    noise: th.Tensor | float,
    subset: int | None,
    learner_bonus: th.Tensor | float = 0.0,
) -> th.Tensor:
    """
    IBRL's bootstrap under ``choose_action``: ``max(min_i Q'_i(s', μ_a'(s') + ε), min_i Q'_i(s', μ_s(s') + ε))``,
    ``(batch, 1)``: the value of the better of the two actions at ``s'``, so the critic keeps the worth of the
    supervisor's action where the young learner's is worse (the push is not unlearned while the learner is bad).
    ``learner_bonus`` is added to the learner's side only: SAC's ``-α log π(a'|s')`` of its sampled ``a'`` (the
    supervisor's action is deterministic, it has no entropy to count).
    """
    learner_q = target_min(critic_target, next_observations, (next_learner + noise).clamp(-1, 1), subset) + learner_bonus
    supervisor_q = target_min(critic_target, next_observations, (next_supervisor + noise).clamp(-1, 1), subset)
    return th.max(learner_q, supervisor_q)


def target_min(
    critic: th.nn.Module, observations: th.Tensor | dict[str, th.Tensor], actions: th.Tensor, subset: int | None
) -> th.Tensor:
    """
    ``min_i Q'_i(s', a')`` over every member or a random ``subset`` (``subset_min``), ``(batch, 1)``. A batched
    ensemble (``common/ensemble.py``) evaluates only the members drawn: the same draw, a fraction of the work.
    """
    n_critics = getattr(critic, "n_critics", 0)
    if hasattr(critic, "all_q") and subset is not None and subset < n_critics:
        members = th.randperm(n_critics, device=actions.device)[:subset]  # as subset_min draws them
        return critic.all_q(observations, actions, members).min(dim=0, keepdim=True)[0].T  # type: ignore[operator]
    return subset_min(th.cat(critic(observations, actions), dim=1), subset)
