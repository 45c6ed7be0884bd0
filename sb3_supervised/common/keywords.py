"""The supervision keywords, written once: name, default and meaning.

This table feeds the docstrings of :class:`~sb3_supervised.SupervisedDDPG` and
:class:`~sb3_supervised.SupervisedTD3` (their signatures are checked against it by a test), the
presets (a ``None`` default means "the preset's value"), ``load(**kwargs)`` and the check of a zoo
hyperparameter file. Every keyword is an attribute of the model under the same name, holding the
value in force (a preset's value already resolved).
"""

import math
from dataclasses import dataclass
from typing import Any

from sb3_supervised.common.pioneer import PIONEER_TARGETS
from sb3_supervised.common.schedule import check_unit_interval


@dataclass(frozen=True)
class Keyword:
    """One supervision keyword: its default and the docstring line that explains it."""

    default: Any
    doc: str


SUPERVISION_KEYWORDS: dict[str, Keyword] = {
    "supervisor": Keyword(
        None,
        "the supervisor ``mu_s``: a callable on a batch of raw observations, an SB3 model or policy, a path to a saved "
        'SB3 zip, ``"builtin:<name>"`` or ``"zoo:<run folder>"``. String specs (and Supervisor objects built from one) '
        "are saved with the model; other objects must be passed again to ``load``",
    ),
    "k": Keyword(1.0, "initial combination factor ``k`` (the supervisor's weight in the executed action), in [0, 1]"),
    "k_decay": Keyword(0.06, "fraction of ``k`` removed at each decay step (``k <- k (1 - k_decay)``), in [0, 1]"),
    "k_decay_every": Keyword(
        None, "finished episodes (counted over all envs) between decay steps (None: the preset's, 2 or the paper's 4)"
    ),
    "k_min": Keyword(0.0, "``k`` never drops below this"),
    "k_target_return": Keyword(
        None, "if set, decay only while the mean return of the last ``k_target_window`` episodes reaches it"
    ),
    "k_target_window": Keyword(
        10,
        "episodes averaged by ``k_target_return`` and the failure gates (the no-failure gate waits for a full window; the "
        "no-worse gate judges the episodes so far while there are fewer)",
    ),
    "imitation_coef": Keyword(
        None,
        "weight ``lambda`` of the imitation term: ``\"k\"`` (the paper's ``lambda = k``) or a float >= 0 (None: the preset's, "
        '``"k"`` in both). A value given here is used as is: the preset\'s ``imitation_floor`` then applies only if given too',
    ),
    "use_pioneer": Keyword(True, "train a pioneer and hand over to it when ``k`` drops"),
    "pioneer_gradient_steps": Keyword(50, "pioneer gradient steps in its fit before each decay of ``k``"),
    "pioneer_batch_size": Keyword(256, "minibatch size of the pioneer's fit"),
    "pioneer_learning_rate": Keyword(None, "the pioneer's own (constant) learning rate; None: the actor's, schedule included"),
    "pioneer_buffer_size": Keyword(50_000, "transitions kept in the pioneer buffer ``R_p``"),
    "pioneer_threshold": Keyword(
        None, "initial return threshold ``r_p`` of ``R_p`` (None: accept every episode until it is full)"
    ),
    "pioneer_target": Keyword(
        "buffer",
        'what the next blend is fitted to reproduce: ``"buffer"`` (``R_p``\'s noise-free blend, docs/design.md), '
        '``"executed"`` (``R_p``\'s executed actions, noise included) or ``"current_blend"`` (the current blend on the last '
        "``pioneer_buffer_size`` replay states)",
    ),
    "handover_states": Keyword(
        1000, "recent states (over all envs) on which the hand-over jump and the critic check are measured"
    ),
    "failure": Keyword(
        "auto",
        'what counts as a training failure: ``"auto"``, ``"negative_return"``, ``"terminated"``, ``"cost"``, '
        '``"not_success"`` or a callable ``(episode_return, terminated, info) -> bool`` '
        "(see :mod:`sb3_supervised.common.safety`)",
    ),
    "preset": Keyword(
        "adaptive",
        'defaults of the hand-over mechanisms below: ``"adaptive"`` (ours: it measures how far to trust the supervisor), '
        '``"paper"`` (the paper exactly), ``"choice"`` (ours for phase-switching controllers: one action or the other '
        'per state), ``"safe"`` or ``"arbitrated"`` (earlier ones, :mod:`sb3_supervised.common.presets`)',
    ),
    "imitation_floor": Keyword(None, "``lambda`` is at least this while ``k > 0``"),
    "imitation_release_k": Keyword(None, "below this ``k`` the floor fades as ``floor * k / imitation_release_k`` (0: never)"),
    "q_filter": Keyword(
        None, "imitate only where the critic rates the supervisor's action at least as high as the executed blend"
    ),
    "critic_burn_in": Keyword(None, "gradient steps in which the actor only imitates the supervisor"),
    "k_require_no_failure": Keyword(None, "lower ``k`` only after ``k_target_window`` episodes in a row without a failure"),
    "k_require_no_worse": Keyword(
        None,
        "hold ``k`` while the last ``k_target_window`` episodes fail more than the supervisor: significantly more than "
        "its episodes alone (Fisher's test, ``supervisor_checks``; then ``k`` also steps ``k_step_back`` of the way back "
        "to 1) or than its record's rate (binomial test, ``adaptive_trust``), else above the rate of all episodes before "
        "the previous decay (:mod:`sb3_supervised.common.schedule`)",
    ),
    "k_critic_check": Keyword(None, "hold ``k`` when the critic predicts the next blend scores lower on recent states"),
    "fallback_threshold": Keyword(
        None,
        "while ``k > 0``, the executed action (exploration noise included) is kept within this distance of the supervisor's, "
        "per dimension in the scaled space; ``inf`` turns a preset's fallback off",
    ),
    "normalize_q": Keyword(None, "divide the actor's Q term by its batch mean ``|Q|`` (TD3+BC) while ``k > 0``"),
    "arbitration": Keyword(
        None,
        "per state, the supervisor's weight is ``k`` or 1 as an ensemble of critics judges the learner's action against "
        "the supervisor's (``arbitration_default``; :mod:`sb3_supervised.common.arbitration`); needs ``ensemble_size >= 2``",
    ),
    "arbitration_margin": Keyword(None, "confident: mean advantage minus this many ensemble standard deviations above 0"),
    "arbitration_default": Keyword(
        None,
        'who acts where the ensemble is unsure: ``"supervisor"`` (the learner only where surely better) or ``"learner"`` '
        "(the supervisor only where surely better)",
    ),
    "release_confident": Keyword(None, "no imitation on the states where the ensemble is confident the learner is better"),
    "release_margin": Keyword(
        None,
        "confident, for the release: mean advantage minus this many ensemble standard deviations above 0 "
        "(None: ``arbitration_margin``; 0: the ensemble's mean, a Q-filter over the ensemble)",
    ),
    "ensemble_size": Keyword(
        None,
        "critics in the ensemble (sets ``policy_kwargs['n_critics']`` at construction; a preset's ensemble is not built "
        "for a model that starts at k = 0 unless ``ensemble_size``, ``target_subset`` or ``arbitration=True`` is given)",
    ),
    "target_subset": Keyword(None, "the critic target's min over this many members drawn at random (REDQ); None: all"),
    "learner_takes_states": Keyword(
        None,
        "under the arbitration, where the ensemble is sure the learner is better the supervisor's weight is "
        "``k · max(trust, k)`` (``k²`` with no trust left) instead of ``k``: k is no cap there, but still the clock",
    ),
    "adaptive_trust": Keyword(
        None,
        "a trust in [0, 1] from the supervisor's record (its failures and returns in its own episodes, against the "
        "critics' calibrated view of the learner; :mod:`sb3_supervised.common.trust`) sets the release margin "
        "``2 trust - 1`` and the learner's weight where it is surely better (``learner_takes_states``); "
        '``"relative"``: its failures count against the learner\'s recent ones, not against fixed rates',
    ),
    "choose_action": Keyword(
        None,
        "under the arbitration, execute per state either the learner's action (where the ensemble is sure it is better, "
        "at the release's margin) or the supervisor's, never a blend; the critic target takes the better of the two (IBRL). "
        "For controllers whose half action is no action (a push, a grasp). On SAC the learner's action is its sampled one",
    ),
    "pace_choice": Keyword(
        None,
        "under ``choose_action``, the learner takes a state where it is surely better only with probability "
        "``1 - k max(trust, k)`` (the default's blend weight there), else the supervisor acts: k's schedule, held while "
        "training fails more than the supervisor did, paces how early the critics' verdicts are believed, as in the "
        "default; ``\"blend\"``: every state is drawn so, with the default's blend weight as the supervisor's chance (the "
        "unsure states too, the learner's with chance ``1 - k``, but the supervisor's while ``check_learner`` holds the "
        "learner back): the default's blend, executed as whole actions; False: the "
        "learner takes every surely better state at once and no other",
    ),
    "check_learner": Keyword(
        None,
        "under ``choose_action``, while the last 20 episodes' returns fall significantly with the learner's share of the "
        "actions, the margin it must clear is raised by this many standard deviations of the ensemble (True: 2; "
        "``inf``: the supervisor acts alone meanwhile; False or 0: off; :mod:`sb3_supervised.common.readiness`)",
    ),
    "explore_supervisor": Keyword(
        True,
        "the exploration noise (``action_noise``) perturbs the whole executed action, the supervisor's share too (the "
        "paper); False: it is scaled by the learner's share ``1 - w(s)``, so where the supervisor acts alone its action "
        "runs unperturbed (a scripted arm shaken by the noise drops the cube: the push alone with the training's noise "
        "drops it 8 times in 1800 episodes, without it once)",
    ),
    "imitation_steps": Keyword(
        0,
        "behaviour-cloning steps of the actor alone (``1/2 ||mu_a(s) - mu_s(s)||^2`` on a sampled batch, no critic pass) "
        "per gradient step while ``k > 0``: a cheaper fit for a learner that has not fitted its imitation term (the "
        "arm's learners stay under a clone of their supervisor, ``scripts/imitation_check.py``); 0: none",
    ),
    "supervisor_checks": Keyword(
        None,
        "episodes of the supervisor alone (``w = 1`` in every state; the first ones at ``k = 1`` count) that the no-worse "
        "gate measures the supervisor's own failures on: until there are this many, the episode after each decay point is "
        "one. The gate then holds ``k`` against their rate, and where the last ``k_target_window`` episodes fail "
        "significantly more than they did (Fisher's exact test) it raises ``k`` ``k_step_back`` of the way back to 1; 0: "
        "off (the record's share-weighted rate, held only). None: the preset's, 10 in the default, 0 in the others. Read only "
        "by the no-worse gate, the supervisor's record (``adaptive_trust``) and the learner's (``check_learner``): with "
        "none on (the paper's preset), a value > 0 warns",
    ),
    "k_step_back": Keyword(
        0.5, "under ``supervisor_checks``, how far the gate raises ``k`` back to 1 (``k += k_step_back (1 - k)``); 0: it holds"
    ),
    "learner_alone_every": Keyword(
        0,
        "every n-th episode from ``learning_starts`` on, while ``k > 0``, the learner acts alone (``w = 0`` in every "
        "state, the training's noise kept) and ``mu_s(s)`` is still stored: the imitation term then sees the states the "
        "learner reaches by itself, not only those of the blend (DAgger). Such an episode counts in the failures, stays "
        "out of the schedule's window and out of both records; 0: never",
    ),
}


class SupervisionSettings:
    """The supervision keywords' attributes on the model, typed: each holds the value in force (``_configure_supervision``)."""

    k_decay: float
    k_decay_every: int
    k_min: float
    k_target_return: float | None
    k_target_window: int
    imitation_coef: float | str
    use_pioneer: bool
    pioneer_gradient_steps: int
    pioneer_batch_size: int
    pioneer_learning_rate: float | None
    pioneer_buffer_size: int
    pioneer_threshold: float | None
    pioneer_target: str
    handover_states: int
    failure: Any
    preset: str
    imitation_floor: float
    imitation_release_k: float
    q_filter: bool
    critic_burn_in: int
    k_require_no_failure: bool
    k_require_no_worse: bool
    k_critic_check: bool
    fallback_threshold: float | None
    normalize_q: bool
    arbitration: bool
    arbitration_margin: float
    arbitration_default: str
    release_confident: bool
    release_margin: float | None
    ensemble_size: int | None
    target_subset: int | None
    learner_takes_states: bool
    adaptive_trust: bool | str
    choose_action: bool
    pace_choice: bool | str
    check_learner: bool | float
    explore_supervisor: bool
    imitation_steps: int
    supervisor_checks: int
    k_step_back: float
    learner_alone_every: int


def supervision_docstring(indent: str = "    ") -> str:
    """The ``:param name: ...`` lines of every supervision keyword, in SB3's docstring format."""
    lines = []
    for name, keyword in SUPERVISION_KEYWORDS.items():
        default = "" if keyword.default is None else f" (default: ``{keyword.default!r}``)"
        lines.append(f"{indent}:param {name}: {keyword.doc}{default}")
    return "\n".join(lines)


def document_supervision(cls: type) -> type:
    """Class decorator: put the supervision keywords' docs where the docstring says ``{supervision_params}``."""
    assert cls.__doc__ is not None and "{supervision_params}" in cls.__doc__
    cls.__doc__ = cls.__doc__.replace("    {supervision_params}", supervision_docstring())
    return cls


def check_count(name: str, value: Any, meaning: str) -> None:
    """Raise a clear error unless ``value`` is an int >= 0 (not a bool), saying what it counts."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be an int >= 0 ({meaning}), got {value!r}")


def checks_read(values: dict[str, Any]) -> bool:
    """
    Whether anything reads the episodes of ``supervisor_checks`` under these values: the no-worse gate (their failure
    rate, ``k_require_no_worse``), the supervisor's record (``adaptive_trust``) or the learner's (``check_learner`` under
    ``choose_action``). Under the paper's preset none does: the checks would only cost episodes.
    """
    learner_record = values["choose_action"] and values["check_learner"]
    return bool(values["k_require_no_worse"] or values["adaptive_trust"] or learner_record)


def check_supervision_values(values: dict[str, Any]) -> None:
    """Refuse a supervision keyword's value that cannot work, naming what it must be; ``fallback_threshold=inf`` is None."""
    check_unit_interval("k_decay", values["k_decay"])
    check_unit_interval("k_min", values["k_min"])
    for name in ("k_decay_every", "k_target_window", "pioneer_batch_size", "pioneer_buffer_size", "handover_states"):
        if int(values[name]) < 1:
            raise ValueError(f"{name} must be >= 1, got {values[name]}")
    check_count("imitation_steps", values["imitation_steps"], "behaviour-cloning steps per gradient step")
    check_count("supervisor_checks", values["supervisor_checks"], "episodes of the supervisor alone")
    check_unit_interval("k_step_back", values["k_step_back"])
    check_count("learner_alone_every", values["learner_alone_every"], "episodes between the learner's episodes alone")
    coef = values["imitation_coef"]
    if coef != "k" and not (isinstance(coef, (int, float)) and not isinstance(coef, bool) and coef >= 0):
        raise ValueError(f"imitation_coef must be 'k' or a float >= 0, got {coef!r}")
    check_unit_interval("imitation_release_k", values["imitation_release_k"])
    if values["arbitration_default"] not in ("supervisor", "learner"):
        raise ValueError(f"arbitration_default must be 'supervisor' or 'learner', got {values['arbitration_default']!r}")
    if values["choose_action"] and not values["arbitration"]:
        raise ValueError(
            "choose_action=True chooses per state by the arbitration's ensemble of critics: pass arbitration=True too, "
            "or preset='choice'"
        )
    if values["pace_choice"] not in (True, False, "sure", "blend"):
        raise ValueError(f"pace_choice must be True (or 'sure'), 'blend' or False, got {values['pace_choice']!r}")
    if values["adaptive_trust"] not in (True, False, "relative"):
        raise ValueError(f"adaptive_trust must be True, False or 'relative', got {values['adaptive_trust']!r}")
    raise_by = values["check_learner"]
    if not (isinstance(raise_by, (bool, int, float)) and float(raise_by) >= 0):
        raise ValueError(f"check_learner must be True, False or a float >= 0 (inf allowed), got {raise_by!r}")
    if values["pioneer_target"] not in PIONEER_TARGETS:
        raise ValueError(f"pioneer_target must be one of {PIONEER_TARGETS}, got {values['pioneer_target']!r}")
    if values["fallback_threshold"] is not None and math.isinf(values["fallback_threshold"]):
        values["fallback_threshold"] = None
