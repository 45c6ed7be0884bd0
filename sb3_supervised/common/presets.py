"""The three presets of the hand-over: ``"paper"`` (the paper exactly), ``"adaptive"`` (the default), ``"choice"``.

A preset sets two kinds of values. The keywords of :data:`MECHANISMS` take the preset's value where ``None`` (the
default) is passed, anything else overrides it. The settings of :data:`SETTINGS` are the preset's alone, attributes of
the model that no keyword changes: the data kept them as they are (issue 46 retired their keywords and every mechanism
no preset uses; docs/presets.md, docs/results/archive/). All of them act only while ``k > 0`` except the critic
ensemble (``ensemble_size``, ``target_subset``), which is the critic itself: at ``k = 0`` the model is plain DDPG / TD3
/ SAC on that critic.

The imitation weight at each ``k`` is ``lambda = max(k, imitation_floor)`` while ``k > 0`` (docs/design.md, "The
imitation weight λ at each k"): the paper's ``lambda = k`` under its floor 0, ``lambda = 1`` in the other two.
"""

from typing import Any

# the keywords whose None means "the preset's value"
MECHANISMS = (
    "imitation_coef",
    "release_margin",
    "ensemble_size",
    "pace_choice",
    "check_learner",
    "k_decay_every",
    "supervisor_checks",
)

# what a preset fixes, without a keyword: name -> what it does (the model's attribute of that name holds it)
SETTINGS: dict[str, str] = {
    "imitation_floor": "``lambda`` is at least this while ``k > 0``: the paper's ``lambda = k`` lets the learner drift "
    "off the supervisor exactly when it takes over",
    "normalize_q": "the actor's Q term is divided by its batch mean ``|Q|`` while ``k > 0`` (TD3+BC): the imitation "
    "weight means the same on every reward scale",
    "k_require_no_worse": "the no-worse gate: ``k`` is held while the last ``k_target_window`` episodes fail "
    "significantly more than the supervisor (``supervisor_checks``' episodes alone, Fisher's test, and ``k`` steps half "
    "way back to 1; else the binomial test against its record's rate, :mod:`sb3_supervised.common.schedule`)",
    "arbitration": "per state, an ensemble of critics judges the learner's action against the supervisor's: the "
    "supervisor's weight is 1 where it is surely better, else ``k`` (:mod:`sb3_supervised.common.arbitration`)",
    "release_confident": "no imitation on the states where the ensemble is sure the learner is better",
    "target_subset": "the critic target's min over this many members drawn at random (REDQ); None: all",
    "learner_takes_states": "where the ensemble is sure the learner is better the supervisor's weight is "
    "``k · max(trust, k)`` (``k²`` with no trust left) instead of ``k``: k is no cap there, but still the clock",
    "adaptive_trust": "a trust in [0, 1] from the supervisor's record (its failures and returns in its own episodes, "
    "against the critics' calibrated view of the learner; :mod:`sb3_supervised.common.trust`) sets the release margin "
    "``2 trust - 1`` and the weight ``k · max(trust, k)``",
    "choose_action": "one action per state, the learner's where the ensemble is sure it is better, else the "
    "supervisor's, never a blend; the critic target takes the better of the two (IBRL). For controllers whose half "
    "action is no action (a push, a grasp); on SAC the learner's action is its sampled one",
}

PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "imitation_coef": "k",
        "release_margin": None,
        "ensemble_size": None,
        "pace_choice": False,
        "check_learner": False,
        "k_decay_every": 4,
        "supervisor_checks": 0,
        "imitation_floor": 0.0,
        "normalize_q": False,
        "k_require_no_worse": False,
        "arbitration": False,
        "release_confident": False,
        "target_subset": None,
        "learner_takes_states": False,
        "adaptive_trust": False,
        "choose_action": False,
    },
}

# the default (issue "one default for every supervisor"): an ensemble of 5 critics arbitrates per state, the learner takes
# the states where it is sure it is better (w = k max(trust, k)), the release margin is set by the supervisor's record
# (common/trust.py), normalised Q with lambda >= 1, k lowered every 2 episodes, and 10 episodes of the supervisor alone for
# the no-worse gate: the blend's own crashes, counted against the supervisor by its share, took all trust from a weak one
# and made the gate compare the blend with itself (docs/results.md, "10 episodes of the supervisor alone")
PRESETS["adaptive"] = {
    **PRESETS["paper"],
    "ensemble_size": 5,
    "k_decay_every": 2,
    "supervisor_checks": 10,
    "imitation_floor": 1.0,
    "normalize_q": True,
    "k_require_no_worse": True,
    "arbitration": True,
    "release_confident": True,
    "target_subset": 2,
    "learner_takes_states": True,
    "adaptive_trust": True,
}

# for phase-switching controllers (a push, a pick) whose half action is no action (issue "the robot arm"): the default's
# rule with one of the two actions executed per state instead of a blend, and the better of the two in the critic target;
# the learner's record (common/readiness.py) gives states back while its episodes return less; no checks (the arm's rows
# were measured without them, and the arm's supervisor fails too rarely for 10 episodes to tell its rate)
PRESETS["choice"] = {**PRESETS["adaptive"], "choose_action": True, "check_learner": True, "supervisor_checks": 0}

# retired in issue 46 (the last commit with them: 5459ed1): what to use instead
RETIRED_PRESETS = {
    "safe": "preset='adaptive' (the default), which kept its no-worse gate and normalised Q with an ensemble's judgement",
    "arbitrated": "preset='adaptive' (the default): the arbitrated preset with the supervisor's measured trust",
}


def resolve_preset(preset: str, **overrides: Any) -> dict[str, Any]:
    """The preset's values (its :data:`MECHANISMS` and :data:`SETTINGS`) with every non-None override applied."""
    if preset in RETIRED_PRESETS:
        raise ValueError(
            f"preset {preset!r} was retired in issue 46 (last in commit 5459ed1; its results: docs/results/archive/): use "
            f"{RETIRED_PRESETS[preset]}. See docs/presets.md"
        )
    if preset not in PRESETS:
        raise ValueError(f"Unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    unknown = set(overrides) - set(MECHANISMS)
    if unknown:
        raise TypeError(f"Not a keyword a preset sets: {sorted(unknown)} (the preset's own settings: {', '.join(SETTINGS)})")
    settings = dict(PRESETS[preset])
    given = {name: value for name, value in overrides.items() if value is not None}
    if "imitation_coef" in given:
        settings["imitation_floor"] = 0.0  # a lambda the user chose is not overridden by the preset's floor
    settings.update(given)
    return settings


def preset_table() -> str:
    """The markdown table of what each preset sets, one row per value (docs/guide.md holds it; a test checks it)."""

    def cell(value: Any) -> str:
        return "–" if value is None else f'`"{value}"`' if isinstance(value, str) else f"`{value}`"

    def label(key: str) -> str:
        return f"`{key}`" if key in MECHANISMS else f"{key} (fixed)"

    lines = ["| value | " + " | ".join(f"`{name}`" for name in PRESETS) + " |", "| --- |" + " --- |" * len(PRESETS)]
    rows = PRESETS["paper"]
    lines += [f"| {label(key)} | " + " | ".join(cell(PRESETS[name][key]) for name in PRESETS) + " |" for key in rows]
    return "\n".join(lines) + "\n"
