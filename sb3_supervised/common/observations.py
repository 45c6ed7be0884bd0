"""Batches of observations that are arrays (Box spaces) or dicts of arrays (Dict spaces), handled alike.

The supervisor, the pioneer buffer and the hand-over measurements move observations around in
batches; these few functions let them do so without asking which kind they hold.
"""

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.utils import obs_as_tensor

Observations = np.ndarray | dict[str, np.ndarray]


def batch_size(obs: Observations) -> int:
    """The number of observations in a batch."""
    return len(next(iter(obs.values()))) if isinstance(obs, dict) else len(obs)


def take(obs: Observations, index: Any) -> Observations:
    """``obs[index]``, key by key for a dict."""
    return {key: value[index] for key, value in obs.items()} if isinstance(obs, dict) else obs[index]


def stack(items: list[Observations]) -> Observations:
    """``np.stack`` of single observations, key by key for dicts."""
    if isinstance(items[0], dict):
        return {key: np.stack([item[key] for item in items]) for key in items[0]}  # type: ignore[index]
    return np.stack(items)  # type: ignore[arg-type]


def concatenate(batches: list[Observations]) -> Observations:
    """``np.concatenate`` of batches, key by key for dicts."""
    if isinstance(batches[0], dict):
        return {key: np.concatenate([batch[key] for batch in batches]) for key in batches[0]}  # type: ignore[index]
    return np.concatenate(batches)  # type: ignore[arg-type]


def flatten_rows(obs: Observations, space: spaces.Space) -> Observations:
    """Rows of ``(..., *obs_shape)`` (e.g. buffer rows of n_envs) as one batch ``(n, *obs_shape)``."""
    if isinstance(obs, dict):
        assert isinstance(space, spaces.Dict)
        return {key: np.asarray(value).reshape(-1, *space[key].shape) for key, value in obs.items()}  # type: ignore[misc]
    return np.asarray(obs).reshape(-1, *space.shape)  # type: ignore[misc]


def in_rows(obs: Observations, rows: tuple[int, ...], space: spaces.Space) -> Observations:
    """A flat batch ``(N, *shape)`` as ``(*rows, *shape)``, per key for a Dict space (``N`` = the product of ``rows``)."""
    if isinstance(space, spaces.Dict):
        assert isinstance(obs, dict), f"a Dict observation space needs a dict of arrays, got {type(obs).__name__}"
        return {key: np.asarray(obs[key]).reshape(*rows, *space[key].shape) for key in space.spaces}  # type: ignore[misc]
    return np.asarray(obs).reshape(*rows, *space.shape)  # type: ignore[misc]


def to_tensor(obs: Observations, device: th.device | str) -> th.Tensor | dict[str, th.Tensor]:
    """Float tensors on ``device`` (SB3's ``obs_as_tensor``)."""
    tensor = obs_as_tensor(obs, th.device(device))  # type: ignore[arg-type]
    return {key: value.float() for key, value in tensor.items()} if isinstance(tensor, dict) else tensor.float()


def is_single(obs: Any, space: spaces.Space) -> bool:
    """Whether ``obs`` is one observation of ``space`` rather than a batch."""
    if isinstance(space, spaces.Dict):
        return all(np.asarray(obs[key]).shape == space[key].shape for key in space.spaces)
    return np.asarray(obs).shape == space.shape


def first_nonfinite(obs: Observations) -> tuple[int, str | None] | None:
    """
    ``(row, key)`` of the first observation of a batch that holds NaN or inf (``key`` None for an array), else None.
    Only float arrays are looked at: an integer one (an image) is always finite.
    """
    for key, value in obs.items() if isinstance(obs, dict) else [(None, obs)]:
        array = np.asarray(value)
        if np.issubdtype(array.dtype, np.inexact):
            bad = ~np.isfinite(array).all(axis=tuple(range(1, array.ndim)))
            if bad.any():
                return int(np.argmax(bad)), key
    return None
