"""``python -m sb3_supervised.plot RUN [RUN ...] [--out FIGURE.png]``: a picture of supervised runs.

Draws, over training episodes, the return (a 10-episode mean over the episode's own), the combination factor
``k`` and the supervisor's share of the executed actions, the training failures so far and the trust in the
supervisor, from the per-episode CSVs of :class:`~sb3_supervised.SupervisionMonitor` (``supervision.csv``)
or of ``python -m sb3_supervised.experiments`` (``<method>/seed<N>.csv``, the same columns). A RUN is such a
CSV or a folder searched for them (an rl_zoo3 log folder, a tensorboard folder, an experiment's output).
"""

import argparse
import csv
import math
from pathlib import Path

from sb3_supervised.common.monitor import FILE_NAME

PANELS = ("return", "k and supervisor share", "training failures (cumulative)", "trust")


def find_logs(paths: list[str]) -> list[Path]:
    """The per-episode CSVs named by ``paths``: files as given, folders searched for ``supervision.csv`` and ``seed*.csv``."""
    found: list[Path] = []
    for name in paths:
        path = Path(name)
        if path.is_file():
            found.append(path)
        elif path.is_dir():
            found += sorted(path.rglob(FILE_NAME)) + sorted(path.rglob("seed*.csv"))
        else:
            raise SystemExit(f"{name}: no such file or folder")
    if not found:
        raise SystemExit(f"no {FILE_NAME} or seed*.csv under {', '.join(paths)}: log a run with SupervisionMonitor")
    return found


def read_log(path: Path) -> dict[str, list[float]]:
    """The CSV's columns as float lists (empty cells: nan)."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    columns = rows[0].keys() if rows else []
    return {name: [float(row[name]) if row[name] not in ("", None) else math.nan for row in rows] for name in columns}


def moving_mean(values: list[float], window: int = 10) -> list[float]:
    """The mean of the last ``window`` values at each point (fewer at the start)."""
    return [sum(values[max(0, i + 1 - window) : i + 1]) / (i + 1 - max(0, i + 1 - window)) for i in range(len(values))]


def cumulative(values: list[float]) -> list[float]:
    total, out = 0.0, []
    for value in values:
        total += value
        out.append(total)
    return out


def label_of(path: Path, common: Path) -> str:
    """The path below the folder the logs share (``method/seed0`` for an experiment's)."""
    relative = path.relative_to(common) if path.is_relative_to(common) else path
    label = str(relative.with_suffix("")).replace(f"/{Path(FILE_NAME).stem}", "")
    return label if label not in ("", ".", Path(FILE_NAME).stem) else path.parent.name


def plot(paths: list[Path], out: Path) -> Path:
    """Draw the four panels of every log into ``out`` (PNG)."""
    try:
        import matplotlib
    except ImportError as error:
        raise SystemExit("the plot needs matplotlib: pip install 'sb3_supervised[bench]'") from error
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    common = Path(*Path(paths[0]).parent.parts)
    for path in paths[1:]:
        while not path.is_relative_to(common) and common != common.parent:
            common = common.parent
    figure, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for path in paths:
        log = read_log(path)
        if not log.get("episode"):
            continue
        episodes, label = log["episode"], label_of(path, common)
        (line,) = axes[0, 0].plot(episodes, moving_mean(log["return"]), label=label)
        axes[0, 1].plot(episodes, log["k"], color=line.get_color(), label=f"{label}: k")
        axes[0, 1].plot(episodes, log["supervisor_share"], color=line.get_color(), linestyle=":", label=f"{label}: share")
        axes[1, 0].plot(episodes, cumulative(log["failure"]), color=line.get_color())
        axes[1, 1].plot(episodes, log.get("trust", [math.nan] * len(episodes)), color=line.get_color())
    for axis, title in zip(axes.flat, PANELS, strict=True):
        axis.set_title(title)
        axis.grid(alpha=0.3)
    for axis in axes[1]:
        axis.set_xlabel("training episode")
    axes[0, 0].legend(fontsize="small")
    axes[0, 1].set_ylim(-0.02, 1.02)
    axes[1, 1].set_ylim(-0.02, 1.02)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=100)
    plt.close(figure)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="per-episode CSVs, or folders holding them")
    parser.add_argument("--out", default="supervision.png", help="the PNG to write (default: supervision.png)")
    args = parser.parse_args(argv)
    logs = find_logs(args.runs)
    print(f"{len(logs)} run(s) drawn into {plot(logs, Path(args.out))}")


if __name__ == "__main__":
    main()
