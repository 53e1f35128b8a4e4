"""Scenario files (TOML): loading and validation with the file, the field and the reason.

Schema (extend it, do not rename)::

    name, seed
    [world]   bounds = [xmin, ymin, xmax, ymax], dt, sensing_range
    [[world.obstacles]]  polygon = [[x, y], ...] | circle = [x, y, r], known = true|false
    [shape]   kind, area (fixed-area kinds), fourier + vary (star), start, goal, q_min, q_max,
              v_max, a_max (per dimension of q), margin, goal_tolerance
    [team]    robots, v_max, omega, k_rho, k_phi
    [planner] step (Δt), round, goal_bias, iterations_per_round, first_plan_budget, max_nodes
    [noise]   mean_error, max_error
    [mission] time_limit
    [[faults]] at, kill
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.model.geometry import Obstacle, circle, polygon
from core.model.shapes import Shape, make_shape


class ConfigError(ValueError):
    """Bad scenario input: ``str(err)`` names the file, the field and why."""

    def __init__(self, path: str, fieldname: str, reason: str) -> None:
        super().__init__(f"{path}: {fieldname}: {reason}")
        self.path, self.field, self.reason = path, fieldname, reason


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
class TeamConfig:
    robots: int
    v_max: float
    omega: float
    k_rho: float
    k_phi: float


@dataclass(frozen=True)
class PlannerConfig:
    step: float
    round: float
    goal_bias: float
    iterations_per_round: int
    first_plan_budget: int
    max_nodes: int


@dataclass(frozen=True)
class NoiseConfig:
    mean_error: float
    max_error: float

    @property
    def sigma(self) -> float:
        """Per-axis σ of N(0, σ²): the error magnitude is Rayleigh with mean σ·sqrt(π/2)."""
        return self.mean_error / math.sqrt(math.pi / 2.0)


@dataclass(frozen=True)
class Fault:
    at: float
    kill: int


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

    @property
    def known_obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.world.obstacles if o.known)


_SCHEMA: dict[str, set[str]] = {
    "": {"name", "seed", "world", "shape", "team", "planner", "noise", "faults", "mission"},
    "world": {"bounds", "dt", "sensing_range", "obstacles"},
    "world.obstacles": {"polygon", "circle", "known"},
    "shape": {"kind", "area", "fourier", "vary", "start", "goal", "q_min", "q_max", "v_max",
              "a_max", "margin", "goal_tolerance"},
    "team": {"robots", "v_max", "omega", "k_rho", "k_phi"},
    "planner": {"step", "round", "goal_bias", "iterations_per_round", "first_plan_budget",
                "max_nodes"},
    "noise": {"mean_error", "max_error"},
    "mission": {"time_limit"},
    "faults": {"at", "kill"},
}


class _Reader:
    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, fieldname: str, reason: str) -> ConfigError:
        return ConfigError(self.path, fieldname, reason)

    def table(self, data: dict, name: str, required: bool = True) -> dict:
        key = name.rsplit(".", 1)[-1]
        if key not in data:
            if required:
                raise self.fail(name, "missing table")
            return {}
        t = data[key]
        if not isinstance(t, dict):
            raise self.fail(name, f"must be a table, got {type(t).__name__}")
        self.check_keys(t, name)
        return t

    def check_keys(self, t: dict, name: str) -> None:
        allowed = _SCHEMA[name.split("[")[0]]
        for k in t:
            if k not in allowed:
                where = f"{name}.{k}" if name else k
                raise self.fail(where, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, t: dict, name: str, key: str, *, default: Any = None, positive=False,
               nonneg=False, integer=False, lo: float | None = None, hi: float | None = None):
        where = f"{name}.{key}" if name else key
        if key not in t:
            if default is None:
                raise self.fail(where, "missing")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(where, f"must be a number, got {type(v).__name__} {v!r}")
        if integer and not isinstance(v, int):
            raise self.fail(where, f"must be an integer, got {v!r}")
        if not math.isfinite(v):
            raise self.fail(where, f"must be finite, got {v!r}")
        if positive and not v > 0:
            raise self.fail(where, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.fail(where, f"must be >= 0, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(where, f"must be >= {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise self.fail(where, f"must be <= {hi}, got {v!r}")
        return v

    def vector(self, t: dict, name: str, key: str, length: int | None, *, positive=False,
               default: Any = None) -> np.ndarray:
        where = f"{name}.{key}"
        if key not in t:
            if default is None:
                raise self.fail(where, "missing")
            return np.asarray(default, float)
        v = t[key]
        if not isinstance(v, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
        ):
            raise self.fail(where, f"must be a list of numbers, got {v!r}")
        if length is not None and len(v) != length:
            raise self.fail(where, f"must have {length} entries (one per dimension), got {len(v)}")
        arr = np.asarray(v, float)
        if not np.all(np.isfinite(arr)):
            raise self.fail(where, "entries must be finite")
        if positive and not np.all(arr > 0):
            raise self.fail(where, f"entries must be > 0, got {v!r}")
        return arr


def load(path: str | Path) -> Scenario:
    """Load and validate a scenario TOML file; raises :class:`ConfigError` on bad input."""
    path = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, "<file>", f"not valid TOML: {e}") from None
    return parse(data, path)


def parse(data: dict, path: str = "<memory>") -> Scenario:
    """Validate an already-parsed TOML document."""
    r = _Reader(path)
    r.check_keys(data, "")
    name = data.get("name", Path(path).stem)
    if not isinstance(name, str) or not name:
        raise r.fail("name", "must be a non-empty string")
    seed = r.number(data, "", "seed", default=0, integer=True, nonneg=True)

    w = r.table(data, "world")
    bounds = r.vector(w, "world", "bounds", 4)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise r.fail("world.bounds", f"inverted or empty bounds {bounds.tolist()} "
                     "(need xmin < xmax, ymin < ymax)")
    dt = r.number(w, "world", "dt", default=0.05, positive=True)
    sensing = r.number(w, "world", "sensing_range", positive=True)
    obstacles: list[Obstacle] = []
    raw_obs = w.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise r.fail("world.obstacles", "must be an array of tables ([[world.obstacles]])")
    for i, o in enumerate(raw_obs):
        where = f"world.obstacles[{i}]"
        if not isinstance(o, dict):
            raise r.fail(where, "must be a table")
        r.check_keys(o, "world.obstacles")
        known = o.get("known", True)
        if not isinstance(known, bool):
            raise r.fail(f"{where}.known", f"must be true or false, got {known!r}")
        if ("polygon" in o) == ("circle" in o):
            raise r.fail(where, "needs exactly one of 'polygon' or 'circle'")
        if "circle" in o:
            c = r.vector(o, where, "circle", 3)
            if not c[2] > 0:
                raise r.fail(f"{where}.circle", f"radius must be > 0, got {c[2]}")
            obstacles.append(circle(i, *c, known=known))
        else:
            pts = o["polygon"]
            ok = isinstance(pts, list) and len(pts) >= 3 and all(
                isinstance(p, list) and len(p) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)
                for p in pts)
            if not ok:
                raise r.fail(f"{where}.polygon", "must be a list of >= 3 [x, y] pairs")
            v = np.asarray(pts, float)
            area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
            if not np.all(np.isfinite(v)) or abs(area2) < 1e-12:
                raise r.fail(f"{where}.polygon", "vertices must be finite and enclose an area")
            obstacles.append(polygon(i, v, known=known))
    world = WorldConfig(tuple(bounds.tolist()), float(dt), float(sensing), tuple(obstacles))

    s = r.table(data, "shape")
    kind = s.get("kind")
    if not isinstance(kind, str):
        raise r.fail("shape.kind", "missing (ellipse, ellipse_fixed_area or star)")
    try:
        if kind == "ellipse_fixed_area":
            area = r.number(s, "shape", "area", positive=True)
            shape = make_shape(kind, area=area)
        elif kind == "star":
            coeffs = r.vector(s, "shape", "fourier", None)
            if len(coeffs) % 2 == 0:
                raise r.fail("shape.fourier", "needs [c0, α1, β1, ...]: an odd number of entries")
            vary = s.get("vary")
            if (not isinstance(vary, list) or not vary
                    or not all(isinstance(i, int) and 0 <= i < len(coeffs) for i in vary)
                    or len(set(vary)) != len(vary)):
                raise r.fail("shape.vary", f"must be distinct indices into fourier, got {vary!r}")
            shape = make_shape(kind, coeffs=coeffs.tolist(), vary=vary)
        else:
            shape = make_shape(kind)
    except ConfigError:
        raise
    except ValueError as e:
        raise r.fail("shape.kind", str(e)) from None
    n = shape.n
    start = r.vector(s, "shape", "start", n)
    goal = r.vector(s, "shape", "goal", n)
    q_min = r.vector(s, "shape", "q_min", n)
    q_max = r.vector(s, "shape", "q_max", n)
    if not np.all(q_min < q_max):
        j = int(np.argmax(~(q_min < q_max)))
        raise r.fail("shape.q_min", f"must be < q_max in every dimension (dimension {j})")
    v_max = r.vector(s, "shape", "v_max", n, positive=True)
    a_max = r.vector(s, "shape", "a_max", n, positive=True)
    margin = r.number(s, "shape", "margin", positive=True)
    goal_tol = r.number(s, "shape", "goal_tolerance", default=1e-3, positive=True)
    for key, q in (("start", start), ("goal", goal)):
        if not np.all((q >= q_min) & (q <= q_max)):
            raise r.fail(f"shape.{key}", f"{q.tolist()} lies outside [q_min, q_max]")
        if not bool(shape.valid_qc(q[: shape.n_c])):
            raise r.fail(f"shape.{key}", "shape parameters do not give a star shape (g <= 0)")
    shape_cfg = ShapeConfig(shape, start, goal, q_min, q_max, v_max, a_max, float(margin),
                            float(goal_tol))

    t = r.table(data, "team")
    robots = r.number(t, "team", "robots", integer=True)
    if robots < 3:
        raise r.fail("team.robots", f"a ring needs at least 3 robots, got {robots}")
    team = TeamConfig(
        robots=int(robots),
        v_max=float(r.number(t, "team", "v_max", positive=True)),
        omega=float(r.number(t, "team", "omega")),
        k_rho=float(r.number(t, "team", "k_rho", positive=True)),
        k_phi=float(r.number(t, "team", "k_phi", positive=True)),
    )
    for key, k in (("k_rho", team.k_rho), ("k_phi", team.k_phi)):
        if k * dt > 1.0:
            raise r.fail(f"team.{key}", f"{key}·world.dt = {k * dt:.3g} must be <= 1 for a "
                         "stable discrete controller")

    p = r.table(data, "planner")
    planner = PlannerConfig(
        step=float(r.number(p, "planner", "step", positive=True)),
        round=float(r.number(p, "planner", "round", positive=True)),
        goal_bias=float(r.number(p, "planner", "goal_bias", default=0.05, lo=0.0, hi=1.0)),
        iterations_per_round=int(r.number(p, "planner", "iterations_per_round", default=300,
                                          integer=True, positive=True)),
        first_plan_budget=int(r.number(p, "planner", "first_plan_budget", default=20000,
                                       integer=True, positive=True)),
        max_nodes=int(r.number(p, "planner", "max_nodes", default=20000, integer=True,
                               positive=True)),
    )
    nz = r.table(data, "noise", required=False)
    noise = NoiseConfig(
        mean_error=float(r.number(nz, "noise", "mean_error", default=0.0, nonneg=True)),
        max_error=float(r.number(nz, "noise", "max_error", default=0.0, nonneg=True)),
    )
    if noise.mean_error > 0 and noise.max_error < noise.mean_error:
        raise r.fail("noise.max_error", "must be >= mean_error")
    m = r.table(data, "mission", required=False)
    time_limit = float(r.number(m, "mission", "time_limit", default=600.0, positive=True))

    faults = []
    raw_f = data.get("faults", [])
    if not isinstance(raw_f, list):
        raise r.fail("faults", "must be an array of tables ([[faults]])")
    for i, f in enumerate(raw_f):
        if not isinstance(f, dict):
            raise r.fail(f"faults[{i}]", "must be a table")
        r.check_keys(f, "faults")
        at = r.number(f, f"faults[{i}]", "at", nonneg=True)
        kill = r.number(f, f"faults[{i}]", "kill", integer=True, lo=0, hi=robots - 1)
        faults.append(Fault(float(at), int(kill)))

    scen = Scenario(str(name), int(seed), world, shape_cfg, team, planner, noise, time_limit,
                    tuple(faults), path)
    _check_free(scen, r)
    return scen


def _check_free(scen: Scenario, r: _Reader) -> None:
    """Start and goal must be collision-free (all obstacles, inflated shape, world bounds)."""
    from core.model.collision import CollisionChecker

    sc = scen.shape
    checker = CollisionChecker(sc.shape, scen.world.obstacles, scen.world.bounds, sc.margin,
                               sc.q_min, sc.q_max)
    for key, q in (("start", sc.start), ("goal", sc.goal)):
        if bool(checker.collides(q)):
            raise r.fail(f"shape.{key}", f"configuration {q.tolist()} is in collision "
                         "(shape inflated by margin vs obstacles and world bounds)")
