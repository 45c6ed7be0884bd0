"""One row per finished episode of what the hand-over did: the log that ``python -m sb3_supervised.plot`` draws.

SB3's ``Monitor`` records each episode's return and length; a supervised run has more to show: whether the
episode was a failure, the combination factor ``k`` after it, the supervisor's share of the executed actions
and the trust in it. :class:`SupervisionMonitor` writes them, episode by episode, to ``supervision.csv``
(in the SB3 logger's folder unless given a path), for any SB3 model (``k`` and the share are 0 without a
supervisor), so a plain run can be drawn beside a supervised one.
"""

import csv
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_supervised.common.safety import AutoFailure, FailureFn, env_id_of, resolve_failure

COLUMNS = [
    "episode", "timesteps", "return", "length", "failure", "k", "handover_jump", "fallbacks", "supervisor_share", "trust"
]  # fmt: skip
FILE_NAME = "supervision.csv"


class SupervisionMonitor(BaseCallback):
    """
    Per finished episode: return, length, failure, ``k``, hand-over jump, fallbacks, supervisor share and trust,
    kept in :attr:`rows` and appended to a CSV as it happens (an interrupted run keeps what it logged). ``fallbacks``
    is 0: the fallback shield that counted them was retired in issue 46; the column stays, so old and new CSVs read alike.

    On a supervised model a row is the schedule's verdict on its own episode, as it stood right after that episode's
    update (:class:`~sb3_supervised.common.schedule.EpisodeVerdict`; envs that end at the same step are updated one after
    the other): its failure, ``k``, trust, and the jump of a hand-over at that very episode (else nan).

    One monitor, one run: a ``learn()`` that continues the model (``reset_num_timesteps=False``, its timesteps at or past
    the last row's) appends to the CSV and goes on counting episodes; any other run starts the CSV afresh, overwriting
    it as SB3's ``Monitor`` does (give each run its own path to keep both), and :attr:`rows` with it.

    The environments must be wrapped in SB3's ``Monitor`` (``make_vec_env`` and the zoo do it): the return
    and length are its ``info["episode"]``.

    :param path: the CSV file, or a folder to write ``supervision.csv`` in; None: the SB3 logger's folder
        (``tensorboard_log`` or a configured logger), else the rows are only kept in memory
    :param failure: the failure rule (a name of :mod:`~sb3_supervised.common.safety` or a callable), applied by the
        monitor to each episode (the cost summed over the episode); None: the schedule's own verdict on a supervised
        model, the model's ``failure`` or ``"auto"`` on any other
    :param verbose: SB3's verbosity
    """

    writes = True  # False: rows in memory only (the experiments' recorder writes its own CSV)

    def __init__(self, path: str | Path | None = None, failure: str | FailureFn | None = None, verbose: int = 0):
        super().__init__(verbose)
        self.path = None if path is None else Path(path)
        self.failure = failure
        self.rows: list[dict[str, Any]] = []
        self._costs = np.zeros(0)  # per env: the summed info["cost"] of the episode in progress
        self._reports_cost = np.zeros(0, dtype=bool)  # per env: whether that episode reported a cost yet
        self._obs_at_end: Any = None  # the model's last observation when the previous learn() ended
        self._file: Any = None
        self._writer: Any = None
        self._offset = 0  # rows already in the file from an earlier run (a continued one): episodes go on counting
        self.log_path: Path | None = None

    def _log_path(self) -> Path | None:
        if self.path is not None:
            return self.path / FILE_NAME if self.path.suffix != ".csv" else self.path
        # SB3 gives every logger a folder, a fresh temporary one unless tensorboard_log or set_logger chose it
        chosen = self.model.tensorboard_log is not None or getattr(self.model, "_custom_logger", False)
        folder = self.logger.get_dir() if chosen else None
        return Path(folder) / FILE_NAME if folder else None

    def _continues(self, last: dict[str, Any] | None) -> bool:
        """
        Whether this ``learn()`` continues the run whose last row is ``last``: SB3 kept the model's timesteps
        (``reset_num_timesteps=False``; else they restart at 0) and they are at or past the row's.
        """
        try:
            return last is not None and 0 < int(last["timesteps"]) <= self.model.num_timesteps
        except (KeyError, TypeError, ValueError):  # not a row of ours
            return False

    def _init_callback(self) -> None:
        self._offset = 0
        rule = self.failure if self.failure is not None else getattr(self.model, "failure", "auto")
        self._failure = resolve_failure(rule, env_id_of(self.training_env))
        if isinstance(self._failure, AutoFailure):
            self._failure.in_use = False  # the schedule's own rule warns where it matters; the log only counts
        path = self._log_path() if self.writes else None
        if path is None:
            if not self._continues(self.rows[-1] if self.rows else None):
                self.rows = []
            if self.writes:
                warnings.warn(
                    "SupervisionMonitor has no folder to write to (no path, no tensorboard_log): the rows are kept in "
                    "its .rows only. Pass SupervisionMonitor(path=...) to write them",
                    stacklevel=2,
                )
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        existing: list[dict[str, Any]] = []
        if path.exists():
            with open(path, newline="") as file:
                existing = list(csv.DictReader(file))
        continued = self._continues(existing[-1] if existing else None)
        if continued:
            self._offset = len(existing) - len(self.rows)
        else:
            self.rows = []  # a new run: a new file
        self._file = open(path, "a" if continued else "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=COLUMNS)
        if not continued:
            self._writer.writeheader()
        self.log_path = path

    def _on_training_start(self) -> None:
        obs = getattr(self.model, "_last_obs", None)
        if obs is None or obs is not self._obs_at_end:  # SB3 reset the envs: the episodes in progress were cut off
            self._costs, self._reports_cost = np.zeros(0), np.zeros(0, dtype=bool)

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        if len(self._costs) != len(infos):
            self._costs, self._reports_cost = np.zeros(len(infos)), np.zeros(len(infos), dtype=bool)
        for env_idx, (info, done) in enumerate(zip(infos, self.locals["dones"], strict=True)):
            if "cost" in info:
                self._costs[env_idx] += float(info["cost"])
                self._reports_cost[env_idx] = True
            if not done:
                continue
            if self._reports_cost[env_idx]:  # as the schedule's failure rules read it: summed over the episode
                info = {**info, "episode_cost": float(self._costs[env_idx])}
            self._costs[env_idx], self._reports_cost[env_idx] = 0.0, False
            if "episode" in info:
                self._add(self.episode_row(env_idx, info))
        return True

    def episode_row(self, env_idx: int, info: dict[str, Any]) -> dict[str, Any]:
        """The row of the episode that just ended in env ``env_idx``, whose last ``info`` this is."""
        ret, length = float(info["episode"]["r"]), int(info["episode"]["l"])
        state = getattr(self.model, "supervision_state", None)
        verdicts = state.verdicts if state is not None else []
        verdict = verdicts[env_idx] if env_idx < len(verdicts) else None  # the schedule's, just now: it runs first
        if verdict is not None and self.failure is None:
            failure = verdict.failure
        else:
            failure = self._failure(ret, not info.get("TimeLimit.truncated", False), info)
        if verdict is not None:
            k, fallbacks, share = verdict.k, verdict.fallbacks, verdict.supervisor_share
            jump = float("nan") if verdict.handover_jump is None else verdict.handover_jump
            trust = float("nan") if verdict.trust is None else verdict.trust
        else:  # no schedule: no hand-over, no trust
            k, jump, fallbacks, trust = getattr(self.model, "k", 0.0), float("nan"), 0, float("nan")
            guide_share = getattr(self.model, "guide_share", None)  # JSRL: the guide's share of the episode's steps
            share = guide_share(env_idx, length) if guide_share is not None else k
        return {
            "episode": self._offset + len(self.rows) + 1,
            "timesteps": self.num_timesteps,
            "return": ret,
            "length": length,
            "failure": int(failure),
            "k": k,
            "handover_jump": jump,
            "fallbacks": fallbacks,
            "supervisor_share": share,
            "trust": trust,
        }

    def _add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if self._writer is not None:
            self._writer.writerow(row)
            self._file.flush()

    def _on_training_end(self) -> None:
        self._obs_at_end = getattr(self.model, "_last_obs", None)
        if self._file is not None:
            self._file.close()
            self._file = self._writer = None
