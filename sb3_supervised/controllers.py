"""Built-in supervisors: hand-written controllers, batched over observations.

Each takes a batch of *raw* environment observations ``(n, obs_dim)`` and returns actions in the
environment's own action units ``(n, act_dim)``. They are resolved by name with
``load_supervisor("builtin:<name>", env)``.
"""

from collections.abc import Callable

import numpy as np


def lunar_lander(obs: np.ndarray) -> np.ndarray:
    """
    Gymnasium's ``lunar_lander.heuristic`` (continuous branch), vectorised over a batch.

    Same arithmetic as the reference, so actions match it to float precision.
    On LunarLanderContinuous-v3 it averages about 280 with rare crashes.
    """
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 8)
    angle_targ = np.clip(s[:, 0] * 0.5 + s[:, 2] * 1.0, -0.4, 0.4)  # point towards the centre
    hover_targ = 0.55 * np.abs(s[:, 0])  # target height grows with the horizontal offset
    angle_todo = (angle_targ - s[:, 4]) * 0.5 - s[:, 5] * 1.0
    hover_todo = (hover_targ - s[:, 1]) * 0.5 - s[:, 3] * 0.5
    contact = (s[:, 6] != 0) | (s[:, 7] != 0)
    angle_todo = np.where(contact, 0.0, angle_todo)
    hover_todo = np.where(contact, -s[:, 3] * 0.5, hover_todo)  # legs down: only brake the fall
    action = np.stack([hover_todo * 20 - 1, -angle_todo * 20], axis=1)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


BUILTIN_SUPERVISORS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "lunar_lander": lunar_lander,
}
