"""Every config setting at its edge values, through a real `train`: the command ends in a result
or in one line, never in a traceback or a run that does not end.

test_bad_input.py's hypothesis tests check that every value is refused or accepted; this runs the
accepted ones. It found two settings that validated and then ran forever (`world.plan_spacing`
of 1e-12 m, `world.time_limit` of 1e-12 s) and a knowledge world that drew balls forever; each
now has its own default-suite test (test_bad_input, test_deliberation). Slow: ~560 commands.
"""

from __future__ import annotations

import dataclasses
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support import any_toml_value
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT

runner = CliRunner()
LONGEST_S = 120  # one trial of each process: seconds with any accepted value, never minutes


def edges(value: Any) -> list[Any]:
    if isinstance(value, bool):
        return [not value, 0, "yes"]
    if isinstance(value, int):
        return [0, -1, 1, 10**7, 2**63, 1.5, "x"]
    if isinstance(value, float):
        return [0.0, -1.0, 1e-12, 1e9, float("nan"), float("inf"), value * 10, value / 10, "x"]
    if isinstance(value, str):
        return ["", "nonsense", 3]
    if isinstance(value, tuple):
        out: list[Any] = [[], ["x"], [1], list(value) * 3, list(reversed(value))]
        if value and isinstance(value[0], (int, float)) and not isinstance(value[0], bool):
            out += [[-1.0] * len(value), [0.0] * len(value), [1e9] * len(value)]
        return out
    return []


def cases() -> Iterator[tuple[str, str, Any]]:
    for section in dataclasses.fields(DEFAULT):
        table = getattr(DEFAULT, section.name)
        if dataclasses.is_dataclass(table):
            for setting in dataclasses.fields(table):
                for value in edges(getattr(table, setting.name)):
                    yield section.name, setting.name, value


class TookTooLong(Exception):
    pass


def _alarm(*_: object) -> None:
    raise TookTooLong


@pytest.mark.slow
@pytest.mark.parametrize("section, setting, value", list(cases()), ids=lambda v: repr(v)[:40])
def test_a_setting_at_its_edge_trains_or_is_one_line(tmp_path: Path, section: str, setting: str,
                                                     value: Any) -> None:
    config = tmp_path / "edge.toml"
    config.write_text(f"[{section}]\n{setting} = {any_toml_value(value)}\n", encoding="utf-8")
    args = ["--db", str(tmp_path / "s.db"), "train", "--process", "all", "--trials", "1", "--workers", "1",
            "--config", str(config)]
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LONGEST_S)
    try:
        done = runner.invoke(app, args)
    except TookTooLong:
        pytest.fail(f"{section}.{setting} = {value!r}: train had not ended after {LONGEST_S} s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    if isinstance(done.exception, TookTooLong):  # raised inside the command: the runner caught it
        pytest.fail(f"{section}.{setting} = {value!r}: train had not ended after {LONGEST_S} s")
    what = f"{section}.{setting} = {value!r}"
    assert done.exception is None or isinstance(done.exception, SystemExit), (what, done.exception)
    if done.exit_code != 0:
        lines = done.stderr.strip().splitlines()
        assert done.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (what, done.stderr)
