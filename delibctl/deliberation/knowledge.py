"""The predictors' knowledge, acquired from collisions observed in the simulator (Figure 7).

The robot throws the ball about a field of randomly placed players (no goalie) and records
every ball collision: incoming velocity, contact normal, outgoing velocity. The first
``quantitative_elements`` observations become the quantitative case base; the first
``qualitative_elements`` of them, abstracted to signs, the qualitative one. Acquisition is
deterministic for the knowledge seed, and the result can be saved and loaded as JSON.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from delibctl.config import KnowledgeConfig, ProcessConfig, WorldConfig
from delibctl.seeding import knowledge_rng
from delibctl.world.field import Scenario, place_players
from delibctl.world.simulator import World

Vec = tuple[float, float]

FORMAT = "delibctl-knowledge/1"


@dataclass(frozen=True, slots=True)
class Case:
    """One observed collision: (velocity, contact normal) -> resulting velocity."""

    velocity: Vec
    normal: Vec
    result: Vec
    kind: str


@dataclass(frozen=True, slots=True)
class Knowledge:
    cases: tuple[Case, ...]
    qualitative_elements: int
    quantitative_elements: int
    seed: int

    def to_json(self) -> str:
        return json.dumps(
            {
                "format": FORMAT,
                "seed": self.seed,
                "qualitative_elements": self.qualitative_elements,
                "quantitative_elements": self.quantitative_elements,
                "cases": [
                    [c.kind, *c.velocity, *c.normal, *c.result] for c in self.cases
                ],
            },
            separators=(",", ":"),
        )

    def digest(self) -> str:
        """The sha256 of :meth:`to_json`: what names this knowledge in the store and in a
        profile set's provenance."""
        import hashlib

        return hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()

    @staticmethod
    def from_json(text: str) -> "Knowledge":
        try:
            data: dict[str, Any] = json.loads(text)
            if data.get("format") != FORMAT:
                raise ValueError(f"not a {FORMAT} document")
            cases = tuple(
                Case((float(r[1]), float(r[2])), (float(r[3]), float(r[4])), (float(r[5]), float(r[6])), str(r[0]))
                for r in data["cases"]
            )
            k = Knowledge(cases, int(data["qualitative_elements"]), int(data["quantitative_elements"]), int(data["seed"]))
        except (KeyError, TypeError, IndexError, json.JSONDecodeError) as exc:
            raise ValueError(f"malformed knowledge file ({exc.__class__.__name__})") from None
        if len(k.cases) < max(k.qualitative_elements, k.quantitative_elements):
            raise ValueError("knowledge file holds fewer cases than its element counts")
        return k

    @property
    def quantitative_cases(self) -> tuple[Case, ...]:
        return self.cases[: self.quantitative_elements]

    @property
    def qualitative_cases(self) -> tuple[Case, ...]:
        return self.cases[: self.qualitative_elements]


BARREN_RUNS = 1000  # the default world gives a collision in nearly every run


@functools.lru_cache(maxsize=8)
def acquire(world: WorldConfig, processes: ProcessConfig, knowledge: KnowledgeConfig) -> Knowledge:
    """Observe collisions until both case bases can be filled (cached per configuration); a
    ValueError (one line) if ``BARREN_RUNS`` ball runs in a row meet nothing, which a valid but
    barren world (a ball too slow to reach anything) would otherwise do forever."""
    need = max(processes.qualitative_elements, processes.quantitative_elements)
    rng = knowledge_rng(knowledge.seed)
    cases: list[Case] = []
    m = world.start_margin / 2
    barren = 0  # ball runs in a row that met nothing: a world that never gives a collision is an error
    while len(cases) < need:
        if barren >= BARREN_RUNS:
            raise ValueError(f"knowledge: {BARREN_RUNS:,} ball runs in a row met no wall or player "
                             f"({len(cases)} of the {need} collisions the case bases need seen): "
                             f"the configured world gives the ball no time, speed or room to hit anything "
                             f"(world.time_limit {world.time_limit:g} s, knowledge speeds {knowledge.speed_min:g}-"
                             f"{knowledge.speed_max:g} m/s)")
        start = (
            float(rng.uniform(m, world.field_width - m)),
            float(rng.uniform(world.goal_depth + m, world.field_length - m)),
        )
        players = place_players(world, rng, start)
        heading = float(rng.uniform(-math.pi, math.pi))
        speed = float(rng.uniform(knowledge.speed_min, knowledge.speed_max))
        scenario = Scenario(-1, players, start, (speed * math.cos(heading), speed * math.sin(heading)))
        sim = World(world, scenario, with_robot=False)
        while not sim.done and sim.t < 4.0:
            sim.advance(500)
        seen = len(cases)
        for e in sim.events:
            vb, n = e.velocity_before, e.normal
            if e.kind in ("wall", "player") and vb[0] * n[0] + vb[1] * n[1] < 0:
                cases.append(Case(vb, n, e.velocity_after, e.kind))
        barren = barren + 1 if len(cases) == seen else 0
    return Knowledge(
        tuple(cases[:need]), processes.qualitative_elements, processes.quantitative_elements, knowledge.seed
    )


def mean_relative_error(respond: Callable[[Vec, Vec, str], Vec], cases: Iterable[Case]) -> float:
    """How far ``respond`` is from what really happened at observed collisions, on average, as a
    share of the real outgoing speed (the knowledge-size figure of docs/decisions.md)."""
    errors = [math.dist(respond(c.velocity, c.normal, c.kind), c.result) / math.hypot(*c.result) for c in cases]
    return float(np.mean(errors))


def as_arrays(cases: tuple[Case, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.array([c.velocity for c in cases], dtype=float)
    n = np.array([c.normal for c in cases], dtype=float)
    r = np.array([c.result for c in cases], dtype=float)
    return v, n, r
