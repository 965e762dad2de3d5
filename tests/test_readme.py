"""The README's examples run, in order, on a fresh store (issue 11: the README chains)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from delibctl.cli.app import app

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(heading: str, language: str = "bash") -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text.split(f"## {heading}\n", 1)[1]
    block = re.search(rf"```{language}\n(.*?)```", section, re.S)
    assert block is not None, f"no bash block under {heading!r}"
    return [line for line in block.group(1).splitlines() if line.strip() and not line.startswith("#")]


def test_your_own_loop_runs_in_order_on_a_fresh_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    env = {"DELIBCTL_DB": str(tmp_path / "delibctl.db")}  # the default store, as the README's Python opens it
    lines = _block("Your own loop")
    assert lines[0].startswith("delibctl train")
    for line in lines:
        command, _, target = line.partition(" > ")
        words = shlex.split(command)
        assert words[0] == "delibctl", line
        result = runner.invoke(app, words[1:], env=env)
        assert result.exit_code == 0, (line, result.output)
        if target:
            Path(target.strip()).write_text(result.stdout, encoding="utf-8")
    for made in ("report-coordinated/report.html", "report-vs/comparison_interceptions.png", "trial.png", "mine.toml"):
        assert (tmp_path / made).stat().st_size > 0, made
    vs = (tmp_path / "report-vs" / "report.md").read_text(encoding="utf-8")
    assert "paired t (same scenes)" in vs  # both evaluations played seed 1's scenes
    # The README's Python, on the store the loop made ("after the loop above").
    pytest.importorskip("pandas", reason="the README's Python asks for DataFrames (the test extra has pandas)")
    namespace: dict[str, object] = {}
    python = "\n".join(_block("From Python, and your own predictors and selectors", "python"))
    exec(compile(python, "README", "exec"), namespace)  # noqa: S102
    (test,) = namespace["vs"].itertuples()  # type: ignore[attr-defined]
    assert test.test == "paired t (same scenes)" and test.alternative == "two-sided"


def test_the_readme_runs_the_suite_ci_runs_and_its_quick_check_names_real_test_files() -> None:
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```bash\n(.*?)```", text.split("Install with the test extra", 1)[1], re.S)
    suite, quick = blocks[0].strip(), blocks[1].strip()
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8")
    assert suite in ci.splitlines()  # the README's command is the one CI runs, verbatim
    words = shlex.split(quick)
    assert words[:4] == ["python", "-m", "pytest", "-q"]
    files = words[4:]
    assert files and all((README.parent / f).is_file() for f in files), files
    assert "tests/test_architecture.py" in files  # the layers are the first thing to hold
