"""Logged transitions (e.g. the supervisor's own episodes) put in the replay buffer before ``learn()``.

SB3's buffers hold one column per env and fill a row of every column at a time; n-step returns and
HER read a column as one env's stream of episodes. So each logged episode must sit whole, in order,
in one column: :func:`episode_columns` deals the episodes to the columns.
"""

from itertools import pairwise

import numpy as np


def episode_bounds(done: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each episode in a flat log; a last episode without its end is one too."""
    ends = [int(i) + 1 for i in np.flatnonzero(done)]
    if not ends or ends[-1] != len(done):
        ends.append(len(done))
    return list(pairwise([0, *ends]))


def episode_columns(done: np.ndarray, n_envs: int) -> np.ndarray:
    """
    The transition index at each buffer row and env column, ``(rows, n_envs)``: every episode whole and
    in order in one column, dealt in the logged order to the column filled least so far (round robin for
    episodes of one length). An unfinished last episode stays last in its column.

    :param done: ``(N,)``: where each logged episode ends (terminated or truncated)
    :param n_envs: the buffer's env columns
    :raises ValueError: when the episodes cannot fill the columns to one length without cutting one
    """
    bounds = episode_bounds(np.asarray(done, dtype=bool))
    columns: list[list[int]] = [[] for _ in range(n_envs)]
    for start, stop in bounds:
        min(columns, key=len).extend(range(start, stop))  # min() takes the first of equal columns
    lengths = [len(column) for column in columns]
    if len(set(lengths)) > 1:
        raise ValueError(
            f"prefill_replay_buffer keeps each logged episode whole in one of the buffer's {n_envs} env columns "
            f"(n-step returns and HER read a column as one env's episodes), and the columns must end equally long: "
            f"the {len(bounds)} episodes of lengths {[stop - start for start, stop in bounds]} fill them to {lengths}. "
            f"Pass episodes that split evenly over {n_envs} envs (e.g. a multiple of {n_envs} episodes of one length), "
            "or prefill a model built on one env"
        )
    return np.array(columns, dtype=np.int64).T.reshape(-1, n_envs)
