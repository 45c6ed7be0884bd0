"""RL Zoo integration: hyperparams/supervised_ddpg.yml, ``python -m sb3_supervised.zoo train|enjoy``, the saved run.

Training runs are tiny (Pendulum-v1, a few hundred steps, one torch thread) and go to tmp_path.
The helpers here are shared by the other test_zoo_* modules.
"""

import argparse
import inspect
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rl_zoo3")

from sb3_supervised import SupervisedDDPG, SupervisedSAC
from sb3_supervised.common.controllers import BUILTIN_MODELS, BUILTIN_SUPERVISORS
from sb3_supervised.zoo import HYPERPARAMS_DIR, main, prepare_train_argv, register
from sb3_supervised.zoo.entry import default_hyperparams_file

HYPERPARAMS_FILE = Path(__file__).resolve().parent.parent / "hyperparams" / "supervised_ddpg.yml"
# One torch thread: the CI box has few cores and workers run side by side
FAST = ["--num-threads", "1", "--verbose", "1"]


def run_module(module: str, *args: str, cwd: Path, timeout: float = 180) -> str:
    """``python -m module args`` in ``cwd``; fails the test with the output's tail unless it exits 0."""
    process = subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=subprocess_env()
    )
    output = process.stdout + process.stderr
    assert process.returncode == 0, f"python -m {module} {' '.join(args)} exited {process.returncode}:\n{output[-4000:]}"
    return output


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def zoo(*args: str, cwd: Path, timeout: float = 180) -> str:
    return run_module("sb3_supervised.zoo", *args, cwd=cwd, timeout=timeout)


def run_folder(root: Path, algo: str = "supervised_ddpg", env: str = "Pendulum-v1", run_id: int = 1) -> Path:
    return root / "logs" / algo / f"{env}_{run_id}"


# -- the hyperparameters file -------------------------------------------------------------------

ENTRIES = {
    "Pendulum-v1": "builtin:pendulum",
    "LunarLanderContinuous-v3": "builtin:lunar_lander",
    "InvertedPendulum-v5": "builtin:inverted_pendulum",
    "HalfCheetah-v5": "builtin:half_cheetah_weak",
    "Reacher-v5": "builtin:reacher",
    "PandaPush-v3": "builtin:panda_push",
    "PandaPickAndPlace-v3": "builtin:panda_pick_and_place",
}
# Keys the zoo consumes itself before building the model
ZOO_KEYS = {"n_timesteps", "noise_type", "noise_std", "normalize", "n_envs", "env_wrapper", "frame_stack", "callback"}


def zoo_model(algo: str, env_id: str, folder: Path, hyperparams: dict):
    """The model rl_zoo3's own preprocessing (schedules, noise, wrappers, policy_kwargs) builds from this yml's entry."""
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    manager = ExperimentManager(
        argparse.Namespace(),
        algo,
        env_id,
        str(folder / "logs"),
        n_timesteps=10,
        eval_freq=-1,
        hyperparams=hyperparams,
        config=str(HYPERPARAMS_FILE),
        device="cpu",
        verbose=0,
    )
    model, saved = manager.setup_experiment()
    return model, saved


def load_hyperparams() -> dict:
    with open(HYPERPARAMS_FILE) as file:
        return yaml.safe_load(file)


def test_the_hyperparams_and_the_sampler_use_only_kept_keywords():
    """Issue 46: every supervision key of the zoo's files, and every sampled one, is in the keyword table, none retired."""
    from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
    from sb3_supervised.common.retired import RETIRED_KEYWORDS
    from sb3_supervised.zoo.sampler import SUPERVISION_PARAMS

    assert set(SUPERVISION_PARAMS) <= set(SUPERVISION_KEYWORDS)
    for path in sorted(HYPERPARAMS_DIR.glob("*.yml")):
        for env_id, entry in yaml.safe_load(path.read_text()).items():
            assert not set(entry) & set(RETIRED_KEYWORDS), (path.name, env_id)
            assert entry.get("preset", "adaptive") in ("paper", "adaptive", "choice"), (path.name, env_id)


def test_hyperparams_file_is_the_default_conf():
    assert HYPERPARAMS_FILE.is_file()
    assert HYPERPARAMS_DIR == HYPERPARAMS_FILE.parent


@pytest.mark.parametrize("env_id", list(ENTRIES))
def test_hyperparams_entry(env_id):
    entry = load_hyperparams()[env_id]
    assert entry["supervisor"] == ENTRIES[env_id]  # a spec string, not an object
    assert entry["policy"] == ("MultiInputPolicy" if env_id.startswith("Panda") else "MlpPolicy")  # Dict observations
    assert isinstance(entry["k_decay"], float) and isinstance(entry["k_decay_every"], int)  # flat schedule keys
    constructor = set(inspect.signature(SupervisedDDPG.__init__).parameters)
    unknown = set(entry) - constructor - ZOO_KEYS
    assert not unknown, f"{env_id}: keys SupervisedDDPG does not take: {unknown}"
    if env_id.startswith("LunarLander"):
        assert entry["failure"] == "negative_return"
    if env_id == "Pendulum-v1":
        assert entry["n_timesteps"] <= 1000 and entry["policy_kwargs"] == "dict(net_arch=[16, 16])"
        assert "pendulum" in BUILTIN_SUPERVISORS


@pytest.mark.parametrize(
    ("algo", "env_id"),
    [("supervised_ddpg", env_id) for env_id in ENTRIES]
    + [("supervised_td3", "Pendulum-v1"), ("supervised_sac", "Pendulum-v1")],
)
def test_hyperparams_entry_builds_a_model_through_the_zoo(algo, env_id, tmp_path):
    """The zoo's own preprocessing (schedules, noise, policy_kwargs) turns each entry into a SupervisedDDPG."""
    from rl_zoo3.utils import ALGOS

    if env_id.startswith("Panda"):
        pytest.importorskip("panda_gym")  # registers PandaPush-v3 (the zoo's --gym-packages panda_gym)
    name = ENTRIES[env_id].split(":", 1)[1]
    assert name in BUILTIN_SUPERVISORS or name in BUILTIN_MODELS, f"builtin:{name} is not a built-in supervisor"
    model, saved = zoo_model(algo, env_id, tmp_path, {"buffer_size": 100, "pioneer_buffer_size": 100})
    try:
        assert type(model) is ALGOS[algo]
        assert model.supervisor_spec == ENTRIES[env_id] and model.supervisor is not None
        assert model.action_noise is not None and model.k == 1.0
        assert saved["supervisor"] == ENTRIES[env_id]
        if env_id.startswith("Panda"):  # HER and the cube-off-the-table cost reach the model
            from stable_baselines3 import HerReplayBuffer

            from sb3_supervised.experiments.envs import CubeOffTable, SeededResets

            assert isinstance(model.replay_buffer, HerReplayBuffer) and model.failure == "cost"
            assert model.env.env_is_wrapped(CubeOffTable)[0] and model.env.env_is_wrapped(SeededResets)[0]
    finally:
        model.env.close()


def test_the_pick_entry_is_the_push_entry_with_the_scripted_pick_and_the_learners_episodes():
    """
    The pick's figures in the yml are the push's row with the learner's episodes, run on the pick before the push took
    standardised observations and cloning on own goals: nothing else differs.
    """
    entries = load_hyperparams()
    pick = {
        **entries["PandaPush-v3"],
        "supervisor": "builtin:panda_pick_and_place",
        "learner_alone_every": 10,
        "replay_buffer_kwargs": "dict(goal_selection_strategy='future', n_sampled_goal=4)",
        "normalize": False,
    }
    assert entries["PandaPickAndPlace-v3"] == pick
    assert "imitation_her_ratio=0.0" in entries["PandaPush-v3"]["replay_buffer_kwargs"]


# -- train, load, enjoy ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One zoo run of SupervisedDDPG on Pendulum-v1: 300 steps, one finished episode."""
    root = tmp_path_factory.mktemp("zoo_train")
    output = zoo(
        "train",
        "--algo",
        "supervised_ddpg",
        "--env",
        "Pendulum-v1",
        "-n",
        "300",
        "-f",
        "logs",
        "--seed",
        "0",
        "--eval-freq",
        "-1",
        *FAST,
        cwd=root,
    )
    return root, output


def test_train_lands_in_the_zoo_layout(trained):
    root, output = trained
    folder = run_folder(root)
    assert (folder / "Pendulum-v1.zip").is_file()
    for name in ("args.yml", "config.yml", "command.txt"):
        assert (folder / "Pendulum-v1" / name).is_file(), name
    assert str(HYPERPARAMS_FILE) in output  # "Loading hyperparameters from: ..."
    config = yaml.load((folder / "Pendulum-v1" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert config["supervisor"] == "builtin:pendulum" and config["k_decay"] == 0.5
    args = yaml.load((folder / "Pendulum-v1" / "args.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert args["algo"] == "supervised_ddpg" and args["seed"] == 0 and args["n_timesteps"] == 300
    assert args["failure_penalty"] == 0.0 and args["multi_objective"] is False
    assert "sb3_supervised.zoo" in (folder / "Pendulum-v1" / "command.txt").read_text()


def test_saved_zip_loads_with_supervised_ddpg(trained):
    root, _ = trained
    path = run_folder(root) / "Pendulum-v1.zip"
    model = SupervisedDDPG.load(path, device="cpu")
    assert model.num_timesteps == 300
    assert model.supervisor_spec == "builtin:pendulum" and model.supervisor is not None
    assert model.supervision_state.episodes == 1  # 200-step episodes
    assert model.k == pytest.approx(0.5)  # k_decay 0.5 after every episode
    assert model.policy.actor.mu[0].out_features == 16
    action, _ = model.predict(model.observation_space.sample(), deterministic=True)
    assert action.shape == (1,)


def test_enjoy_replays_the_trained_model(trained):
    root, _ = trained
    output = zoo(
        "enjoy",
        "--algo",
        "supervised_ddpg",
        "--env",
        "Pendulum-v1",
        "-f",
        "logs",
        "--no-render",
        "-n",
        "210",
        "--deterministic",
        "--num-threads",
        "1",
        cwd=root,
    )
    assert f"Loading {os.path.join('logs', 'supervised_ddpg', 'Pendulum-v1_1', 'Pendulum-v1.zip')}" in output
    assert "Episode Reward" in output and "1 Episodes" in output


def test_continue_training_keeps_the_schedule(trained, tmp_path):
    """``-i <zip>``: a new run (id 2) from the saved model; its k, not the yml's initial one, carries on."""
    root, _ = trained
    shutil.copytree(root / "logs", tmp_path / "logs")
    zoo("train", "--algo", "supervised_ddpg", "--env", "Pendulum-v1", "-n", "50", "-f", "logs", "--eval-freq", "-1",
        "-i", str(run_folder(tmp_path) / "Pendulum-v1.zip"), "-params", "k_decay:0.25", "preset:'paper'", *FAST,
        cwd=tmp_path)  # fmt: skip
    model = SupervisedDDPG.load(run_folder(tmp_path, run_id=2) / "Pendulum-v1.zip", device="cpu")
    assert model.k_decay == 0.25 and model.num_timesteps == 50  # the zoo restarts the step count
    # the yml keys reach load(): a preset given there re-resolves the mechanisms, as in the constructor
    assert model.preset == "paper" and model.normalize_q is False and model.imitation_floor == 0.0
    assert model.k == pytest.approx(0.5) and model.supervision_state.episodes == 1


# -- the entry itself -------------------------------------------------------------------------------


def test_argv_gets_the_default_conf_for_supervised_algos():
    argv, options = prepare_train_argv(["--algo", "supervised_ddpg", "--env", "Pendulum-v1"])
    assert argv[-2:] == ["--conf-file", str(HYPERPARAMS_FILE)]
    assert options.failure_penalty == 0.0 and not options.multi_objective
    for given in (["-conf", "mine.yml"], ["--conf-file", "mine.yml"], ["--conf-file=mine.yml"]):
        argv, _ = prepare_train_argv(["--algo", "supervised_ddpg", *given])
        assert "mine.yml" in " ".join(argv) and str(HYPERPARAMS_FILE) not in argv
    argv, _ = prepare_train_argv(["--algo", "td3", "--env", "Pendulum-v1"])  # zoo algorithms: the zoo's own file
    assert argv == ["--algo", "td3", "--env", "Pendulum-v1"]


def test_argv_for_optimize():
    argv, options = prepare_train_argv(
        ["--algo", "supervised_ddpg", "-f", "runs", "--study-name", "s", "--failure-penalty", "2.5", "--n-trials", "3"],
        optimize=True,
    )
    assert "-optimize" in argv and "--failure-penalty" not in argv and options.failure_penalty == 2.5
    assert argv[argv.index("--storage") + 1] == os.path.join("runs", "supervised_ddpg", "s.log")  # the embedded journal
    argv, options = prepare_train_argv(
        ["--algo", "supervised_ddpg", "--storage", "x.log", "--multi-objective", "-optimize"], optimize=True
    )
    assert argv.count("-optimize") == 1 and argv[argv.index("--storage") + 1] == "x.log" and options.multi_objective
    argv, _ = prepare_train_argv(["--algo", "supervised_ddpg"], optimize=True)
    assert "--storage" not in argv  # no study name: in memory, as in the zoo
    with pytest.raises(SystemExit):
        prepare_train_argv(["--failure-penalty", "1", "--multi-objective"])
    with pytest.raises(SystemExit):
        prepare_train_argv(["--failure-penalty", "-1"])


def test_main_usage_and_unknown_command(capsys):
    assert main([]) == 2
    assert main(["--help"]) == 0
    assert "train" in capsys.readouterr().out
    assert main(["fly"]) == 2
    assert "Unknown command 'fly'" in capsys.readouterr().err


def test_registration():
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    from sb3_supervised import SupervisedTD3
    from sb3_supervised.zoo.sampler import sample_supervised_ddpg_params

    register()
    register()  # idempotent
    assert ALGOS["supervised_ddpg"] is SupervisedDDPG and ALGOS["supervised_td3"] is SupervisedTD3
    assert HYPERPARAMS_SAMPLER["supervised_ddpg"] is sample_supervised_ddpg_params
    assert "supervised_ddpg" in HYPERPARAMS_CONVERTER and ALGOS["td3"].__name__ == "TD3"


def test_console_script():
    script = Path(sys.executable).parent / "sb3-supervised-zoo"
    if not script.exists():
        pytest.skip("the package is not installed with its console scripts (pip install -e .)")
    process = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert process.returncode == 0 and "optimize" in process.stdout


def test_supervised_sac_reads_its_own_hyperparams(tmp_path):
    """SAC's entries are the zoo's sac.yml (no action noise), not DDPG's."""
    from rl_zoo3.exp_manager import ExperimentManager

    assert default_hyperparams_file("supervised_sac") == HYPERPARAMS_DIR / "supervised_sac.yml"
    assert default_hyperparams_file("supervised_td3") == HYPERPARAMS_FILE
    entries = yaml.safe_load((HYPERPARAMS_DIR / "supervised_sac.yml").read_text())
    assert set(entries) == set(load_hyperparams())  # the same tasks as DDPG's file
    constructor = set(inspect.signature(SupervisedSAC.__init__).parameters)
    for env_id, entry in entries.items():
        assert entry["supervisor"] == ENTRIES[env_id] and "noise_type" not in entry
        assert not set(entry) - constructor - ZOO_KEYS, env_id
    register()
    config = str(default_hyperparams_file("supervised_sac"))
    manager = ExperimentManager(argparse.Namespace(), "supervised_sac", "Pendulum-v1", str(tmp_path), n_timesteps=10,
                                eval_freq=-1, config=config, device="cpu", verbose=0)  # fmt: skip
    model, _ = manager.setup_experiment()
    assert isinstance(model, SupervisedSAC) and model.action_noise is None and model.lr_schedule(1.0) == 1e-3
