"""
Which committed runs of the default a change of the no-worse gate's rate touches, from their CSVs alone.

The gate (``decay_due`` with ``adaptive_trust``) tests the last ``k_target_window`` episodes' failures against the
supervisor's failure rate. Until 72563cf that was the record's posterior mean (``failure_rate``); since, it is
``gate_failure_rate`` (the observed rate where higher, once the supervisor has acted ``MIN_ACTED`` episodes' worth).
This replays each run's record from its ``failure`` and ``supervisor_share`` columns and prints the first episode
where the two rates give a different verdict: a run with none is the same run under either rule (on the machine that
made it), one with an episode repeats up to it.

    python scripts/gate_replay.py docs/results/*/adaptive_td3*/seed*.csv
"""

import argparse
import csv

from sb3_supervised.common.schedule import SupervisionState, significantly_more


def first_difference(path: str, window: int = 10) -> tuple[int | None, int]:
    """The first episode where the gate's verdict differs between the two rates (None: never), and how many do."""
    state, first, count = SupervisionState(), None, 0
    record = state.record
    with open(path) as f:
        for row in csv.DictReader(f):
            failed = bool(int(float(row["failure"])))
            record.record_episode(float(row["supervisor_share"]), failed, 0.0, None)
            state.record_episode(float(row["return"]), failed, window)  # the window, kept as the schedule keeps it
            failures = state.recent_failures
            if float(row["k"]) <= 0.0:
                break
            before = significantly_more(sum(failures), len(failures), record.failure_rate)
            now = significantly_more(sum(failures), len(failures), record.gate_failure_rate)
            if before != now:
                count += 1
                first = first or int(row["episode"])
    return first, count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("csvs", nargs="+")
    parser.add_argument("--window", type=int, default=10, help="k_target_window of the runs")
    args = parser.parse_args()
    print("| run | first episode the gate differs | episodes it differs |\n| --- | --- | --- |")
    for path in args.csvs:
        first, count = first_difference(path, args.window)
        print(f"| {path} | {first if first is not None else 'none'} | {count} |")


if __name__ == "__main__":
    main()
