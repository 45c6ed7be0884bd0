"""The critic ensemble of the arbitration as one batched network: N members, one matmul per layer.

SB3's ``ContinuousCritic`` runs its ``n_critics`` MLPs one after the other. The arbitration evaluates
its ensemble several times per gradient step and at every env step (``common/arbitration.py``), so
with N = 5 that loop dominated the step (issue "safe and better": overhead at most 1.3x TD3's).
``EnsembleCritic`` stores the members' layers stacked, ``(N, in, out)``, and evaluates all of them
with one batched matmul per layer; each member is initialised as ``nn.Linear`` initialises its layer.
The policies of ``SupervisedTD3`` / ``SupervisedSAC`` build it when ``ensemble_critic=True`` (set
by ``ensemble_size``); otherwise they are SB3's, bit for bit.
"""

import math
from collections.abc import Callable
from functools import partial
from itertools import pairwise
from typing import Any

import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class BatchedLinear(nn.Module):
    """
    ``n`` independent linear layers applied at once: ``y_i = x_i W_i + b_i``.

    :param n: number of members
    :param in_features: input size
    :param out_features: output size
    """

    def __init__(self, n: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = nn.Parameter(th.empty(n, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n, 1, out_features))
        bound = 1 / math.sqrt(in_features)  # nn.Linear's default init: U(-1/sqrt(in), 1/sqrt(in)) for both
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """
        ``x``: ``(batch, in)`` (the same input for every member) or ``(n, batch, in)``; returns ``(n, batch, out)``.
        ``members``: indices of the members to evaluate (all by default); ``n`` is then their number.
        """
        weight, bias = (self.weight, self.bias) if members is None else (self.weight[members], self.bias[members])
        if x.dim() == 2:
            return th.matmul(x, weight) + bias
        return th.baddbmm(bias, x, weight)

    def member(self, index: int, x: th.Tensor) -> th.Tensor:
        """Member ``index`` alone, ``(batch, in) -> (batch, out)``."""
        return th.addmm(self.bias[index], x, self.weight[index])


class EnsembleCritic(ContinuousCritic):
    """
    SB3's ``ContinuousCritic`` (same constructor, ``forward`` and ``q1_forward``) with its ``n_critics``
    MLPs evaluated as one batched network. ``all_q`` returns every member's Q at once, ``(n_critics, batch)``.
    """

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
    ):
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim,
            activation_fn,
            normalize_images,
            n_critics=0,  # no per-member MLPs: the batched layers below replace them
            share_features_extractor=share_features_extractor,
        )
        self.n_critics = n_critics
        sizes = [features_dim + get_action_dim(action_space), *net_arch, 1]  # a (2, 2) action box: 4 inputs
        self.layers = nn.ModuleList(BatchedLinear(n_critics, i, o) for i, o in pairwise(sizes))
        self.activation = activation_fn()

    @property  # type: ignore[override]
    def q_networks(self) -> list[Callable[[th.Tensor], th.Tensor]]:
        """Each member as a function of ``cat(features, action)``, as SB3's ``q_networks`` are."""
        return [partial(self._member, index) for index in range(self.n_critics)]

    @q_networks.setter
    def q_networks(self, value: list) -> None:
        assert value == [], "the members are the batched layers"  # ContinuousCritic.__init__ sets [] with n_critics=0

    def _q_input(self, obs: th.Tensor, actions: th.Tensor, grad: bool) -> th.Tensor:
        with th.set_grad_enabled(grad):
            features = self.extract_features(obs, self.features_extractor)
        return th.cat([features, actions], dim=1)

    def _stacked(self, x: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        *hidden, last = self.layers  # unpacked, not sliced: slicing a ModuleList builds a new one per call
        for layer in hidden:
            x = self.activation(layer(x, members))
        return last(x, members)  # (n, batch, 1)

    def _member(self, index: int, x: th.Tensor) -> th.Tensor:
        *hidden, last = self.layers
        for layer in hidden:
            x = self.activation(layer.member(index, x))  # type: ignore[operator]
        return last.member(index, x)  # type: ignore[operator]

    def all_q(self, obs: th.Tensor, actions: th.Tensor, members: th.Tensor | None = None) -> th.Tensor:
        """Every member's ``Q_i(s, a)``: ``(n_critics, batch)``; only those indexed by ``members`` if given."""
        grad = th.is_grad_enabled() and not self.share_features_extractor
        return self._stacked(self._q_input(obs, actions, grad), members).squeeze(-1)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        # the features extractor learns from the policy loss only when it is shared with the actor (as SB3's)
        return tuple(self._stacked(self._q_input(obs, actions, not self.share_features_extractor)).unbind(0))

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The first member only (TD3's actor loss)."""
        return self._member(0, self._q_input(obs, actions, grad=False))


class EnsembleCriticPolicy:
    """
    Mixin for SB3's TD3 / SAC policies: ``ensemble_critic=True`` builds an ``EnsembleCritic``
    instead of a ``ContinuousCritic``; ``False`` (the default) leaves the policy SB3's.
    """

    critic_kwargs: dict[str, Any]

    def __init__(self, *args: Any, ensemble_critic: bool = False, **kwargs: Any):
        self.ensemble_critic = ensemble_critic
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContinuousCritic:
        if not self.ensemble_critic:
            return super().make_critic(features_extractor)  # type: ignore[misc]
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)  # type: ignore[attr-defined]
        return EnsembleCritic(**critic_kwargs).to(self.device)  # type: ignore[attr-defined]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "ensemble_critic": self.ensemble_critic}  # type: ignore[misc]
