"""SB3's own tests of DDPG, TD3 and SAC, run with our classes in their place (``scripts/sb3_suite_plugin.py``).

    python scripts/run_sb3_suite.py                 # both modes, SB3's tests of the installed version
    python scripts/run_sb3_suite.py --mode k0 --tests path/to/stable-baselines3/tests

Without ``--tests`` the sdist of the installed stable-baselines3 (it ships ``tests/``) is fetched with
``pip download`` into ``--cache``. Prints a table per mode and exits 1 on a failure not listed in
``EXPECTED``: the tests that measure learning with a fixed, useless supervisor (the plugin's middle of
the action box) in the ``default`` mode, and the two that ask for SB3's own buffer class by identity.
Besides the tests whose names say DDPG, TD3 or SAC, SB3's n-step file runs whole: its SAC and TD3 tests ask for
buffers by class and keywords, and their names do not say so.
"""

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import stable_baselines3

HERE = Path(__file__).resolve().parent
SELECT = "DDPG or TD3 or SAC or test_n_step_replay"
IGNORED = ("test_utils.py",)  # imports ale_py (Atari) at module level; it tests no DDPG / TD3 / SAC
SAME_CLASS = {  # ``type(model.replay_buffer) is ReplayBuffer``: ours is its subclass that stores the supervisor's actions
    f"test_n_step_replay.py::test_n_steps_warns_with_custom_replay_buffer_class[{name}]": "the buffer is SB3's subclass"
    for name in ("ReplayBuffer", "NStepReplayBuffer")
}
# mode -> test id -> why it cannot pass there
EXPECTED: dict[str, dict[str, str]] = {
    "k0": SAME_CLASS,
    "default": {
        **SAME_CLASS,
        **{
            f"test_identity.py::test_continuous[{algo}]": "learns identity in 400 steps while a constant supervisor acts"
            for algo in ("DDPG", "TD3", "SAC")
        },
        "test_gae.py::test_infinite_horizon[True-SAC]": "reads Q at the learner's action, where the critic has no data",
    },
}


def fetch_tests(cache: Path) -> Path:
    """SB3's ``tests/`` from the sdist of the installed version."""
    version = stable_baselines3.__version__
    folder = cache / f"stable_baselines3-{version}"
    if not (folder / "tests").is_dir():
        cache.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", f"stable-baselines3=={version}", "--no-binary", ":all:", "--no-deps",
             "-q", "-d", str(cache)],
            check=True,
        )  # fmt: skip
        with tarfile.open(cache / f"stable_baselines3-{version}.tar.gz") as archive:
            archive.extractall(cache, filter="data")
    return folder / "tests"


def run(mode: str, tests: Path, extra: list[str]) -> dict[str, str]:
    """Test id -> ``passed`` / ``failed`` / ``skipped`` for one mode."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.xml"
        env = {**os.environ, "SB3_SUITE_MODE": mode, "PYTHONPATH": f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        ignores = [f"--ignore={tests / name}" for name in IGNORED]
        command = [sys.executable, "-m", "pytest", "-p", "sb3_suite_plugin", "-p", "no:cacheprovider", "-q", "-k", SELECT,
                   *ignores, f"--junitxml={report}", *extra, str(tests)]  # fmt: skip
        subprocess.run(command, env=env, cwd=tests, check=False)
        outcomes = {}
        for case in ET.parse(report).iter("testcase"):
            name = f"{case.get('classname', '').split('.')[-1]}.py::{case.get('name')}"
            failed = case.find("failure") is not None or case.find("error") is not None
            outcomes[name] = "failed" if failed else "skipped" if case.find("skipped") is not None else "passed"
    return outcomes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mode", choices=("k0", "default", "both"), default="both")
    parser.add_argument("--tests", type=Path, help="SB3's tests/ folder (default: fetched for the installed version)")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "sb3_suite")
    args, extra = parser.parse_known_args()
    tests = args.tests or fetch_tests(args.cache)
    unexpected = 0
    for mode in ("k0", "default") if args.mode == "both" else (args.mode,):
        outcomes = run(mode, tests, extra)
        failed = sorted(name for name, outcome in outcomes.items() if outcome == "failed")
        counts = {outcome: list(outcomes.values()).count(outcome) for outcome in ("passed", "failed", "skipped")}
        print(f"\n| SB3 {stable_baselines3.__version__}, mode {mode} | passed | failed | skipped |\n| --- | --- | --- | --- |")
        print(f"| DDPG / TD3 / SAC tests | {counts['passed']} | {counts['failed']} | {counts['skipped']} |")
        for name in failed:
            why = EXPECTED[mode].get(name)
            print(f"- {name}: " + (f"expected ({why})" if why else "UNEXPECTED"))
            unexpected += why is None
    return int(unexpected > 0)


if __name__ == "__main__":
    sys.exit(main())
