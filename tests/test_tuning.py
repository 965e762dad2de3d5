"""The tuning split: constants are chosen on tuning seeds by a stated rule, and `delibctl tune` runs it."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT
from delibctl.experiments import tuning
from delibctl.experiments.executor import SerialExecutor
from delibctl.experiments.tuning import TuneRow, choose, standard_error

runner = CliRunner()


def rows(key, table):
    """table: value -> (interceptions % per seed, reasoning ms); 1,000 trials per seed."""
    return [TuneRow(key, v, seed, pct, ms, 1000) for v, (pcts, ms) in table.items() for seed, pct in enumerate(pcts)]


def test_a_clear_winner_is_chosen_whatever_it_costs():
    r = rows("learning.tolerance", {0.0: ([70.0, 71.0], 90_000.0), 0.1: ([60.0, 61.0], 40_000.0)})
    assert choose(r) == {"learning.tolerance": 0.0}


def test_the_highest_mean_wins_even_by_less_than_a_standard_error():
    """Since tuning pass 6: a cheaper value behind by less than one standard error no longer wins
    (taken for every setting at once, such ties compounded into a loss; docs/decisions.md)."""
    r = rows("learning.tolerance", {0.0: ([66.0, 66.4], 90_000.0), 0.1: ([65.6, 66.0], 40_000.0),
                                     0.2: ([60.0, 60.0], 10_000.0)})
    se = standard_error([x for x in r if x.value == 0.0])
    assert 0.9 < se < 1.2  # binomial, 2,000 trials near 66%: 0.4 points behind is well inside it
    assert choose(r) == {"learning.tolerance": 0.0}


def test_an_exact_tie_keeps_the_configs_value_then_goes_to_the_cheaper():
    r = rows("learning.min_count", {1: ([66.0, 66.0], 40_000.0), 5: ([66.0, 66.0], 45_000.0)})
    assert choose(r, {"learning.min_count": 5}) == {"learning.min_count": 5}
    assert choose(r) == {"learning.min_count": 1}


def test_tuning_trains_once_per_config_and_scores_every_value_on_every_seed():
    cfg = DEFAULT
    grid = {"learning.tolerance": (0.02, 0.1), "perception.lookahead": (0.5,)}
    count = []
    out = tuning.tune(cfg, grid, (9001, 9002), SerialExecutor(), train_trials=2, runs=1, trials=2,
                      on_trial=count.append)
    assert [(r.key, r.value, r.seed) for r in out] == [
        ("learning.tolerance", 0.02, 9001), ("learning.tolerance", 0.02, 9002),
        ("learning.tolerance", 0.1, 9001), ("learning.tolerance", 0.1, 9002),
        ("perception.lookahead", 0.5, 9001), ("perception.lookahead", 0.5, 9002),
    ]
    assert all(r.trials == 2 and 0 <= r.interceptions_pct <= 100 for r in out)
    # The tolerance only selects: its two values share one training per seed; the lookahead
    # changes the classes, so it trains again: 3 trainings x 2 seeds x 3 processes x 2 trials,
    # plus 3 values x 2 seeds x 2 evaluation trials.
    assert len(count) == 3 * 2 * 3 * 2 + 3 * 2 * 2 - 2 * 3 * 2
    assert len(count) == tuning.trials_needed(cfg, grid, (9001, 9002), train_trials=2, runs=1, trials=2)


def test_the_default_config_names_tuning_seeds_apart_from_the_study_seed():
    assert DEFAULT.tuning.seeds and DEFAULT.experiment.seed not in DEFAULT.tuning.seeds


def test_tune_command_prints_its_choice_as_json():
    result = runner.invoke(app, ["tune", "--param", "learning.tolerance=0.05,0.1", "--train-trials", "2",
                                 "--runs", "1", "--trials", "2", "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["seeds"] == list(DEFAULT.tuning.seeds)
    assert {e["value"] for e in data["table"]} == {0.05, 0.1}
    assert data["chosen"]["learning.tolerance"] in (0.05, 0.1)


def test_tune_refuses_an_unknown_setting_or_value_in_one_line():
    for bad in ("learning.nope=1", "learning.tolerance=abc", "tolerance=1", "learning.tolerance="):
        result = runner.invoke(app, ["tune", "--param", bad])
        assert result.exit_code == 2, (bad, result.output)
        assert result.output.count("\n") == 1 and result.output.startswith("error: ")
