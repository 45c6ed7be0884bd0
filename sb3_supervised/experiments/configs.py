"""The experiments: environment, budget, hyperparameters and the rows compared on it.

The rows are data: a table per kind of experiment, one :class:`Method` per row (its name, class, supervisor,
keywords and label). The rows of retired mechanisms left these tables with the keywords that ran them; their committed
runs are in ``docs/results/archive/`` (its README names the commit that ran each).
"""

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from stable_baselines3 import HerReplayBuffer

from sb3_supervised.experiments.envs import make_panda_pick_and_place, make_panda_push


@dataclass(frozen=True)
class Method:
    """One row of a results table: an algorithm with its supervisor, or a supervisor alone (``algo=None``)."""

    name: str
    label: str
    algo: str | None = "SupervisedDDPG"
    supervisor: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    demonstrations: int = 0  # logged supervisor episodes put in the replay buffer before training (not counted)
    pretrain_steps: int = 0  # then this many steps of behaviour cloning on them (``pretrain_actor``)
    actor_net: tuple[int, ...] | None = None  # the actor's hidden layers, if not the experiment's net (the critics keep it)
    noisy: bool = False  # a supervisor alone (algo=None) with the training's exploration noise on its every action
    normalize_obs: bool = False  # the learner's observations standardised by VecNormalize (the supervisor's stay raw)


@dataclass(frozen=True)
class Experiment:
    name: str
    env_id: str
    episodes: int
    success: float  # a "landing" / "solved" episode returns more than this
    target: float  # "episodes until the 20-episode mean first reaches" this
    failure: str
    hyperparams: dict[str, Any]
    methods: dict[str, Method]
    groups: dict[str, list[str]]
    default_methods: list[str]
    net: tuple[int, ...] = (64, 64)
    policy: str = "MlpPolicy"
    make_env: Callable[[], gym.Env] | None = None  # instead of gym.make(env_id): wrappers, registration
    goal: bool = False  # a goal task: reports count successes per window, not crashes (report.goal_table)
    # HalfCheetah never terminates; an episode below this after the first FLIP_AFTER is a flip (issue "safe and better")
    flip_below: float | None = None
    eval_episodes: int = 20  # the learner alone after training, deterministic (the arm: 50, as issue "the robot arm" asks)


# a row's supervisor in the tables below: the experiment's good one or its weak one
GOOD, WEAK = "good", "weak"

# residual RL started as Silver et al. start it (experiments/baselines.py, ResidualTD3): the correction at zero, the
# warm-up with the supervisor plus noise, the critic alone for the first 1000 gradient steps
RESIDUAL_START = {"zero_init": True, "zero_warmup": True, "critic_burn_in": 1000}
RESIDUAL_START_LABEL = "correction from 0, critic alone for 1000 steps"
NO_CHECKS = {"supervisor_checks": 0}  # the default as it ran before its 10 episodes of the supervisor alone
NO_CHECKS_LABEL = "without the 10 episodes of the supervisor alone (the default before them)"


def _rows(quality: str, who: str, schedule: dict[str, Any]) -> list[Method]:
    """
    The table of a task with a good and a weak supervisor: ``who`` is GOOD or WEAK (the weak rows' names end in
    ``_weak``), ``quality`` its word in the labels (HalfCheetah's only supervisor is a weak TD3: "weak"), ``schedule``
    the paper's k schedule on the task.
    """
    q, end = quality, "" if who == GOOD else "_weak"
    paper = {"preset": "paper", **schedule}
    return [
        Method(f"{'' if who == GOOD else 'weak_'}supervisor", f"{q} supervisor alone", None, who),
        # the package's default: no keyword but the supervisor (and the task's failure rule)
        Method(f"adaptive{end}", f"default (adaptive), DDPG: {q} supervisor", "SupervisedDDPG", who),
        Method(f"adaptive_td3{end}", f"default (adaptive), TD3: {q} supervisor", "SupervisedTD3", who),
        # one action per state instead of a blend (issue "the robot arm"), and at the default's pace
        Method(f"choice_td3{end}", f"choice, TD3: {q} supervisor", "SupervisedTD3", who, {"preset": "choice"}),
        Method(
            f"paced_choice_td3{end}",
            f"paced choice, TD3: {q} supervisor",
            "SupervisedTD3",
            who,
            {"preset": "choice", "pace_choice": True},
        ),
        # what users would pick instead (sb3_supervised/experiments/baselines.py), on TD3
        Method(f"jsrl{end}", f"JSRL (TD3): {q} supervisor as guide", "JSRLTD3", who),
        Method(f"residual{end}", f"residual RL (TD3) on the {q} supervisor", "ResidualTD3", who),
        Method(
            f"residual_start{end}",
            f"residual RL (TD3) on the {q} supervisor, {RESIDUAL_START_LABEL}",
            "ResidualTD3",
            who,
            RESIDUAL_START,
        ),
        # the paper's preset and schedule
        Method(f"paper{end}", f"paper: {q} supervisor + pioneer", "SupervisedDDPG", who, paper),
        *(
            [
                Method(
                    "paper_no_pioneer",
                    f"paper: {q} supervisor, no pioneer",
                    "SupervisedDDPG",
                    who,
                    paper | {"use_pioneer": False},
                )
            ]
            if who == GOOD
            else []
        ),
    ]


def _no_checks(method: Method) -> Method:
    """A default row as it ran before the checks were the default's: ``<its name>_no_checks``."""
    return _variant(method, "no_checks", NO_CHECKS_LABEL, **NO_CHECKS)


def _variant(method: Method, suffix: str, what: str, **kwargs: Any) -> Method:
    """``method`` with more keywords, named ``<its name>_<suffix>`` and labelled ``<its label>, <what>``."""
    return dataclasses.replace(
        method, name=f"{method.name}_{suffix}", label=f"{method.label}, {what}", kwargs={**method.kwargs, **kwargs}
    )


def _experiment(
    name: str,
    env_id: str,
    episodes: int,
    success: float,
    target: float,
    failure: str,
    hyperparams: dict[str, Any],
    supervisors: dict[str, str],
    schedule: dict[str, Any],
    no_checks: tuple[str, ...],
    quality: str = "good",
    flip_below: float | None = None,
) -> Experiment:
    """
    An experiment with the rows of :func:`_rows` for each of its ``supervisors`` (GOOD, and WEAK if it has one), DDPG
    and TD3 from scratch, and ``<row>_no_checks`` for each row of ``no_checks``.
    """
    rows = [Method("ddpg", "DDPG (no supervisor)", "DDPG"), Method("td3", "TD3 (no supervisor)", "TD3")]
    rows += _rows(quality, GOOD, schedule) + (_rows("weak", WEAK, schedule) if WEAK in supervisors else [])
    methods = {row.name: dataclasses.replace(row, supervisor=supervisors.get(row.supervisor or "")) for row in rows}
    methods |= {f"{row}_no_checks": _no_checks(methods[row]) for row in no_checks}
    paper: list[str] = [
        m for m in ("ddpg", "paper", "paper_no_pioneer", "paper_weak", "supervisor", "weak_supervisor") if m in methods
    ]
    default: list[str] = [
        m for m in ("supervisor", "td3", "adaptive_td3", "weak_supervisor", "adaptive_td3_weak") if m in methods
    ]
    peers = [m for m in methods if m.startswith(("jsrl", "residual"))]
    groups: dict[str, list[str]] = {"reproduce": paper, "default": default, "peers": peers, "all": list(methods)}
    return Experiment(
        name, env_id, episodes, success, target, failure, hyperparams, methods, groups, default, flip_below=flip_below
    )


_MUJOCO = dict(gamma=0.99, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1)


def _lunar(name: str, good: str, weak: str, no_checks: tuple[str, ...], quality: str = "good") -> Experiment:
    """LunarLander: 300 episodes, a crash is a return below 0, the paper's k - 6 % every 4 episodes."""
    hyperparams = dict(gamma=0.98, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1)
    return _experiment(
        name,
        "LunarLanderContinuous-v3",
        300,
        200.0,
        200.0,
        "negative_return",
        hyperparams,
        {GOOD: good, WEAK: weak},
        dict(k_decay=0.06, k_decay_every=4),
        no_checks,
        quality=quality,
    )


# Zoo's DDPG settings for each env (gamma, buffer, noise), with 64x64 nets instead of the zoo's
# 400x300 so that a 300-episode run fits in minutes on 2 CPU cores, and learning from step 1000.
EXPERIMENTS: dict[str, Experiment] = {
    "lunar": _lunar(
        "lunar",
        "builtin:lunar_lander",
        "builtin:lunar_lander_weak",
        ("adaptive_td3_weak", "adaptive_td3", "adaptive_weak", "adaptive"),
    ),
    # the paper's own kind of supervisor: SB3 DDPG networks of the learner's structure (64 x 64),
    # made by scripts/train_lunar_lander_supervisors.py; same task, budget and schedule as "lunar"
    "lunar_net": _lunar(
        "lunar_net", "builtin:lunar_lander_ddpg", "builtin:lunar_lander_ddpg_weak", ("adaptive_td3_weak", "adaptive_weak")
    ),
    # supervisors of the held-out kinds, written after the rule (a check that it is not tuned to the two above):
    # one wrong in part of the state space (28 % crashes alone), one weak in another way (23 %)
    "lunar_check": _lunar(
        "lunar_check",
        "builtin:lunar_lander_partial",
        "builtin:lunar_lander_soft",
        ("adaptive_td3_weak", "adaptive_td3", "adaptive"),
        "partly wrong",
    ),
    "pendulum": _experiment(
        "pendulum",
        "InvertedPendulum-v5",
        250,
        950.0,
        950.0,
        "terminated",
        _MUJOCO,
        {GOOD: "builtin:inverted_pendulum", WEAK: "builtin:inverted_pendulum_weak"},
        dict(k_decay=0.10, k_decay_every=5),
        ("adaptive_td3_weak", "adaptive_td3"),
    ),
    "cheetah": _experiment(
        "cheetah",
        "HalfCheetah-v5",
        300,
        4800.0,
        4800.0,
        "terminated",
        {**_MUJOCO, "gamma": 0.98},
        {GOOD: "builtin:half_cheetah_weak"},
        dict(k_decay=0.10, k_decay_every=5),
        ("adaptive_td3",),
        quality="weak",
        flip_below=2000.0,
    ),
    "reacher": _experiment(
        "reacher",
        "Reacher-v5",
        350,
        -3.75,
        -3.75,
        "terminated",
        {**_MUJOCO, "gamma": 0.98},
        {GOOD: "builtin:reacher"},
        dict(k_decay=0.06, k_decay_every=4),
        ("adaptive_td3",),
    ),
}

# Rows of one task. The no-worse gate's window: in the first 50 episodes the default crashed 21 and 14 times with the weak
# heuristic (seeds 0 and 2), the heuristic alone 8: about 40 % against its 20 %, which 10 episodes cannot tell (4 of 10
# at 20 %: tail 0.12), and 35 can (13 of 35: 0.014). The same rule over the last 30 episodes, as a row
EXPERIMENTS["lunar"].methods["adaptive_td3_weak_w30"] = _variant(
    EXPERIMENTS["lunar"].methods["adaptive_td3_weak"],
    "w30",
    "the no-worse gate over 30 episodes",
    k_target_window=30,
    **NO_CHECKS,
)
# InvertedPendulum's weak PD falls in every episode it leads, so the falls count the episodes before the learner holds the
# pole alone: a probe of whether faster learning, not who acts, is what the <= 40 target needs
EXPERIMENTS["pendulum"].methods["adaptive_td3_weak_g2"] = _variant(
    EXPERIMENTS["pendulum"].methods["adaptive_td3_weak"], "g2", "2 gradient steps per env step", gradient_steps=2, **NO_CHECKS
)


for _experiment_rows in (EXPERIMENTS["lunar"], EXPERIMENTS["pendulum"]):
    _experiment_rows.groups["all"] = list(_experiment_rows.methods)


# A robot arm with goal-conditioned Dict observations (issue: every SB3 workflow). The zoo's Panda
# settings (gamma 0.95, HER "future" with 4 goals) with a 128 x 128 net instead of 512 x 512 x 512.
# A success ends the episode with return -(steps before it), a miss returns -50: "landed" is success.
_PANDA_HER = dict(n_sampled_goal=4, goal_selection_strategy="future")
_PANDA_HYPERPARAMS = dict(
    gamma=0.95,
    buffer_size=200_000,
    learning_starts=1_000,
    learning_rate=1e-3,
    noise_std=0.1,
    replay_buffer_class=HerReplayBuffer,
    replay_buffer_kwargs=_PANDA_HER,
)
DEEP = (256, 256, 256)  # a deeper actor (the critics keep 128 x 128): its clone of the push reaches 90 %, 128 x 128 50 %


def _arm_rows(controller: str, what: str) -> list[Method]:
    """
    The arm's table (``what`` names the scripted ``controller``: push, pick): the controller alone, TD3 / SAC + HER
    from scratch, the peers, the default, the choice preset, and the choice's hold (the controller alone while the
    learner's episodes go worse) on the way to the zoo's entry, ``arm_recipe``.
    """
    choice = {"preset": "choice"}
    hold = {**choice, "release_margin": 2.0, "check_learner": float("inf")}
    hold_label = f"choice, base margin 2, the {what} alone while the learner's episodes go worse"
    # λ = 100, then 2 or 4 gradient steps per env step with the actor updated at each (SB3's gradient_steps, policy_delay)
    il100, deep_label = {**hold, "imitation_coef": 100.0}, f"{hold_label}, actor 256x256x256"
    steps2 = {**il100, "gradient_steps": 2, "policy_delay": 1}
    steps4 = {**il100, "gradient_steps": 4, "policy_delay": 1}
    steps_label = "λ = 100, {} gradient steps per env step, actor updated at each"
    # the 2-step hold with 4 cloning steps of the actor alone per gradient step, learning from step 100, paced at k_decay
    # 0.02 (a surely-better state is the learner's with chance 1 - k max(trust, k)): the zoo's entry before
    fit4 = {**steps2, "imitation_steps": 4}
    paced = {**fit4, "learning_starts": 100, "pace_choice": True, "k_decay": 0.02}
    paced_label = (
        f"{deep_label}, {steps_label.format(2)}, 4 cloning steps per gradient step, learning from step 100, paced choice, "
        "k_decay 0.02"
    )
    # the cloning steps on the episodes' own goals (the critic's batches and the imitation term keep HER's relabelling)
    own_goals = {"replay_buffer_kwargs": {**_PANDA_HER, "imitation_her_ratio": 0.0}}
    return [
        Method("supervisor", f"scripted {what} alone", None, controller),
        # the training's exploration noise on the controller's every action: what the noise alone costs a hand-over
        Method("supervisor_noise", f"scripted {what} alone, with the training's noise", None, controller, noisy=True),
        Method("td3_her", "TD3 + HER (no supervisor)", "TD3"),
        Method("sac_her", "SAC + HER (no supervisor)", "SAC"),
        Method("jsrl", f"JSRL (TD3 + HER): scripted {what} as guide", "JSRLTD3", controller),
        Method("residual", f"residual RL (TD3 + HER) on the scripted {what}", "ResidualTD3", controller),
        # the package default as a user gets it: its own schedule (k every 2 episodes)
        Method(
            "adaptive_td3",
            f"default (adaptive) on TD3 + HER: scripted {what}",
            "SupervisedTD3",
            controller,
            {"preset": "adaptive"},
        ),
        Method(
            "adaptive_td3_no_checks",
            f"default (adaptive) on TD3 + HER: scripted {what}, {NO_CHECKS_LABEL}",
            "SupervisedTD3",
            controller,
            {"preset": "adaptive", **NO_CHECKS},
        ),
        Method(
            "paper_td3",
            f"paper on TD3 + HER: scripted {what}",
            "SupervisedTD3",
            controller,
            {"preset": "paper", "k_decay": 0.06, "k_decay_every": 8},
        ),
        # one action per state (issue "the robot arm"); paced; with a fixed base margin; without the learner's record
        Method(
            "choice_td3", f"choice (one action per state) on TD3 + HER: scripted {what}", "SupervisedTD3", controller, choice
        ),
        Method(
            "paced_choice_td3",
            f"paced choice on TD3 + HER: scripted {what}",
            "SupervisedTD3",
            controller,
            {**choice, "pace_choice": True},
        ),
        Method(
            "choice_margin2",
            f"choice, base margin 2: scripted {what}",
            "SupervisedTD3",
            controller,
            {**choice, "release_margin": 2.0},
        ),
        Method(
            "choice_no_record",
            f"choice without the learner's record: scripted {what}",
            "SupervisedTD3",
            controller,
            {**choice, "check_learner": False},
        ),
        *(
            Method(
                f"choice_no_record_margin{m:g}",
                f"choice without the learner's record, margin {m}: scripted {what}",
                "SupervisedTD3",
                controller,
                {**choice, "release_margin": m, "check_learner": False},
            )
            for m in (1.0, 2.0)
        ),
        # the hold: the controller alone while the learner's episodes go worse
        Method(
            "choice_hold",
            f"choice, the {what} alone while the learner's episodes go worse",
            "SupervisedTD3",
            controller,
            {**choice, "check_learner": float("inf")},
        ),
        Method("hold", hold_label, "SupervisedTD3", controller, hold),
        Method("hold_imitation10", f"{hold_label}, λ = 10", "SupervisedTD3", controller, {**hold, "imitation_coef": 10.0}),
        Method("hold_imitation100", f"{hold_label}, λ = 100", "SupervisedTD3", controller, il100),
        Method("hold_2steps", f"{hold_label}, {steps_label.format(2)}", "SupervisedTD3", controller, steps2),
        Method("hold_4steps", f"{hold_label}, {steps_label.format(4)}", "SupervisedTD3", controller, steps4),
        Method(
            "hold_2steps_fit2",
            f"{hold_label}, {steps_label.format(2)}, 2 cloning steps per gradient step",
            "SupervisedTD3",
            controller,
            {**steps2, "imitation_steps": 2},
        ),
        # the same with the deeper actor
        Method("hold_deep", deep_label, "SupervisedTD3", controller, hold, actor_net=DEEP),
        Method(
            "hold_deep_imitation10",
            f"{deep_label}, λ = 10",
            "SupervisedTD3",
            controller,
            {**hold, "imitation_coef": 10.0},
            actor_net=DEEP,
        ),
        Method("hold_deep_imitation100", f"{deep_label}, λ = 100", "SupervisedTD3", controller, il100, actor_net=DEEP),
        Method(
            "hold_deep_2steps", f"{deep_label}, {steps_label.format(2)}", "SupervisedTD3", controller, steps2, actor_net=DEEP
        ),
        Method(
            "hold_deep_4steps", f"{deep_label}, {steps_label.format(4)}", "SupervisedTD3", controller, steps4, actor_net=DEEP
        ),
        Method(
            "hold_deep_2steps_fit4",
            f"{deep_label}, {steps_label.format(2)}, 4 cloning steps per gradient step",
            "SupervisedTD3",
            controller,
            fit4,
            actor_net=DEEP,
        ),
        Method(
            "hold_deep_2steps_fit4_early",
            f"{deep_label}, {steps_label.format(2)}, 4 cloning steps per gradient step, learning from step 100",
            "SupervisedTD3",
            controller,
            {**fit4, "learning_starts": 100},
            actor_net=DEEP,
        ),
        Method(
            "hold_deep_2steps_early",
            f"{deep_label}, {steps_label.format(2)}, learning from step 100",
            "SupervisedTD3",
            controller,
            {**steps2, "learning_starts": 100},
            actor_net=DEEP,
        ),
        # paced: the zoo's entry before; every 10th episode the learner's alone (the pick's entry); standardised
        # observations (VecNormalize) and the cloning steps on the episodes' own goals: the push's entry
        Method("arm_paced", paced_label, "SupervisedTD3", controller, paced, actor_net=DEEP),
        Method(
            "arm_paced_learner10",
            f"{paced_label}, the learner alone every 10th episode",
            "SupervisedTD3",
            controller,
            {**paced, "learner_alone_every": 10},
            actor_net=DEEP,
        ),
        Method(
            "arm_paced_norm",
            f"{paced_label}, observations standardised (VecNormalize)",
            "SupervisedTD3",
            controller,
            paced,
            actor_net=DEEP,
            normalize_obs=True,
        ),
        Method(
            "arm_paced_own_goals",
            f"{paced_label}, cloning steps on the episodes' own goals",
            "SupervisedTD3",
            controller,
            {**paced, **own_goals},
            actor_net=DEEP,
        ),
        Method(
            "arm_recipe",
            f"{paced_label}, observations standardised, cloning steps on the episodes' own goals",
            "SupervisedTD3",
            controller,
            {**paced, **own_goals},
            actor_net=DEEP,
            normalize_obs=True,
        ),
    ]


def _arm(name: str, env_id: str, make_env: Callable[[], gym.Env], controller: str, what: str) -> Experiment:
    """A panda-gym task: 600 episodes, success ends an episode (return above -49.5), a cube off the table is a failure."""
    methods = {method.name: method for method in _arm_rows(controller, what)}
    everything = list(methods)
    return Experiment(
        name,
        env_id,
        600,
        -49.5,
        -30.0,
        "cost",
        _PANDA_HYPERPARAMS,
        methods,
        {"all": everything, "her": everything},
        everything,
        net=(128, 128),
        policy="MultiInputPolicy",
        make_env=make_env,
        goal=True,
        eval_episodes=50,
    )


EXPERIMENTS["panda"] = _arm("panda", "PandaPush-v3", make_panda_push, "builtin:panda_push", "push")
# the second arm task (issue "the robot arm": a check that the method is not tuned to one push): the scripted pick,
# the same settings, rows and budget
EXPERIMENTS["panda_pick"] = _arm(
    "panda_pick", "PandaPickAndPlace-v3", make_panda_pick_and_place, "builtin:panda_pick_and_place", "pick"
)
