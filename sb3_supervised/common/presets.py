"""Presets of the hand-over mechanisms: ``"paper"`` reproduces the paper exactly, ``"adaptive"`` is the default.

Each mechanism is a constructor keyword; ``None`` means "take the preset's value", anything else
overrides it. All of them act only while ``k > 0`` except the critic ensemble (``ensemble_size``,
``target_subset``), which is the critic itself and stays: at ``k = 0`` the model is plain DDPG / TD3 on that critic.

The imitation weight at each ``k`` (``imitation_lambda``) is written once, in ``docs/design.md`` ("The
imitation weight λ at each k"): with ``imitation_floor = 1`` every preset but the paper's keeps λ = 1 while k > 0.

- ``imitation_floor``: lambda is at least this while the supervisor is in the blend (the paper's
  ``lambda <- k`` lets the learner drift off the supervisor exactly when it takes over).
- ``imitation_release_k``: below this ``k`` the floor fades in proportion to ``k`` (``floor * k /
  imitation_release_k``): the floor protects the hand-over, and once it is done (k small) it no
  longer anchors the learner to a supervisor it could outgrow. 0 keeps the full floor while k > 0.
- ``q_filter``: imitate only on samples where the critic rates the supervisor's action at least as
  high as the executed blend's (DDPG-from-demonstrations' Q-filter), so a floor does not cap the
  learner at the supervisor's level. (The blend, not the learner alone: it is what acts, and its
  Q is already computed for the policy term, so the filter costs one critic pass, not two.)
- ``critic_burn_in``: gradient steps during which the actor only imitates while the critic learns
  the value of what acts; the policy gradient of a random critic is what first pushes the learner off.
- ``k_require_no_failure``: lower ``k`` only after ``k_target_window`` episodes without a failure.
- ``k_require_no_worse``: hold ``k`` while the last ``k_target_window`` episodes fail more than the supervisor:
  significantly more than its episodes alone under ``supervisor_checks`` (then ``k`` also steps back), than its
  record's rate under ``adaptive_trust``, else above the rate of all episodes before the previous decay (the safe
  preset's). A weak supervisor's own crashes must not hold it in control (the no-failure gate did: k stuck at 0.33,
  54 crashes).
- ``k_critic_check``: before lowering ``k``, hold it if the critic predicts the next blend
  (``k'`` with the pioneer) does worse than the current one on recent states.
- ``fallback_threshold``: per step, the executed action is kept within this distance of the
  supervisor's, per action dimension (scaled space): the combined action is projected onto that box.
- ``supervisor_checks``: episodes of the supervisor alone (``w = 1``) after the first decay points, whose failure rate
  the no-worse gate holds ``k`` against and steps it back from (common/callbacks.py); the blend's episodes are no clean
  evidence of the supervisor.
- ``normalize_q``: divide the actor's Q term by the batch mean ``|Q|`` (TD3+BC), so the imitation
  weight means the same on every reward scale; without it a Q of a few hundred drowns lambda = 1.
"""

from typing import Any

MECHANISMS = (
    "imitation_coef",
    "imitation_floor",
    "q_filter",
    "critic_burn_in",
    "k_require_no_failure",
    "k_require_no_worse",
    "k_critic_check",
    "fallback_threshold",
    "normalize_q",
    "imitation_release_k",
    "arbitration",
    "arbitration_margin",
    "arbitration_default",
    "release_confident",
    "release_margin",
    "ensemble_size",
    "target_subset",
    "learner_takes_states",
    "adaptive_trust",
    "choose_action",
    "pace_choice",
    "check_learner",
    "k_decay_every",
    "supervisor_checks",
)

PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "imitation_coef": "k",
        "imitation_floor": 0.0,
        "q_filter": False,
        "critic_burn_in": 0,
        "k_require_no_failure": False,
        "k_require_no_worse": False,
        "k_critic_check": False,
        "fallback_threshold": None,
        "normalize_q": False,
        "imitation_release_k": 0.0,
        "arbitration": False,
        "arbitration_margin": 1.0,
        "arbitration_default": "supervisor",
        "release_confident": False,
        "release_margin": None,
        "ensemble_size": None,
        "target_subset": None,
        "learner_takes_states": False,
        "adaptive_trust": False,
        "choose_action": False,
        "pace_choice": False,
        "check_learner": False,
        "k_decay_every": 4,
        "supervisor_checks": 0,
    },
    # chosen on LunarLander (docs/presets.md): normalised Q with Q-filtered imitation at
    # lambda >= 1 keeps the learner near the supervisor until the critic knows better; the no-worse
    # gate holds k while crashes are above the rate at the higher k's. Burn-in and the fallback did not
    # pay for themselves there.
    "safe": {
        "imitation_coef": "k",
        "imitation_floor": 1.0,
        "q_filter": True,
        "critic_burn_in": 0,
        "k_require_no_failure": False,
        "k_require_no_worse": True,
        "k_critic_check": False,
        "fallback_threshold": None,
        "normalize_q": True,
        "imitation_release_k": 0.0,
        "arbitration": False,
        "arbitration_margin": 1.0,
        "arbitration_default": "supervisor",
        "release_confident": False,
        "release_margin": None,
        "ensemble_size": None,
        "target_subset": None,
        "learner_takes_states": False,
        "adaptive_trust": False,
        "choose_action": False,
        "pace_choice": False,
        "check_learner": False,
        "k_decay_every": 4,
        "supervisor_checks": 0,
    },
}


# the safe preset with the per-state arbitration of common/arbitration.py (issue: "safe and better"). The learner acts
# where the ensemble is unsure: with the supervisor acting there, a good supervisor kept half of every action at k = 0.01
# and a weak one crashed more than alone (docs/results/lunar/arbitration.md)
PRESETS["arbitrated"] = {
    **PRESETS["safe"],
    "q_filter": False,
    "arbitration": True,
    "arbitration_margin": 1.0,
    "arbitration_default": "learner",
    "release_confident": True,
    "release_margin": None,
    "ensemble_size": 5,
    "target_subset": 2,
}


# the default (issue "one default for every supervisor"): the arbitrated preset, with the learner taking the states where
# the ensemble is sure it is better (w = k max(trust, k)), the release margin set by the supervisor's record
# (common/trust.py), k lowered every 2 episodes (the arbitration's measured schedule), and 10 episodes of the supervisor
# alone for the no-worse gate: the blend's own crashes, counted against the supervisor by its share, took all trust from a
# weak one and made the gate compare the blend with itself (docs/results.md, "10 episodes of the supervisor alone")
PRESETS["adaptive"] = {
    **PRESETS["arbitrated"],
    "learner_takes_states": True,
    "adaptive_trust": True,
    "k_decay_every": 2,
    "supervisor_checks": 10,
}


# for phase-switching controllers (a push, a pick) whose half action is no action (issue "the robot arm"): the default's
# rule with one of the two actions executed per state instead of a blend, and the better of the two in the critic target;
# the learner's record (common/readiness.py) gives states back while its episodes return less; no checks (the arm's rows
# were measured without them, and the arm's supervisor fails too rarely for 10 episodes to tell its rate)
PRESETS["choice"] = {**PRESETS["adaptive"], "choose_action": True, "check_learner": True, "supervisor_checks": 0}


def resolve_preset(preset: str, **overrides: Any) -> dict[str, Any]:
    """The preset's mechanism settings with every non-None override applied."""
    if preset not in PRESETS:
        raise ValueError(f"Unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    unknown = set(overrides) - set(MECHANISMS)
    if unknown:
        raise TypeError(f"Not a hand-over mechanism: {sorted(unknown)}")
    settings = dict(PRESETS[preset])
    given = {name: value for name, value in overrides.items() if value is not None}
    if "imitation_coef" in given and "imitation_floor" not in given:
        given["imitation_floor"] = 0.0  # a lambda the user chose is not overridden by the preset's floor
    settings.update(given)
    return settings


def preset_table() -> str:
    """The markdown table of what each preset sets, one row per mechanism (docs/guide.md holds it; a test checks it)."""

    def cell(value: Any) -> str:
        return "–" if value is None else f'`"{value}"`' if isinstance(value, str) else f"`{value}`"

    lines = ["| mechanism | " + " | ".join(f"`{name}`" for name in PRESETS) + " |", "| --- |" + " --- |" * len(PRESETS)]
    lines += [f"| `{key}` | " + " | ".join(cell(PRESETS[name][key]) for name in PRESETS) + " |" for key in MECHANISMS]
    return "\n".join(lines) + "\n"
