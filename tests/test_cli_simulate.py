"""`delibctl simulate`, `--help` and `--version`: useful output, one-line errors, exit code 2."""

import csv
import json
import struct

import pytest
from typer.testing import CliRunner

from delibctl import __version__
from delibctl.cli.app import app

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args))


def test_version_and_help():
    assert invoke("--version").output.strip() == f"delibctl {__version__}"
    out = invoke("--help").output
    for word in ("simulate", "train", "evaluate", "profiles", "runs", "reproduce", "report", "problem classes"):
        assert word in out
    for command in ("simulate", "train", "evaluate", "reproduce", "report", "profiles", "runs", "db"):
        result = invoke(command, "--help")
        assert result.exit_code == 0 and "Usage" in result.output


def test_simulate_json_reports_every_cycle():
    result = invoke("simulate", "--seed", "3", "--process", "quantitative", "--budget", "100", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["outcome"] in ("intercepted", "goal", "stopped")
    assert data["cycles"] and all(c["budget_ms"] == 100 and c["modelled_ms"] == 100 for c in data["cycles"])
    assert {"problem_class", "class_label", "error_m", "wall_ms"} <= set(data["cycles"][0])


def test_simulate_table(tmp_path):
    result = invoke("simulate", "--seed", "1", "--process", "binary")
    assert result.exit_code == 0 and "outcome" in result.output


def test_simulate_writes_trajectory_events_and_render(tmp_path):
    traj, events, png = tmp_path / "t.csv", tmp_path / "e.csv", tmp_path / "r.png"
    result = invoke("simulate", "--seed", "2", "--trajectory", str(traj), "--events", str(events), "--render", str(png))
    assert result.exit_code == 0, result.output
    rows = list(csv.reader(traj.open()))
    assert rows[0][:3] == ["t", "ball_x", "ball_y"] and len(rows) > 100
    assert list(csv.reader(events.open()))[0][1] == "hit"
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", head[16:24])
    assert (width, height) == (480, 600)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--process", "psychic"], "unknown process"),
        (["--process", "binary", "--budget", "70"], "no 70 ms budget"),
        (["--seed", "-1"], "--seed"),
        (["--budget", "nan"], "--budget"),
        (["--trajectory", "/nonexistent-dir/x.csv"], "does not exist"),
        (["--render", "out.bmp"], ".png or .gif"),
    ],
)
def test_simulate_bad_input_is_one_line_exit_2(args, message, tmp_path):
    result = runner.invoke(app, ["simulate", *args])
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output


def test_simulate_directory_as_output_path(tmp_path):
    result = invoke("simulate", "--trajectory", str(tmp_path))
    assert result.exit_code == 2 and "is a directory" in result.output
