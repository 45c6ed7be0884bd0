"""The supervision schedule: when and how far the combination factor ``k`` drops.

``k <- k (1 - k_decay)`` every ``k_decay_every`` finished episodes (counted over all envs of a VecEnv),
optionally only while the mean return of the last ``k_target_window`` episodes reaches ``k_target_return``
(the paper's "decrease k if a target score is achieved"), and, under the no-worse gate (``k_require_no_worse``, a
preset's setting), only while those episodes fail no more than the supervisor.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from sb3_supervised.common.readiness import LearnerRecord
from sb3_supervised.common.trust import SupervisorRecord


SIGNIFICANCE = 0.05  # the no-worse gate's test against the supervisor's failure rate
K_STEP_BACK = 0.5  # under supervisor_checks, how far the gate raises k back to 1: k += K_STEP_BACK (1 - k)


def significantly_more(failures: int, episodes: int, rate: float, alpha: float = SIGNIFICANCE) -> bool:
    """
    Whether ``failures`` in ``episodes`` are more than a failure rate of ``rate`` would give by chance:
    the binomial tail ``P(X >= failures | episodes, rate) < alpha``. One failure in ten is no evidence
    against a 5 % rate (tail 0.40); three are (0.012).
    """
    tail = sum(math.comb(episodes, x) * rate**x * (1 - rate) ** (episodes - x) for x in range(failures, episodes + 1))
    return failures > 0 and tail < alpha


def check_unit_interval(name: str, value: float) -> float:
    """Raise a clear error unless ``0 <= value <= 1``."""
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value}")
    return float(value)


def next_k(k: float, k_decay: float) -> float:
    """The ``k`` the next decay step sets (``k'`` of the pioneer loss): ``k' = k (1 - k_decay)``."""
    return max(0.0, k * (1.0 - k_decay)) if k > 0.0 else k


@dataclass
class StepTally:
    """One env's episode in progress, per step: the supervisor's weight executed and what the arbitration saw."""

    steps: int = 0
    share: float = 0.0  # Σ w(s)
    overrides: int = 0  # steps where the ensemble found the learner surely better (LB > 0)
    takebacks: int = 0  # steps where it found the supervisor surely better (UB < 0)
    disagreement: float = 0.0  # Σ std_i D_i

    def means(self) -> dict[str, float]:
        """Each sum over the steps, per step (0 with no step)."""
        n = max(self.steps, 1)
        return {
            "supervisor_share": self.share / n,
            "override_rate": self.overrides / n,
            "takeback_rate": self.takebacks / n,
            "disagreement": self.disagreement / n,
        }


class EpisodeVerdict(NamedTuple):
    """
    What the schedule made of one env's finished episode, right after that episode's update: the monitor's row
    reads it, as several envs that end at the same step are updated one after the other.
    """

    failure: bool  # the schedule's failure rule, the cost summed over the whole episode
    k: float
    trust: float | None  # None without adaptive_trust (None, not nan: a saved state compares equal)
    handover_jump: float | None  # None unless this very episode's update handed over
    fallbacks: int  # 0: the fallback shield that counted them was retired in issue 46 (kept: the monitor's CSV column)
    supervisor_share: float  # the supervisor's mean weight in the episode's executed actions


@dataclass
class SupervisionState:
    """Everything the schedule has counted so far; saved with the model."""

    k: float = 1.0
    episodes: int = 0
    episodes_since_decay: int = 0
    recent_returns: list[float] = field(default_factory=list)
    recent_failures: list[bool] = field(default_factory=list)
    handovers: int = 0
    step_backs: int = 0  # times the no-worse gate raised k (``supervisor_checks``)
    checking: list[int] = field(default_factory=list)  # the envs whose episode in progress is a check (the supervisor alone)
    learner_alone: list[int] = field(default_factory=list)  # the envs whose episode in progress is the learner's alone
    failures: int = 0
    last_handover_jump: float = float("nan")
    tallies: list[StepTally] = field(default_factory=list)  # per env: the steps of its episode in progress
    last_supervisor_share: float = float("nan")  # the supervisor's mean weight in the last finished episode
    finished_shares: list[float] = field(default_factory=list)  # per env: the same, of that env's last finished episode
    verdicts: list[EpisodeVerdict | None] = field(default_factory=list)  # per env: its last finished episode's
    record: SupervisorRecord = field(default_factory=SupervisorRecord)  # what the supervisor has shown (common/trust.py)
    learner_record: LearnerRecord = field(default_factory=LearnerRecord)  # shares against returns (common/readiness.py)

    def __setstate__(self, state: dict) -> None:
        """
        A state saved before the learner's record was kept gets an empty one. One saved when the steps were tallied over
        all envs together (``step_count``, ...) gets that tally as its first env's: exact with one env. The counters of
        mechanisms retired in issue 46 (``holds``, ``fallbacks``, ``baseline_failure_rate``) go.
        """
        for name in ("holds", "fallbacks", "baseline_failure_rate"):
            state.pop(name, None)
        pooled = [state.pop(name, 0) for name in ("step_count", "share_sum", "override_count", "takeback_count")]
        pooled.append(state.pop("disagreement_sum", 0.0))
        defaults = {
            "learner_record": LearnerRecord(),
            "step_backs": 0,
            "checking": [],
            "learner_alone": [],
            "tallies": [StepTally(*pooled)] if pooled[0] else [],
            "finished_shares": [],
            "verdicts": [],
        }
        self.__dict__.update({**defaults, **state})

    def record_steps(
        self,
        weights: Sequence[float],
        overrides: Sequence[bool] | None = None,
        disagreements: Sequence[float] | None = None,
        takebacks: Sequence[bool] | None = None,
    ) -> None:
        """
        One env step of every env, each env's entry in its own episode's tally: the supervisor's weight executed, and
        what the arbitration saw (surely better, its disagreement, surely worse; none without the arbitration).
        """
        while len(self.tallies) < len(weights):
            self.tallies.append(StepTally())
        for i, weight in enumerate(weights):
            tally = self.tallies[i]
            tally.steps += 1
            tally.share += float(weight)
            tally.overrides += int(bool(overrides[i])) if overrides is not None else 0
            tally.disagreement += float(disagreements[i]) if disagreements is not None else 0.0
            tally.takebacks += int(bool(takebacks[i])) if takebacks is not None else 0

    def close_steps(self, env_idx: int = 0) -> dict[str, float]:
        """
        The means over the steps of env ``env_idx``'s episode that just ended (supervisor share, override rate
        ``mean [LB > 0]``, take-back rate ``mean [UB < 0]``, disagreement); that env's tally starts afresh. Per env, not
        over all envs: two episodes that end at the same step each get their own steps (pooled, the second got none).
        """
        tally = self.tallies[env_idx] if env_idx < len(self.tallies) else StepTally()
        means = tally.means()
        self.last_supervisor_share = means["supervisor_share"] if tally.steps else float("nan")
        while len(self.finished_shares) <= env_idx:
            self.finished_shares.append(float("nan"))
        self.finished_shares[env_idx] = self.last_supervisor_share
        if env_idx < len(self.tallies):
            self.tallies[env_idx] = StepTally()
        return means

    def record_verdict(self, env_idx: int, failed: bool, handover_jump: float | None, trust: float | None) -> None:
        """Keep env ``env_idx``'s :class:`EpisodeVerdict`, after its episode's update (and :meth:`close_steps`)."""
        while len(self.verdicts) <= env_idx:
            self.verdicts.append(None)
        share = self.finished_shares[env_idx] if env_idx < len(self.finished_shares) else float("nan")
        self.verdicts[env_idx] = EpisodeVerdict(bool(failed), self.k, trust, handover_jump, 0, share)

    def clear_steps(self) -> None:
        """Forget the steps of the episodes in progress: the envs restart (``learn`` with ``reset_num_timesteps``)."""
        self.tallies = []

    def record_episode(self, episode_return: float, failed: bool, window: int, check: bool = False) -> None:
        """One finished episode; a check (the supervisor or the learner alone) counts, but not in the blend's window."""
        self.episodes += 1
        self.failures += int(failed)
        if check:
            return
        self.episodes_since_decay += 1
        self.recent_returns.append(float(episode_return))
        self.recent_failures.append(bool(failed))
        del self.recent_returns[:-window], self.recent_failures[:-window]


def record_decay(state: SupervisionState, handover_jump: float) -> None:
    """Book a decay step (``k`` already lowered): the counters and the jump."""
    state.last_handover_jump = handover_jump
    state.episodes_since_decay = 0
    state.handovers += 1


def fails_more_than_alone(failures: int, episodes: int, alone_failures: int, alone: int, alpha: float = SIGNIFICANCE) -> bool:
    """
    Whether ``failures`` in ``episodes`` are significantly more than ``alone_failures`` in the supervisor's ``alone``
    episodes: Fisher's exact test, one-sided, ``P(X >= failures) < alpha`` for ``X`` hypergeometric (both counts from
    one rate). Both rates are uncertain: against 1 failure in 10 alone, 5 in a window of 10 are no evidence (0.07), 6 are
    (0.03); against 3 in 10, 8 are (0.03).
    """
    total, failed = episodes + alone, failures + alone_failures
    if failures == 0 or total == 0:
        return False
    tail = sum(
        math.comb(failed, x) * math.comb(total - failed, episodes - x) for x in range(failures, min(failed, episodes) + 1)
    )
    return tail / math.comb(total, episodes) < alpha


def stepped_back_k(k: float, fraction: float) -> float:
    """The ``k`` the gate sets when the blend fails significantly more than the supervisor alone: ``fraction`` back to 1."""
    return k + fraction * (1.0 - k)


def step_back_due(state: SupervisionState, k_decay_every: int, k_target_window: int, min_alone: int = 5) -> bool:
    """
    Whether the no-worse gate raises ``k`` after the episode just recorded (``supervisor_checks``): at a decay point,
    the failures of the window are significantly more than those of the supervisor's episodes alone
    (:func:`fails_more_than_alone`, once ``min_alone`` of them are in). Holding ``k`` does not bound the failures by the
    supervisor's: on ``lunar_check``'s soft supervisor the blend hovered in 140 episodes at ``k`` from 0.5 down, and a
    30-episode window that held ``k`` at 0.095 did not help the weak heuristic.
    """
    record = state.record
    if state.episodes_since_decay < k_decay_every or state.k >= 1.0 or record.alone < min_alone:
        return False
    recent = state.recent_failures[-k_target_window:]
    return fails_more_than_alone(sum(recent), len(recent), record.alone_failed, record.alone)


def decay_due(
    state: SupervisionState,
    k_decay_every: int,
    k_target_return: float | None,
    k_target_window: int,
    k_require_no_worse: bool = False,
    supervisor_failure_rate: float | None = None,
) -> bool:
    """
    Whether ``k`` drops after the episode just recorded (readiness gates included).

    :param supervisor_failure_rate: the no-worse gate holds ``k`` while the failures ``f`` of the window's ``n``
        episodes are significantly more than this rate ``p`` gives, ``P(X >= f | n, p) < 0.05``
        (:func:`significantly_more`): the supervisor's own, measured alone or by its record
        (``SupervisorRecord.alone_failure_rate`` / ``gate_failure_rate``); the gate is off without it
    """
    if state.k <= 0.0 or state.episodes_since_decay < k_decay_every:
        return False
    recent_failures = state.recent_failures[-k_target_window:]
    if k_require_no_worse and supervisor_failure_rate is not None:
        if significantly_more(sum(recent_failures), len(recent_failures), supervisor_failure_rate):
            return False
    if k_target_return is None:
        return True
    recent = state.recent_returns[-k_target_window:]
    return len(recent) >= k_target_window and sum(recent) / len(recent) >= k_target_return
