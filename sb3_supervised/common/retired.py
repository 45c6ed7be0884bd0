"""What issue 46 retired, and the errors that say so: 22 keywords, the presets ``"safe"`` and ``"arbitrated"``.

The data rejected the mechanisms no kept preset uses (their results: docs/results/archive/; the last commit with them:
5459ed1); what a kept preset uses became its fixed setting (:data:`~sb3_supervised.common.presets.SETTINGS`), and the
rest a constant of the code. A retired keyword given to a constructor or to ``load`` is refused with a ``TypeError``
that names it; a model saved before loads where its saved values are what the kept code runs, else it is refused with
the setting named (:func:`check_saved_settings`).
"""

import math
from typing import Any

from sb3_supervised.common.keywords import RETIRED_BLEND_PACE
from sb3_supervised.common.presets import PRESETS, RETIRED_PRESETS, SETTINGS

REMOVED = "removed: no kept preset used it, the data rejected it (docs/results/archive/)"
FIXED = "now a fixed setting of the preset (docs/presets.md): choose the preset that runs it"

# name -> (the value the kept code runs, what became of it); for a preset's setting (SETTINGS) the preset's value runs
RETIRED_KEYWORDS: dict[str, tuple[Any, str]] = {
    "k_min": (0.0, "fixed at 0: k decays towards 0"),
    "pioneer_target": ("buffer", "fixed at 'buffer': the pioneer reproduces R_p's noise-free blend"),
    "handover_states": (1000, "fixed at 1000 recent states"),
    "imitation_floor": (None, FIXED + " (1 in adaptive and choice, 0 in paper; a given imitation_coef goes without it)"),
    "imitation_release_k": (0.0, REMOVED),
    "q_filter": (False, REMOVED),
    "critic_burn_in": (0, REMOVED),
    "k_require_no_failure": (False, REMOVED + "; the no-worse gate of adaptive and choice stays"),
    "k_require_no_worse": (None, FIXED + " (on in adaptive and choice)"),
    "k_critic_check": (False, REMOVED),
    "fallback_threshold": (None, REMOVED),
    "normalize_q": (None, FIXED + " (on in adaptive and choice)"),
    "arbitration": (None, FIXED + " (on in adaptive and choice)"),
    "arbitration_margin": (1.0, "fixed at 1 ensemble standard deviation"),
    "arbitration_default": ("learner", "fixed at 'learner': the supervisor acts alone only where surely better"),
    "release_confident": (None, FIXED + " (on in adaptive and choice)"),
    "target_subset": (None, FIXED + " (2 in adaptive and choice)"),
    "learner_takes_states": (None, FIXED + " (on in adaptive and choice)"),
    "adaptive_trust": (None, FIXED + " (on in adaptive and choice; 'relative' was removed)"),
    "choose_action": (None, FIXED + ": preset='choice'"),
    "explore_supervisor": (True, "fixed at True: the exploration noise perturbs the whole executed action"),
    "k_step_back": (0.5, "fixed at 0.5: the no-worse gate steps k half way back to 1"),
}

# what the ensemble's absence switches off (a model that starts at k = 0, or one critic): the code's own values
ENSEMBLE_MECHANISMS = ("arbitration", "release_confident", "learner_takes_states", "choose_action")


def retired_keyword_error(owner: str, names: list[str]) -> TypeError:
    """The ``TypeError`` for retired keywords given to ``owner`` (a constructor or ``load``), naming each and its fate."""
    details = "; ".join(f"{name!r}: {RETIRED_KEYWORDS[name][1]}" for name in names)
    return TypeError(f"{owner} got keywords retired in issue 46 (see docs/presets.md): {details}")


def refuse_retired_keywords(owner: str, keywords: dict[str, Any]) -> None:
    """Raise :func:`retired_keyword_error` where ``keywords`` holds a retired one."""
    retired = [name for name in keywords if name in RETIRED_KEYWORDS]
    if retired:
        raise retired_keyword_error(owner, retired)


def _runs(name: str, value: Any, saved: dict[str, Any]) -> bool:
    """Whether the saved ``value`` of a retired constant or removed mechanism is what the kept code runs."""
    runs = RETIRED_KEYWORDS[name][0]
    if name == "arbitration_default" and not saved.get("arbitration"):
        return True  # read only by the arbitration: the paper's "supervisor" never acted
    if name == "fallback_threshold" and value is not None:
        return math.isinf(value)  # inf: the shield off
    return bool(value == runs)


def _setting_runs(name: str, value: Any, preset: str, saved: dict[str, Any]) -> bool:
    """Whether a saved preset setting is what the preset runs now (or what the code sets without the ensemble)."""
    allowed = [PRESETS[preset][name]]
    if saved.get("ensemble_size") is None:  # the ensemble dropped: a model that started at k = 0, or one critic
        allowed += [False] if name in ENSEMBLE_MECHANISMS else [None] if name == "target_subset" else []
    if name == "imitation_floor" and "imitation_coef" in saved.get("supervision_given", []):
        allowed.append(0.0)
    return value in allowed


def check_saved_settings(saved: dict[str, Any]) -> None:
    """
    A model saved before issue 46 (``saved``: its attributes, as ``load`` set them) holds the retired keywords'
    attributes: they are dropped where they hold what the kept code runs (the default's, the paper's, the choice's),
    else the model is refused, naming each setting that differs. Its supervision state's retired counters go with it.
    """
    if saved.get("pace_choice") == "blend":  # a retired value of a kept keyword
        raise ValueError(f"this model was saved with {RETIRED_BLEND_PACE}, or load it with sb3_supervised at commit 5459ed1")
    retired_saved = [name for name in RETIRED_KEYWORDS if name in saved and name not in SETTINGS]
    old = bool(retired_saved) or any(name in RETIRED_KEYWORDS for name in saved.get("supervision_given", []))
    if not old:
        return
    preset = saved.get("preset", "adaptive")
    if preset in RETIRED_PRESETS:
        raise ValueError(
            f"this model was saved with preset={preset!r}, retired in issue 46 (last in commit 5459ed1; its results: "
            f"docs/results/archive/): train a new one with {RETIRED_PRESETS[preset]}, or load it with sb3_supervised at "
            "commit 5459ed1. See docs/presets.md"
        )
    differs = [f"{name}={saved[name]!r}" for name in retired_saved if not _runs(name, saved[name], saved)]
    differs += [
        f"{name}={saved[name]!r} (preset {preset!r} runs {PRESETS[preset][name]!r})"
        for name in SETTINGS
        if name in saved and not _setting_runs(name, saved[name], preset, saved)
    ]
    if differs:
        raise ValueError(
            f"this model was saved with settings retired in issue 46, which no kept preset runs: {', '.join(differs)}. "
            "Train a new model with a kept preset (preset='adaptive', the default, or 'paper' or 'choice'), or load it "
            "with sb3_supervised at commit 5459ed1. See docs/presets.md; their results: docs/results/archive/"
        )
    for name in retired_saved:
        del saved[name]
    saved["supervision_given"] = [name for name in saved.get("supervision_given", []) if name not in RETIRED_KEYWORDS]
