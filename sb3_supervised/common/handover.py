"""The pioneer and the hand-over: how the learner takes the supervisor's place as ``k`` drops.

Before each decay step ``k -> k'`` the pioneer ``mu_p`` (a copy of the actor) is fitted so that what acts at
``k'`` (``w'(s) mu_s + (1 - w'(s)) mu_p``, ``w' = k'`` in the paper) reproduces what acted (``common/pioneer.py``);
the hand-over then loads it into the actor and its target, so the executed action does not jump. The jump measures
what acts, through :meth:`~sb3_supervised.common.acting.ActingMixin.executed_blend`. Mixed
into :class:`~sb3_supervised.common.supervised.SupervisedMixin`; the schedule callback (``common/callbacks.py``)
decides when.
"""

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch as th
from stable_baselines3.common.utils import update_learning_rate

from sb3_supervised.common.arbitration import Verdict
from sb3_supervised.common.observations import batch_size, to_tensor
from sb3_supervised.common.pioneer import PioneerBuffer, PioneerFit, mean_action, train_pioneer

HANDOVER_STATES = 1000  # recent states (over all envs) on which the hand-over's jump is measured

if TYPE_CHECKING:  # what the mixin is mixed into, for the type checker
    from stable_baselines3 import TD3 as _MixedInto
else:
    _MixedInto = object


class HandoverMixin(_MixedInto):
    """The pioneer ``mu_p``, its fit before a decay step, and the hand-over that makes it the learner."""

    pioneer: Any
    use_pioneer: bool
    pioneer_learning_rate: float | None
    pioneer_gradient_steps: int
    pioneer_batch_size: int
    pioneer_buffer_size: int
    pioneer_buffer: PioneerBuffer
    choose_action: bool
    k: float  # SupervisedMixin's property: the combination factor

    if TYPE_CHECKING:
        # ActingMixin's
        def _normalize_obs(self, raw_obs: Any) -> Any: ...
        def arbitrates(self, k: float) -> bool: ...
        def executed_weight(
            self, obs: Any, supervisor_action: Any, learner_action: Any, k: float, deterministic: bool = False
        ) -> tuple[float | th.Tensor, Verdict | None]: ...
        def executed_blend(self, obs: Any, supervisor_action: th.Tensor, learner_action: th.Tensor, k: float) -> th.Tensor: ...

    def _make_pioneer(self) -> None:
        """
        The pioneer ``mu_p``: a copy of the actor with its own optimizer (None without ``use_pioneer``, or under
        ``choose_action``: one action or the other acts whatever ``k``, so a drop of ``k`` has no jump to smooth).
        """
        self.pioneer = None
        if self.use_pioneer and not self.choose_action:
            self.pioneer = self.policy.make_actor(features_extractor=None)
            self.pioneer.load_state_dict(self.actor.state_dict())
            self.pioneer.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
                self.pioneer.parameters(), lr=self.pioneer_learning_rate or self.lr_schedule(1), **self.policy.optimizer_kwargs
            )
            self.pioneer.set_training_mode(False)
            if self.shares_features_extractor():  # the critic's too: the pioneer fits its head only (see hand_over)
                self.pioneer.features_extractor.requires_grad_(False)

    def _pioneer_optimizers(self) -> list[th.optim.Optimizer]:
        """The pioneer's optimizer where it follows the actor's learning rate; with its own it is set here instead."""
        if self.pioneer is None:
            return []
        if self.pioneer_learning_rate is None:
            return [self.pioneer.optimizer]
        update_learning_rate(self.pioneer.optimizer, self.pioneer_learning_rate)
        return []

    def refresh_pioneer(self, k_next: float) -> PioneerFit | None:
        """
        ``theta_p <- theta``, then fit the pioneer at ``k_next`` so that what acts next reproduces ``R_p``'s noise-free
        combined action (docs/design.md): ``1/2 ||w'(s) mu_s(s) + (1 - w'(s)) mu_p(s) - mu_c(s)||^2``.

        Under the arbitration what acts at ``k_next`` is ``w'(s) mu_s + (1 - w'(s)) mu_p`` with ``w'`` per state, so the
        fit uses ``w'(s)`` in place of ``k_next``: the weights at ``k_next`` from the current critics' verdict on the
        current learner, held fixed through the fit (the actor and the critics do not move during it). Not the verdict
        on the pioneer as it moves: ``w'`` is a step function of that verdict, with no gradient, and a weight that flips
        as the fit goes would change the target under it; the pioneer starts as the learner, so the weights are exact
        at the start, and the hand-over's jump, measured after the fit on the pioneer itself, tells how far they held.
        In the paper (no arbitration) ``w' = k_next`` everywhere and the fit is the paper's.
        """
        assert self.pioneer is not None
        self.pioneer.load_state_dict(self.actor.state_dict())
        return train_pioneer(
            self.pioneer,
            self.pioneer_buffer,
            k_next,
            self.pioneer_gradient_steps,
            self.pioneer_batch_size,
            lambda array: to_tensor(array, self.device),  # type: ignore[arg-type, return-value]
            self._normalize_obs,
            self._weights_at(k_next) if self.arbitrates(k_next) else None,
        )

    def _weights_at(self, k_next: float) -> Callable[[Any, th.Tensor], th.Tensor]:
        """``w'(s)`` at ``k_next`` on a batch, ``(batch, 1)``: the verdict on the current learner (:meth:`refresh_pioneer`)."""

        def weights(obs: Any, supervisor_action: th.Tensor) -> th.Tensor:
            with th.no_grad():
                learner_action = mean_action(self.actor, obs)
                weight, _ = self.executed_weight(obs, supervisor_action, learner_action, k_next, deterministic=True)
            return th.as_tensor(weight).reshape(len(learner_action), *[1] * (learner_action.ndim - 1))

        return weights

    def _actor_targets(self) -> list[th.nn.Module]:
        """The actor's target network(s): TD3's one; SAC has none."""
        return [self.actor_target] if hasattr(self, "actor_target") else []

    def _recent_states(self) -> tuple[th.Tensor, th.Tensor] | None:
        """The last ``HANDOVER_STATES`` states (normalised) and their scaled supervisor actions, as tensors."""
        raw_obs, supervisor_action = self.replay_buffer.recent(HANDOVER_STATES)  # type: ignore[attr-defined, union-attr]
        if batch_size(raw_obs) == 0:
            return None
        obs = to_tensor(self._normalize_obs(raw_obs), self.device)
        return obs, th.as_tensor(supervisor_action, device=self.device)  # type: ignore[return-value]

    def handover_jump(self, k_next: float) -> float:
        """
        Mean ``||mu_c,before(s) - mu_c,after(s)||`` over the last ``HANDOVER_STATES`` states: what acts now (``k``, the
        actor) against what acts after the hand-over (``k_next``, the pioneer, or the actor without one), through
        :meth:`executed_blend`: under the arbitration with its per-state ``w(s)`` (under ``choose_action`` 0 where the
        same action acts before and after).
        """
        recent = self._recent_states()
        if recent is None:
            return 0.0
        obs, supervisor_action = recent
        successor = self.pioneer if self.pioneer is not None else self.actor
        with th.no_grad():
            now = self.executed_blend(obs, supervisor_action, mean_action(self.actor, obs), self.k)
            after = self.executed_blend(obs, supervisor_action, mean_action(successor, obs), k_next)
        return float(th.linalg.vector_norm(now - after, dim=1).mean())

    def shares_features_extractor(self) -> bool:
        """Whether the actor's features extractor has weights and is the critic's too (``share_features_extractor``)."""
        shared = bool(getattr(self.policy, "share_features_extractor", False))
        return shared and any(True for _ in self.actor.features_extractor.parameters())

    def hand_over(self, k_next: float) -> float:
        """Lower ``k`` to ``k_next``; the learner and its target become the pioneer. Returns the jump."""
        jump = self.handover_jump(k_next)
        if self.pioneer is not None:
            state, shared = self.pioneer.state_dict(), self.shares_features_extractor()
            if shared:  # the actor's extractor is the critic's: a hand-over must not move Q (the pioneer's is a copy)
                state = {name: value for name, value in state.items() if not name.startswith("features_extractor.")}
            self.actor.load_state_dict(state, strict=not shared)
            for target in self._actor_targets():
                target.load_state_dict(self.pioneer.state_dict())
        self.k = k_next
        return jump
