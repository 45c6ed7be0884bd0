"""Distributed tuning: two zoo workers at the same time share one optuna study through --storage.

* a journal file (one machine, no server);
* a PostgreSQL server (several machines): ``.ci/services`` installs and starts one and writes its
  URL to ``/tmp/sb3_supervised_pg_url`` (or set ``SB3_SUPERVISED_PG_URL``). Without a reachable
  server the test is skipped, unless ``CI`` is set: then it fails.
"""

import os
import subprocess
import sys
import uuid
from pathlib import Path

import optuna
import pytest

pytest.importorskip("rl_zoo3")

from optuna.trial import TrialState

from sb3_supervised.zoo.optimize import make_storage
from tests.test_zoo import FAST, subprocess_env

PG_URL_FILE = Path(os.environ.get("SB3_SUPERVISED_PG_URL_FILE", "/tmp/sb3_supervised_pg_url"))
WORKER_TIMEOUT = 240


def worker_command(storage: str, study_name: str, log_folder: str, *objective: str) -> list[str]:
    return [
        sys.executable, "-m", "sb3_supervised.zoo", "optimize", "--algo", "supervised_ddpg", "--env", "Pendulum-v1",
        "-n", "210", "-f", log_folder, "--n-trials", "1", "--storage", storage, "--study-name", study_name,
        "--eval-episodes", "1", "--no-optim-plots", "-params", "learning_starts:200", "failure:'negative_return'",
        *objective, *FAST,
    ]  # fmt: skip


def run_workers(commands: list[list[str]], cwd: Path) -> list[str]:
    """Start all workers at once, wait for all; fail with their output if one does not exit 0."""
    processes = [
        subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=subprocess_env())
        for command in commands
    ]
    outputs = []
    try:
        for process in processes:
            outputs.append(process.communicate(timeout=WORKER_TIMEOUT)[0])
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
    for i, (process, output) in enumerate(zip(processes, outputs, strict=False)):
        assert process.returncode == 0, f"worker {i} exited {process.returncode}:\n{output[-4000:]}"
    return outputs


def check_shared_study(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    trials = study.get_trials(states=[TrialState.COMPLETE])
    assert len(trials) == 2, [t.state for t in study.trials]
    assert sorted(t.number for t in trials) == [0, 1]
    workers = {t.user_attrs["worker"] for t in trials}
    assert len(workers) == 2, workers  # one trial from each process
    for trial in trials:
        assert trial.user_attrs["episodes"] == 1 and trial.user_attrs["failures"] == 1
    return trials


def test_two_workers_share_a_journal_file(tmp_path):
    journal = str(tmp_path / "optuna" / "study.log")
    penalty = ["--failure-penalty", "10"]
    outputs = run_workers([worker_command(journal, "shared", f"logs{i}", *penalty) for i in range(2)], tmp_path)
    assert all("Objective: maximize mean_reward - 10.0 * failures" in output for output in outputs)
    study = optuna.load_study(study_name="shared", storage=make_storage(journal))
    for trial in check_shared_study(study):
        assert trial.value == pytest.approx(trial.user_attrs["mean_reward"] - 10.0 * trial.user_attrs["failures"])


def postgres_url() -> str:
    """The test server's URL; skip (fail under CI) when there is none or it does not answer."""
    url = os.environ.get("SB3_SUPERVISED_PG_URL") or (PG_URL_FILE.read_text().strip() if PG_URL_FILE.is_file() else None)
    reason = None
    if not url:
        reason = f"no PostgreSQL URL: run .ci/services (it writes {PG_URL_FILE}) or set SB3_SUPERVISED_PG_URL"
    else:
        try:
            import sqlalchemy

            engine = sqlalchemy.create_engine(url, connect_args={"connect_timeout": 5})
            with engine.connect() as connection:
                connection.execute(sqlalchemy.text("SELECT 1"))
            engine.dispose()
        except Exception as error:
            reason = f"PostgreSQL at {url} is not reachable: {type(error).__name__}: {error}"
    if reason is not None:
        if os.environ.get("CI", "").lower() not in ("", "0", "false", "no"):
            pytest.fail(f"CI is set and {reason}")
        pytest.skip(reason)
    return url


def test_two_workers_share_a_postgresql_study(tmp_path):
    url = postgres_url()
    study_name = f"sb3-supervised-test-{uuid.uuid4().hex[:8]}"
    try:
        run_workers([worker_command(url, study_name, f"logs{i}", "--multi-objective") for i in range(2)], tmp_path)
        study = optuna.load_study(study_name=study_name, storage=url)
        assert len(study.directions) == 2
        for trial in check_shared_study(study):
            assert trial.values == [pytest.approx(trial.user_attrs["mean_reward"]), 1.0]
    finally:
        try:
            optuna.delete_study(study_name=study_name, storage=url)
        except KeyError:
            pass
