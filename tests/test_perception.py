"""The preprocessor (Figure 9): five problem features, 72 problem classes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from delibctl import seeding
from delibctl.config import DEFAULT
from delibctl.perception import (
    CLASS_COUNT,
    DISTANCE,
    FEATURES,
    PAPER_LAYOUT,
    SPEED,
    Preprocessor,
    ProblemClass,
    class_label,
)
from delibctl.world.field import Scenario, place_players
from delibctl.world.rolling import travel
from delibctl.world.scene import Scene
from delibctl.world.simulator import Observation, World

W = DEFAULT.world
PERC = DEFAULT.perception


def preprocessor(players: tuple[tuple[float, float], ...] = ()) -> Preprocessor:
    world = World(W, Scenario(0, players, (2.0, 4.3), (0.0, 0.0)))
    return Preprocessor(PERC, W, Scene(world.space, W.ball_radius))


def obs(ball, velocity, robot=(2.0, 0.45)) -> Observation:
    return Observation(0.0, ball, velocity, robot, (0.0, 0.0))


# -- the 72 classes --------------------------------------------------------------------------


def test_there_are_72_classes_and_index_round_trips():
    assert CLASS_COUNT == 72 == 3 * 3 * 2 * 2 * 2
    assert FEATURES == ("distance", "speed", "wall", "object", "direction")
    seen = set()
    for i in range(CLASS_COUNT):
        pc = PAPER_LAYOUT.problem_class(i)
        assert pc.index == i
        seen.add(pc.bins)
    assert len(seen) == 72
    assert len({PAPER_LAYOUT.problem_class(i).label for i in range(72)}) == 72


@given(
    st.integers(0, 2), st.integers(0, 2), st.booleans(), st.booleans(), st.booleans(),
)
def test_from_index_inverts_index(distance, speed, wall, obj, towards):
    pc = ProblemClass(PAPER_LAYOUT, (distance, speed, int(wall), int(obj), int(towards)))
    assert 0 <= pc.index < 72
    assert PAPER_LAYOUT.problem_class(pc.index) == pc


@pytest.mark.parametrize("bad", [-1, 72, 1000])
def test_out_of_range_index_is_refused(bad):
    with pytest.raises(ValueError, match="0..71"):
        PAPER_LAYOUT.problem_class(bad)


def test_label_names_every_feature():
    pc = ProblemClass(PAPER_LAYOUT, (0, 2, 1, 0, 1))
    assert pc.values == {
        "distance": "short", "speed": "fast", "wall": "wall", "object": "no-object", "direction": "towards",
    }
    assert pc.label == "short/fast/wall/no-object/towards"
    assert DISTANCE == ("short", "medium", "far") and SPEED == ("slow", "medium", "fast")


def test_class_label_is_one_spelling_of_every_feature_bin_in_order():
    assert class_label(PAPER_LAYOUT.index((2, 2, 1, 0, 1))) == "far/fast/wall/no-object/towards"
    assert class_label(PAPER_LAYOUT.index((0, 0, 0, 1, 0))) == "short/slow/no-wall/object/away"
    assert len({class_label(i) for i in range(CLASS_COUNT)}) == CLASS_COUNT
    # The same words a --feature filter takes, so a label read in a table can be typed back.
    for i in (0, 17, 71):
        assert class_label(i).split("/") == list(PAPER_LAYOUT.values(i).values()) == list(PAPER_LAYOUT.label_parts(i))
        assert PAPER_LAYOUT.problem_class(i).label == class_label(i)


# -- the bins --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "distance, expected",
    [(0.0, 0), (0.999, 0), (1.0, 1), (1.5, 1), (1.999, 1), (2.0, 2), (3.5, 2)],
)
def test_distance_bins_at_1_and_2_metres(distance, expected):
    assert PERC.distance_edges == (1.0, 2.0)
    pre = preprocessor()
    pc = pre.classify(obs((0.5 + distance, 2.5), (0.0, 0.1), robot=(0.5, 2.5)))
    assert pc["distance"] == expected


@pytest.mark.parametrize("speed, expected", [(0.0, 0), (1.99, 0), (2.0, 1), (4.99, 1), (5.0, 2), (8.0, 2)])
def test_speed_bins(speed, expected):
    """slow < 2 m/s <= medium < 5 m/s <= fast (the edges chosen on the tuning seeds)."""
    lo, hi = PERC.speed_edges
    pre = preprocessor()
    pc = pre.classify(obs((2.0, 2.5), (speed, 0.0)))
    assert (lo, hi) == (2.0, 5.0)
    assert pc["speed"] == expected


# -- impending collisions and direction ------------------------------------------------------


def test_impending_wall_is_within_the_lookahead_travel():
    pre = preprocessor()
    speed = 4.0
    reach = travel(speed, W.rolling_deceleration, PERC.lookahead)
    edge = W.field_width - W.ball_radius  # where the ball's centre touches the side wall
    near = pre.classify(obs((edge - reach + 0.01, 2.5), (speed, 0.0)))
    far = pre.classify(obs((edge - reach - 0.01, 2.5), (speed, 0.0)))
    away = pre.classify(obs((edge - 0.05, 2.5), (-speed, 0.0)))
    touching_leaving = pre.classify(obs((edge, 2.5), (-speed, 0.0)))
    assert near["wall"] and not far["wall"] and not away["wall"] and not touching_leaving["wall"]
    assert not (near["object"] or far["object"] or away["object"])


def test_impending_object_is_a_player_not_a_wall_nor_the_goal():
    player = (2.0, 2.0)
    pre = preprocessor((player,))
    ahead = pre.classify(obs((2.0, 2.5), (0.0, -3.0)))
    assert ahead["object"] and not ahead["wall"]
    grazing = pre.classify(obs((2.0 + W.player_radius + W.ball_radius - 0.002, 2.5), (0.0, -3.0)))
    missing = pre.classify(obs((2.0 + W.player_radius + W.ball_radius + 0.002, 2.5), (0.0, -3.0)))
    assert grazing["object"] and not missing["object"]
    # Rolling into the goal area is neither a wall nor an object collision.
    goal = preprocessor().classify(obs((2.0, 0.6), (0.0, -3.0), robot=(3.0, 2.0)))
    assert not goal["wall"] and not goal["object"] and goal["direction"]


def test_a_ball_at_rest_has_no_impending_collision():
    pc = preprocessor(((2.0, 2.3),)).classify(obs((2.0, 2.5), (0.0, 0.0)))
    assert (pc["speed"], pc["wall"], pc["object"], pc["direction"]) == (0, False, False, False)


def test_direction_is_towards_the_goal_mouth():
    pre = preprocessor()
    assert pre.classify(obs((3.0, 3.0), (-1.0, -1.0)))["direction"]
    assert not pre.classify(obs((3.0, 3.0), (1.0, 1.0)))["direction"]
    assert pre.classify(obs((1.0, 3.0), (0.0, -1.0)))["direction"]  # closing in, if not aimed
    assert not pre.classify(obs((1.0, 3.0), (-1.0, 0.2)))["direction"]


def test_impending_collision_features_agree_with_the_world():
    """Whether the ball really meets a wall / player within the lookahead, robot-free."""
    rng = seeding.rng(17, 3)
    steps = round(PERC.lookahead / W.dt)
    agree = total = 0
    for _ in range(150):
        start = (float(rng.uniform(0.3, 3.7)), float(rng.uniform(0.6, 4.7)))
        heading = float(rng.uniform(-math.pi, math.pi))
        speed = float(rng.uniform(0.5, 8.0))
        players = place_players(W, rng, start)
        scenario = Scenario(0, players, start, (speed * math.cos(heading), speed * math.sin(heading)))
        world = World(W, scenario, with_robot=False)
        pc = Preprocessor(PERC, W, Scene(world.space, W.ball_radius)).classify(world.observe())
        world.advance(steps)
        events = world.events
        first = events[0].kind if events else None
        if first == "goal":
            continue  # ended in the goal area: nothing to compare
        total += 1
        if first is None:
            agree += not pc["wall"] and not pc["object"]
        else:  # the first thing it meets must have been foreseen
            agree += pc["wall"] if first == "wall" else pc["object"]
    assert total > 100
    assert agree / total >= 0.98, (agree, total)  # grazing contacts aside, always
