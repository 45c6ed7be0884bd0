"""``python -m sb3_supervised.experiments.rebuild [--out docs/results] [--check]``: every report from its CSVs.

Each table and figure under ``docs/results/<experiment>/`` is written by
:func:`~sb3_supervised.experiments.report.write_report` from the committed per-episode CSVs of the methods
:data:`REPORTS` lists for it. This command rewrites them all; ``--check`` rewrites only the tables, in a
scratch copy, and fails naming any that differ from the committed ones (figures are drawn, not compared).
The commands that produced the runs are the reports' own (``python -m sb3_supervised.experiments <experiment>
--methods <the methods below> --seeds ...``; ``README.md`` and ``docs/results.md`` name them).
"""

import argparse
import shutil
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

from sb3_supervised.experiments.configs import EXPERIMENTS
from sb3_supervised.experiments.report import OVERVIEW_ROWS, overview, write_report


class Report(NamedTuple):
    experiment: str
    name: str  # <name>.md and the figures prefixed <name>_
    methods: list[str]
    compact: bool = False  # the headline table (report.headline) instead of the full one
    note: str = ""  # printed under the title: which code measured which rows
    drawn: tuple[str, ...] = ()  # the goal tasks' success figure: these methods (default: the first six)


BEFORE_CALIBRATION = (
    "Rows of the default measured before the critics' calibration of the supervisor's record (commit 76e3906) ran at "
    "commit 4d9396d: {rows}. The other rows of the default ran at 76e3906 or 53b9a6d, whose default is today's."
)


PANDA_NOTE = (
    "Commits, seed 0: the default 69461c9, JSRL and residual RL b70d44d, the choice without the learner's record "
    "7c70af2 (margin 1 and 2: a1d4a37), before the record existed: `check_learner=False` reproduces them; the choice "
    "with it a11beb9; the hold rows 6ddfcea. Seeds 1 and 2 of every row: 6ddfcea (the same code for each row), but "
    "residual RL's and TD3 + HER's: 803a627. The hold with a 256x256x256 actor: 3efca47; with it and λ = 10: 1636b5e, "
    "seeds 1 and 2 at 8ad70dd (the same code for it); with λ = 100: a9b7758 (3 seeds), and 2 gradient steps per env "
    "step: cae5fd5 (3 seeds), 4 gradient steps: fd9253e (seed 0), c1e802f (seeds 1 and 2), and the noise on the "
    "learner's share only (archived): 450f110 (seeds 0 and 1), c1e802f (seed 2); the 2-step hold with 4 cloning steps of the "
    "actor alone per gradient step (imitation_steps=4): 5ce2f63 (3 seeds); with it and learning_starts=100: 4123560 (3 "
    "seeds); the 2-step hold with learning_starts=100 alone: 256899a (3 seeds); with both and the paced choice at "
    "k_decay 0.02: f32872c (seeds 0-2), 9b66c96 (seeds 3-5, the same code for it); with the learner alone every 10th "
    "episode: fbc3c6d (3 seeds); with the observations standardised and the cloning steps on the episodes' own goals: "
    "da36c50 (3 seeds). The push alone with the training's noise: 18caed7. The learner alone: 20 episodes at k = 0 "
    "after training (residual RL: the push plus its correction); 50 in the runs at 803a627 and later. Runs before "
    "606323e drew every episode's cube and goal after the first from the OS (panda-gym re-seeds on each unseeded "
    "reset): they do not repeat exactly; runs from it on do."
)

PICK_NOTE = (
    "Every row ran at defe096 (the pick alone and the choice with margin 2 and the hold: 3 seeds; the default and the "
    "choice: seed 0) but the hold with λ = 10 (8ad70dd, seed 0) and λ = "
    "100 (seed 0 at 793ca04, seeds 1 and 2 at a9b7758, the same code for it), with 2 gradient steps per env step at "
    "cae5fd5, with 4: seed 0 at 915b300, seeds 1 and 2 at fd9253e (the same code for it). The pick alone with the "
    "training's noise: 18caed7. The 2-gradient-step hold with 2 cloning steps of the actor alone "
    "per gradient step (imitation_steps=2): a4a91ff (3 seeds); the push's zoo entry (paced): fa0c34f (3 seeds), with "
    "the learner alone every 10th episode: fbc3c6d. The learner alone: 20 episodes at k = 0 after training (50 at "
    "8ad70dd and later). Runs before 606323e drew every episode's cube and goal after the first from the OS (panda-gym "
    "re-seeds on each unseeded reset): they do not repeat exactly; runs from it on do."
)


CHOICE_NOTE = (
    "The choice rows ran at 7daffbe (seeds 0 and 1 of the good heuristic, seed 0 of the weak one; the other seeds were "
    "stopped unfinished for the paced rows), the paced choice at 0d886cc (the weak heuristic's seeds 1 and 2 at "
    "469b2ce, the same code for it). The default's rows are the default report's."
)


GATE_NOTE = (
    "The no-worse gate tests against the supervisor's observed failure rate since 72563cf (before: its posterior, "
    "whose prior held k at 1 through episode 26 on a supervisor failing every episode). {rows}"
)


CHECKS_NOTE = (
    "The default has 10 episodes of the supervisor alone (`supervisor_checks=10`) since the session of 2026-12-22; the "
    "`_no_checks` rows are the default before, at the commits named above. The default's rows with them ran as the "
    "option `<row>_checks` (the same code as today's default, `k_step_back=0.5`): LunarLander's soft, weak-heuristic "
    "and partly wrong supervisors and the good heuristic's seed 0 at ef084bc and b9e2b7f, one machine; the soft "
    "supervisor's seed 0 at 63c2eaf, whose binomial one-step form fired no step back there (Fisher's test, replayed on "
    "its CSV, fires at none of its episodes: the same run); SupervisedDDPG's weak heuristic at dc36666; the rest (the "
    "good heuristic's seeds 1 and 2, lunar_net, Reacher, InvertedPendulum's first 100 episodes, HalfCheetah's seed 0, "
    "SupervisedDDPG's good heuristic seeds 0 and 1) at 897555c and 930a389 (the same code for them), 5-7 runs at "
    "once; HalfCheetah's seeds 1 and 2, InvertedPendulum's weak PD over 250 episodes and SupervisedDDPG's good "
    "heuristic seed 2 at 25a6b78 (the same code for them), 6-7 runs at once; InvertedPendulum's LQR at 605121a "
    "(25a6b78's package code), 3 runs at once. The weak heuristic's seed 0 in the binomial form: "
    "`adaptive_td3_weak/binomial_step/`."
)


REPORTS = [
    # the default (issue "one default for every supervisor"), 3 seeds each
    Report(
        "lunar",
        "default",
        [
            "td3",
            "supervisor",
            "adaptive_td3",
            "adaptive",
            "jsrl",
            "residual",
            "residual_start",
            "weak_supervisor",
            "adaptive_td3_weak",
            "adaptive_weak",
            "jsrl_weak",
            "residual_weak",
            "residual_start_weak",
            "adaptive_td3_no_checks",
            "adaptive_no_checks",
            "adaptive_td3_weak_no_checks",
            "adaptive_weak_no_checks",
        ],
        compact=True,
        note="Without the checks: SupervisedDDPG's rows ran at dc36666 (the weak heuristic's seeds 0 and 1, the good "
        "one's seeds 0 and 1) and deb3212 (the weak heuristic's seed 2), the same code for one env, 4-5 runs at once "
        "on one machine; its weak seed 0 before the critics' calibration of the supervisor's record (76e3906), at "
        "4d9396d: `adaptive_weak_no_checks/before_calibration/`. The TD3 rows ran at 76e3906 or 53b9a6d. Residual RL "
        "with Silver et al.'s start (ResidualTD3's options): 06fc6e7, two runs beside it. "
        + GATE_NOTE.format(
            rows="The weak heuristic's row without the checks ran at 72563cf, 3 seeds on one machine; its earlier "
            "runs, at the posterior: `adaptive_td3_weak_no_checks/gate_posterior/`. The good heuristic's runs are the "
            "same under either rate (a replay of their CSVs, `scripts/gate_replay.py` at 5459ed1: the verdicts never differ)."
        )
        + " "
        + CHECKS_NOTE,
    ),
    Report(
        "lunar_net",
        "default",
        [
            "weak_supervisor",
            "adaptive_td3_weak",
            "adaptive_weak",
            "jsrl_weak",
            "residual_weak",
            "adaptive_td3_weak_no_checks",
            "adaptive_weak_no_checks",
        ],
        compact=True,
        note="The default's row without the checks ran at commit 53b9a6d. "
        + GATE_NOTE.format(
            rows="Seed 0 of the default without the checks is the same run under either rate (a replay of its CSV, "
            "`scripts/gate_replay.py` at 5459ed1); seeds 1 and 2 ran at the posterior and would differ from episodes 37 "
            "and 24: not rerun."
        )
        + " "
        + CHECKS_NOTE,
    ),
    Report(
        "lunar_check",
        "default",
        [
            "supervisor",
            "adaptive_td3",
            "adaptive",
            "jsrl",
            "residual",
            "weak_supervisor",
            "adaptive_td3_weak",
            "jsrl_weak",
            "residual_weak",
            "adaptive_td3_no_checks",
            "adaptive_no_checks",
            "adaptive_td3_weak_no_checks",
        ],
        compact=True,
        note=BEFORE_CALIBRATION.format(rows="the DDPG row")
        + " "
        + GATE_NOTE.format(
            rows="The default's rows without the checks ran at 72563cf on one machine (the weak one, "
            "`builtin:lunar_lander_soft`, first measured there); the partly wrong supervisor's earlier runs, at the "
            "posterior: `adaptive_td3_no_checks/gate_posterior/` (and `adaptive_td3_no_checks/rerun_2026-12-21/`), the "
            "weak one's seeds 0 and 1 at the posterior on the same machine (49b3a17): "
            "`adaptive_td3_weak_no_checks/gate_posterior/`. JSRL and residual RL with the weak one ran at 993747c, one "
            "machine."
        )
        + " "
        + CHECKS_NOTE,
    ),
    Report(
        "reacher",
        "default",
        ["td3", "supervisor", "adaptive_td3", "jsrl", "residual", "adaptive_td3_no_checks", "choice_td3", "paced_choice_td3"],
        compact=True,
        note='The choice preset\'s row (issue "The robot arm") ran at commit 6ddfcea, the paced choice at 39adb71. '
        + CHECKS_NOTE,
    ),
    Report(
        "pendulum",
        "default",
        [
            "supervisor",
            "weak_supervisor",
            "td3",
            "adaptive_td3",
            "adaptive_td3_weak",
            "adaptive_td3_no_checks",
            "adaptive_td3_weak_no_checks",
            "jsrl",
            "residual",
            "residual_start",
            "jsrl_weak",
            "residual_weak",
        ],
        note="Without the checks: the default with the weak PD ran at 83f7395 (seed 0), a9b7758 (seed 1) and 0c141dc "
        "(seed 2), with the LQR at 0c141dc (seeds 0 and 1) and cf0cb93 (seed 2), the supervisors alone at 8ad70dd (the "
        "same code for them). JSRL and residual RL ran at cf0cb93 with the weak PD, at da36c50 with the LQR (the same "
        "code for them), 2-3 runs at once on one machine; residual RL with Silver et al.'s start (ResidualTD3's "
        "options) at 06fc6e7. TD3 from scratch at 993747c. "
        + GATE_NOTE.format(
            rows="Every row of the default here ran at the posterior but the LQR's seed 2 (at the observed rate). The "
            "LQR's are the same runs under either rate; the weak PD's would differ from episode 5 on every seed (a "
            "replay of their CSVs, `scripts/gate_replay.py` at 5459ed1): not rerun."
        )
        + " The default with the checks, an earlier run of the weak PD's first 100 episodes (`--episodes 100`): "
        "`adaptive_td3_weak/first_100ep/`, episode for episode the 250-episode runs' first 100. " + CHECKS_NOTE,
    ),
    Report(
        "cheetah",
        "default",
        ["supervisor", "ddpg", "td3", "adaptive_td3", "jsrl", "residual", "adaptive_td3_no_checks"],
        note="The default without the checks, the weak TD3 alone and DDPG from scratch ran at 2bc215d on one 2-core "
        "machine, 5 runs at once: the default's 3 seeds, the others seed 0 each. JSRL and residual RL ran at 993747c "
        "in a later session, 3 runs at once; TD3 from scratch (seed 0) at 993747c, 1-3 runs beside it. DDPG from "
        "scratch seeds 1-2, TD3 from scratch seed 1 and the weak TD3 alone seeds 1-2 at dc36666 (no code they run "
        "changed since "
        "2bc215d), 2-5 runs at once. " + CHECKS_NOTE,
    ),
    # the paper's preset on the DDPG-network supervisors
    Report(
        "lunar_net",
        "results",
        [
            "supervisor",
            "weak_supervisor",
            "paper",
            "paper_no_pioneer",
            "paper_weak",
        ],
    ),
    # the hand-over that keeps the arm pushing (issue "the robot arm"): the default, the choice, and the peers
    Report(
        "panda",
        "handover",
        [
            "supervisor",
            "supervisor_noise",
            "jsrl",
            "residual",
            "adaptive_td3_no_checks",
            "choice_td3",
            "hold",
            "td3_her",
            "hold_deep",
            "hold_deep_imitation10",
            "hold_deep_imitation100",
            "hold_deep_2steps",
            "hold_deep_4steps",
            "hold_deep_2steps_fit4",
            "hold_deep_2steps_fit4_early",
            "hold_deep_2steps_early",
            "arm_paced",
            "arm_paced_learner10",
            "arm_recipe",
            "choice_margin2",
            "choice_hold",
            "choice_no_record",
            "choice_no_record_margin1",
            "choice_no_record_margin2",
        ],
        note=PANDA_NOTE,
        # the push alone (with and without the training's noise), the peers, the zoo's entry before and the zoo's entry
        drawn=(
            "supervisor",
            "supervisor_noise",
            "jsrl",
            "residual",
            "arm_paced",
            "arm_recipe",
        ),
    ),
    # the second arm task (issue "the robot arm"): the scripted pick, the push's rows
    Report(
        "panda_pick",
        "handover",
        [
            "supervisor",
            "supervisor_noise",
            "adaptive_td3_no_checks",
            "choice_td3",
            "hold",
            "hold_imitation10",
            "hold_imitation100",
            "hold_2steps",
            "hold_4steps",
            "hold_2steps_fit2",
            "arm_paced",
            "arm_paced_learner10",
        ],
        note=PICK_NOTE,
        drawn=(
            "supervisor",
            "adaptive_td3_no_checks",
            "hold",
            "hold_2steps_fit2",
            "arm_paced",
            "arm_paced_learner10",
        ),
    ),
    # the choice on the default's table (issue "one default for every supervisor"): is it the default?
    Report(
        "lunar",
        "choice",
        [
            "supervisor",
            "adaptive_td3_no_checks",
            "choice_td3",
            "paced_choice_td3",
            "weak_supervisor",
            "adaptive_td3_weak_no_checks",
            "choice_td3_weak",
            "paced_choice_td3_weak",
            "adaptive_td3_weak_w30",
        ],
        compact=True,
        note=CHOICE_NOTE + " The default with the no-worse gate over 30 episodes: 8aae2de (the weak heuristic, seed 0).",
    ),
    Report(
        "lunar_check",
        "choice",
        [
            "supervisor",
            "adaptive_td3_no_checks",
            "paced_choice_td3",
            "jsrl",
            "residual",
            "weak_supervisor",
            "adaptive_td3_weak_no_checks",
        ],
        compact=True,
        note=(
            "The paced choice ran at 0d886cc (seeds 1 and 2 at c62a1df, the same code for it); the other rows are the "
            "default report's. The soft supervisor's rows (weak): the default at 72563cf."
        ),
    ),
    Report(
        "panda",
        "results",
        ["supervisor", "td3_her", "sac_her", "paper_td3"],
    ),
]


OVERVIEW = "overview.md"  # the README's headline table, across tasks


def rebuild(out: Path, reports: list[Report] = REPORTS, draw: bool = True, with_overview: bool = True) -> list[Path]:
    """Rewrite the reports (and ``overview.md``) under ``out`` from the CSVs there; returns the files written."""
    written = []
    if with_overview:
        (out / OVERVIEW).write_text(overview(out, EXPERIMENTS))
        written.append(out / OVERVIEW)
    for report in reports:
        write_report(
            EXPERIMENTS[report.experiment],
            report.methods,
            out,
            report.name,
            report.compact,
            draw=draw,
            note=report.note,
            drawn=report.drawn,
        )
        written.append(out / report.experiment / f"{report.name}.md")
    return written


def differing(out: Path, reports: list[Report] = REPORTS, with_overview: bool = True) -> list[str]:
    """The reports (and ``overview.md``) whose table, rebuilt from ``out``'s CSVs in a scratch copy, differs from ``out``'s."""
    runs = {(report.experiment, method) for report in reports for method in report.methods}
    if with_overview:
        runs |= {cell for _, cells in OVERVIEW_ROWS for cell in cells}
    with tempfile.TemporaryDirectory() as scratch:
        copy = Path(scratch)
        for experiment, method in runs:
            if (out / experiment / method).is_dir():
                shutil.copytree(out / experiment / method, copy / experiment / method, ignore=shutil.ignore_patterns("*.zip"))
        rebuild(copy, reports, draw=False, with_overview=with_overview)
        names = [f"{report.experiment}/{report.name}.md" for report in reports]
        if with_overview:
            names.append(OVERVIEW)
        return [name for name in names if (copy / name).read_text() != (out / name).read_text()]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/results", help="the folder of the CSVs and the reports")
    parser.add_argument("--check", action="store_true", help="only compare the rebuilt tables with the committed ones")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.check:
        changed = differing(out)
        print("\n".join(f"differs: {name}" for name in changed) or f"all {len(REPORTS)} reports match their CSVs")
        sys.exit(1 if changed else 0)
    for path in rebuild(out):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
