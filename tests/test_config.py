"""The config: examples/paper.toml is the built-in default; bad values name their key."""

import tomllib
from pathlib import Path

import pytest

from delibctl.config import DEFAULT, ConfigError, from_mapping, load

ROOT = Path(__file__).resolve().parents[1]


def test_example_config_is_the_default():
    assert load(ROOT / "examples" / "paper.toml") == DEFAULT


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
    assert tomllib.loads((ROOT / "examples" / "paper.toml").read_text())["world"]["players"] == 10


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
