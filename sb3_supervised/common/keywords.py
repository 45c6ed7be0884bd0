"""The 22 supervision keywords, written once: name, default and what each is for.

This table feeds the docstrings of :class:`~sb3_supervised.SupervisedDDPG`, :class:`~sb3_supervised.SupervisedTD3` and
:class:`~sb3_supervised.SupervisedSAC` (their signatures are checked against it by a test), the presets (a ``None``
default means "the preset's value"), ``load(**kwargs)`` and the check of a zoo hyperparameter file. Every keyword is an
attribute of the model under the same name, holding the value in force (a preset's value already resolved). What a
preset fixes without a keyword is in :mod:`sb3_supervised.common.presets`; the keywords retired in issue 46 are refused
by :mod:`sb3_supervised.common.retired`.
"""

from dataclasses import dataclass
from typing import Any

from sb3_supervised.common.schedule import check_unit_interval


@dataclass(frozen=True)
class Keyword:
    """One supervision keyword: its default and the docstring line that explains it."""

    default: Any
    doc: str


PANDA_PUSH = "the arm's zoo entry, ``PandaPush-v3`` in ``hyperparams/supervised_ddpg.yml``"
RETIRED_BLEND_PACE = (
    "pace_choice='blend' (every state drawn with the default's blend weight) was retired in issue 46: no kept preset or "
    "recipe uses it (its runs: docs/results/archive/; last in commit 5459ed1). Use pace_choice=True"
)

SUPERVISION_KEYWORDS: dict[str, Keyword] = {
    "supervisor": Keyword(
        None,
        "the supervisor ``mu_s``: a callable on a batch of raw observations, an SB3 model or policy, a path to a saved "
        'SB3 zip, ``"builtin:<name>"`` or ``"zoo:<run folder>"``. String specs (and Supervisor objects built from one) '
        "are saved with the model; other objects must be passed again to ``load``",
    ),
    "failure": Keyword(
        "auto",
        'what counts as a training failure: ``"auto"``, ``"negative_return"``, ``"terminated"``, ``"cost"``, '
        '``"not_success"`` or a callable ``(episode_return, terminated, info) -> bool`` '
        "(see :mod:`sb3_supervised.common.safety`)",
    ),
    "preset": Keyword(
        "adaptive",
        'how the hand-over is run (docs/presets.md): ``"adaptive"`` (the default: an ensemble of critics decides per '
        'state, and the supervisor\'s measured record how far to trust it), ``"paper"`` (the paper exactly), '
        '``"choice"`` (for phase-switching controllers, a push, a pick: one action or the other per state, never a blend)',
    ),
    "k": Keyword(1.0, "initial combination factor ``k`` (the supervisor's weight in the executed action), in [0, 1]"),
    "k_decay": Keyword(0.06, "fraction of ``k`` removed at each decay step (``k <- k (1 - k_decay)``), in [0, 1]"),
    "k_decay_every": Keyword(
        None, "finished episodes (counted over all envs) between decay steps (None: the preset's, 2 or the paper's 4)"
    ),
    "k_target_return": Keyword(
        None, "if set, decay only while the mean return of the last ``k_target_window`` episodes reaches it"
    ),
    "k_target_window": Keyword(
        10, "episodes averaged by ``k_target_return`` and judged by the no-worse gate (the episodes so far while fewer)"
    ),
    "imitation_coef": Keyword(
        None,
        'weight ``lambda`` of the imitation term: ``"k"`` (the paper\'s ``lambda = k``) or a float >= 0 (None: the '
        'preset\'s, ``"k"`` with the floor ``lambda >= 1`` while ``k > 0`` in adaptive and choice). A value given here '
        "is used as is, without the floor",
    ),
    "use_pioneer": Keyword(True, "train a pioneer and hand over to it when ``k`` drops"),
    "pioneer_gradient_steps": Keyword(50, "pioneer gradient steps in its fit before each decay of ``k``"),
    "pioneer_batch_size": Keyword(256, "minibatch size of the pioneer's fit"),
    "pioneer_learning_rate": Keyword(None, "the pioneer's own (constant) learning rate; None: the actor's, schedule included"),
    "pioneer_buffer_size": Keyword(50_000, "transitions kept in the pioneer buffer ``R_p``"),
    "pioneer_threshold": Keyword(
        None, "initial return threshold ``r_p`` of ``R_p`` (None: accept every episode until it is full)"
    ),
    "ensemble_size": Keyword(
        None,
        "critics in the ensemble that judges the learner's action against the supervisor's per state (sets "
        "``policy_kwargs['n_critics']``; None: the preset's, 5 in adaptive and choice, none in the paper's; a model "
        "that starts at k = 0 builds it only when given)",
    ),
    "supervisor_checks": Keyword(
        None,
        "episodes of the supervisor alone (``w = 1`` in every state; the first ones at ``k = 1`` count), one after each "
        "decay point until there are this many: the no-worse gate holds ``k`` while the last ``k_target_window`` episodes "
        "fail significantly more than they did (Fisher's exact test) and steps ``k`` half way back to 1. None: the "
        "preset's, 10 in adaptive, 0 in the others (choice: the record's rate, held only); under the paper's preset "
        "nothing reads them and a value > 0 warns",
    ),
    "release_margin": Keyword(
        None,
        "ensemble standard deviations by which the learner must be surely better for the imitation to be released (and, "
        "under choice, for it to act); None: ``2 trust - 1`` from the supervisor's record. Used by " + PANDA_PUSH + " (2)",
    ),
    "check_learner": Keyword(
        None,
        "under choice, while the last 20 episodes' returns fall significantly with the learner's share of the actions, "
        "the margin it must clear is raised by this many ensemble standard deviations (True: 2; ``inf``: the supervisor "
        "acts alone meanwhile; False or 0: off; :mod:`sb3_supervised.common.readiness`). None: the preset's, True in "
        "choice. Used by " + PANDA_PUSH + " (``inf``)",
    ),
    "imitation_steps": Keyword(
        0,
        "behaviour-cloning steps of the actor alone (``1/2 ||mu_a(s) - mu_s(s)||^2`` on a sampled batch, no critic pass) "
        "per gradient step while ``k > 0``, for a learner that has not fitted its imitation term; 0: none. "
        f"Used by {PANDA_PUSH} (4; ``python -m sb3_supervised.experiments imitation_check``)",
    ),
    "pace_choice": Keyword(
        None,
        "under choice, the learner takes a state where it is surely better only with probability ``1 - k max(trust, k)`` "
        "(the default's blend weight there), else the supervisor acts, so k's schedule paces how early the critics are "
        "believed; False: the learner takes every surely better state at once. None: the preset's, False. Used by "
        + PANDA_PUSH
        + " (True)",
    ),
    "learner_alone_every": Keyword(
        0,
        "every n-th episode from ``learning_starts`` on, while ``k > 0``, the learner acts alone (``w = 0``, the "
        "training's noise kept) and ``mu_s(s)`` is still stored, so the imitation term sees the states the learner reaches "
        "by itself (DAgger); it counts in the failures, not in the schedule's window nor the records; 0: never. Used by "
        "the arm's ``PandaPickAndPlace-v3`` entry in ``hyperparams/supervised_ddpg.yml`` (10)",
    ),
}


class SupervisionSettings:
    """
    The model's supervision attributes, typed: each keyword's holds the value in force (``_configure_supervision``), and
    the preset's fixed settings (:data:`~sb3_supervised.common.presets.SETTINGS`, not keywords) what the preset sets.
    """

    failure: Any
    preset: str
    k_decay: float
    k_decay_every: int
    k_target_return: float | None
    k_target_window: int
    imitation_coef: float | str
    use_pioneer: bool
    pioneer_gradient_steps: int
    pioneer_batch_size: int
    pioneer_learning_rate: float | None
    pioneer_buffer_size: int
    pioneer_threshold: float | None
    ensemble_size: int | None
    supervisor_checks: int
    release_margin: float | None
    check_learner: bool | float
    imitation_steps: int
    pace_choice: bool | str
    learner_alone_every: int
    # the preset's fixed settings
    imitation_floor: float
    normalize_q: bool
    k_require_no_worse: bool
    arbitration: bool
    release_confident: bool
    target_subset: int | None
    learner_takes_states: bool
    adaptive_trust: bool
    choose_action: bool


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
    """Refuse a supervision keyword's value that cannot work, naming what it must be."""
    check_unit_interval("k_decay", values["k_decay"])
    for name in ("k_decay_every", "k_target_window", "pioneer_batch_size", "pioneer_buffer_size"):
        if int(values[name]) < 1:
            raise ValueError(f"{name} must be >= 1, got {values[name]}")
    check_count("imitation_steps", values["imitation_steps"], "behaviour-cloning steps per gradient step")
    check_count("supervisor_checks", values["supervisor_checks"], "episodes of the supervisor alone")
    check_count("learner_alone_every", values["learner_alone_every"], "episodes between the learner's episodes alone")
    coef = values["imitation_coef"]
    if coef != "k" and not (isinstance(coef, (int, float)) and not isinstance(coef, bool) and coef >= 0):
        raise ValueError(f"imitation_coef must be 'k' or a float >= 0, got {coef!r}")
    if values["pace_choice"] == "blend":
        raise ValueError(RETIRED_BLEND_PACE)
    if values["pace_choice"] not in (True, False, "sure"):
        raise ValueError(f"pace_choice must be True (or 'sure') or False, got {values['pace_choice']!r}")
    raise_by = values["check_learner"]
    if not (isinstance(raise_by, (bool, int, float)) and float(raise_by) >= 0):
        raise ValueError(f"check_learner must be True, False or a float >= 0 (inf allowed), got {raise_by!r}")
