"""The versions pyproject.toml declares are ones the code runs on (issue: declared versions that did not work)."""

import pathlib
import sys
import tomllib

from packaging.requirements import Requirement
from packaging.version import Version

PYPROJECT = tomllib.loads((pathlib.Path(__file__).parents[1] / "pyproject.toml").read_text())


def floor(specifier: str) -> Version:
    return min(Version(spec.version) for spec in Requirement(f"x{specifier}").specifier if spec.operator == ">=")


def requirement(name: str) -> Requirement:
    for line in PYPROJECT["project"]["dependencies"]:
        if Requirement(line).name == name:
            return Requirement(line)
    raise KeyError(name)


def test_declared_python_has_what_the_replay_buffers_call():
    assert floor(PYPROJECT["project"]["requires-python"]) >= Version("3.11")  # object.__getstate__
    assert sys.version_info >= (3, 11)


def test_declared_stable_baselines3_has_what_the_package_imports():
    sb3 = requirement("stable-baselines3")
    assert floor(str(sb3.specifier)) >= Version("2.7")  # NStepReplayBuffer
    import stable_baselines3

    assert Version(stable_baselines3.__version__) in sb3.specifier
