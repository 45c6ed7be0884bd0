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
    kept in :attr:`rows` and appended to a CSV as it happens (an interrupted run keeps what it logged).

    The environments must be wrapped in SB3's ``Monitor`` (``make_vec_env`` and the zoo do it): the return
    and length are its ``info["episode"]``.

    :param path: the CSV file, or a folder to write ``supervision.csv`` in; None: the SB3 logger's folder
        (``tensorboard_log`` or a configured logger), else the rows are only kept in memory
    :param failure: the failure rule (a name of :mod:`~sb3_supervised.common.safety` or a callable); None: the
        model's own ``failure``, or ``"auto"``
    :param verbose: SB3's verbosity
    """

    writes = True  # False: rows in memory only (the experiments' recorder writes its own CSV)

    def __init__(self, path: str | Path | None = None, failure: str | FailureFn | None = None, verbose: int = 0):
        super().__init__(verbose)
        self.path = None if path is None else Path(path)
        self.failure = failure
        self.rows: list[dict[str, Any]] = []
        self._handovers = 0
        self._costs: np.ndarray | None = None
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

    def _init_callback(self) -> None:
        rule = self.failure if self.failure is not None else getattr(self.model, "failure", "auto")
        self._failure = resolve_failure(rule, env_id_of(self.training_env))
        if isinstance(self._failure, AutoFailure):
            self._failure.in_use = False  # the schedule's own rule warns where it matters; the log only counts
        if not self.writes:
            return
        path = self._log_path()
        if path is None:
            warnings.warn(
                "SupervisionMonitor has no folder to write to (no path, no tensorboard_log): the rows are kept in "
                "its .rows only. Pass SupervisionMonitor(path=...) to write them",
                stacklevel=2,
            )
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not path.exists() or path.stat().st_size == 0
        if not fresh:
            with open(path) as existing:
                self._offset = sum(1 for _ in existing) - 1 - len(self.rows)
        self._file = open(path, "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=COLUMNS)
        if fresh:
            self._writer.writeheader()
        self.log_path = path

    def _on_step(self) -> bool:
        if self._costs is None:
            self._costs = np.zeros(len(self.locals["infos"]))
        for env_idx, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"], strict=True)):
            if "cost" in info:
                self._costs[env_idx] += float(info["cost"])
                info = {**info, "episode_cost": self._costs[env_idx]}
            if not done:
                continue
            self._costs[env_idx] = 0.0
            if "episode" in info:
                self._add(self.episode_row(env_idx, info))
        return True

    def episode_row(self, env_idx: int, info: dict[str, Any]) -> dict[str, Any]:
        """The row of the episode that just ended in env ``env_idx``, whose last ``info`` this is."""
        state = getattr(self.model, "supervision_state", None)
        ret, length = float(info["episode"]["r"]), int(info["episode"]["l"])
        jump = float("nan")
        if state is not None and state.handovers > self._handovers:
            self._handovers, jump = state.handovers, state.last_handover_jump
        terminated = not info.get("TimeLimit.truncated", False)
        k = getattr(self.model, "k", 0.0)
        if state is not None:  # the supervisor's mean weight in this episode's executed actions
            shares = state.finished_shares
            share = shares[env_idx] if env_idx < len(shares) else float("nan")
        else:
            guide_share = getattr(self.model, "guide_share", None)  # JSRL: the guide's share of the episode's steps
            share = guide_share(env_idx, length) if guide_share is not None else k
        trust = self.model.trust if getattr(self.model, "adaptive_trust", False) else float("nan")  # type: ignore[attr-defined]
        return {
            "episode": self._offset + len(self.rows) + 1,
            "timesteps": self.num_timesteps,
            "return": ret,
            "length": length,
            "failure": int(self._failure(ret, terminated, info)),
            "k": state.k if state is not None else k,
            "handover_jump": jump,
            "fallbacks": state.fallbacks if state is not None else 0,
            "supervisor_share": share,
            "trust": trust,
        }

    def _add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if self._writer is not None:
            self._writer.writerow(row)
            self._file.flush()

    def _on_training_end(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = self._writer = None
