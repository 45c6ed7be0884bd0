"""How far to trust the supervisor overall, from what it has shown: the record behind ``adaptive_trust``.

A user does not know how good their controller is, so the model measures it while training. After
every episode the record takes two kinds of evidence. Both are read from the supervisor's own episodes (``w̄ = 1``: at
``k = 1``, or a check, ``supervisor_checks``) once ``MIN_ACTED`` of them are in: a blended episode's failure is the
blend's, and charging it to a controller whose own episodes never fail took the README swing-up's trust to 0.18 by
episode 28 with 0 failures in its 10 episodes alone. Before that, every episode counts with the supervisor's share
``w̄`` of its executed action (the mean of ``w(s)``):

- **failures while it acted**: the supervisor's failure rate is estimated as
  ``p = (Σ w̄·failed + a) / (Σ w̄ + a + b)`` (a Beta prior of mean ``a / (a + b)`` = 5 %, worth 10 episodes),
  and ``trust_failures`` falls linearly from 1 at ``p ≤ FAILURE_OK`` to 0 at ``p ≥ FAILURE_BAD``;
- **returns while it acted, against what the critics expect of the learner**: the supervisor's mean
  discounted return from the episodes' start states ``G`` (and its spread ``σ_G``), share-weighted, against
  a recent average ``V`` of the ensemble's lower bound on the learner's value at those states,
  ``mean_i Q_i(s_0, μ_a(s_0)) - std_i Q_i(s_0, μ_a(s_0))``, in the env's own reward units (under
  ``VecNormalize(norm_reward=True)`` the model scales the critics' values back). ``trust_returns`` falls linearly from 1
  at ``V - C ≤ G`` to 0 at ``V - C ≥ G + RETURN_TOLERANCE · max(σ_G, RETURN_FLOOR · max(|G|, 1))``: the floor keeps it
  continuous where the returns do not vary (an LQR that never falls). A supervisor that never fails still loses trust when
  the critics are sure the learner does better from where episodes start (HalfCheetah's weak gait never
  falls: its returns are what is weak). Nothing is concluded before ``MIN_ACTED`` episodes' worth of it.

  The critics' values are calibrated against what was measured first (Cal-QL grounds Q in Monte Carlo
  returns for the same reason): ``C``, a recent average over every episode of ``mean_i Q_i(s_0, μ_c(s_0)) - G``
  (the critics' value of what acted, the supervisor's own action in a check, against the return it got), is taken off
  ``V``. An untrained critic near 0 above returns of -5 (Reacher) would otherwise read as a learner far better than the
  supervisor; with ``C``, ``V - C`` is the return measured plus the advantage the critics see of the learner over what
  acted.

``trust = trust_failures · trust_returns``, in [0, 1]. The model uses it where a fixed setting would
have to know the supervisor's quality (``preset="adaptive"``, :mod:`~sb3_supervised.common.presets`):
the release margin of the imitation term ``2 trust - 1`` (1: keep imitating unless the learner is surely
better, what a good supervisor needs; -1: imitate only where the supervisor is surely better, what a weak
one needs), and how far the learner may take a state where it is surely better (``w = k · max(trust, k)``).
"""

import math
from dataclasses import dataclass

FAILURE_PRIOR = (0.5, 9.5)  # Beta(a, b): mean 5 %, the weight of 10 episodes
FAILURE_OK, FAILURE_BAD = 0.05, 0.15  # failure rates of full trust and of none
RETURN_TOLERANCE = 1.0  # in the supervisor's own spread of returns: V this far above G leaves no trust
RETURN_FLOOR = 0.01  # the least spread, as a fraction of |G| (at least 1): returns that never vary are no exact bar
VALUE_MEMORY = 0.9  # per episode: the exponential averages of the learner's value bound and of the critics' error
MIN_ACTED = 5.0  # Σ w̄ before the returns are compared
ALONE_SHARE = 1.0 - 1e-6  # w̄ of an episode the supervisor acted alone in


def posterior_rate(failed: float, acted: float) -> float:
    """The posterior mean of a failure rate under ``FAILURE_PRIOR``, after ``failed`` failures in ``acted`` episodes' worth."""
    a, b = FAILURE_PRIOR
    return (failed + a) / (acted + a + b)


def gate_rate(failed: float, acted: float) -> float:
    """What the no-worse gate tests against: the posterior mean, or the observed rate where higher, once ``MIN_ACTED`` in."""
    if acted < MIN_ACTED:
        return posterior_rate(failed, acted)
    return max(posterior_rate(failed, acted), failed / acted)


@dataclass
class SupervisorRecord:
    """What the supervisor has shown so far; saved with the model (inside its ``SupervisionState``)."""

    acted: float = 0.0  # Σ w̄ over the episodes
    failed: float = 0.0  # Σ w̄ over the failed episodes
    returns: float = 0.0  # Σ w̄ G
    squares: float = 0.0  # Σ w̄ G²
    learner_value: float | None = None  # V: the recent average of the critics' lower bound at the start states
    episodes: int = 0
    bias: float | None = None  # C: the recent average of the critics' value of what acted minus the return it got
    alone: int = 0  # episodes the supervisor acted alone in (w̄ = 1: at k = 1, or a check episode)
    alone_failed: int = 0  # those of them that failed
    alone_returns: float = 0.0  # Σ G over them
    alone_squares: float = 0.0  # Σ G² over them

    def __setstate__(self, state: dict) -> None:
        """
        A record saved before the episodes alone were counted starts counting them now; one saved before their returns
        were summed takes the share-weighted mean and spread for them (an estimate: the sums were not kept). The
        learner's failures (``adaptive_trust="relative"``, retired in issue 46) go.
        """
        state = {name: value for name, value in state.items() if name not in ("learner_acted", "learner_failed")}
        self.__dict__.update({"alone": 0, "alone_failed": 0, **state})
        if "alone_returns" not in state:
            mean, spread = (0.0, 0.0) if self.acted <= 0 else _mean_spread(self.returns, self.squares, self.acted)
            self.alone_returns, self.alone_squares = self.alone * mean, self.alone * (mean**2 + spread**2)

    def record_episode(
        self,
        share: float,
        failed: bool,
        discounted_return: float,
        learner_value: float | None,
        executed_value: float | None = None,
    ) -> None:
        """
        One finished episode.

        :param share: the supervisor's mean weight ``w̄`` in the episode's executed actions
        :param failed: whether the episode was a failure
        :param discounted_return: ``Σ_t γ^t r_t`` from its start state
        :param learner_value: the critics' lower bound on the learner's value at that start state (None: unknown)
        :param executed_value: the critics' mean value of the combined action at that start state (None: unknown)
        """
        self.acted += share
        self.failed += share * float(failed)
        if share >= ALONE_SHARE:
            self.alone += 1
            self.alone_failed += int(failed)
            self.alone_returns += discounted_return
            self.alone_squares += discounted_return**2
        self.returns += share * discounted_return
        self.squares += share * discounted_return**2
        if learner_value is not None:
            previous = self.learner_value
            self.learner_value = (
                learner_value if previous is None else VALUE_MEMORY * previous + (1 - VALUE_MEMORY) * learner_value
            )
        if executed_value is not None:
            error = executed_value - discounted_return
            self.bias = error if self.bias is None else VALUE_MEMORY * self.bias + (1 - VALUE_MEMORY) * error
        self.episodes += 1

    @property
    def calibrated_learner_value(self) -> float | None:
        """``V - C``: the critics' lower bound on the learner, less their recent error on what acted (None before any)."""
        if self.learner_value is None:
            return None
        return self.learner_value - (self.bias if self.bias is not None else 0.0)

    @property
    def clean(self) -> bool:
        """Whether the evidence is the supervisor's own episodes (``MIN_ACTED`` of them in), not every episode by share."""
        return self.alone >= MIN_ACTED

    @property
    def failure_rate(self) -> float:
        """
        The supervisor's estimated failure rate (the posterior mean): over its own episodes once :attr:`clean`, else over
        every episode by its share.
        """
        if self.clean:
            return posterior_rate(self.alone_failed, self.alone)
        return posterior_rate(self.failed, self.acted)

    @property
    def gate_failure_rate(self) -> float:
        """
        The rate the no-worse gate tests the last episodes' failures against: the posterior mean, or the rate
        observed ``Σ w̄·failed / Σ w̄`` where that is higher, once ``MIN_ACTED`` episodes' worth of it is in.

        The prior keeps the trust from concluding on a few episodes, but in the gate it made the supervisor's own
        failures look worse than the supervisor: with one that fails every episode, 10 failures in 10 stayed
        significant against ``(n + 0.5) / (n + 10)`` through episode 26, and held ``k`` at 1, where only it acts.
        """
        return gate_rate(self.failed, self.acted)

    @property
    def alone_failure_rate(self) -> float:
        """
        The no-worse gate's rate under ``supervisor_checks``: measured on the episodes the supervisor acted alone in,
        the posterior mean or the rate observed where that is higher (as :attr:`gate_failure_rate`), once
        ``MIN_ACTED`` of them are in; before, :attr:`gate_failure_rate`.

        The share-weighted rate counts a blended episode's failure as the supervisor's by its share: with a
        supervisor that fails 21 % alone (``lunar_check``'s soft one), the blend's failures took that rate to
        0.48-0.60 in episodes 10-30, and the gate compared the blend with itself.
        """
        if self.alone < MIN_ACTED:
            return self.gate_failure_rate
        return gate_rate(self.alone_failed, self.alone)

    @property
    def trust_failures(self) -> float:
        """1 at ``p ≤ FAILURE_OK``, falling linearly to 0 at ``p ≥ FAILURE_BAD``."""
        return min(1.0, max(0.0, (FAILURE_BAD - self.failure_rate) / (FAILURE_BAD - FAILURE_OK)))

    @property
    def supervisor_return(self) -> tuple[float, float]:
        """
        ``(G, σ_G)``: the mean and spread of the supervisor's discounted returns, over its own episodes once :attr:`clean`,
        else share-weighted over every episode (nan before any).
        """
        if self.clean:
            return _mean_spread(self.alone_returns, self.alone_squares, self.alone)
        if self.acted <= 0:
            return float("nan"), float("nan")
        return _mean_spread(self.returns, self.squares, self.acted)

    @property
    def trust_returns(self) -> float:
        """1 at ``V - C ≤ G``, falling linearly to 0 a tolerance above: ``RETURN_TOLERANCE · max(σ_G, RETURN_FLOOR · |G|)``."""
        value = self.calibrated_learner_value
        if self.acted < MIN_ACTED or value is None:
            return 1.0
        mean, spread = self.supervisor_return
        gap = (value - mean) / (RETURN_TOLERANCE * max(spread, RETURN_FLOOR * max(abs(mean), 1.0)))
        return min(1.0, max(0.0, 1.0 - gap))

    @property
    def trust(self) -> float:
        """In [0, 1]: 1 for a supervisor that neither fails nor is expected to be beaten by the learner."""
        return self.trust_failures * self.trust_returns


def _mean_spread(total: float, squares: float, weight: float) -> tuple[float, float]:
    """The weighted mean and standard deviation from ``Σ w x``, ``Σ w x²`` and ``Σ w`` (``weight > 0``)."""
    mean = total / weight
    return mean, math.sqrt(max(squares / weight - mean**2, 0.0))
