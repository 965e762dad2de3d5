"""The config: the shipped file and examples/paper.toml are the built-in default, written out;
`config show` prints TOML that reads back as the very config; bad values name their key."""

import doctest
import math
import struct
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from delibctl import config as config_module
from delibctl.cli.app import app
from delibctl.config import (
    DEFAULT,
    PAPER_HEADER,
    ConfigError,
    from_mapping,
    load,
    shipped_path,
    to_toml,
    toml_value,
)

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def test_the_shipped_config_and_the_example_are_the_default_written_out():
    shipped, example = shipped_path(), ROOT / "examples" / "paper.toml"
    assert shipped == ROOT / "delibctl" / "data" / "paper.toml"  # inside the package: found wherever it is installed
    assert load(shipped) == DEFAULT and load(example) == DEFAULT
    assert shipped.read_text(encoding="utf-8") == example.read_text(encoding="utf-8") == to_toml(DEFAULT, PAPER_HEADER)


def test_config_show_prints_the_defaults_and_they_read_back_exactly(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing is looked up relative to a checkout
    shown = runner.invoke(app, ["config", "show"])
    assert shown.exit_code == 0, shown.output
    assert shown.stdout == shipped_path().read_text(encoding="utf-8")
    mine = tmp_path / "mine.toml"
    mine.write_text(shown.stdout, encoding="utf-8")
    assert load(mine) == DEFAULT
    where = runner.invoke(app, ["config", "path"])
    assert where.exit_code == 0 and Path(where.stdout.strip()) == shipped_path()


def test_config_show_of_a_file_fills_in_the_defaults(tmp_path):
    part = tmp_path / "part.toml"
    part.write_text("[learning]\nalpha = 0.1\n\n[experiment]\nearly_checkpoints = []\nselectors = ['binary']\n")
    shown = runner.invoke(app, ["config", "show", "--config", str(part)])
    assert shown.exit_code == 0, shown.output
    full = tomllib.loads(shown.stdout)
    assert from_mapping(full) == load(part) and full["learning"]["alpha"] == 0.1
    assert {k: set(v) for k, v in full.items()} == {k: set(v) for k, v in DEFAULT.to_dict().items()}  # every setting
    bad = runner.invoke(app, ["config", "show", "--config", str(tmp_path / "none.toml")])
    assert bad.exit_code == 2 and bad.stderr.strip() == f"error: {tmp_path / 'none.toml'}: no such config file"


def test_a_copy_of_config_show_trains_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(runner.invoke(app, ["config", "show"]).stdout, encoding="utf-8")
    trained = runner.invoke(app, ["--db", "s.db", "train", "--config", "mine.toml", "--process", "binary", "--trials",
                                  "1", "--workers", "1", "--json"])
    assert trained.exit_code == 0, trained.output


SETTINGS = [(s.name, f.name) for s in fields(DEFAULT) for f in fields(getattr(DEFAULT, s.name))]


def _near(value):
    """Values of a setting's type around its default (most of them valid, few of them round)."""
    if isinstance(value, float):
        return st.floats(min_value=value / 2, max_value=value * 2 if value else 1.0)
    if isinstance(value, int):
        return st.integers(value // 2, value * 2 + 1)
    if value and isinstance(value[0] if isinstance(value, tuple) else None, float):
        return st.floats(0.5, 2.0).map(lambda f: [v * f for v in value])
    return st.just(list(value) if isinstance(value, tuple) else value)


_configs = st.lists(st.sampled_from(SETTINGS), min_size=1, max_size=6).flatmap(
    lambda keys: st.tuples(*[st.tuples(st.just(k), _near(getattr(getattr(DEFAULT, k[0]), k[1]))) for k in keys]))


@settings(max_examples=300, deadline=None)
@given(changes=_configs)
def test_any_valid_config_round_trips_through_its_toml(changes):
    """Every config from_mapping accepts is written so that it reads back equal, floats bit for bit."""
    data: dict = {}
    for (section, key), value in changes:
        data.setdefault(section, {})[key] = value
    try:
        cfg = from_mapping(data)
    except ConfigError:
        return
    assert from_mapping(tomllib.loads(to_toml(cfg))) == cfg


def bits(x: float) -> int:
    return int(struct.unpack("<q", struct.pack("<d", x))[0])


@settings(max_examples=500, deadline=None)
@given(x=st.floats(), text=st.text(), n=st.integers(-(2**63), 2**63 - 1), flag=st.booleans())
def test_toml_values_read_back_exactly(x, text, n, flag):
    """Any double (repr; inf and nan are TOML's), any text (quotes, escapes, control characters,
    unicode), any 64-bit integer, booleans, and lists of them."""
    got = tomllib.loads(f"x = {toml_value(x)}\ns = {toml_value(text)}\nn = {toml_value(n)}\nb = {toml_value(flag)}\n"
                        f"l = {toml_value((x, x))}\nt = {toml_value([text, 'a'])}\n")
    assert (math.isnan(got["x"]) and math.isnan(x)) or bits(got["x"]) == bits(x)
    assert (got["s"], got["n"], got["b"], got["t"]) == (text, n, flag, [text, "a"])
    assert type(got["n"]) is int and type(got["x"]) is float


def test_toml_writer_refuses_what_toml_cannot_hold():
    with pytest.raises(ValueError, match="lone surrogate"):
        toml_value("\ud800")
    with pytest.raises(TypeError):
        toml_value({"a": 1})


def test_config_docstring_examples():
    assert doctest.testmod(config_module).failed == 0


def test_paper_numbers_are_the_defaults():
    w = DEFAULT.world
    assert (w.field_width, w.field_length, w.players, w.restitution) == (4.0, 5.0, 10, 0.9)
    assert (w.robot_radius * 2, w.robot_max_speed, w.robot_max_acceleration) == (0.2, 2.0, 4.0)
    assert (w.speed_min, w.speed_max, w.start_distance) == (6.0, 8.0, 4.0)
    assert DEFAULT.processes.cycle_period == 0.2
    assert DEFAULT.perception.distance_edges == (1.0, 2.0)
    e = DEFAULT.experiment
    assert (e.train_trials, e.block_trials, e.runs, e.trials) == (180, 30, 20, 100)
    assert e.early_checkpoints == (1, 3, 10)  # a choice, not the paper's (docs/decisions.md)


@pytest.mark.parametrize(
    "data, key",
    [
        ({"learning": {"alpha": 0.0}}, "learning.alpha"),
        ({"learning": {"alpha": 1.5}}, "learning.alpha"),
        ({"world": {"restitution": "high"}}, "world.restitution"),
        ({"world": {"colour": 1}}, "world.colour"),
        ({"wrold": {}}, "wrold"),
        ({"experiment": {"runs": 0}}, "experiment.runs"),
        ({"experiment": {"selectors": ["coordinated", "psychic"]}}, "experiment.selectors"),
        ({"experiment": {"early_checkpoints": [3, 1]}}, "experiment.early_checkpoints"),
        ({"experiment": {"early_checkpoints": [1, 1]}}, "experiment.early_checkpoints"),
        ({"experiment": {"early_checkpoints": [0, 3]}}, "experiment.early_checkpoints"),
        ({"experiment": {"early_checkpoints": [1, 180]}}, "experiment.early_checkpoints"),
        ({"experiment": {"train_trials": 10}}, "experiment.early_checkpoints"),
        ({"experiment": {"early_checkpoints": [1.5]}}, "experiment.early_checkpoints[0]"),
        ({"world": {"dt": 0.01}}, "world.dt"),
        ({"perception": {"speed_edges": [5.0, 2.0]}}, "perception.speed_edges"),
        ({"processes": {"time_model": "guess"}}, "processes.time_model"),
    ],
)
def test_bad_values_name_their_key(data, key):
    with pytest.raises(ConfigError) as info:
        from_mapping(data)
    assert str(info.value).startswith(key)


def test_no_early_checkpoints_is_allowed():
    cfg = from_mapping({"experiment": {"early_checkpoints": [], "train_trials": 1}})
    assert cfg.experiment.early_checkpoints == ()


def test_toml_syntax_error_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[world\nfield_width = 4\n")
    with pytest.raises(ConfigError) as info:
        load(bad)
    assert "not valid TOML" in str(info.value) and "\n" not in str(info.value)


def test_round_trip_through_dict():
    assert from_mapping(DEFAULT.to_dict()) == DEFAULT
    assert tomllib.loads(shipped_path().read_text())["world"]["players"] == 10


def test_a_batch_stored_before_early_checkpoints_resumes_without_them():
    """Its resume takes the snapshots it would have taken, and a short training stays valid."""
    from delibctl.experiments.batch import Batch

    old = DEFAULT.to_dict()
    del old["experiment"]["early_checkpoints"]
    old["experiment"]["train_trials"] = 5
    batch = Batch.from_dict("old", {"format": "delibctl-batch/1", "kind": "train", "config": old, "plans": [],
                                    "profile_set": "p", "learn": True})
    assert batch.cfg.experiment.early_checkpoints == () and batch.cfg.experiment.train_trials == 5
    new = Batch("new", "train", DEFAULT, (), "p", True)
    assert Batch.from_dict("new", new.to_dict()).cfg == DEFAULT
