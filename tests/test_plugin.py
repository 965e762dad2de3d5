"""examples/plugin: a predictor and a learning selector from outside the package, registered by
entry points, used through the CLI (issue 12)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PLUGIN = Path(__file__).resolve().parents[1] / "examples" / "plugin"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The plugin installed (with its entry points) into a folder of its own, put on the path
    of the commands below: the test environment itself is left as it was."""
    import shutil

    target = tmp_path_factory.mktemp("plugin-site")
    source = tmp_path_factory.mktemp("plugin-build") / "plugin"
    # A copy: building writes build/ and *.egg-info beside the sources, never into the checkout.
    shutil.copytree(PLUGIN, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    result = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index",
         "--target", str(target), str(source)],
        capture_output=True, text=True, cwd=source, timeout=300,
    )
    if result.returncode != 0:
        pytest.fail(f"installing examples/plugin failed: {result.stderr[-2000:]}")
    return target


def cli(site: Path, db: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "delibctl", "--db", str(db), *args], capture_output=True, text=True,
                          env=env, timeout=600)


def test_the_plugins_names_are_offered_and_run_through_the_cli(site: Path, tmp_path: Path) -> None:
    db = tmp_path / "p.db"
    helped = cli(site, db, "train", "--help")
    assert "specular" in helped.stdout
    trained = cli(site, db, "train", "--process", "specular", "--trials", "3", "--profiles", "mine", "--workers", "1",
                  "--json")
    assert trained.returncode == 0, trained.stderr
    runs = json.loads(trained.stdout)["runs"]
    assert [r["selector"] for r in runs] == ["specular"] and runs[0]["trials"] == 3
    shown = json.loads(cli(site, db, "profiles", "show", "mine", "--process", "specular", "--json").stdout)
    # Every budget of the new process was learnt: 10 ms overhead + 20 elements x 0.1 ms per
    # collision, for chains of 1 to max_chain (4 by default) collisions.
    assert {e["budget_ms"] for e in shown} == {12.0, 14.0, 16.0, 18.0}
    evaluated = cli(site, db, "evaluate", "--selector", "greedy", "--runs", "2", "--trials", "3", "--workers", "2",
                    "--json")
    assert evaluated.returncode == 0, evaluated.stderr
    assert [r["selector"] for r in json.loads(evaluated.stdout)["runs"]] == ["greedy", "greedy"]
    # db check counts the plugin's samples from what its batches recorded: where the plugin is
    # installed, and where it is not.
    checked = cli(site, db, "db", "check", "--json")
    assert checked.returncode == 0 and json.loads(checked.stdout)["ok"], checked.stdout + checked.stderr
    elsewhere = subprocess.run([sys.executable, "-m", "delibctl", "--db", str(db), "db", "check"], capture_output=True,
                               text=True, timeout=600)
    assert elsewhere.returncode == 0, elsewhere.stderr
    sim = json.loads(cli(site, db, "simulate", "--seed", "3", "--selector", "greedy", "--json").stdout)
    sources = [c["process"] for c in sim["cycles"]]
    # The greedy selector tries each arm in a class first, then learns from its feedback.
    assert len(set(sources)) > 1


def test_the_plugins_feature_makes_a_layout_its_profiles_record(site: Path, tmp_path: Path) -> None:
    """A third-party feature (entry point ``delibctl.features``) in ``perception.features``
    doubles the paper's classes; the set learnt under it is refused under the default layout."""
    db = tmp_path / "f.db"
    config = tmp_path / "side.toml"
    config.write_text('[perception]\nfeatures = ["distance", "speed", "wall", "object", "direction", "side"]\n')
    trained = cli(site, db, "train", "--process", "binary", "--trials", "3", "--profiles", "sided", "--workers", "1",
                  "--config", str(config), "--json")
    assert trained.returncode == 0, trained.stderr
    shown = json.loads(cli(site, db, "profiles", "show", "sided", "--json").stdout)
    assert shown and all(e["label"].endswith(("/left", "/right")) for e in shown)
    assert all(0 <= e["problem_class"] < 144 for e in shown)
    refused = cli(site, db, "evaluate", "--selector", "coordinated", "--profiles", "sided", "--runs", "1",
                  "--trials", "1", "--workers", "1")
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "error: profile set 'sided' was learnt under another class layout: features distance, speed, wall, object, "
        "direction, side there, distance, speed, wall, object, direction, arrival here: use another set "
        "(--profiles NAME) or the settings it was learnt under"]


def test_the_greedy_selector_learns_from_feedback() -> None:
    sys.path.insert(0, str(PLUGIN))
    try:
        import numpy as np

        from delibctl.coordination.selectors import Feedback, SelectorContext
        from delibctl_example_plugin.greedy import GreedySelector
    finally:
        sys.path.remove(str(PLUGIN))
    arms = (("binary", 10.0), ("qualitative", 20.0))
    greedy = GreedySelector.build(SelectorContext("greedy", arms))
    rng = np.random.default_rng(0)
    first = greedy.choose(5, rng)
    assert first.arm == arms[0] and first.source == "untried"
    assert greedy.choose(5, rng).arm == arms[1]  # the other arm next, before any feedback
    greedy.observe(Feedback(0, 0.0, 5, "binary", 10.0, 2.0, 10.0, False))
    greedy.observe(Feedback(1, 0.2, 5, "qualitative", 20.0, 0.5, 20.0, False))
    picks = [greedy.choose(5, rng) for _ in range(200)]
    exploit = [c for c in picks if not c.exploration]
    assert exploit and all(c.arm == arms[1] for c in exploit)  # the lower mean error wins
    assert 0 < sum(c.exploration for c in picks) < 60
