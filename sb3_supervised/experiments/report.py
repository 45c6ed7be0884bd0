"""Tables and figures from the per-episode CSVs of the experiments runner."""

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_supervised.experiments.configs import Experiment

K_DONE = 0.05  # "the hand-over completes": k at or below this
PARTIAL = "*"  # marks a mean over fewer seeds than the row has
FOOTNOTE = "\\* mean over the seeds that have a value, – : no value (e.g. the target never reached)"


def _runs(out: Path, experiment: Experiment, method: str) -> list[tuple[pd.DataFrame, dict]]:
    folder = out / experiment.name / method
    runs = []
    for csv_path in sorted(folder.glob("seed*.csv")):
        summary_path = csv_path.with_suffix(".json")
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        runs.append((pd.read_csv(csv_path), summary))
    return runs


def run_metrics(df: pd.DataFrame, summary: dict, experiment: Experiment) -> dict[str, float]:
    """The numbers of one run (one seed), one row of the results table.

    ``worst10_during_decay`` is the lowest 10-episode mean over the episodes of :func:`decay_returns`
    (the mean of them all when the decay lasted fewer than 10 episodes; nan without a decay).
    ``k_done_episode`` is the episode after which k is first at or below ``K_DONE``.

    :param df: the run's per-episode CSV
    :param summary: the run's json summary (``learner_return``, ``wall_time_s``)
    :param experiment: the experiment it belongs to (``target``, ``success``)
    :return: metric name -> value, nan where the run has none
    """
    returns = df["return"].to_numpy()
    rolling20 = pd.Series(returns).rolling(20).mean().to_numpy()
    reached = np.flatnonzero(rolling20 >= experiment.target)
    done = np.flatnonzero(df["k"].to_numpy() <= K_DONE)
    decay = decay_returns(returns, df["k"].to_numpy())
    worst10 = pd.Series(decay).rolling(min(10, len(decay))).mean().min() if len(decay) else float("nan")
    return {
        "episodes": len(df),
        "crashes": int(df["failure"].sum()),
        "landed_pct": 100.0 * float(np.mean(returns > experiment.success)),
        "mean_return": float(np.mean(returns)),
        "episodes_to_target": float(reached[0] + 1) if len(reached) else float("nan"),
        "worst10_during_decay": float(worst10),
        "final_k": float(df["k"].iloc[-1]),
        "k_done_episode": float(done[0] + 1) if len(done) else float("nan"),
        "share_done_episode": _share_done_episode(df),
        "handover_jump": float(np.nanmean(df["handover_jump"])) if df["handover_jump"].notna().any() else float("nan"),
        "last20_mean": float(np.mean(returns[-20:])),
        "fallback_pct_last50": _fallback_pct(df.tail(51)),
        "flips": _flips(returns, experiment.flip_below),
        "learner_return": float(summary.get("learner_return", float("nan"))),
        "wall_time_s": float(summary.get("wall_time_s", float("nan"))),
    }


FLIP_AFTER = 50  # episodes: the flips counted are those after the learner has had time to learn to run


def _flips(returns: np.ndarray, below: float | None) -> float:
    """Episodes after the first ``FLIP_AFTER`` that return less than ``below`` (nan: the experiment counts none)."""
    return float(np.sum(returns[FLIP_AFTER:] < below)) if below is not None else float("nan")


def _has_share(df: pd.DataFrame) -> bool:
    """Whether the run logged a supervisor share and had a supervisor in its executed action (not k = 0 throughout)."""
    return "supervisor_share" in df and not df["supervisor_share"].isna().all() and not (df["k"] == 0).all()


def _share_done_episode(df: pd.DataFrame) -> float:
    """The first episode whose mean supervisor weight in the executed actions is at most ``K_DONE`` (nan: never,
    or a run without a supervisor, whose k is 0 throughout)."""
    if not _has_share(df):
        return float("nan")
    done = np.flatnonzero(df["supervisor_share"].to_numpy() <= K_DONE)
    return float(done[0] + 1) if len(done) else float("nan")


def decay_returns(returns: np.ndarray, k: np.ndarray) -> np.ndarray:
    """The returns of the episodes played during the k-decay, for the worst-window metric.

    The CSV's ``k`` column is k *after* each episode: the runner's recorder runs after the schedule
    callback, which may already have lowered k at the end of that episode. So episode ``i`` was played
    at ``k[i - 1]`` (the first at the initial k), and the decay's episodes are from the row after the
    first row with ``k < 1`` (the first episode played at k < 1) to the row after the first row with
    ``k <= K_DONE`` (the first episode played at k <= K_DONE), inclusive; to the end if k never gets there.
    A run whose k never changes (plain DDPG / TD3 record 0, the supervisor alone 1) has no decay.

    :param returns: the return of each episode
    :param k: the CSV's ``k`` column, k after each episode
    :return: the decay's returns, in order (empty without a decay)
    """
    if len(k) == 0 or np.all(k == k[0]) or not np.any(k < 1.0):
        return returns[:0]
    start = int(np.argmax(k < 1.0)) + 1
    done = np.flatnonzero(k <= K_DONE)
    end = int(done[0]) + 2 if len(done) else len(returns)
    return returns[start:end]


def _fallback_pct(df: pd.DataFrame) -> float:
    """Share of env steps whose executed action the fallback changed, over the rows given."""
    steps = df["timesteps"].iloc[-1] - df["timesteps"].iloc[0]
    return 100.0 * float(df["fallbacks"].iloc[-1] - df["fallbacks"].iloc[0]) / steps if steps > 0 else float("nan")


def _fmt(values: list[float], digits: int = 0) -> str:
    """One table cell: the mean over the seeds, then each seed's value in brackets.

    A seed without a value (nan: the target never reached, no k-decay, ...) shows as ``–``, and the mean
    of the others is marked ``*`` (see ``FOOTNOTE``) so that it does not read as the mean of all seeds.

    :param values: one value per seed, nan where the seed has none
    :param digits: decimals to print
    :return: ``"198 (190, 206)"``, ``"198* (–, 198, –)"``, ``"198"`` for one seed, ``"–"`` when no seed has a value
    """
    present = [v for v in values if not np.isnan(v)]
    if not present:
        return "–"
    mean = f"{np.mean(present):.{digits}f}"
    if len(values) == 1:
        return mean
    mark = PARTIAL if len(present) < len(values) else ""
    seeds = ", ".join("–" if np.isnan(v) else f"{v:.{digits}f}" for v in values)
    return f"{mean}{mark} ({seeds})"


# (metric, decimals) of the table's columns after method and seeds
TABLE_COLUMNS = [
    ("crashes", 0),
    ("landed_pct", 0),
    ("episodes_to_target", 0),
    ("worst10_during_decay", 0),
    ("final_k", 3),
    ("last20_mean", 0),
    ("learner_return", 0),
    ("handover_jump", 3),
    ("fallback_pct_last50", 1),
    ("share_done_episode", 0),
    ("mean_return", 0),
]


def table(experiment: Experiment, methods: list[str], out: Path) -> str:
    """Markdown: one row per method, mean over seeds (per-seed values in brackets), then ``FOOTNOTE`` if a mean is partial.

    :param experiment: the experiment whose runs to read
    :param methods: the methods to show, in order (those without runs are left out)
    :param out: the runner's output folder
    :return: the markdown table
    """
    header = (
        "| method | seeds | crashes | landed % | episodes to 20-ep mean ≥ {t:g} | worst 10-ep mean in k-decay | "
        "final k | last-20 mean | learner alone (k=0) | handover jump | fallback % (last 50 ep) | "
        "episode supervisor share ≤ 5 % | mean return (all episodes) |\n|" + " --- |" * 13
    ).format(t=experiment.target)
    columns = list(TABLE_COLUMNS)
    if experiment.flip_below is not None:  # one more column: the count of flips (HalfCheetah)
        columns.append(("flips", 0))
        head, rule = header.split("\n")
        header = f"{head} episodes < {experiment.flip_below:g} after episode {FLIP_AFTER} |\n{rule} --- |"
    lines, partial = [header], False
    for method in methods:
        runs = _runs(out, experiment, method)
        if not runs:
            continue
        metrics = [run_metrics(df, summary, experiment) for df, summary in runs]
        cells = [_fmt([m[key] for m in metrics], digits) for key, digits in columns]
        partial = partial or any(PARTIAL in cell for cell in cells)
        lines.append(f"| {experiment.methods[method].label} | {len(metrics)} | " + " | ".join(cells) + " |")
    if partial:
        lines += ["", FOOTNOTE]  # a blank line first, or markdown would read the footnote as one more row
    return "\n".join(lines)


def share_kept_low(df: pd.DataFrame, after: int) -> float:
    """% of the episodes after the first ``after`` whose supervisor share is at most ``K_DONE`` (nan without a share)."""
    if not _has_share(df) or len(df) <= after:
        return float("nan")  # no share, or no supervisor in the executed action (k = 0 throughout: residual RL)
    return 100.0 * float(np.mean(df["supervisor_share"].to_numpy()[after:] <= K_DONE))


def _alone(experiment: Experiment, method: str, methods: list[str]) -> str | None:
    """The row of ``method``'s supervisor acting alone among ``methods``, if there is one."""
    supervisor = experiment.methods[method].supervisor
    alone = [m for m in methods if experiment.methods[m].algo is None and experiment.methods[m].supervisor == supervisor]
    return alone[0] if alone and alone[0] != method else None


def headline(experiment: Experiment, methods: list[str], out: Path) -> str:
    """Markdown: the few numbers a user asks of each method (``--compact``), mean and per seed.

    Training failures, their ratio to the same supervisor alone (ratio of the means over the seeds both have), the learner
    alone at k = 0, the last-20 mean, and the share of the second half's episodes in which the supervisor's
    share of the action was at most 5 %.

    :param experiment: the experiment whose runs to read
    :param methods: the methods to show, in order (those without runs are left out)
    :param out: the runner's output folder
    :return: the markdown table
    """
    half, digits = experiment.episodes // 2, 0 if abs(experiment.target) >= 10 else 2  # Reacher's returns: -5.38
    lines = [
        f"| method | seeds | training failures | × the supervisor alone | learner alone (k=0) | last-20 mean | "
        f"episodes after {half} with supervisor share ≤ 5 % (%) |",
        "|" + " --- |" * 7,
    ]
    runs_of = {m: _runs(out, experiment, m) for m in methods}  # read once: the ratio needs the supervisor's too
    crashes = {m: _failures_by_seed(runs) for m, runs in runs_of.items()}  # method -> seed -> failures
    for method in methods:
        runs = runs_of[method]
        if not runs:
            continue
        alone = _alone(experiment, method, methods)
        seeds = [seed for seed in crashes[method] if alone is not None and seed in crashes[alone]]
        base = np.mean([crashes[alone][seed] for seed in seeds]) if alone is not None and seeds else 0.0
        # the ratio of the means over the seeds both rows have
        ratio = f"{np.mean([crashes[method][seed] for seed in seeds]) / base:.2f}" if base > 0 else "–"
        cells = [
            _fmt(list(crashes[method].values())),
            ratio,
            _fmt([float(summary.get("learner_return", float("nan"))) for _, summary in runs], digits),
            _fmt([float(np.mean(df["return"].to_numpy()[-20:])) for df, _ in runs], digits),
            _fmt([share_kept_low(df, half) for df, _ in runs]),
        ]
        lines.append(f"| {experiment.methods[method].label} | {len(runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


SUCCESS_WINDOW = 50  # episodes per window of a goal task's success rate (issue "the robot arm")


def success_windows(df: pd.DataFrame, experiment: Experiment, window: int = SUCCESS_WINDOW) -> np.ndarray:
    """% of the episodes that succeeded (return above ``experiment.success``) in each whole window of ``window`` episodes."""
    success = df["return"].to_numpy() > experiment.success
    n = len(success) // window
    return 100.0 * success[: n * window].reshape(n, window).mean(axis=1)


def learner_success(summary: dict, experiment: Experiment) -> float:
    """% of the learner-alone evaluation episodes (k = 0) that succeeded; nan without them (a supervisor alone)."""
    returns = summary.get("learner_returns") or []
    return 100.0 * float(np.mean(np.asarray(returns) > experiment.success)) if returns else float("nan")


def _failures_by_seed(runs: list[tuple[pd.DataFrame, dict]]) -> dict[int, float]:
    """Seed (from the json, else the file's order) -> the run's training failures."""
    return {int(summary.get("seed", i)): float(df["failure"].sum()) for i, (df, summary) in enumerate(runs)}


def goal_table(experiment: Experiment, methods: list[str], out: Path) -> str:
    """
    Markdown for a goal task (the robot arm): per method, the success rate over all training episodes, in its
    worst window of ``SUCCESS_WINDOW`` episodes, the failures (the cube off the table) and their ratio to the
    supervisor alone (the ratio of the means over the seeds both rows have; – where the supervisor had none), and
    the learner alone's success at k = 0; mean and per seed.
    """
    alone = [m for m in methods if experiment.methods[m].algo is None]
    alone_failures = _failures_by_seed(_runs(out, experiment, alone[0])) if alone else {}  # ratios: the seeds both have
    evaluated = {len(summary.get("learner_returns") or []) for m in methods for _, summary in _runs(out, experiment, m)}
    n_eval = "/".join(str(n) for n in sorted(evaluated - {0})) or "–"
    lines = [
        f"| method | seeds | training success % | worst {SUCCESS_WINDOW}-episode window % | failures | × the supervisor "
        f"alone | learner alone (k=0) success % of {n_eval} |",
        "|" + " --- |" * 7,
    ]
    for method in methods:
        runs = _runs(out, experiment, method)
        if not runs:
            continue
        failures = _failures_by_seed(runs)
        seeds = [seed for seed in failures if seed in alone_failures]
        base = np.mean([alone_failures[seed] for seed in seeds]) if seeds else 0.0
        cells = [
            _fmt([100.0 * float(np.mean(df["return"].to_numpy() > experiment.success)) for df, _ in runs]),
            _fmt([float(success_windows(df, experiment).min()) for df, _ in runs]),
            _fmt(list(failures.values())),
            f"{np.mean([failures[seed] for seed in seeds]) / base:.1f}" if base > 0 else "–",
            _fmt([learner_success(summary, experiment) for _, summary in runs]),
        ]
        lines.append(f"| {experiment.methods[method].label} | {len(runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _success_curves(experiment: Experiment, methods: list[str], out: Path, path: Path, title: str) -> None:
    """Success % per window of ``SUCCESS_WINDOW`` episodes (mean over seeds, band: their range) and k (dotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    k_axis = ax.twinx()
    for i, method in enumerate(methods[:LINES_PER_PANEL]):
        runs = _runs(out, experiment, method)
        windows = [success_windows(df, experiment) for df, _ in runs]
        n = min(len(w) for w in windows)
        centres = SUCCESS_WINDOW * (np.arange(n) + 0.5)
        stacked, color = np.array([w[:n] for w in windows]), plt.get_cmap("tab10")(i)
        ax.plot(
            centres,
            stacked.mean(axis=0),
            color=color,
            marker="o",
            label=f"{experiment.methods[method].label} ({len(runs)} seeds)",
        )
        if len(runs) > 1:
            ax.fill_between(centres, stacked.min(axis=0), stacked.max(axis=0), color=color, alpha=0.15, linewidth=0)
        if experiment.methods[method].supervisor is not None and experiment.methods[method].algo is not None:
            k = np.mean([df["k"].to_numpy()[: n * SUCCESS_WINDOW] for df, _ in runs], axis=0)
            k_axis.plot(np.arange(1, len(k) + 1), k, color=color, linestyle=":", alpha=0.7)
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"success % per {SUCCESS_WINDOW} episodes (mean; band: seeds' range)")
    ax.set_ylim(0, 100)
    k_axis.set_ylabel("k (dotted)")
    k_axis.set_ylim(0, 1.05)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13))  # below the axes: the arm's labels are long
    ax.set_title(title)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


LINES_PER_PANEL = 6  # more lines than this in one panel cannot be told apart


def panels(methods: list[str], per_panel: int = LINES_PER_PANEL) -> list[list[str]]:
    """Split the methods of one figure into panels of at most ``per_panel`` lines, as evenly as possible.

    :param methods: the methods to draw, in order
    :param per_panel: the most lines one panel may hold
    :return: the methods of each panel, in order (one panel when they fit)
    """
    if not methods:
        return [[]]
    n_panels = -(-len(methods) // per_panel)
    size = -(-len(methods) // n_panels)
    return [methods[i : i + size] for i in range(0, len(methods), size)]


def seed_band(curves: list[np.ndarray], window: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds of the ``window``-episode average, and the lowest and highest seed's average (the spread).

    :param curves: one per-episode return array per seed, of equal length
    :param window: episodes in the running average
    :return: (mean, low, high) per episode
    """
    smooth = np.array([pd.Series(c).rolling(window, min_periods=1).mean().to_numpy() for c in curves])
    return smooth.mean(axis=0), smooth.min(axis=0), smooth.max(axis=0)


def _curves(experiment: Experiment, methods: list[str], out: Path, path: Path, title: str) -> None:
    """One panel per ``LINES_PER_PANEL`` methods: mean return over seeds with the seeds' spread shaded, k dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = panels(methods)
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 4.5 * len(groups)), squeeze=False)
    for ax, group in zip(axes[:, 0], groups, strict=True):
        k_axis = ax.twinx()
        for i, method in enumerate(group):
            runs = _runs(out, experiment, method)
            if not runs:
                continue
            n = min(len(df) for df, _ in runs)
            episodes = np.arange(1, n + 1)
            mean, low, high = seed_band([df["return"].to_numpy()[:n] for df, _ in runs])
            color = plt.get_cmap("tab10")(i)  # at most LINES_PER_PANEL per panel: never a repeated colour
            ax.plot(episodes, mean, color=color, label=f"{experiment.methods[method].label} ({len(runs)} seeds)")
            if len(runs) > 1:
                ax.fill_between(episodes, low, high, color=color, alpha=0.15, linewidth=0)
            if experiment.methods[method].supervisor is not None and experiment.methods[method].algo is not None:
                k = np.mean([df["k"].to_numpy()[:n] for df, _ in runs], axis=0)
                k_axis.plot(episodes, k, color=color, linestyle=":", alpha=0.7)
        ax.axhline(experiment.success, color="grey", linewidth=0.8, linestyle="--")
        ax.set_xlabel("training episode")
        ax.set_ylabel("return (10-ep average; mean, band: seeds' range)")
        k_axis.set_ylabel("k (dotted)")
        k_axis.set_ylim(0, 1.05)
        ax.legend(fontsize=7, loc="lower right")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# name: (title, methods or None for all, the figure is drawn only if one of these has runs)
FIGURES = {
    "returns": ("all methods", None, None),
    "pioneer": ("pioneer vs no pioneer", ["paper", "paper_no_pioneer"], None),
    "good_vs_bad": ("good vs weak supervisor", ["paper", "paper_weak"], ["paper_weak"]),
    "weak_alone": ("weak supervisor alone vs combined", ["weak_supervisor", "paper_weak"], ["weak_supervisor"]),
}


def _figures(experiment: Experiment, methods: list[str], out: Path, folder: Path, prefix: str, draw: bool) -> list[str]:
    """Draw (with ``draw``) the return figures of ``FIGURES`` that have runs; their markdown links."""
    links = []
    for figure, (title, subset, needs) in FIGURES.items():
        chosen = [m for m in (subset or methods) if m in methods and _runs(out, experiment, m)]
        if len(chosen) >= (1 if subset is None else 2) and (needs is None or any(m in chosen for m in needs)):
            if draw:
                _curves(experiment, chosen, out, folder / f"{prefix}{figure}.png", f"{experiment.env_id}: {title}")
            links.append(f"![{title}]({prefix}{figure}.png)")
    return links


def write_report(
    experiment: Experiment,
    methods: list[str],
    out: Path,
    name: str = "results",
    compact: bool = False,
    draw: bool = True,
    note: str = "",
    drawn: Sequence[str] = (),
) -> str:
    """Write ``<out>/<experiment>/<name>.md`` and its figures (prefixed ``<name>_`` unless ``results``); return it.

    ``compact``: the :func:`headline` table instead of the full one; ``draw=False``: the markdown only (it links
    the figures all the same); ``note``: a paragraph under the title (which code measured which rows). A goal task
    (``experiment.goal``: the robot arm) gets :func:`goal_table` and the success per window instead, of the
    methods ``drawn`` (default: the first ``LINES_PER_PANEL`` of ``methods``).
    """
    folder = out / experiment.name
    folder.mkdir(parents=True, exist_ok=True)
    lengths = sorted({len(df) for m in methods for df, _ in _runs(out, experiment, m)})
    budget = "/".join(str(n) for n in lengths) if lengths else str(experiment.episodes)
    if experiment.goal:
        body = goal_table(experiment, methods, out)
    else:
        body = headline(experiment, methods, out) if compact else table(experiment, methods, out)
    text = [f"## {experiment.env_id}: {budget} training episodes per run", "", *([note, ""] if note else []), body, ""]
    prefix = "" if name == "results" else f"{name}_"
    if experiment.goal:  # a goal task: its success per window, not the return curves
        chosen = [m for m in (drawn or methods) if _runs(out, experiment, m)]
        if draw and chosen:
            _success_curves(experiment, chosen, out, folder / f"{prefix}success.png", f"{experiment.env_id}: success")
        text.append(f"![success per {SUCCESS_WINDOW} episodes]({prefix}success.png)")
    else:
        text += _figures(experiment, methods, out, folder, prefix, draw)
    markdown = "\n".join(text) + "\n"
    (folder / f"{name}.md").write_text(markdown)
    return markdown


# the README's headline table: per task and supervisor, what each method did (experiment, method per column)
OVERVIEW_COLUMNS = (
    "supervisor alone",
    "TD3, no supervisor",
    "JSRL (TD3)",
    "residual RL (TD3)",
    "ours: the default (TD3)",
    "the default without the checks (before)",
)


def _overview_row(
    label: str, experiment: str, weak: bool = False, scratch: str | None = None
) -> tuple[str, list[tuple[str, str]]]:
    """
    One row of the headline table: ``experiment``'s good (or ``weak``) supervisor, TD3 from scratch on ``scratch``'s
    runs (default: the same experiment's; the LunarLander experiments share ``lunar``'s), the peers, the default and the
    default before its 10 episodes of the supervisor alone.
    """
    suffix = "_weak" if weak else ""
    methods = (
        "weak_supervisor" if weak else "supervisor",
        "td3",
        f"jsrl{suffix}",
        f"residual{suffix}",
        f"adaptive_td3{suffix}",
        f"adaptive_td3{suffix}_no_checks",
    )
    return label, [(scratch or experiment if method == "td3" else experiment, method) for method in methods]


OVERVIEW_ROWS: list[tuple[str, list[tuple[str, str]]]] = [
    _overview_row("LunarLander, good heuristic", "lunar"),
    _overview_row("LunarLander, weak heuristic", "lunar", weak=True),
    _overview_row("LunarLander, weak DDPG network", "lunar_net", weak=True, scratch="lunar"),
    _overview_row("LunarLander, right in part, wrong in another", "lunar_check", scratch="lunar"),
    _overview_row("LunarLander, weak in another way (lands softly)", "lunar_check", weak=True, scratch="lunar"),
    _overview_row("InvertedPendulum, LQR", "pendulum"),
    _overview_row("InvertedPendulum, weak PD", "pendulum", weak=True),
    _overview_row("Reacher, Jacobian-transpose controller", "reacher"),
    _overview_row("HalfCheetah, weak TD3 gait", "cheetah"),
]


def overview_cell(runs: list[tuple[pd.DataFrame, dict]], alone: bool, digits: int = 0) -> str:
    """
    ``failures / score`` over a method's runs (means): the score is the learner alone, or the supervisor's own mean
    return (``alone``).
    """
    if not runs:
        return "not run"
    failures = np.mean([df["failure"].sum() for df, _ in runs])
    scores = [df["return"].mean() if alone else summary.get("learner_return", np.nan) for df, summary in runs]
    seeds = "" if len(runs) == 3 else f" ({len(runs)} seed{'s' if len(runs) > 1 else ''})"
    return f"{failures:.0f} / {np.nanmean(scores):.{digits}f}{seeds}"


def overview(out: Path, experiments: dict[str, Experiment]) -> str:
    """
    The headline table across tasks: training failures / learner alone, per method (3 seeds unless said); scores with
    2 decimals where the supervisor's own is below 20 in size (Reacher), else none.
    """
    runs = {cell: _runs(out, experiments[cell[0]], cell[1]) for _, cells in OVERVIEW_ROWS for cell in cells}  # read once
    lines = ["| task, supervisor | " + " | ".join(OVERVIEW_COLUMNS) + " |", "| --- |" + " --- |" * len(OVERVIEW_COLUMNS)]
    for label, cells in OVERVIEW_ROWS:
        first = runs[cells[0]]
        digits = 2 if first and abs(np.mean([df["return"].mean() for df, _ in first])) < 20 else 0
        values = [overview_cell(runs[cell], i == 0, digits) for i, cell in enumerate(cells)]
        lines.append(f"| {label} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"
