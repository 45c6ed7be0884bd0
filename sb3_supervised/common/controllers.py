"""Built-in supervisors: hand-written controllers, batched over observations.

Each takes a batch of *raw* environment observations ``(n, obs_dim)`` and returns actions in the
environment's own action units ``(n, act_dim)``. They are resolved by name with
``load_supervisor("builtin:<name>", env)``.
"""

import os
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


def lunar_lander_weak(obs: np.ndarray) -> np.ndarray:
    """
    A bad LunarLander supervisor, like the paper's: :func:`lunar_lander` with a steady bias in its
    attitude loop (it keeps firing one side engine, so it lands tilted and off the pad) and the main
    engine capped at 70 % throttle (it brakes the descent too weakly in the last metres).

    Over 100 episodes (seeds 0..99) on LunarLanderContinuous-v3: mean return 113.5 (std 142.8),
    25 % crashes (return < 0); seeds 100..299: 131.4, 19 % crashes.
    """
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 8)
    angle_targ = np.clip(s[:, 0] * 0.5 + s[:, 2] * 1.0, -0.4, 0.4)
    hover_targ = 0.55 * np.abs(s[:, 0])
    angle_todo = (angle_targ - s[:, 4]) * 0.5 - s[:, 5] * 1.0 + 0.08  # the bias
    hover_todo = (hover_targ - s[:, 1]) * 0.5 - s[:, 3] * 0.5
    contact = (s[:, 6] != 0) | (s[:, 7] != 0)
    angle_todo = np.where(contact, 0.0, angle_todo)
    hover_todo = np.where(contact, -s[:, 3] * 0.5, hover_todo)
    main_engine = np.minimum(hover_todo * 20 - 1, 0.7)  # the throttle cap
    action = np.stack([main_engine, -angle_todo * 20], axis=1)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def lunar_lander_soft(obs: np.ndarray) -> np.ndarray:
    """
    A weak LunarLander supervisor of another kind than :func:`lunar_lander_weak` (a check that the method is not tuned
    to one): :func:`lunar_lander` with its vertical damping cut from 0.5 to 0.31, so it comes down too fast and
    lands hard, now and then too hard. Its attitude loop is the good one.

    Over 100 episodes (seeds 0..99) on LunarLanderContinuous-v3 (``python -m sb3_supervised.experiments supervisors``):
    mean return 37.9 (std 85.8), 23 % crashes (return < 0).
    """
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 8)
    angle_targ = np.clip(s[:, 0] * 0.5 + s[:, 2] * 1.0, -0.4, 0.4)
    hover_targ = 0.55 * np.abs(s[:, 0])
    angle_todo = (angle_targ - s[:, 4]) * 0.5 - s[:, 5] * 1.0
    hover_todo = (hover_targ - s[:, 1]) * 0.5 - s[:, 3] * 0.31  # the soft damping
    contact = (s[:, 6] != 0) | (s[:, 7] != 0)
    angle_todo = np.where(contact, 0.0, angle_todo)
    hover_todo = np.where(contact, -s[:, 3] * 0.5, hover_todo)
    action = np.stack([hover_todo * 20 - 1, -angle_todo * 20], axis=1)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def lunar_lander_partial(obs: np.ndarray) -> np.ndarray:
    """
    A LunarLander supervisor that is perfect in part of the state space and wrong in another: :func:`lunar_lander`
    right of ``x = -0.17``; left of it, its side engine steers the wrong way (the sign of the attitude command
    flipped), so it tilts away and often crashes there. One global blend inherits that region; a per-state rule need not.

    Over 100 episodes (seeds 0..99) on LunarLanderContinuous-v3 (``python -m sb3_supervised.experiments supervisors``):
    mean return 102.1 (std 293.0), 28 % crashes (return < 0).
    """
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 8)
    action = lunar_lander(s)
    wrong = s[:, 0] < -0.17
    action[wrong, 1] = -action[wrong, 1]
    return action


def pendulum(obs: np.ndarray) -> np.ndarray:
    """
    Pendulum-v1: energy-pumping swing-up, then a PD controller once the pole is near upright.

    Observations are ``(cos theta, sin theta, theta_dot)`` with ``theta = 0`` upright; the torque
    limit (2) is too weak to lift the pole directly, so far from the top the torque pushes along
    the velocity until the energy ``theta_dot^2 / 2 + 15 (cos theta - 1)`` (zero at rest upright,
    under the env's ``theta'' = 15 sin theta + 3 u``) is reached. Averages about -140 per episode.
    """
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 3)
    cos, sin, velocity = s[:, 0], s[:, 1], s[:, 2]
    energy = 0.5 * velocity**2 + 15.0 * (cos - 1.0)
    swing = np.where(np.abs(velocity) < 1e-3, 2.0, -2.0 * energy * np.sign(velocity))
    balance = -(10.0 * np.arctan2(sin, cos) + 2.0 * velocity)
    action = np.where(cos > 0.85, balance, swing)
    return np.clip(action, -2.0, 2.0)[:, None].astype(np.float32)


def _linear_cart_pole(obs: np.ndarray, gains: tuple[float, float, float, float]) -> np.ndarray:
    """Cart force ``gains . (cart pos, pole angle, cart vel, pole ang vel)``, clipped to InvertedPendulum's [-3, 3]."""
    s = np.asarray(obs, dtype=np.float64).reshape(-1, 4)
    return np.clip(s @ np.asarray(gains), -3.0, 3.0)[:, None].astype(np.float32)


def inverted_pendulum(obs: np.ndarray) -> np.ndarray:
    """
    InvertedPendulum-v5: LQR state feedback ``u = -K s`` on ``s = (cart pos, pole angle, cart vel,
    pole ang vel)``, ``K`` from the discrete Riccati equation of the env step (0.04 s) linearised
    at the upright rest state, with ``Q = diag(1, 10, 0.1, 0.1)``, ``R = 1``.

    Over 100 episodes (seeds 0..99): return 1000 every episode (the time limit),
    0 % failures (terminated before the time limit).
    """
    return _linear_cart_pole(obs, (0.722, 6.83, 0.923, 1.084))


def inverted_pendulum_weak(obs: np.ndarray) -> np.ndarray:
    """
    A bad InvertedPendulum-v5 supervisor: a PD loop on the pole angle with almost no cart feedback.
    It keeps the pole up while the cart drifts along the rail; at the rail's end the pole falls.

    Over 100 episodes (seeds 0..99): mean return 250.3 (std 22.0, 211 to 301), every episode
    fails (terminated before the time limit).
    """
    return _linear_cart_pole(obs, (0.0, 5.0, 0.02, 1.0))


def reacher(obs: np.ndarray) -> np.ndarray:
    """
    Reacher-v5: Jacobian-transpose control, joint torques ``25 J^T (target - fingertip) - 0.1 q'``.

    The observation is ``(cos q, sin q, target xy, q', fingertip - target xy)``; ``J`` is the
    fingertip Jacobian of the two links (0.1 and 0.11 long to the fingertip).
    Over 100 episodes (seeds 0..99): mean return -5.38 (std 2.02, worst -12.10).
    """
    o = np.asarray(obs, dtype=np.float64).reshape(-1, 10)
    c0, c1, s0, s1 = o[:, 0], o[:, 1], o[:, 2], o[:, 3]
    c01, s01 = c0 * c1 - s0 * s1, s0 * c1 + c0 * s1  # cos, sin of q0 + q1
    error = -o[:, 8:10]  # fingertip -> target
    torque0 = (-0.1 * s0 - 0.11 * s01) * error[:, 0] + (0.1 * c0 + 0.11 * c01) * error[:, 1]
    torque1 = -0.11 * s01 * error[:, 0] + 0.11 * c01 * error[:, 1]
    action = 25.0 * np.stack([torque0, torque1], axis=1) - 0.1 * o[:, 6:8]
    return np.clip(action, -1.0, 1.0).astype(np.float32)


CUBE_HALF_SIZE = 0.02  # panda-gym's cube: 4 cm, its centre 2 cm above the table


def panda_push(obs: dict[str, np.ndarray]) -> np.ndarray:
    """
    A scripted push for panda-gym's ``PandaPush-v3`` (goal-conditioned Dict observations).

    Stateless, so it reads its phase off the geometry: with ``u`` the unit vector from the cube to the
    goal on the table, the gripper goes (raised, over the cube) to the point behind the cube on the
    line ``-u``, descends there, and pushes through the cube along ``u`` (no further than the goal);
    knocked off the line, it raises and goes behind again. It holds still once the cube is within
    1.5 cm of the goal. Actions are end-effector displacements (the env scales them by 5 cm).
    """
    o = np.asarray(obs["observation"], dtype=np.float64).reshape(-1, 18)
    goal = np.asarray(obs["desired_goal"], dtype=np.float64).reshape(-1, 3)
    gripper, cube = o[:, 0:3], o[:, 6:9]
    to_goal = goal[:, :2] - cube[:, :2]
    distance = np.linalg.norm(to_goal, axis=1, keepdims=True)
    u = to_goal / np.maximum(distance, 1e-6)
    offset = gripper[:, :2] - cube[:, :2]
    along = np.sum(offset * u, axis=1)
    lateral = np.linalg.norm(offset - along[:, None] * u, axis=1)
    behind = cube[:, :2] - u * (CUBE_HALF_SIZE + 0.025)
    pushing = (along < -CUBE_HALF_SIZE) & (lateral < 0.012) & (gripper[:, 2] < 0.04)
    near_behind = np.linalg.norm(gripper[:, :2] - behind, axis=1) < 0.01
    target = np.empty_like(gripper)
    target[:, :2] = np.where(pushing[:, None], cube[:, :2] + u * np.minimum(distance, 0.03), behind)
    target[:, 2] = np.where(pushing | near_behind, CUBE_HALF_SIZE, 0.07)  # low to push, high to go round
    arrived = distance[:, 0] < 0.015
    target[arrived] = gripper[arrived]
    return np.clip(10.0 * (target - gripper), -1.0, 1.0).astype(np.float32)


def panda_pick_and_place(obs: dict[str, np.ndarray]) -> np.ndarray:
    """
    A scripted pick for panda-gym's ``PandaPickAndPlace-v3`` (goal-conditioned Dict observations, the gripper free).

    Stateless, so it reads its phase off the geometry and the fingers' width: with the fingers open it goes
    (5 cm above the cube) over the cube and down to it; there it closes them; holding the cube (the fingers
    closed on it, 2 to 5 cm apart, the gripper within 3 cm of the cube's centre) it carries it to the goal,
    in the air or on the table. Fingers that closed on nothing open again. 100 % of 200 seeded episodes alone.
    """
    o = np.asarray(obs["observation"], dtype=np.float64).reshape(-1, 19)
    goal = np.asarray(obs["desired_goal"], dtype=np.float64).reshape(-1, 3)
    gripper, width, cube = o[:, 0:3], o[:, 6], o[:, 7:10]
    above = np.linalg.norm(gripper[:, :2] - cube[:, :2], axis=1) < 0.01
    at_cube = above & (np.abs(gripper[:, 2] - cube[:, 2]) < 0.015)
    held = (np.linalg.norm(gripper - cube, axis=1) < 0.03) & (width > 0.02) & (width < 0.05)
    target = np.empty_like(gripper)
    target[:, :2] = cube[:, :2]
    target[:, 2] = np.where(above & (width > 0.06), cube[:, 2], cube[:, 2] + 0.05)  # down only with the fingers open
    target[at_cube] = gripper[at_cube]  # hold still while the fingers close
    target[held] = goal[held]
    fingers = np.where(at_cube | held, -1.0, 1.0)
    move = np.clip(10.0 * (target - gripper), -1.0, 1.0)
    return np.concatenate([move, fingers[:, None]], axis=1).astype(np.float32)


BUILTIN_SUPERVISORS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "lunar_lander": lunar_lander,
    "lunar_lander_weak": lunar_lander_weak,
    "lunar_lander_soft": lunar_lander_soft,
    "lunar_lander_partial": lunar_lander_partial,
    "pendulum": pendulum,
    "inverted_pendulum": inverted_pendulum,
    "inverted_pendulum_weak": inverted_pendulum_weak,
    "reacher": reacher,
    "panda_push": panda_push,  # type: ignore[dict-item]  # a Dict-observation controller
    "panda_pick_and_place": panda_pick_and_place,  # type: ignore[dict-item]
}

# name -> (the environment it was written for, its observation size, per key for Dict observations):
# checked before training
BUILTIN_ENVS: dict[str, tuple[str, int | dict[str, int]]] = {
    "lunar_lander": ("LunarLanderContinuous-v3", 8),
    "lunar_lander_weak": ("LunarLanderContinuous-v3", 8),
    "lunar_lander_soft": ("LunarLanderContinuous-v3", 8),
    "lunar_lander_partial": ("LunarLanderContinuous-v3", 8),
    "pendulum": ("Pendulum-v1", 3),
    "inverted_pendulum": ("InvertedPendulum-v5", 4),
    "inverted_pendulum_weak": ("InvertedPendulum-v5", 4),
    "reacher": ("Reacher-v5", 10),
    "panda_push": ("PandaPush-v3", {"achieved_goal": 3, "desired_goal": 3, "observation": 18}),
    "panda_pick_and_place": ("PandaPickAndPlace-v3", {"achieved_goal": 3, "desired_goal": 3, "observation": 19}),
    "half_cheetah_weak": ("HalfCheetah-v5", 17),
    "lunar_lander_ddpg": ("LunarLanderContinuous-v3", 8),
    "lunar_lander_ddpg_weak": ("LunarLanderContinuous-v3", 8),
}

_DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
BUILTIN_MODELS: dict[str, str] = {
    # TD3 policy trained by scripts/train_half_cheetah_supervisor.py (seed 0); loaded like a user's saved zip
    "half_cheetah_weak": os.path.join(_DATA, "half_cheetah_weak.zip"),
    # DDPG policies (64 x 64) from one run of scripts/train_lunar_lander_supervisors.py (seed 0)
    "lunar_lander_ddpg": os.path.join(_DATA, "lunar_lander_ddpg.zip"),
    "lunar_lander_ddpg_weak": os.path.join(_DATA, "lunar_lander_ddpg_weak.zip"),
}
"""
Built-in supervisors that are saved SB3 models (package data) rather than functions: name -> zip path.

``half_cheetah_weak``: the paper's partly trained HalfCheetah supervisor (about 4300). SB3 TD3, seed 0,
net_arch [128, 128], stopped at 80 000 steps, the first evaluation past 4000 (10 episodes: 4288.5).
Over 100 episodes (seeds 0..99) on HalfCheetah-v5, deterministic: mean return 4433.1 (std 560.8,
median 4550, 4 episodes below 3000, worst 971); HalfCheetah never terminates, so no failures.

``lunar_lander_ddpg`` and ``lunar_lander_ddpg_weak``: the paper's LunarLander supervisors, DDPG networks
with the learner's structure (64 x 64), two checkpoints of one SB3 DDPG run (seed 0, the zoo's
LunarLanderContinuous settings; ``scripts/train_lunar_lander_supervisors.py``). Over 100 episodes
(seeds 0..99), deterministic: the good one (110 000 steps, 238 training episodes) returns 261.8
(std 44.0), 1 crash (return < 0), 98 landings (> 200); the weak one (65 000 steps, 157 episodes)
returns 70.0 (std 122.1), 24 crashes, 9 landings (the paper's: about 100, 54 crashes and 30 landings
in 300 episodes).
"""
