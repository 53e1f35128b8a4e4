"""Scenario files (TOML): typed tables, decoded and checked with the file, the field and why.

The file's tables are declared once, below: ``[team]``, ``[planner]``, ``[noise]`` and
``[[faults]]`` are the scenario's own parts (:class:`TeamConfig`, ...), each field with its
type, bound and default; ``[world]``, ``[[world.obstacles]]``, ``[shape]`` and ``[mission]``
are the tables the built parts (:class:`WorldConfig`, :class:`ShapeConfig`) are made from.
``msgspec.convert`` checks types, bounds, defaults and unknown keys; the checks that need more
than one field follow (start and goal collision-free and within bounds, ``K·dt <= 1``, faults
naming robots of the team, ...). Every number must be finite.

Schema (extend it, do not rename)::

    name, seed
    [world]   bounds = [xmin, ymin, xmax, ymax], dt, sensing_range
    [[world.obstacles]]  polygon = [[x, y], ...] | circle = [x, y, r], known = true|false
    [shape]   kind, area (fixed-area kinds), fourier + vary (star), start, goal, q_min, q_max,
              v_max, a_max (per dimension of q), margin, goal_tolerance
    [team]    robots, v_max, omega, k_rho, k_phi, robot_radius, watch_radius
    [planner] step (Δt), round, goal_bias, iterations_per_round, budget, first_plan_budget,
              max_nodes, velocity_scale, bridge_bias, bridge_spread, domain, domain_growth,
              shape_candidates, clearance_levels, along_axis, bidirectional, connect_bias,
              rewire, shortcut_share
              (docs/planner.md)
    [noise]   mean_error, max_error
    [mission] time_limit
    [[faults]] at, kill
    [[intruders]] start = [x, y], at, speed, target = [x, y], strategy (docs/watch.md)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import Meta, Struct

from core.model.geometry import MAX_OBSTACLES, MAX_VERTICES, Obstacle, circle, polygon
from core.model.shapes import Shape, make_shape
from core.model.validation import dotted, explain


class ConfigError(ValueError):
    """Bad scenario input: ``str(err)`` names the file, the field and why."""

    def __init__(self, path: str, fieldname: str, reason: str) -> None:
        super().__init__(f"{path}: {fieldname}: {reason}")
        self.path, self.field, self.reason = path, fieldname, reason


Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Count = Annotated[int, Meta(gt=0)]
Vector = Annotated[list[float], Meta(extra={"expect": "a list of numbers"})]


# ------------------------------------------------------------ the scenario's own parts


@dataclass(frozen=True)
class TeamConfig:
    robots: int
    v_max: Positive
    omega: float
    k_rho: Positive
    k_phi: Positive
    robot_radius: NonNegative | None = None  # m, for the referee's contacts (None: derived)
    watch_radius: Positive | None = None  # m, what a robot watches (None: derived)


@dataclass(frozen=True)
class PlannerConfig:
    step: Positive
    round: Positive
    goal_bias: Annotated[float, Meta(ge=0, le=1)] = 0.05
    iterations_per_round: Count = 300
    # a round's growth: ``iterations_per_round`` (deterministic) or ``round`` s of each robot's
    # own CPU time (the paper's budget; lockstep mission time dilates, not deterministic)
    budget: Literal["iterations", "cpu"] = "iterations"
    first_plan_budget: Count = 20000
    max_nodes: Count = 20000
    # the tree's heuristics (docs/planner.md: each default and its rule)
    velocity_scale: Annotated[float, Meta(ge=0, le=1)] = 0.25
    bridge_bias: Annotated[float, Meta(ge=0, le=1)] = 0.5
    bridge_spread: Positive = 0.05
    domain: Positive = 2.0
    domain_growth: Annotated[float, Meta(ge=1)] = 2.0
    shape_candidates: Annotated[int, Meta(ge=0)] = 0  # 0: the rule, 16·(n_c + 1)
    clearance_levels: Annotated[int, Meta(ge=0)] = 4
    along_axis: bool = True
    bidirectional: bool = False
    connect_bias: Annotated[float, Meta(ge=0, le=1)] = 0.1
    rewire: bool = True  # choose-parent and rewiring: a kinodynamic RRT* (docs/planner.md)
    # shortcut tries of a round's plan (and of a first plan) per iteration grown (issue 22)
    shortcut_share: Annotated[float, Meta(ge=0)] = 0.25


@dataclass(frozen=True)
class NoiseConfig:
    mean_error: NonNegative = 0.0
    max_error: NonNegative = 0.0

    @property
    def sigma(self) -> float:
        """Per-axis σ of N(0, σ²): the error magnitude is Rayleigh with mean σ·sqrt(π/2)."""
        return self.mean_error / math.sqrt(math.pi / 2.0)


@dataclass(frozen=True)
class Fault:
    at: NonNegative
    kill: Annotated[int, Meta(ge=0)]


@dataclass(frozen=True)
class Intruder:
    """Someone who tries to cross the fence (docs/watch.md): from ``start`` at mission time
    ``at``, at ``speed``, straight toward ``target`` (None: the shape's centre when it starts)
    or, ``widest_gap``, toward the middle of the widest arc the fence leaves unwatched then; on
    past it along the same line. The world moves it and judges it; the robots never know."""

    start: tuple[float, float]
    speed: Positive
    at: NonNegative = 0.0
    target: tuple[float, float] | None = None
    strategy: Literal["straight", "widest_gap"] = "straight"


def _table(part: type) -> Any:
    """The TOML table of a frozen dataclass part: its fields, types, bounds and defaults, and
    no other key (so a part is declared once, as the dataclass)."""
    hints = typing.get_type_hints(part, include_extras=True)
    fields = [(f.name, hints[f.name]) if f.default is dataclasses.MISSING
              else (f.name, hints[f.name], f.default) for f in dataclasses.fields(part)]
    return msgspec.defstruct(part.__name__.removesuffix("Config") + "Table", fields,
                             forbid_unknown_fields=True, frozen=True, module=__name__)


TeamTable, PlannerTable, NoiseTable, FaultTable, IntruderTable = map(
    _table, (TeamConfig, PlannerConfig, NoiseConfig, Fault, Intruder))


# ---------------------------------------------------------- the tables the rest is built of


class ObstacleTable(Struct, forbid_unknown_fields=True, frozen=True):
    polygon: Annotated[list[Annotated[list[float], Meta(min_length=2, max_length=2)]], Meta(
        min_length=3, max_length=MAX_VERTICES,
        extra={"expect": f"a list of >= 3 [x, y] pairs (at most {MAX_VERTICES}: what the "
                         "wire carries)"})] | None = None
    circle: Vector | None = None  # [x, y, r]
    known: bool = True


class WorldTable(Struct, forbid_unknown_fields=True, frozen=True):
    bounds: Vector
    sensing_range: Positive
    dt: Positive = 0.05
    obstacles: Annotated[list[ObstacleTable], Meta(
        max_length=MAX_OBSTACLES,
        extra={"expect": f"an array of at most {MAX_OBSTACLES} tables ([[world.obstacles]], "
                         "what the wire carries)"})] = []


class ShapeTable(Struct, forbid_unknown_fields=True, frozen=True):
    kind: Annotated[str, Meta(extra={"expect": "a string (ellipse, ellipse_fixed_area or star)"})]
    start: Vector
    goal: Vector
    q_min: Vector
    q_max: Vector
    v_max: Vector
    a_max: Vector
    margin: Positive
    goal_tolerance: Positive = 1e-3
    area: Positive | None = None
    fourier: Vector | None = None
    vary: Annotated[list[int], Meta(extra={"expect": "distinct indices into fourier"})
                    ] | None = None


class MissionTable(Struct, forbid_unknown_fields=True, frozen=True):
    time_limit: Positive = 600.0


class ScenarioFile(Struct, forbid_unknown_fields=True, frozen=True):
    """A whole scenario file, as written."""

    world: WorldTable
    shape: ShapeTable
    team: TeamTable  # type: ignore[valid-type]
    planner: PlannerTable  # type: ignore[valid-type]
    name: Annotated[str, Meta(min_length=1, extra={"expect": "a non-empty string"})
                    ] | None = None
    seed: Annotated[int, Meta(ge=0)] = 0
    noise: NoiseTable = NoiseTable()  # type: ignore[valid-type]
    mission: MissionTable = MissionTable()
    faults: Annotated[list[FaultTable], Meta(  # type: ignore[valid-type]
        extra={"expect": "an array of tables ([[faults]])"})] = []
    intruders: Annotated[list[IntruderTable], Meta(  # type: ignore[valid-type]
        extra={"expect": "an array of tables ([[intruders]])"})] = []


# ------------------------------------------------------------------------ the built parts


@dataclass(frozen=True)
class WorldConfig:
    bounds: tuple[float, float, float, float]
    dt: float
    sensing_range: float
    obstacles: tuple[Obstacle, ...]


@dataclass(frozen=True)
class ShapeConfig:
    shape: Shape
    start: np.ndarray
    goal: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    margin: float
    goal_tolerance: float


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    world: WorldConfig
    shape: ShapeConfig
    team: TeamConfig
    planner: PlannerConfig
    noise: NoiseConfig
    time_limit: float
    faults: tuple[Fault, ...] = field(default_factory=tuple)
    path: str = "<memory>"
    intruders: tuple[Intruder, ...] = field(default_factory=tuple)

    @property
    def known_obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.world.obstacles if o.known)

    @property
    def robot_radius(self) -> float:
        """A robot's radius (m), for the referee's contacts: ``team.robot_radius``, else a
        tenth of the team's spacing round the smallest shape it may escort,
        ``0.1 · 2π ρ_min / N`` (``ρ_min`` the shape's least radius over its ``q_C`` box)."""
        if self.team.robot_radius is not None:
            return float(self.team.robot_radius)
        return ROBOT_SPACING_FRACTION * self.least_spacing

    @property
    def least_spacing(self) -> float:
        """The team's spacing round the smallest shape it may escort, ``2π ρ_min / N``
        (``ρ_min`` the shape's least radius over its ``q_C`` box)."""
        sc = self.shape
        n_c = sc.shape.n_c
        rho_min = float(sc.shape.radius_lower_bound(sc.q_min[:n_c], sc.q_max[:n_c]))
        return 2.0 * math.pi * rho_min / self.team.robots


    @property
    def watch_radius(self) -> float:
        """How far a robot watches (m; docs/watch.md): ``team.watch_radius``, else a quarter of
        the team's spacing round the smallest shape it may escort, ``0.25 · 2π ρ_min / N``, so
        evenly spread robots watch half of that boundary at any time and leave gaps between
        them (what a refresh time measures)."""
        if self.team.watch_radius is not None:
            return float(self.team.watch_radius)
        return WATCH_SPACING_FRACTION * self.least_spacing


ROBOT_SPACING_FRACTION = 0.1  # a robot's default radius, of the spacing at the least radius
WATCH_SPACING_FRACTION = 0.25  # a robot's default watch radius, of that spacing


# -------------------------------------------------------------------------- load and check


MAX_CONFIG_BYTES = 1 << 20  # a scenario file (the largest in configs/ is a few KB)


def load(path: str | Path) -> Scenario:
    """Load and check a scenario TOML file; raises :class:`ConfigError` on bad input."""
    path = str(path)
    try:
        with open(path, "rb") as f:  # (bounded: a path naming an endless device is refused)
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(path, "<file>", "is a directory, not a scenario file") from None
    except OSError as e:
        raise ConfigError(path, "<file>", f"cannot read it ({e.strerror or e})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(path, "<file>", f"larger than {MAX_CONFIG_BYTES} bytes: not a "
                          "scenario file") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(path, "<file>", f"not UTF-8 text (byte {raw[e.start]:#04x} at offset "
                          f"{e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, "<file>", f"not valid TOML: {e}") from None
    return parse(data, path)


def parse(data: dict, path: str = "<memory>") -> Scenario:
    """Check an already-parsed TOML document and build its scenario."""
    _check_finite(data, path, [])
    try:
        f = msgspec.convert(data, ScenarioFile)
    except msgspec.ValidationError as e:
        raise ConfigError(path, *explain(e, ScenarioFile, data)) from None
    c = _Checks(path)
    world = c.world(f.world)
    shape = c.shape(f.shape)
    team = TeamConfig(**msgspec.structs.asdict(f.team))
    if team.robots < 3:
        raise c.fail("team.robots", f"a ring needs at least 3 robots, got {team.robots}")
    for key, k in (("k_rho", team.k_rho), ("k_phi", team.k_phi)):
        if k * world.dt > 1.0:
            raise c.fail(f"team.{key}", f"{key}·world.dt = {k * world.dt:.3g} must be <= 1 for "
                         "a stable discrete controller")
    if team.v_max * world.dt > world.sensing_range / 2:  # a tick's step: half the range at most
        raise c.fail("world.dt", f"team.v_max·dt = {team.v_max * world.dt:.3g} m must be <= "
                     f"world.sensing_range / 2 = {world.sensing_range / 2:.3g} m (a robot "
                     "must sense an obstacle ticks before it can reach it)")
    noise = NoiseConfig(**msgspec.structs.asdict(f.noise))
    if noise.mean_error > 0 and noise.max_error < noise.mean_error:
        raise c.fail("noise.max_error", "must be >= mean_error")
    faults = tuple(Fault(**msgspec.structs.asdict(x)) for x in f.faults)
    for i, fault in enumerate(faults):
        if fault.kill >= team.robots:
            raise c.fail(f"faults[{i}].kill", f"must be <= {team.robots - 1} (a team of "
                         f"{team.robots}), got {fault.kill}")
    intruders = tuple(Intruder(**msgspec.structs.asdict(x)) for x in f.intruders)
    x0, y0, x1, y1 = world.bounds
    for i, intr in enumerate(intruders):
        if not (x0 <= intr.start[0] <= x1 and y0 <= intr.start[1] <= y1):
            raise c.fail(f"intruders[{i}].start", f"{list(intr.start)} lies outside "
                         f"world.bounds {list(world.bounds)}")
        if intr.target is not None and intr.target == intr.start:
            raise c.fail(f"intruders[{i}].target", "equals start: no direction to go")
    scen = Scenario(f.name or Path(path).stem, f.seed, world, shape, team,
                    PlannerConfig(**msgspec.structs.asdict(f.planner)), noise,
                    f.mission.time_limit, faults, path, intruders)
    c.free(scen)
    return scen


def _check_finite(node: Any, path: str, at: list[str | int]) -> None:
    """No number of a scenario is nan or infinite."""
    if isinstance(node, float) and not math.isfinite(node):
        k = max((i for i, a in enumerate(at) if isinstance(a, str)), default=-1)
        if k == len(at) - 1:
            raise ConfigError(path, dotted(at) or "<file>", f"must be finite, got {node!r}")
        raise ConfigError(path, dotted(at[:k + 1]), f"entries must be finite, got entry "
                          f"{at[-1]} = {node!r}")
    items = node.items() if isinstance(node, dict) else (
        enumerate(node) if isinstance(node, list) else ())
    for key, v in items:
        _check_finite(v, path, [*at, key])


class _Checks:
    """The checks that need more than one field, and the building of world and shape."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, fieldname: str, reason: str) -> ConfigError:
        return ConfigError(self.path, fieldname, reason)

    def vector(self, v: list[float], where: str, length: int, positive: bool = False,
               per: str = " (one per dimension)") -> np.ndarray:
        if len(v) != length:
            raise self.fail(where, f"must have {length} entries{per}, got {len(v)}")
        arr = np.asarray(v, float)
        if positive and not np.all(arr > 0):
            raise self.fail(where, f"entries must be > 0, got {v!r}")
        return arr

    def world(self, w: WorldTable) -> WorldConfig:
        b = self.vector(w.bounds, "world.bounds", 4, per=" [xmin, ymin, xmax, ymax]")
        if not (b[0] < b[2] and b[1] < b[3]):
            raise self.fail("world.bounds", f"inverted or empty bounds {b.tolist()} "
                            "(need xmin < xmax, ymin < ymax)")
        obstacles: list[Obstacle] = []
        for i, o in enumerate(w.obstacles):
            where = f"world.obstacles[{i}]"
            if (o.polygon is None) == (o.circle is None):
                raise self.fail(where, "needs exactly one of 'polygon' or 'circle'")
            if o.circle is not None:
                x, y, r = self.vector(o.circle, f"{where}.circle", 3, per=" [x, y, r]")
                if not r > 0:
                    raise self.fail(f"{where}.circle", f"radius must be > 0, got {r}")
                obstacles.append(circle(i, x, y, r, known=o.known))
                continue
            v = np.asarray(o.polygon, float)
            area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
            if abs(area2) < 1e-12:
                raise self.fail(f"{where}.polygon", "vertices must be finite and enclose an area")
            obstacles.append(polygon(i, v, known=o.known))
        return WorldConfig((float(b[0]), float(b[1]), float(b[2]), float(b[3])), float(w.dt),
                           float(w.sensing_range), tuple(obstacles))

    def shape(self, s: ShapeTable) -> ShapeConfig:
        try:
            if s.kind == "ellipse_fixed_area":
                if s.area is None:
                    raise self.fail("shape.area", "missing")
                shape = make_shape(s.kind, area=s.area)
            elif s.kind == "star":
                if s.fourier is None:
                    raise self.fail("shape.fourier", "missing")
                if len(s.fourier) % 2 == 0:
                    raise self.fail("shape.fourier", "needs [c0, α1, β1, ...]: an odd number "
                                    "of entries")
                vary = s.vary
                if (not vary or not all(0 <= i < len(s.fourier) for i in vary)
                        or len(set(vary)) != len(vary)):
                    raise self.fail("shape.vary", f"must be distinct indices into fourier, got "
                                    f"{vary!r}")
                shape = make_shape(s.kind, coeffs=list(s.fourier), vary=vary)
            else:
                shape = make_shape(s.kind)
        except ConfigError:
            raise
        except ValueError as e:
            raise self.fail("shape.kind", str(e)) from None
        n = shape.n
        start, goal, q_min, q_max = (self.vector(getattr(s, k), f"shape.{k}", n)
                                     for k in ("start", "goal", "q_min", "q_max"))
        if not np.all(q_min < q_max):
            j = int(np.argmax(~(q_min < q_max)))
            raise self.fail("shape.q_min", f"must be < q_max in every dimension (dimension {j})")
        v_max = self.vector(s.v_max, "shape.v_max", n, positive=True)
        a_max = self.vector(s.a_max, "shape.a_max", n, positive=True)
        for key, q in (("start", start), ("goal", goal)):
            if not np.all((q >= q_min) & (q <= q_max)):
                raise self.fail(f"shape.{key}", f"{q.tolist()} lies outside [q_min, q_max]")
            if not bool(shape.valid_qc(q[: shape.n_c])):
                raise self.fail(f"shape.{key}", "shape parameters do not give a star shape "
                                "(g <= 0)")
        return ShapeConfig(shape, start, goal, q_min, q_max, v_max, a_max, float(s.margin),
                           float(s.goal_tolerance))

    def free(self, scen: Scenario) -> None:
        """Start and goal must be collision-free (all obstacles, inflated shape, bounds)."""
        from core.model.collision import CollisionChecker

        sc = scen.shape
        checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                                   sc.q_min, sc.q_max)
        for key, q in (("start", sc.start), ("goal", sc.goal)):
            if bool(checker.collides(q)):
                raise self.fail(f"shape.{key}", f"configuration {q.tolist()} is in collision "
                                "(shape inflated by margin vs obstacles and world bounds)")
