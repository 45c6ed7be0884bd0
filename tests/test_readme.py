"""The README's API block runs as written, and every repository file the README names exists."""

import re
from pathlib import Path

import torch as th

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _run_first_block(heading: str, folder: Path, monkeypatch) -> dict:
    """Run the first python block after ``heading`` as written, in ``folder``; return its namespace."""
    block = re.search(r"```python\n(.*?)```", README[README.index(heading) :], re.DOTALL)
    assert block is not None
    monkeypatch.chdir(folder)
    th.set_num_threads(1)
    namespace: dict = {}
    exec(compile(block.group(1), "README.md", "exec"), namespace)
    return namespace


def test_api_block_runs_as_written(tmp_path, monkeypatch):
    model = _run_first_block("## API", tmp_path, monkeypatch)["model"]
    assert model.num_timesteps == 3_000 and (tmp_path / "lander.zip").exists()


def test_files_the_readme_names_exist():
    named = set(re.findall(r"`((?:sb3_supervised|docs|tests|scripts|examples|hyperparams)/[\w./-]+)`", README))
    named |= set(re.findall(r"\]\(((?:docs|sb3_supervised|tests|scripts|examples|hyperparams)/[^)#\s]+)\)", README))
    assert named, "the README names no file"
    missing = sorted(path for path in named if not (ROOT / path).exists())
    assert not missing, missing


def test_quick_start_block_runs_as_written(tmp_path, monkeypatch):
    namespace = _run_first_block("## Quick start", tmp_path, monkeypatch)
    assert len((tmp_path / "runs" / "pendulum" / "supervision.csv").read_text().splitlines()) == 1 + 10  # 200-step episodes
    assert (tmp_path / "pendulum.zip").exists() and namespace["model"].k < 1.0


def test_the_headline_table_is_the_rebuilt_overview():
    """The README's table is docs/results/overview.md as ``python -m sb3_supervised.experiments.rebuild`` writes it."""
    overview = (ROOT / "docs" / "results" / "overview.md").read_text()
    assert overview in README


def test_the_docs_links_and_named_files_exist():
    missing = []
    for page in (ROOT / "docs").glob("*.md"):
        text = page.read_text()
        for link in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if not link.startswith("http") and not (page.parent / link).exists():
                missing.append(f"{page.name}: {link}")
        for path in re.findall(r"`((?:sb3_supervised|tests|scripts|examples|hyperparams)/[\w./-]+)`", text):
            if not (ROOT / path).exists():
                missing.append(f"{page.name}: {path}")
    assert not missing, missing
