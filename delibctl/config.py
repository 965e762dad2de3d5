"""Every setting of the study in one place, with its default and why.

The defaults are the paper's numbers where it gives them (section IV, Figures 8 and 9) and a
stated choice where it does not (see docs/decisions.md). A config is a tree of frozen
dataclasses; :func:`from_mapping` builds one from a TOML-shaped mapping and names the exact key
that is wrong when something is.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from importlib.resources import files
from pathlib import Path
from typing import Any, Mapping, get_type_hints

from delibctl.parsing import closest, did_you_mean, unknown


MAX_SEED = 2**63 - 1  # seeds are stored as signed 64-bit integers
MAX_SETTING = 1e6  # no positive setting is sensible beyond this; larger values are typos or overflow


class ConfigError(ValueError):
    """A setting is missing, misspelt, of the wrong type or out of range (message names the key)."""


@dataclass(frozen=True, slots=True)
class WorldConfig:
    """The simulated field, ball and goalie (paper section IV; SI units)."""

    field_width: float = 4.0  # m, the short side (x); the goal sits on the y = 0 wall
    field_length: float = 5.0  # m (y)
    wall_radius: float = 0.05  # m; thick segments outside the edge so an 8 m/s ball cannot tunnel
    goal_width: float = 1.6  # m, goal area width, centred on the short side
    goal_depth: float = 0.30  # m, how far the goal area reaches into the field
    players: int = 10
    player_radius: float = 0.09  # m (a robot-soccer player's body)
    player_clearance: float = 0.10  # m, least gap between players, ball start and goalie
    player_goal_margin: float = 0.60  # m, players keep out of this band in front of the goal area
    ball_radius: float = 0.0215  # m, robot-soccer ball
    ball_mass: float = 0.046  # kg
    restitution: float = 0.9  # ball against walls, players and goalie
    start_distance: float = 4.0  # m from the goal area's front edge
    start_margin: float = 0.5  # m, least distance of the ball start from a side wall
    speed_min: float = 6.0  # m/s
    speed_max: float = 8.0  # m/s
    aim_widen: float = 1.0  # m; heading aims at a point of the goal mouth widened by this each side
    rolling_deceleration: float = 0.5  # m/s^2, constant rolling resistance (SSL simulators)
    stop_speed: float = 0.01  # m/s; below this the ball has stopped
    robot_radius: float = 0.10  # m (20 cm diameter)
    robot_max_speed: float = 2.0  # m/s
    robot_max_acceleration: float = 4.0  # m/s^2
    robot_mass: float = 100.0  # kg; a motor-held base: a ball bounce barely moves it
    guard_offset: float = 0.05  # m, guard position's gap in front of the goal area
    defence_band: float = 1.5  # m in front of the goal area where the goalie meets the ball
    plan_spacing: float = 0.05  # m between candidate meeting points along a predicted path
    # Where the goalie meets the ball: this share of the contact radius on the goal's side of
    # the ball's predicted centre, so the ball strikes its front and rebounds away from the goal
    # rather than glancing off a flank into it (chosen on the tuning seeds, docs/decisions.md).
    plan_offset: float = 0.5
    # s after the goalie first touches the ball in which a goal still counts as conceded: a
    # touch is an interception only if the ball does not enter the goal within this time.
    confirm_s: float = 0.5
    dt: float = 0.001  # s, physics step
    control_period: float = 0.010  # s, sequencing-layer tick (a multiple of dt)
    time_limit: float = 20.0  # s, safety net; a trial this long is recorded as "timeout"

    def validate(self, where: str) -> None:
        _positive(self, where, exclude={"players", "plan_offset"})
        if not (math.isfinite(self.plan_offset) and 0.0 <= self.plan_offset <= 1.0):
            raise ConfigError(f"{where}.plan_offset: must be in [0, 1], got {self.plan_offset}")
        if not 0 <= self.players <= 1000:
            raise ConfigError(f"{where}.players: must be in 0..1000, got {self.players}")
        if not 0.0 < self.restitution <= 1.0:
            raise ConfigError(f"{where}.restitution: must be in (0, 1], got {self.restitution}")
        if self.speed_min > self.speed_max:
            raise ConfigError(f"{where}.speed_min: must not exceed speed_max ({self.speed_max})")
        if self.goal_width >= self.field_width:
            raise ConfigError(f"{where}.goal_width: must be smaller than field_width")
        if self.goal_depth + self.start_distance + self.ball_radius >= self.field_length:
            raise ConfigError(
                f"{where}.start_distance: the ball would start outside the field "
                "(goal_depth + start_distance + ball_radius must be less than field_length)"
            )
        if self.dt > 0.002:
            raise ConfigError(f"{where}.dt: at most 0.002 s, or an 8 m/s ball can tunnel")
        if self.dt < 1e-5:
            raise ConfigError(f"{where}.dt: at least 1e-05 s (a trial would take forever), got {self.dt}")
        # The meeting points tried grow as 1 / spacing: 1e-5 m made a trial 15x slower.
        if self.plan_spacing < 0.001:
            raise ConfigError(f"{where}.plan_spacing: at least 0.001 m (finer only multiplies the meeting "
                              f"points tried: a trial would take forever), got {self.plan_spacing}")
        # No ball is faster than it starts (rolling and bounces only slow it): a trial shorter
        # than the fastest ball's way to the goal ends before any ball could arrive.
        if self.time_limit < self.start_distance / self.speed_max:
            raise ConfigError(f"{where}.time_limit: at least start_distance / speed_max = "
                              f"{self.start_distance / self.speed_max:g} s (a shorter trial ends before the "
                              f"fastest ball could reach the goal), got {self.time_limit}")
        if self.time_limit > 3600:
            raise ConfigError(f"{where}.time_limit: at most 3600 s of simulated time per trial, got {self.time_limit}")
        steps = self.control_period / self.dt
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ConfigError(f"{where}.control_period: must be a whole multiple of dt")


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    """The problem features (registry.FEATURES, in this order) and the built-ins' bin edges.

    The paper's five features of Figure 9 make 72 problem classes."""

    # The paper's five (72 classes) and the arrival feature (issue 26; chosen on the tuning seeds).
    features: tuple[str, ...] = ("distance", "speed", "wall", "object", "direction", "arrival")
    distance_edges: tuple[float, float] = (1.0, 2.0)  # m: short < 1 <= medium < 2 <= far (paper)
    speed_edges: tuple[float, float] = (2.0, 5.0)  # m/s: slow < 2 <= medium < 5 <= fast (tuned)
    # s of travel checked for an impending collision: chosen on the tuning seeds
    # (docs/decisions.md, "tuning"); longer than a cycle, so the class flags the collisions
    # that change the interception plan.
    lookahead: float = 1.0
    # s until the ball's straight path reaches the goalie's meeting box: soon < 0.4 <= later <
    # 1.0 <= not soon (the arrival feature, issue 26; used only if listed in ``features``).
    arrival_edges: tuple[float, float] = (0.4, 1.0)

    def validate(self, where: str) -> None:
        for name in ("distance_edges", "speed_edges", "arrival_edges"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ConfigError(f"{where}.{name}: need two increasing positive edges")
        if not self.features or len(set(self.features)) != len(self.features):
            raise ConfigError(f"{where}.features: need one or more features, each once, got {list(self.features)}")
        from delibctl.registry import FEATURES  # names only: loads no feature

        for name in self.features:
            if name not in FEATURES.builtin_names() and name not in FEATURES:
                raise ConfigError(f"{where}.features: {unknown('feature', name, FEATURES.names())}")
        _positive(self, where, exclude={"distance_edges", "speed_edges", "arrival_edges", "features"})


@dataclass(frozen=True, slots=True)
class ProcessConfig:
    """The three predictors and Figure 8's time model."""

    cycle_period: float = 0.2  # s between deliberations (paper: 200 ms)
    overhead_ms: float = 10.0  # unavoidable overhead per deliberation (paper)
    ms_per_element: float = 0.1  # per knowledge element examined (paper)
    qualitative_elements: int = 100  # paper: ~100
    quantitative_elements: int = 300  # paper: ~300
    # Collisions a chain may reason through: Figure 8 has 1, 2 or 3; a fourth link (qualitative
    # 50 ms, quantitative 130 ms) was chosen on the tuning seeds (issue 26, docs/decisions.md).
    max_chain: int = 4
    horizon: float = 3.0  # s of ball motion each process predicts ahead
    # "budget": a deliberation given t ms uses all t ms (Figure 8 read as an allotment);
    # "used": it is charged only for the links it actually reasoned through (at least one);
    # "free": it is charged 0 ms (its plan takes effect at once; the budget still fixes the
    # chain's depth): a reference for `delibctl decompose`, not a time model anyone would claim.
    time_model: str = "budget"
    # Qualitative sign calculus: a component is "0" when smaller than this share of the vector.
    sign_deadband: float = 0.2
    # How the quantitative process adapts its matched element's stored outcome to the query
    # (docs/decisions.md, "knowledge"): "rotate-scale" turns it by the angle between the two
    # contact normals and scales it by the ratio of the incoming speeds; "scale" only scales;
    # "none" uses the stored outcome as it is; "exact" ignores the outcome and applies the exact
    # law of a static frictionless obstacle (a reference for `delibctl decompose`; its elements
    # are still examined, so its cost is Figure 8's as before).
    case_adaptation: str = "rotate-scale"

    def validate(self, where: str) -> None:
        _positive(self, where, exclude={"time_model", "overhead_ms", "case_adaptation"})
        if self.case_adaptation not in CASE_ADAPTATIONS:
            raise ConfigError(
                f"{where}.case_adaptation: one of {', '.join(CASE_ADAPTATIONS)}, got {self.case_adaptation!r}"
            )
        if not (math.isfinite(self.overhead_ms) and 0 <= self.overhead_ms <= MAX_SETTING):
            raise ConfigError(f"{where}.overhead_ms: must be a number in 0..{MAX_SETTING:g}, got {self.overhead_ms}")
        if self.time_model not in TIME_MODELS:
            raise ConfigError(f"{where}.time_model: one of {', '.join(TIME_MODELS)}, got {self.time_model!r}")
        if self.max_chain > 5:
            raise ConfigError(f"{where}.max_chain: at most 5, got {self.max_chain}")
        if not 0 < self.sign_deadband < 0.7:
            raise ConfigError(f"{where}.sign_deadband: must be in (0, 0.7)")


CASE_ADAPTATIONS = ("rotate-scale", "scale", "none", "exact")
TIME_MODELS = ("budget", "used", "free")
MEASURES = ("horizon", "cycle", "plan")


@dataclass(frozen=True, slots=True)
class EvaluationConfig:
    """What a cycle's prediction is scored on (Figure 3's evaluation box; docs/decisions.md).

    "cycle" is the paper's literal measure: the distance between the predicted and the actual
    ball position at the end of the 200 ms cycle. "horizon" is the mean of that distance at
    every ``sample_period`` over the next ``horizon_s`` seconds, the part of the prediction the
    interception plan is made from; it is scored once that time has passed, or when the trial
    (or the goalie's touch) ends the window early.
    """

    measure: str = "plan"
    horizon_s: float = 2.0
    sample_period: float = 0.05

    def validate(self, where: str) -> None:
        if self.measure not in MEASURES:
            raise ConfigError(f"{where}.measure: one of {', '.join(MEASURES)}, got {self.measure!r}")
        _positive(self, where, exclude={"measure"})
        if self.sample_period > self.horizon_s:
            raise ConfigError(f"{where}.sample_period: must not exceed horizon_s ({self.horizon_s})")


@dataclass(frozen=True, slots=True)
class TuningConfig:
    """The seeds every measured constant is chosen on (docs/decisions.md, "tuning").

    Claims are reported on study seeds that are not among these; `delibctl tune` re-runs the
    choice on them and prints its table.
    """

    seeds: tuple[int, ...] = (9001, 9002, 9003)

    def validate(self, where: str) -> None:
        if not self.seeds:
            raise ConfigError(f"{where}.seeds: need at least one tuning seed")
        for s in self.seeds:
            if not 0 <= s <= MAX_SEED:
                raise ConfigError(f"{where}.seeds: each must be in 0..{MAX_SEED}, got {s}")


@dataclass(frozen=True, slots=True)
class KnowledgeConfig:
    """How the predictors' knowledge is acquired from collisions observed in the simulator."""

    seed: int = 12345  # knowledge is a fixed asset of the robot, not redrawn per study
    speed_min: float = 0.5  # m/s, throw speeds while observing collisions
    speed_max: float = 8.0

    def validate(self, where: str) -> None:
        if not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"{where}.seed: must be in 0..{MAX_SEED}, got {self.seed}")
        if not 0 < self.speed_min <= self.speed_max:
            raise ConfigError(f"{where}.speed_min: need 0 < speed_min <= speed_max")
        if not self.speed_max <= 100:
            raise ConfigError(f"{where}.speed_max: at most 100 m/s, got {self.speed_max}")


@dataclass(frozen=True, slots=True)
class LearningConfig:
    """Section III's recency-weighted profile update and experiment 2's selection rule."""

    alpha: float = 0.1  # Q <- Q + alpha (e - Q); the first sample sets Q (tuned)
    tolerance: float = 0.05  # m of the measure; "as good as the best" (chosen on the tuning seeds)
    epsilon: float = 0.0  # exploration rate of the coordinated selector when it learns
    min_count: int = 5  # samples an arm needs in a class before that class's Q is trusted (tuned)
    # Experiment 1 scores every arm on every cycle, not only the training process's budgets, so
    # every arm's Q is learnt on the same situations (issue 26; the paper trains each process on
    # its own, which makes arms of different processes be judged on different scenes).
    from_all_arms: bool = False

    def validate(self, where: str) -> None:
        if not (math.isfinite(self.alpha) and 0.0 < self.alpha <= 1.0):
            raise ConfigError(f"{where}.alpha: must be in (0, 1], got {self.alpha}")
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0):
            raise ConfigError(f"{where}.tolerance: must be >= 0, got {self.tolerance}")
        if not (math.isfinite(self.epsilon) and 0.0 <= self.epsilon <= 1.0):
            raise ConfigError(f"{where}.epsilon: must be in [0, 1], got {self.epsilon}")
        if self.min_count < 1:
            raise ConfigError(f"{where}.min_count: must be >= 1")


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """The paper's two experiments (section IV.B and IV.C)."""

    seed: int = 1
    train_trials: int = 180  # per process (experiment 1)
    block_trials: int = 30  # RMS checkpoint every this many trials (Figure 10)
    # Checkpoints before the first block, so Figure 10 shows Q converging rather than converged
    # (by 30 trials it has); spaced about x3 apart. See docs/decisions.md.
    early_checkpoints: tuple[int, ...] = (1, 3, 10)
    validation_trials: int = 30  # held-out trials per process that Figure 10 is scored on
    runs: int = 20  # experiment 2
    trials: int = 100  # per run
    selectors: tuple[str, ...] = (
        "coordinated", "binary", "quantitative", "random", "qualitative", "oracle", "perfect",
    )
    # Also evaluate every always-(process, budget) arm the coordinator chooses among (issue 26):
    # the single best of them (SBS) and the per-trial best in hindsight (VBS) are the
    # algorithm-selection field's yardsticks for the coordinator (docs/decisions.md).
    fixed_arms: bool = True
    # Independent studies, each trained and evaluated from its own seed derived from ``seed``
    # (seeding.replicate_seed); 1 is the one study seeded ``seed`` itself.
    replicates: int = 1

    def validate(self, where: str) -> None:
        if not 1 <= self.replicates <= 1000:
            raise ConfigError(f"{where}.replicates: must be in 1..1000, got {self.replicates}")
        for name in ("train_trials", "block_trials", "validation_trials", "runs", "trials"):
            value = getattr(self, name)
            if value < 1 or value > 1_000_000:
                raise ConfigError(f"{where}.{name}: must be in 1..1000000, got {value}")
        if not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"{where}.seed: must be in 0..{MAX_SEED}, got {self.seed}")
        early = list(self.early_checkpoints)
        if any(k < 1 or k >= self.train_trials for k in early) or early != sorted(set(early)):
            raise ConfigError(
                f"{where}.early_checkpoints: must be increasing whole numbers in 1..{self.train_trials - 1} "
                f"(below train_trials), got {early}"
            )
        from delibctl.registry import selector_names

        known = selector_names()
        for name in self.selectors:
            if name not in known:
                raise ConfigError(f"{where}.selectors: {unknown('selector', name, known)}")


@dataclass(frozen=True, slots=True)
class Config:
    world: WorldConfig = field(default_factory=WorldConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    processes: ProcessConfig = field(default_factory=ProcessConfig)
    knowledge: KnowledgeConfig = field(default_factory=KnowledgeConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    tuning: TuningConfig = field(default_factory=TuningConfig)

    def validate(self) -> "Config":
        for f in fields(self):
            getattr(self, f.name).validate(f.name)
        if round(self.processes.cycle_period / self.world.dt) < 1:  # a cycle of no steps never ends
            raise ConfigError(f"processes.cycle_period: must be at least world.dt ({self.world.dt} s)")
        return self

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _section_dict(getattr(self, f.name)) for f in fields(self)}

    def replace(self, section: str, **changes: Any) -> "Config":
        """A copy with some settings of one section changed, validated."""
        return from_mapping(_merge(self.to_dict(), {section: changes}))


def _section_dict(section: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(section):
        value = getattr(section, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def _merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key].update(value)
        else:
            out[key] = value
    return out


def _positive(section: Any, where: str, exclude: set[str]) -> None:
    for f in fields(section):
        if f.name in exclude:
            continue
        value = getattr(section, f.name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value) or value <= 0:
                raise ConfigError(f"{where}.{f.name}: must be a positive number, got {value}")
            if value > MAX_SETTING:
                raise ConfigError(f"{where}.{f.name}: at most {MAX_SETTING:g}, got {value}")


def _coerce(where: str, hint: Any, value: Any) -> Any:
    """Check one TOML value against the field's type; ints are accepted where floats are."""
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    origin = getattr(hint, "__origin__", None)
    if origin is tuple:
        args = hint.__args__
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{where}[{i}]", args[0], v) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    raise ConfigError(f"{where}: unsupported setting type")  # pragma: no cover


def setting_hint(section: str, key: str) -> str:
    """`` (did you mean learning.alpha?)`` for a mistyped ``section.key``: the nearest setting of
    that section, else of any section (a setting put in the wrong table); else ``""``."""
    settings = DEFAULT.to_dict()
    near = closest(key, settings.get(section, {}))
    if near is not None:
        return f" (did you mean {section}.{near}?)"
    elsewhere = {k: s for s, values in settings.items() for k in values}
    near = closest(key, elsewhere)
    return f" (did you mean {elsewhere[near]}.{near}?)" if near is not None else ""


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(section: type) -> dict[str, Any]:
    """A section's settings and their types, evaluated once: ``get_type_hints`` evaluates the
    string annotations afresh on every call, and a config is read for every stored row a page or
    a report lists (four fifths of the time reading one took: 1.76 ms, now 0.36 ms)."""
    hints = _HINTS.get(section)
    if hints is None:
        hints = _HINTS[section] = get_type_hints(section)
    return hints


def from_mapping(data: Mapping[str, Any]) -> Config:
    """Build and validate a Config; unknown sections or keys are errors naming the key."""
    sections: dict[str, Any] = {}
    known = {f.name: f for f in fields(Config)}
    for name in data:
        if name not in known:
            hint = did_you_mean(name, known)
            raise ConfigError(f"{name}: unknown section{hint} (known: {', '.join(known)})")
    for name, f in known.items():
        factory = f.default_factory
        assert callable(factory), f"Config.{name}: a section is a field(default_factory=...)"
        cls = factory()
        raw = data.get(name, {})
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{name}: expected a table of settings")
        hints = _hints(type(cls))
        values: dict[str, Any] = {}
        for key, value in raw.items():
            if key not in hints:
                raise ConfigError(f"{name}.{key}: unknown setting{setting_hint(name, key)}")
            values[key] = _coerce(f"{name}.{key}", hints[key], value)
        sections[name] = dataclasses.replace(cls, **values)
    return Config(**sections).validate()


def load(path: Path) -> Config:
    """Read a TOML config file; every problem becomes a one-line ConfigError."""
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, not a config file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        return from_mapping(data)
    except ConfigError as exc:  # say which file as well as which key
        raise ConfigError(f"{path}: {exc}") from None


DEFAULT = Config()

# The installed copy of DEFAULT as a file to start from (`delibctl config path`); it is
# to_toml(DEFAULT, PAPER_HEADER) byte for byte, and so is examples/paper.toml (tests/test_config.py).
SHIPPED = "data/paper.toml"
PAPER_HEADER = """\
# The paper's study (Ulam, section IV) with this project's choices where it is silent.
# Every value here is the built-in default (docs/decisions.md says why): `delibctl config show`
# prints them, and `--config FILE` reads a copy you edit. Units: metres, seconds, kilograms,
# milliseconds where a name says _ms.
"""


def shipped_path() -> Path:
    """Where the installed package keeps its copy of the default config."""
    return Path(str(files("delibctl").joinpath(SHIPPED)))


def to_toml(cfg: Config, header: str = "") -> str:
    """The config as TOML that :func:`load` reads back as ``cfg`` exactly (``header``: comment
    lines put first). One ``[section]`` per part, every setting written out."""
    return sections_toml(cfg.to_dict(), header)


def sections_toml(sections: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """``{section: {key: value}}`` as TOML, one ``[section]`` each (an empty one is left out)."""
    parts = [header] if header else []
    for name, values in sections.items():
        if values:
            lines = [f"[{_toml_key(name)}]"] + [f"{_toml_key(k)} = {toml_value(v)}" for k, v in values.items()]
            parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)


def changed_settings(data: Mapping[str, Any], base: Config = DEFAULT) -> dict[str, dict[str, Any]]:
    """The settings of a stored config (``Config.to_dict``'s shape) that differ from ``base``'s,
    section by section; a setting ``base`` does not have (an older or newer delibctl's) counts
    as changed. Tuples and lists compare alike, as JSON keeps only lists.

    >>> changed_settings({"learning": {"alpha": 0.2, "tolerance": 0.05}})
    {'learning': {'alpha': 0.2}}
    """
    defaults = base.to_dict()
    out: dict[str, dict[str, Any]] = {}
    for section, values in data.items():
        if not isinstance(values, Mapping):
            continue
        known = defaults.get(section, {})
        changed = {k: v for k, v in values.items() if k not in known or _plain(v) != _plain(known[k])}
        if changed:
            out[section] = changed
    return out


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, (list, tuple)) else value


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else toml_value(key)


def toml_value(value: Any) -> str:
    """One TOML value for the types a config holds: bool, int, float (as ``repr``, the shortest
    text that reads back as the same double; ``inf`` and ``nan`` are TOML's too), str, and
    lists or tuples of these.

    >>> toml_value((0.1, 2.0, 1e-05)), toml_value(['say "hi"']), toml_value(3)
    ('[0.1, 2.0, 1e-05]', '["say \\\\"hi\\\\""]', '3')
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        out = []
        for ch in value:
            code = ord(ch)
            if ch in _TOML_ESCAPES:
                out.append(_TOML_ESCAPES[ch])
            elif code < 0x20 or code == 0x7F:  # control characters: TOML wants them escaped
                out.append(f"\\u{code:04x}")
            elif 0xD800 <= code <= 0xDFFF:
                raise ValueError(f"cannot write a lone surrogate (U+{code:04X}) in TOML")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for a {type(value).__name__}")
