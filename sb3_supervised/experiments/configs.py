"""The experiments: environment, budget, hyperparameters and the methods compared on it."""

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


# residual RL started as Silver et al. start it (experiments/baselines.py, ResidualTD3): the correction at zero, the
# warm-up with the supervisor plus noise, the critic alone for the first 1000 gradient steps
RESIDUAL_START = {"zero_init": True, "zero_warmup": True, "critic_burn_in": 1000}
RESIDUAL_START_LABEL = "correction from 0, critic alone for 1000 steps"


def _supervised(
    name: str, label: str, supervisor: str, preset: str = "paper", algo: str = "SupervisedDDPG", **kwargs: Any
) -> Method:
    return Method(name, label, algo, supervisor, {"preset": preset, **kwargs})


def _faster(schedule: dict[str, Any]) -> dict[str, Any]:
    """The schedule with k lowered twice as often: the supervisor's share cannot fall below k."""
    return {**schedule, "k_decay_every": max(1, schedule["k_decay_every"] // 2)}


# the per-state arbitration (issue "safe and better", TD3 with 5 critics): name -> (label, keywords over the preset);
# "unsure": who acts where the ensemble is unsure (arbitration_default)
_LEARNER = {"arbitration_default": "learner"}
ARBITRATION_VARIANTS: dict[str, tuple[str, dict[str, Any], bool]] = {  # the bool: k lowered twice as often
    "arbitrated": ("unsure: supervisor", {"arbitration_default": "supervisor"}, False),
    "arbitrated_learner": ("unsure: learner", _LEARNER, False),
    # release of imitation: strict (default, LB > 0), "mean" (mean D > 0), "liberal" (unless the supervisor is surely better)
    "arbitrated_learner_liberal": ("unsure: learner, liberal release", {**_LEARNER, "release_margin": -1.0}, False),
    "arbitrated_learner_fast": ("unsure: learner, k every 2 ep", _LEARNER, True),
    "arbitrated_learner_fast_mean": ("unsure: learner, mean release, k every 2 ep", {**_LEARNER, "release_margin": 0.0}, True),
    "arbitrated_learner_fast_liberal": (
        "unsure: learner, liberal release, k every 2 ep",
        {**_LEARNER, "release_margin": -1.0},
        True,
    ),
    "arbitrated_learner_fast_fade": (
        "unsure: learner, floor fades below k = 0.5, k every 2 ep",
        {**_LEARNER, "imitation_release_k": 0.5},
        True,
    ),
}


def _arbitrated(supervisor: str, quality: str, schedule: dict[str, Any], suffix: str = "") -> list[Method]:
    """``preset="arbitrated"`` on TD3 with 5 critics, one row per entry of ``ARBITRATION_VARIANTS``."""
    methods = []
    for name, (label, kwargs, faster) in ARBITRATION_VARIANTS.items():
        rows_schedule = _faster(schedule) if faster else schedule
        methods.append(
            _supervised(
                name + suffix,
                f"arbitrated ({label}): {quality} supervisor",
                supervisor,
                preset="arbitrated",
                algo="SupervisedTD3",
                **kwargs,
                **rows_schedule,
            )
        )
    return methods


def _methods(good: str, weak: str | None, schedule: dict[str, Any], quality: str = "good") -> dict[str, Method]:
    """``quality`` names the main supervisor in the labels (HalfCheetah's only one is a weak TD3)."""
    methods = [
        Method("ddpg", "DDPG (no supervisor)", "DDPG"),
        Method("td3", "TD3 (no supervisor)", "TD3"),
        Method("supervisor", f"{quality} supervisor alone", None, good),
        # the package's default: no keyword but the supervisor (and the task's failure rule)
        Method("adaptive", f"default (adaptive), DDPG: {quality} supervisor", "SupervisedDDPG", good),
        Method("adaptive_td3", f"default (adaptive), TD3: {quality} supervisor", "SupervisedTD3", good),
        _supervised(
            "adaptive_td3+critic_check",
            f"default, TD3, critic check: {quality} supervisor",
            good,
            preset="adaptive",
            algo="SupervisedTD3",
            k_critic_check=True,
        ),
        # the default with the supervisor's failures counted against the learner's recent ones (common/trust.py)
        _supervised(
            "relative_td3",
            f"default, TD3, trust relative to the learner's failures: {quality} supervisor",
            good,
            preset="adaptive",
            algo="SupervisedTD3",
            adaptive_trust="relative",
        ),
        # one action per state instead of a blend (issue "the robot arm"), on the tasks of the default's table
        _supervised("choice_td3", f"choice, TD3: {quality} supervisor", good, preset="choice", algo="SupervisedTD3"),
        # the choice at the default's pace: a surely better state is the learner's with probability 1 - k max(trust, k)
        _supervised(
            "paced_choice_td3",
            f"paced choice, TD3: {quality} supervisor",
            good,
            preset="choice",
            algo="SupervisedTD3",
            pace_choice=True,
        ),
        # the default's blend weight as each state's chance, unsure states too: the default as whole actions
        _supervised(
            "blend_choice_td3",
            f"blend-paced choice, TD3: {quality} supervisor",
            good,
            preset="choice",
            algo="SupervisedTD3",
            pace_choice="blend",
        ),
        *_arbitrated(good, quality, schedule),
        # what users would pick instead (sb3_supervised/experiments/baselines.py), on TD3
        Method("jsrl", f"JSRL (TD3): {quality} supervisor as guide", "JSRLTD3", good),
        Method("residual", f"residual RL (TD3) on the {quality} supervisor", "ResidualTD3", good),
        Method(
            "residual_start",
            f"residual RL (TD3) on the {quality} supervisor, {RESIDUAL_START_LABEL}",
            "ResidualTD3",
            good,
            RESIDUAL_START,
        ),
        _supervised("paper", f"paper: {quality} supervisor + pioneer", good, **schedule),
        _supervised("paper_no_pioneer", f"paper: {quality} supervisor, no pioneer", good, use_pioneer=False, **schedule),
        _supervised("safe", f"safe default: {quality} supervisor", good, preset="safe", **schedule),
        _supervised(
            "safe+release",
            f"safe default, floor released below k = 0.05: {quality} supervisor",
            good,
            preset="safe",
            imitation_release_k=0.05,
            **schedule,
        ),
        _supervised(
            "safe_no_pioneer",
            f"safe default: {quality} supervisor, no pioneer",
            good,
            preset="safe",
            use_pioneer=False,
            **schedule,
        ),
        # the ablation: the paper preset plus one mechanism at a time
        _supervised("paper+floor", "paper + imitation floor 1", good, imitation_floor=1.0, **schedule),
        _supervised(
            "paper+qfilter", "paper + Q-filtered imitation, floor 1", good, imitation_floor=1.0, q_filter=True, **schedule
        ),
        _supervised("paper+burn_in", "paper + critic burn-in", good, critic_burn_in=2_000, **schedule),
        _supervised("paper+gate", "paper + no-failure gate", good, k_require_no_failure=True, **schedule),
        _supervised("paper+no_worse", "paper + no-worse gate", good, k_require_no_worse=True, **schedule),
        _supervised("paper+critic_check", "paper + critic check", good, k_critic_check=True, **schedule),
        _supervised("paper+fallback", "paper + per-step fallback 0.3", good, fallback_threshold=0.3, **schedule),
        _supervised(
            "paper+qnorm",
            "paper + normalised Q, Q-filtered imitation floor 1",
            good,
            imitation_floor=1.0,
            q_filter=True,
            normalize_q=True,
            **schedule,
        ),
        # what the pioneer is fitted to reproduce (pioneer_target), under the paper's preset
        _supervised(
            "paper+executed", "paper, pioneer fitted to the executed actions", good, pioneer_target="executed", **schedule
        ),
        _supervised(
            "paper+distill", "paper, pioneer fitted to the current blend", good, pioneer_target="current_blend", **schedule
        ),
        _supervised(
            "safe+distill",
            "safe default, pioneer fitted to the current blend",
            good,
            preset="safe",
            pioneer_target="current_blend",
            **schedule,
        ),
        _supervised("paper+td3", "paper on TD3 (twin critics)", good, algo="SupervisedTD3", **schedule),
        _supervised("safe_td3", "safe default on TD3", good, preset="safe", algo="SupervisedTD3", **schedule),
        # the control for the arbitration rows: the same TD3 and schedule, one global k, no ensemble
        _supervised(
            "safe_td3_fast",
            f"safe default on TD3, k every 2 ep: {quality} supervisor",
            good,
            preset="safe",
            algo="SupervisedTD3",
            **_faster(schedule),
        ),
        _supervised(
            "safe+fallback",
            "safe + critic burn-in + fallback 0.3",
            good,
            preset="safe",
            critic_burn_in=2_000,
            fallback_threshold=0.3,
            **schedule,
        ),
    ]
    if weak is not None:
        methods += [
            Method("weak_supervisor", "weak supervisor alone", None, weak),
            Method("adaptive_weak", "default (adaptive), DDPG: weak supervisor", "SupervisedDDPG", weak),
            Method("adaptive_td3_weak", "default (adaptive), TD3: weak supervisor", "SupervisedTD3", weak),
            _supervised(
                "relative_td3_weak",
                "default, TD3, trust relative to the learner's failures: weak supervisor",
                weak,
                preset="adaptive",
                algo="SupervisedTD3",
                adaptive_trust="relative",
            ),
            _supervised("choice_td3_weak", "choice, TD3: weak supervisor", weak, preset="choice", algo="SupervisedTD3"),
            _supervised(
                "paced_choice_td3_weak",
                "paced choice, TD3: weak supervisor",
                weak,
                preset="choice",
                algo="SupervisedTD3",
                pace_choice=True,
            ),
            _supervised(
                "blend_choice_td3_weak",
                "blend-paced choice, TD3: weak supervisor",
                weak,
                preset="choice",
                algo="SupervisedTD3",
                pace_choice="blend",
            ),
            *_arbitrated(weak, "weak", schedule, suffix="_weak"),
            Method("jsrl_weak", "JSRL (TD3): weak supervisor as guide", "JSRLTD3", weak),
            Method("residual_weak", "residual RL (TD3) on the weak supervisor", "ResidualTD3", weak),
            Method(
                "residual_start_weak",
                f"residual RL (TD3) on the weak supervisor, {RESIDUAL_START_LABEL}",
                "ResidualTD3",
                weak,
                RESIDUAL_START,
            ),
            _supervised("paper_weak", "paper: weak supervisor + pioneer", weak, **schedule),
            _supervised("safe_weak", "safe default: weak supervisor", weak, preset="safe", **schedule),
            _supervised(
                "safe_weak+release",
                "safe default, floor released below k = 0.05: weak supervisor",
                weak,
                preset="safe",
                imitation_release_k=0.05,
                **schedule,
            ),
        ]
    return {method.name: method for method in methods}


def _groups(methods: dict[str, Method]) -> dict[str, list[str]]:
    paper: list[str] = [
        m for m in ("ddpg", "paper", "paper_no_pioneer", "paper_weak", "supervisor", "weak_supervisor") if m in methods
    ]
    safe: list[str] = [m for m in ("safe", "safe_no_pioneer", "safe_weak") if m in methods]
    ablation = ["paper"] + [m for m in methods if m.startswith("paper+")] + ["safe", "safe+fallback", "safe_td3"]
    pioneer = ["paper", "paper_no_pioneer", "paper+executed", "paper+distill", "safe", "safe_no_pioneer", "safe+distill"]
    arbitrated = [name + suffix for suffix in ("", "_weak") for name in ARBITRATION_VARIANTS]
    peers: list[str] = [m for m in (*arbitrated, "jsrl", "residual", "jsrl_weak", "residual_weak") if m in methods]
    groups: dict[str, list[str]] = {
        "reproduce": paper,
        "handover": safe,
        "ablation": ablation,
        "peers": peers,
        "pioneer": pioneer,
    }
    return {**groups, "all": list(methods)}


def _experiment(
    name: str,
    env_id: str,
    episodes: int,
    success: float,
    target: float,
    failure: str,
    hyperparams: dict[str, Any],
    good: str,
    weak: str | None,
    schedule: dict[str, Any],
    quality: str = "good",
    flip_below: float | None = None,
) -> Experiment:
    methods = _methods(good, weak, schedule, quality)
    groups = _groups(methods)
    return Experiment(
        name,
        env_id,
        episodes,
        success,
        target,
        failure,
        hyperparams,
        methods,
        groups,
        groups["reproduce"] + groups["handover"],
        flip_below=flip_below,
    )


def _lunar(name: str, good: str, weak: str, quality: str = "good") -> Experiment:
    """LunarLander: 300 episodes, a crash is a return below 0, k - 6 % every 4 episodes."""
    hyperparams = dict(gamma=0.98, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1)
    schedule = dict(k_decay=0.06, k_decay_every=4)
    env_id, episodes, success, target = "LunarLanderContinuous-v3", 300, 200.0, 200.0
    return _experiment(
        name, env_id, episodes, success, target, "negative_return", hyperparams, good, weak, schedule, quality=quality
    )


# Zoo's DDPG settings for each env (gamma, buffer, noise), with 64x64 nets instead of the zoo's
# 400x300 so that a 300-episode run fits in minutes on 2 CPU cores, and learning from step 1000.
EXPERIMENTS: dict[str, Experiment] = {
    "lunar": _lunar("lunar", "builtin:lunar_lander", "builtin:lunar_lander_weak"),
    # the paper's own kind of supervisor: SB3 DDPG networks of the learner's structure (64 x 64),
    # made by scripts/train_lunar_lander_supervisors.py; same task, budget and schedule as "lunar"
    "lunar_net": _lunar("lunar_net", "builtin:lunar_lander_ddpg", "builtin:lunar_lander_ddpg_weak"),
    # supervisors of the held-out kinds, written after the rule (a check that it is not tuned to the two above):
    # one wrong in part of the state space (28 % crashes alone), one weak in another way (23 %)
    "lunar_check": _lunar("lunar_check", "builtin:lunar_lander_partial", "builtin:lunar_lander_soft", "partly wrong"),
    "pendulum": _experiment(
        "pendulum",
        "InvertedPendulum-v5",
        250,
        950.0,
        950.0,
        "terminated",
        dict(gamma=0.99, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1),
        "builtin:inverted_pendulum",
        "builtin:inverted_pendulum_weak",
        dict(k_decay=0.10, k_decay_every=5),
    ),
    "cheetah": _experiment(
        "cheetah",
        "HalfCheetah-v5",
        300,
        4800.0,
        4800.0,
        "terminated",
        dict(gamma=0.98, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1),
        "builtin:half_cheetah_weak",
        None,
        dict(k_decay=0.10, k_decay_every=5),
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
        dict(gamma=0.98, buffer_size=200_000, learning_starts=1_000, learning_rate=1e-3, noise_std=0.1),
        "builtin:reacher",
        None,
        dict(k_decay=0.06, k_decay_every=4),
    ),
}


def _variant(method: Method, suffix: str, what: str, **kwargs: Any) -> Method:
    """``method`` with more keywords, named ``<its name>_<suffix>`` and labelled ``<its label>, <what>``."""
    return dataclasses.replace(
        method, name=f"{method.name}_{suffix}", label=f"{method.label}, {what}", kwargs={**method.kwargs, **kwargs}
    )


def _without_checks(method: Method) -> Method:
    """A default row as it ran before the checks were the default's: ``<its name>_no_checks``, ``supervisor_checks=0``."""
    return _variant(
        method, "no_checks", "without the 10 episodes of the supervisor alone (the default before them)", supervisor_checks=0
    )


def _panda_methods(schedule: dict[str, Any], controller: str = "builtin:panda_push", what: str = "push") -> dict[str, Method]:
    """
    A panda-gym task with HER: the scripted controller ``controller`` (``what`` names it: push, pick), the default
    preset on TD3 and SAC, the choice, the peers, and TD3 / SAC from scratch.
    """
    methods = [
        Method("supervisor", f"scripted {what} alone", None, controller),
        # the training's exploration noise on the controller's every action: what the noise alone costs a hand-over
        Method("supervisor_noise", f"scripted {what} alone, with the training's noise", None, controller, noisy=True),
        Method("td3_her", "TD3 + HER (no supervisor)", "TD3"),
        Method("sac_her", "SAC + HER (no supervisor)", "SAC"),
        # the package default as a user gets it: its own schedule (k every 2 episodes), not the rows' slower one
        _supervised(
            "adaptive_td3", f"default (adaptive) on TD3 + HER: scripted {what}", controller, "adaptive", "SupervisedTD3"
        ),
        _supervised(
            "choice_td3", f"choice (one action per state) on TD3 + HER: scripted {what}", controller, "choice", "SupervisedTD3"
        ),
        _supervised(
            "paced_choice_td3",
            f"paced choice on TD3 + HER: scripted {what}",
            controller,
            "choice",
            "SupervisedTD3",
            pace_choice=True,
        ),
        _supervised(
            "blend_choice_td3",
            f"blend-paced choice on TD3 + HER: scripted {what}",
            controller,
            "choice",
            "SupervisedTD3",
            pace_choice="blend",
        ),
        _supervised(
            "choice_td3_m2.0",
            f"choice, base margin 2: scripted {what}",
            controller,
            "choice",
            "SupervisedTD3",
            release_margin=2.0,
        ),
        _supervised(
            "choice_td3_hold",
            f"choice, the {what} alone while the learner's episodes go worse",
            controller,
            "choice",
            "SupervisedTD3",
            check_learner=float("inf"),
        ),
        _supervised(
            "choice_td3_hold_m2.0",
            f"choice, base margin 2, the {what} alone while the learner's episodes go worse",
            controller,
            "choice",
            "SupervisedTD3",
            release_margin=2.0,
            check_learner=float("inf"),
        ),
        # without the learner's record: at the supervisor's record's margin, and at fixed margins 1 and 2
        _supervised(
            "choice_td3_unchecked",
            f"choice without the learner's record: scripted {what}",
            controller,
            "choice",
            "SupervisedTD3",
            check_learner=False,
        ),
        # the same with a deeper actor (the critics keep 128 x 128): cloning the push alone reaches 90 % with it, 50 % with
        # 128 x 128 (600 logged pushes, 20 000 steps, seed 0)
        Method(
            "choice_td3_hold_m2.0_pi256x3",
            f"choice, base margin 2, the {what} alone while the learner's episodes go worse, actor 256x256x256",
            "SupervisedTD3",
            controller,
            {"preset": "choice", "release_margin": 2.0, "check_learner": float("inf")},
            actor_net=(256, 256, 256),
        ),
        *(
            _supervised(
                f"choice_td3_hold_m2.0_il{coef}",
                f"choice, base margin 2, the {what} alone while the learner's episodes go worse, λ = {coef}",
                controller,
                "choice",
                "SupervisedTD3",
                release_margin=2.0,
                check_learner=float("inf"),
                imitation_coef=float(coef),
            )
            for coef in (10, 100)
        ),
        *(
            Method(
                f"choice_td3_hold_m2.0_pi256x3_il{coef}",
                f"choice, base margin 2, the {what} alone while the learner's episodes go worse, actor 256x256x256, "
                f"λ = {coef}",
                "SupervisedTD3",
                controller,
                {"preset": "choice", "release_margin": 2.0, "check_learner": float("inf"), "imitation_coef": float(coef)},
                actor_net=(256, 256, 256),
            )
            for coef in (10, 100)
        ),
        *(
            _supervised(
                f"choice_td3_unchecked_m{m}",
                f"choice without the learner's record, margin {m}: scripted {what}",
                controller,
                "choice",
                "SupervisedTD3",
                release_margin=m,
                check_learner=False,
            )
            for m in (1.0, 2.0)
        ),
        Method("jsrl", f"JSRL (TD3 + HER): scripted {what} as guide", "JSRLTD3", controller),
        Method("residual", f"residual RL (TD3 + HER) on the scripted {what}", "ResidualTD3", controller),
        _supervised(
            "safe_td3", f"safe default on TD3 + HER: scripted {what}", controller, "safe", "SupervisedTD3", **schedule
        ),
        _supervised(
            "safe_sac", f"safe default on SAC + HER: scripted {what}", controller, "safe", "SupervisedSAC", **schedule
        ),
        _supervised("paper_td3", f"paper on TD3 + HER: scripted {what}", controller, algo="SupervisedTD3", **schedule),
        # demonstrations first: 50 logged pushes in the HER buffer, the actor cloned on them, then the schedule
        Method(
            "safe_td3_demo",
            f"safe default on TD3 + HER, 50 logged {what} episodes cloned first: scripted {what}",
            "SupervisedTD3",
            controller,
            {"preset": "safe", **schedule},
            demonstrations=50,
            pretrain_steps=5_000,
        ),
        # a failed push is no crash, so the failure gates never hold k here: hold it on the return instead
        _supervised(
            "safe_td3_target",
            f"safe default on TD3 + HER, k held while the 10-ep mean < -25: scripted {what}",
            controller,
            "safe",
            "SupervisedTD3",
            k_target_return=-25.0,
            **schedule,
        ),
    ]
    # the λ = 100 holds with 2 or 4 gradient steps per env step and the actor updated at each (SB3's gradient_steps,
    # policy_delay): about 26 000 or 52 000 actor updates instead of 7 000. Cloning the saved learners of the λ = 100
    # rows 20 000 steps more raised them from 46 to 98 % (the pick, seed 1) and from 34 to 66 % (the push, seed 0)
    by_name = {method.name: method for method in methods}
    methods += [
        _variant(
            by_name[base],
            f"g{steps}",
            f"{steps} gradient steps per env step, actor updated at each",
            gradient_steps=steps,
            policy_delay=1,
        )
        for steps in (2, 4)
        for base in ("choice_td3_hold_m2.0_il100", "choice_td3_hold_m2.0_pi256x3_il100")
    ]
    # the push alone with the training's noise drops the cube 8 times in 1800 episodes (without: once), and 10 of the 13
    # cubes of the push's 2-step hold fell in episodes the push led 90 % or more: the rows with the learner's noise only
    by_name = {method.name: method for method in methods}
    methods += [
        _variant(by_name[base], "learner_noise", "the noise on the learner's share only", explore_supervisor=False)
        for base in (
            "choice_td3_hold_m2.0_il100_g2",
            "choice_td3_hold_m2.0_pi256x3_il100_g2",
            "choice_td3_hold_m2.0_pi256x3_il100_g4",
        )
    ]
    # the learner alone stays under the clone of the same run (more cloning of a saved learner lifts it): the imitation is
    # released where the ensemble is sure the learner is better (release_confident); this row imitates in every state
    methods.append(
        _variant(by_name["choice_td3_hold_m2.0_il100_g2"], "imitate_all", "imitation in every state", release_confident=False)
    )
    # the imitation term pulls 18-23x harder than the policy term on the saved learners, which still sit off the push
    # (docs/results/bench/imitation_check.md): under-fitted. Cloning steps of the actor alone (imitation_steps) per
    # gradient step are the cheaper fit
    by_name = {method.name: method for method in methods}
    methods += [
        _variant(by_name[base], f"fit{steps}", f"{steps} cloning steps per gradient step", imitation_steps=steps)
        for base, steps in (("choice_td3_hold_m2.0_il100_g2", 2), ("choice_td3_hold_m2.0_pi256x3_il100_g2", 4))
    ]
    # the push's worst window is one of episodes 1-100 on every seed of the 2-step rows: k falls from 1 to 0.21-0.33 in
    # the 37-51 episodes before learning_starts (1 000 steps) and the learner takes its first states almost untrained.
    # HER needs learning_starts above the 50-step episode: 100 trains from about the 5th episode
    by_name = {method.name: method for method in methods}
    methods += [
        _variant(by_name[base], "ls100", "learning from step 100", learning_starts=100)
        for base in ("choice_td3_hold_m2.0_pi256x3_il100_g2_fit4", "choice_td3_hold_m2.0_pi256x3_il100_g2")
    ]
    # unpaced, k moves almost nothing in these rows (lambda is fixed, the choice runs at any 0 < k < 1): the learner takes
    # every surely-better state from its first gradient steps, and episodes 51-100 are the worst window on 2 seeds of 3.
    # Paced, a surely-better state is the learner's with chance 1 - k max(trust, k): at k_decay 0.02, k is 0.6 at episode 50
    by_name = {method.name: method for method in methods}
    methods.append(
        _variant(
            by_name["choice_td3_hold_m2.0_pi256x3_il100_g2_fit4_ls100"],
            "paced_k0.02",
            "paced choice, k_decay 0.02",
            pace_choice=True,
            k_decay=0.02,
        )
    )
    # the learner alone stays at 44-76 % (6 seeds) under a clone of 90 %: it imitates the push on the states of the push and
    # of the choice, not on those it reaches by itself. Every 10th episode the learner's alone, the push's actions stored
    # for the imitation term (DAgger)
    paced = {method.name: method for method in methods}["choice_td3_hold_m2.0_pi256x3_il100_g2_fit4_ls100_paced_k0.02"]
    methods.append(_variant(paced, "learner10", "the learner alone every 10th episode", learner_alone_every=10))
    # a clone of the push on standardised observations succeeded 90, 94 % alone against 84, 78 % on raw ones (offline,
    # 600 pushes, 20 000 steps, seeds 0, 1): the push's phases switch at 1 cm, small against the raw observations' spread
    methods.append(
        dataclasses.replace(_variant(paced, "norm", "observations standardised (VecNormalize)"), normalize_obs=True)
    )
    # through the package, the clone alone rose from 90, 62, 76 % to 92, 88, 80 % standardised, when cloned on the episodes'
    # own goals only (docs/results/bench/clone_check.md): 80 % of a HER batch has relabelled goals. The cloning steps on
    # the episodes' own goals (imitation_her_ratio=0; the critic's batches and the imitation term keep HER's relabelling)
    own_goals = dict(replay_buffer_kwargs={**_PANDA_HER, "imitation_her_ratio": 0.0})
    methods.append(_variant(paced, "own_goals", "cloning steps on the episodes' own goals", **own_goals))
    what = "observations standardised, cloning steps on the episodes' own goals"
    methods.append(dataclasses.replace(_variant(paced, "norm_own_goals", what, **own_goals), normalize_obs=True))
    return {method.name: method for method in methods}


# InvertedPendulum's weak PD falls in every episode alone, and the default held k at 1 for its first 25 episodes (25 falls
# in 25, every seed): its no-worse gate tests the window's falls against the supervisor's record, whose 5 % prior (worth
# 10 episodes) lags behind them. What the gate costs with each supervisor that fails often, as a row
for _name, _base in (
    ("pendulum", "adaptive_td3_weak"),
    ("lunar", "adaptive_td3_weak"),
    ("lunar_net", "adaptive_td3_weak"),
    ("lunar_check", "adaptive_td3"),
):
    EXPERIMENTS[_name].methods[f"{_base}_no_gate"] = _variant(
        EXPERIMENTS[_name].methods[_base], "no_gate", "without the no-worse gate", k_require_no_worse=False
    )


# The no-worse gate's window: in the first 50 episodes the default at the gate's posterior crashed 21 and 14 times with the
# weak heuristic (seeds 0 and 2, lunar/adaptive_td3_weak_no_checks/gate_posterior/), the heuristic alone 8: about 40 %
# against its 20 %, which 10 episodes cannot tell (4 of 10 at 20 %: tail 0.12), and 35 can (13 of 35: 0.014). The same
# rule over the last 30 episodes, as a row
EXPERIMENTS["lunar"].methods["adaptive_td3_weak_w30"] = _variant(
    EXPERIMENTS["lunar"].methods["adaptive_td3_weak"], "w30", "the no-worse gate over 30 episodes", k_target_window=30
)


# The gate against the supervisor's own rate: on lunar_check's soft supervisor (21 % alone) the blend failed 48-60 % of
# episodes 10-30 and the share-weighted record rose with it, so the gate compared the blend with itself and never held;
# seed 0 then hovered in 140 episodes at k from 0.5 down. Ten episodes of the supervisor alone give the gate its own rate,
# and the gate raises k back while the window fails significantly more (supervisor_checks, common/schedule.py). They are
# the default's since the rows with them failed less in all (docs/results.md); each default row has its form without
# them
for _name, _base in (
    ("lunar_check", "adaptive_td3_weak"),
    ("lunar_check", "adaptive_td3"),
    ("lunar_check", "adaptive"),
    ("lunar", "adaptive_td3_weak"),
    ("lunar", "adaptive_td3"),
    ("lunar", "adaptive_weak"),  # SupervisedDDPG's default
    ("lunar", "adaptive"),
    ("lunar_net", "adaptive_td3_weak"),
    ("lunar_net", "adaptive_weak"),
    ("pendulum", "adaptive_td3_weak"),
    ("pendulum", "adaptive_td3"),
    ("reacher", "adaptive_td3"),
    ("cheetah", "adaptive_td3"),
):
    EXPERIMENTS[_name].methods[f"{_base}_no_checks"] = _without_checks(EXPERIMENTS[_name].methods[_base])
# how far the gate raises k when the window fails more than the checks: halfway (the default), all the way, not at all
for _name, _base in (
    ("lunar_check", "adaptive_td3_weak"),
    ("lunar_check", "adaptive_td3"),
    ("lunar", "adaptive_td3_weak"),
    ("lunar", "adaptive_td3"),
    ("lunar", "adaptive_weak"),
    ("lunar_net", "adaptive_td3_weak"),
    ("pendulum", "adaptive_td3_weak"),
):
    for _fraction, _what in ((1.0, "k back to 1 while worse"), (0.0, "k held while worse")):
        EXPERIMENTS[_name].methods[f"{_base}_checks_back{_fraction:g}"] = _variant(
            EXPERIMENTS[_name].methods[_base],
            f"checks_back{_fraction:g}",
            f"the checks' gate: {_what}",
            supervisor_checks=10,
            k_step_back=_fraction,
        )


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


def _arm(name: str, env_id: str, make_env: Callable[[], gym.Env], controller: str, what: str) -> Experiment:
    """A panda-gym task: 600 episodes, success ends an episode (return above -49.5), a cube off the table is a failure."""
    methods = _panda_methods(dict(k_decay=0.06, k_decay_every=8), controller, what)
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
for _name in ("panda", "panda_pick"):  # the arm's default rows ran before the checks were the default's
    EXPERIMENTS[_name].methods["adaptive_td3_no_checks"] = _without_checks(EXPERIMENTS[_name].methods["adaptive_td3"])


# InvertedPendulum's weak PD falls in every episode it leads, so the falls count the episodes before the learner holds the
# pole alone (about episode 50-60 at one gradient step per env step): a probe of whether faster learning, not who acts,
# is what the <= 40 target needs. Two gradient steps per env step, the default otherwise
EXPERIMENTS["pendulum"].methods["adaptive_td3_weak_g2"] = _variant(
    EXPERIMENTS["pendulum"].methods["adaptive_td3_weak"], "g2", "2 gradient steps per env step", gradient_steps=2
)


# The checks (10 episodes of the supervisor alone) became the default's after these rows were measured: every row of the
# default preset but the default's own keeps ``supervisor_checks=0``, so that its command repeats its committed data
for _table in EXPERIMENTS.values():
    for _row, _method in _table.methods.items():
        if (
            _method.algo is not None
            and _method.algo.startswith("Supervised")
            and _method.kwargs.get("preset", "adaptive") == "adaptive"
            and "supervisor_checks" not in _method.kwargs
            and _row not in ("adaptive", "adaptive_td3", "adaptive_weak", "adaptive_td3_weak")
        ):
            _table.methods[_row] = dataclasses.replace(_method, kwargs={**_method.kwargs, "supervisor_checks": 0})
