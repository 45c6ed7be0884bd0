"""How far to trust the supervisor overall, from what it has shown: the record behind ``adaptive_trust``.

A user does not know how good their controller is, so the model measures it while training. After
every episode the record takes two kinds of evidence:

- **failures while it acted**: each episode counts for the supervisor with its share ``w̄`` of the
  executed action (the mean of ``w(s)``), failed or not. The supervisor's failure rate is estimated as
  ``p = (Σ w̄·failed + a) / (Σ w̄ + a + b)`` (a Beta prior of mean ``a / (a + b)`` = 5 %, worth 10 episodes),
  and ``trust_failures`` falls linearly from 1 at ``p ≤ FAILURE_OK`` to 0 at ``p ≥ FAILURE_BAD``;
- **returns, through the critics**: per step, the ensemble says whether the learner's action is surely
  better than the supervisor's (LB > 0) or surely worse (UB < 0) (:mod:`~sb3_supervised.common.arbitration`).
  Their shares over recent episodes (an exponential average, ``VERDICT_MEMORY``), ``o`` and ``u``, give
  ``trust_returns = (u + c) / (o + u + c)``: 1 while the critics find nothing either way, lower as they
  find the learner better more often than the supervisor, so a supervisor that never fails still loses
  trust when it is weak (HalfCheetah's weak gait never falls: its returns are what is weak).

``trust = trust_failures · trust_returns``, in [0, 1]. The model uses it where a fixed setting would
have to know the supervisor's quality (:mod:`~sb3_supervised.common.presets`, ``preset="adaptive"``):
the release margin ``2 trust - 1`` (1: keep imitating unless the learner is surely better, as a good
supervisor needs; -1: imitate only where the supervisor is surely better, as a weak one needs), and the
imitation floor ``imitation_floor · trust``.
"""

from dataclasses import dataclass

FAILURE_PRIOR = (0.5, 9.5)  # Beta(a, b): mean 5 %, the weight of 10 episodes
FAILURE_OK, FAILURE_BAD = 0.05, 0.15  # failure rates of full trust and of none
VERDICT_MEMORY = 0.9  # per episode: the exponential average of the verdicts' shares
VERDICT_PRIOR = 0.1  # c: the share of verdicts for the supervisor it is credited with before any is seen


@dataclass
class SupervisorRecord:
    """What the supervisor has shown so far; saved with the model (inside its ``SupervisionState``)."""

    acted: float = 0.0  # Σ w̄ over the episodes
    failed: float = 0.0  # Σ w̄ over the failed episodes
    learner_better: float = 0.0  # o: the recent share of steps where the learner was surely better
    supervisor_better: float = 0.0  # u: the recent share of steps where the supervisor was
    episodes: int = 0

    def record_episode(self, share: float, failed: bool, learner_better: float, supervisor_better: float) -> None:
        """
        One finished episode.

        :param share: the supervisor's mean weight ``w̄`` in the episode's executed actions
        :param failed: whether the episode was a failure
        :param learner_better: the share of its steps where the ensemble found the learner surely better
        :param supervisor_better: the share of its steps where it found the supervisor surely better
        """
        self.acted += share
        self.failed += share * float(failed)
        memory = VERDICT_MEMORY if self.episodes else 0.0
        self.learner_better = memory * self.learner_better + (1 - memory) * learner_better
        self.supervisor_better = memory * self.supervisor_better + (1 - memory) * supervisor_better
        self.episodes += 1

    @property
    def failure_rate(self) -> float:
        """The supervisor's estimated failure rate while it acts (the posterior mean)."""
        a, b = FAILURE_PRIOR
        return (self.failed + a) / (self.acted + a + b)

    @property
    def trust_failures(self) -> float:
        return min(1.0, max(0.0, (FAILURE_BAD - self.failure_rate) / (FAILURE_BAD - FAILURE_OK)))

    @property
    def trust_returns(self) -> float:
        c = VERDICT_PRIOR
        return (self.supervisor_better + c) / (self.learner_better + self.supervisor_better + c)

    @property
    def trust(self) -> float:
        """In [0, 1]: 1 for a supervisor that neither fails nor is found worse than the learner."""
        return self.trust_failures * self.trust_returns
