"""Whether the learner is ready for the states it takes, from the returns measured, not from the critics.

The critics can be sure of a learner's action where they have never seen what it leads to: an action off
the supervisor's data, in a sparse-reward task above all (PandaPush: with the choice at the record's margin
the critics handed 60-75 % of the steps to a learner that then pushed the cube off the table 47 times).
The episodes' returns are the check. Over the last ``READINESS_WINDOW`` episodes, the discounted return
``G`` from the start is regressed on the supervisor's share ``w̄`` of the episode's executed actions,

    G ≈ a + b · w̄,   b = Σ (w̄ - mean w̄)(G - mean G) / Σ (w̄ - mean w̄)²   (least squares),

so ``b`` is what the supervisor's acting adds to the return per unit of share: ``b > 0`` where the
learner-led episodes went worse. The learner is found worse when ``b`` is significant
(``b / se(b) > SIGNIFICANT``); without that evidence (the shares did not vary enough, or the returns did not
follow them) the critics' verdicts stand. Under ``choose_action`` a learner found worse must clear a margin
``MARGIN_RAISE`` standard deviations of the ensemble higher
(:attr:`~sb3_supervised.common.acting.ActingMixin.choice_margin`): the supervisor takes the states back until
the learner's episodes no longer go worse, and the window forgets, so the learner gets them again to try.
"""

import math
from dataclasses import dataclass, field

READINESS_WINDOW = 20  # episodes regressed
SIGNIFICANT = 2.0  # t statistic of the slope
MARGIN_RAISE = 2.0  # standard deviations of the ensemble added to the choice's margin at no readiness


def share_slope(shares: list[float], returns: list[float]) -> tuple[float, float]:
    """
    The least-squares slope ``b`` of the returns on the shares and its standard error (``nan`` with fewer than
    3 episodes, or shares that do not vary).
    """
    n = len(shares)
    if n < 3:
        return float("nan"), float("nan")
    mean_w, mean_g = sum(shares) / n, sum(returns) / n
    sxx = sum((w - mean_w) ** 2 for w in shares)
    if sxx < 1e-6:
        return float("nan"), float("nan")
    slope = sum((w - mean_w) * (g - mean_g) for w, g in zip(shares, returns, strict=True)) / sxx
    intercept = mean_g - slope * mean_w
    residual = sum((g - intercept - slope * w) ** 2 for w, g in zip(shares, returns, strict=True)) / (n - 2)
    return slope, math.sqrt(residual / sxx)


@dataclass
class LearnerRecord:
    """The last episodes' supervisor shares and discounted returns; saved with the model (in ``SupervisionState``)."""

    shares: list[float] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)

    def record_episode(self, share: float, discounted_return: float) -> None:
        self.shares.append(float(share))
        self.returns.append(float(discounted_return))
        del self.shares[:-READINESS_WINDOW], self.returns[:-READINESS_WINDOW]

    @property
    def learner_worse(self) -> bool:
        """Whether the episodes the learner led more of returned significantly less (a positive slope ``b``)."""
        slope, error = share_slope(self.shares, self.returns)
        return not math.isnan(slope) and slope > 0 and slope > SIGNIFICANT * error
