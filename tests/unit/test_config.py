"""Tests of core.model.config: scenario files are loaded, and bad ones rejected naming the file, the
field and the reason."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from core.model.config import ConfigError, Scenario, load, parse
from core.model.jit import COMPILE_NOTICE
from core.model.shapes import EllipseFixedArea, FourierStar

ROOT = Path(__file__).resolve().parents[2]
HALF_PI = math.pi / 2

# A small valid scenario of our own (independent of configs/paper.toml, which may evolve).
BASE: dict = {
    "name": "base",
    "seed": 1,
    "world": {
        "bounds": [0.0, 0.0, 100.0, 100.0],
        "dt": 0.05,
        "sensing_range": 20.0,
        "obstacles": [
            {"polygon": [[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0]]},
            {"circle": [80.0, 20.0, 5.0], "known": False},
        ],
    },
    "shape": {
        "kind": "ellipse_fixed_area",
        "area": math.pi * 25.0,
        "start": [5.0, 15.0, 15.0, 0.0],
        "goal": [5.0, 85.0, 85.0, 0.0],
        "q_min": [2.0, 0.0, 0.0, -HALF_PI],
        "q_max": [12.5, 100.0, 100.0, HALF_PI],
        "v_max": [1.0, 3.0, 3.0, 0.2],
        "a_max": [0.5, 1.0, 1.0, 0.1],
        "margin": 1.0,
    },
    "team": {"robots": 5, "v_max": 20.0, "omega": 0.2, "k_rho": 1.0, "k_phi": 1.0},
    "planner": {"step": 1.0, "round": 1.0},
    "noise": {"mean_error": 3.0, "max_error": 7.5},
    "mission": {"time_limit": 100.0},
    "faults": [{"at": 10.0, "kill": 2}],
}

STAR_SHAPE = {
    "kind": "star",
    "fourier": [10.0, 1.0, 0.0],
    "vary": [0],
    "start": [10.0, 20.0, 20.0, 0.0],
    "goal": [10.0, 80.0, 80.0, 0.0],
    "q_min": [0.5, 0.0, 0.0, -HALF_PI],
    "q_max": [15.0, 100.0, 100.0, HALF_PI],
    "v_max": [1.0, 3.0, 3.0, 0.2],
    "a_max": [0.5, 1.0, 1.0, 0.1],
    "margin": 1.0,
}


# --------------------------------------------------------------- a minimal TOML writer


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # 'inf' and 'nan' are TOML too
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(type(v))


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _emit(prefix: str, table: dict, out: list[str], header: str | None) -> None:
    if header is not None:
        out.append(header)
    for k, v in table.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            out.append(f"{k} = {_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            _emit(name, v, out, f"[{name}]")
        elif _is_table_array(v):
            for item in v:
                _emit(name, item, out, f"[[{name}]]")


def dumps(data: dict) -> str:
    out: list[str] = []
    _emit("", data, out, None)
    return "\n".join(out) + "\n"


def write(tmp_path: Path, data: dict, name: str = "scenario.toml") -> Path:
    p = tmp_path / name
    p.write_text(dumps(data), encoding="utf-8")
    return p


def test_writer_round_trips_the_base_scenario(tmp_path: Path) -> None:
    import tomllib

    assert tomllib.loads(dumps(BASE)) == BASE


# -------------------------------------------------------------------- valid scenarios


def test_paper_config_loads() -> None:
    s = load(ROOT / "configs" / "paper.toml")
    assert isinstance(s, Scenario)
    assert s.name == "paper"
    assert s.path.endswith("paper.toml")
    assert isinstance(s.shape.shape, EllipseFixedArea)
    assert s.shape.shape.area_value == pytest.approx(math.pi * 14.0**2)
    assert s.shape.shape.n == 4
    for arr in (s.shape.start, s.shape.goal, s.shape.q_min, s.shape.q_max, s.shape.v_max,
                s.shape.a_max):
        assert arr.shape == (4,)
    assert s.team.robots >= 3
    assert s.world.bounds[0] < s.world.bounds[2]
    assert len(s.world.obstacles) > 0
    assert 0 < len(s.known_obstacles) < len(s.world.obstacles)  # some are learnt by sensing
    assert s.noise.sigma == pytest.approx(s.noise.mean_error / math.sqrt(math.pi / 2))


def test_base_scenario_loads_with_defaults(tmp_path: Path) -> None:
    s = load(write(tmp_path, BASE))
    assert s.name == "base" and s.seed == 1
    assert s.world.dt == 0.05 and s.world.sensing_range == 20.0
    assert [o.kind for o in s.world.obstacles] == ["polygon", "circle"]
    assert [o.known for o in s.world.obstacles] == [True, False]
    assert s.known_obstacles == (s.world.obstacles[0],)
    np.testing.assert_array_equal(s.shape.start, BASE["shape"]["start"])
    assert s.shape.goal_tolerance == 1e-3  # default
    assert s.planner.goal_bias == 0.05 and s.planner.iterations_per_round == 300
    assert s.time_limit == 100.0
    assert [(f.at, f.kill) for f in s.faults] == [(10.0, 2)]
    # parse() of the same dict gives the same scenario
    p = parse(copy.deepcopy(BASE), "mem.toml")
    assert p.path == "mem.toml" and p.team == s.team and p.planner == s.planner


def test_optional_tables_and_name_default_to_the_file_stem(tmp_path: Path) -> None:
    d = copy.deepcopy(BASE)
    for k in ("name", "seed", "noise", "mission", "faults"):
        del d[k]
    s = load(write(tmp_path, d, "my-mission.toml"))
    assert s.name == "my-mission" and s.seed == 0
    assert s.noise.mean_error == 0.0 and s.time_limit == 600.0 and s.faults == ()


def test_star_scenario_loads(tmp_path: Path) -> None:
    d = copy.deepcopy(BASE)
    d["shape"] = copy.deepcopy(STAR_SHAPE)
    s = load(write(tmp_path, d))
    assert isinstance(s.shape.shape, FourierStar)
    assert s.shape.shape.coeffs == (10.0, 1.0, 0.0) and s.shape.shape.vary == (0,)


# ---------------------------------------------------------------------- bad scenarios


def mutate(path: str, value) -> Callable[[dict], None]:
    """Set (or with ``value is DELETE`` remove) the entry at a dotted path (ints index lists)."""
    def f(d: dict) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = d
        for k in keys[:-1]:
            node = node[k]
        if value is DELETE:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
    return f


DELETE = object()




def star(**changes) -> Callable[[dict], None]:
    def f(d: dict) -> None:
        d["shape"] = {**copy.deepcopy(STAR_SHAPE), **changes}
    return f


BAD = [
    # unknown keys
    ("unknown top-level key", mutate("colour", "red"), "colour", "unknown key"),
    ("unknown key in a table", mutate("world.gravity", 9.8), "world.gravity", "unknown key"),
    ("unknown key in shape", mutate("shape.colour", "red"), "shape.colour", "unknown key"),
    # (the field names the obstacle and the fault: world.obstacles[0], not world.obstacles)
    ("unknown key in an obstacle", mutate("world.obstacles.0.height", 3.0),
     "world.obstacles[0].height", "unknown key"),
    ("unknown key in a fault", mutate("faults.0.why", "x"), "faults[0].why", "unknown key"),
    # wrong types
    ("string for a number", mutate("world.dt", "fast"), "world.dt", "must be a number"),
    ("bool for a number", mutate("team.robots", True), "team.robots", "must be a number"),
    ("float for an integer", mutate("team.robots", 5.5), "team.robots", "must be an integer"),
    ("string for a vector", mutate("shape.start", "here"), "shape.start", "list of numbers"),
    ("vector of the wrong length", mutate("shape.start", [5.0, 15.0, 15.0]), "shape.start",
     "must have 4 entries"),
    ("scalar for a table", mutate("world", 5), "world", "must be a table"),
    ("name not a string", mutate("name", 3), "name", "non-empty string"),
    ("known not a bool", mutate("world.obstacles.0.known", "yes"), "world.obstacles[0].known",
     "true or false"),
    ("NaN", mutate("world.dt", math.nan), "world.dt", "finite"),
    ("negative seed", mutate("seed", -1), "seed", ">= 0"),
    ("obstacles not an array", mutate("world.obstacles", 3), "world.obstacles", "array"),
    # missing fields
    ("missing field", mutate("world.sensing_range", DELETE), "world.sensing_range", "missing"),
    ("missing margin", mutate("shape.margin", DELETE), "shape.margin", "missing"),
    ("missing goal", mutate("shape.goal", DELETE), "shape.goal", "missing"),
    ("missing table", mutate("team", DELETE), "team", "missing table"),
    ("missing kind", mutate("shape.kind", DELETE), "shape.kind", "missing"),
    pytest.param("missing area", mutate("shape.area", DELETE), "shape.area", "missing"),
    ("missing omega", mutate("team.omega", DELETE), "team.omega", "missing"),
    ("missing planner step", mutate("planner.step", DELETE), "planner.step", "missing"),
    # start / goal
    ("start in collision", mutate("shape.start", [5.0, 50.0, 50.0, 0.0]), "shape.start",
     "in collision"),
    ("goal in collision", mutate("shape.goal", [5.0, 80.0, 20.0, 0.0]), "shape.goal",
     "in collision"),
    ("start through a wall", mutate("shape.start", [5.0, 3.0, 50.0, 0.0]), "shape.start",
     "in collision"),
    ("start within the margin", mutate("shape.start", [5.0, 34.5, 50.0, 0.0]), "shape.start",
     "in collision"),
    ("start outside q bounds", mutate("shape.start", [13.0, 15.0, 15.0, 0.0]), "shape.start",
     "outside [q_min, q_max]"),
    ("goal outside q bounds", mutate("shape.goal", [5.0, 85.0, 85.0, 2.0]), "shape.goal",
     "outside [q_min, q_max]"),
    ("star start with g <= 0", star(start=[1.0, 20.0, 20.0, 0.0]), "shape.start",
     "star shape"),
    # team
    ("fewer than 3 robots", mutate("team.robots", 2), "team.robots", "at least 3"),
    ("k_phi·dt > 1", mutate("team.k_phi", 30.0), "team.k_phi", "must be <= 1 for a stable"),
    # non-positive limits
    ("zero v_max entry", mutate("shape.v_max", [1.0, 0.0, 3.0, 0.2]), "shape.v_max", "> 0"),
    ("negative a_max entry", mutate("shape.a_max", [0.5, 1.0, -1.0, 0.1]), "shape.a_max",
     "> 0"),
    ("zero team speed", mutate("team.v_max", 0.0), "team.v_max", "> 0"),
    ("zero margin", mutate("shape.margin", 0.0), "shape.margin", "> 0"),
    ("zero dt", mutate("world.dt", 0.0), "world.dt", "> 0"),
    ("negative step", mutate("planner.step", -1.0), "planner.step", "> 0"),
    ("zero gain", mutate("team.k_rho", 0.0), "team.k_rho", "> 0"),
    ("negative sensing range", mutate("world.sensing_range", -5.0), "world.sensing_range",
     "> 0"),
    pytest.param("zero area", mutate("shape.area", 0.0), "shape.area", "> 0"),
    ("zero time limit", mutate("mission.time_limit", 0.0), "mission.time_limit", "> 0"),
    ("goal bias above 1", mutate("planner.goal_bias", 1.5), "planner.goal_bias", "<= 1"),
    ("negative noise", mutate("noise.mean_error", -1.0), "noise.mean_error", ">= 0"),
    ("max error below mean", mutate("noise.max_error", 2.0), "noise.max_error",
     ">= mean_error"),
    # inverted bounds
    ("inverted world bounds", mutate("world.bounds", [100.0, 0.0, 0.0, 100.0]), "world.bounds",
     "inverted or empty"),
    ("empty world bounds", mutate("world.bounds", [0.0, 50.0, 100.0, 50.0]), "world.bounds",
     "inverted or empty"),
    ("inverted q bounds", mutate("shape.q_min", [2.0, 100.0, 0.0, -HALF_PI]), "shape.q_min",
     "(dimension 1)"),
    # obstacles
    ("polygon with 2 points", mutate("world.obstacles.0.polygon", [[0.0, 0.0], [1.0, 1.0]]),
     "world.obstacles[0].polygon", ">= 3 [x, y] pairs"),
    ("polygon with a 3-d point",
     mutate("world.obstacles.0.polygon", [[40.0, 40.0], [60.0, 40.0, 1.0], [60.0, 60.0]]),
     "world.obstacles[0].polygon", ">= 3 [x, y] pairs"),
    ("collinear polygon",
     mutate("world.obstacles.0.polygon", [[40.0, 40.0], [50.0, 50.0], [60.0, 60.0]]),
     "world.obstacles[0].polygon", "enclose an area"),
    ("polygon not a list", mutate("world.obstacles.0.polygon", "square"),
     "world.obstacles[0].polygon", ">= 3 [x, y] pairs"),
    ("polygon and circle", mutate("world.obstacles.0.circle", [1.0, 1.0, 1.0]),
     "world.obstacles[0]", "exactly one of"),
    ("neither polygon nor circle", mutate("world.obstacles.1.circle", DELETE),
     "world.obstacles[1]", "exactly one of"),
    ("circle with r = 0", mutate("world.obstacles.1.circle", [80.0, 20.0, 0.0]),
     "world.obstacles[1].circle", "radius must be > 0"),
    ("circle with r < 0", mutate("world.obstacles.1.circle", [80.0, 20.0, -2.0]),
     "world.obstacles[1].circle", "radius must be > 0"),
    ("circle with 2 numbers", mutate("world.obstacles.1.circle", [80.0, 20.0]),
     "world.obstacles[1].circle", "must have 3 entries"),
    # faults
    ("fault kills robot 5 of 0..4", mutate("faults.0.kill", 5), "faults[0].kill", "<= 4"),
    ("fault kills robot -1", mutate("faults.0.kill", -1), "faults[0].kill", ">= 0"),
    ("fault robot id not an integer", mutate("faults.0.kill", 1.5), "faults[0].kill",
     "integer"),
    ("fault at negative time", mutate("faults.0.at", -1.0), "faults[0].at", ">= 0"),
    # shapes
    ("unknown shape kind", mutate("shape.kind", "blob"), "shape.kind", "unknown shape kind"),
    pytest.param("star with an even coefficient count", star(fourier=[10.0, 1.0]),
                 "shape.fourier", "odd number"),
    pytest.param("star vary out of range", star(vary=[3]), "shape.vary", "distinct indices"),
    pytest.param("star vary repeated", star(vary=[0, 0]), "shape.vary", "distinct indices"),
]


@pytest.mark.parametrize(("what", "change", "field", "reason"), BAD,
                         ids=[(b.values if hasattr(b, "values") else b)[0] for b in BAD])
def test_bad_scenario_is_rejected_naming_file_field_and_reason(
        tmp_path: Path, what: str, change, field: str, reason: str) -> None:
    d = copy.deepcopy(BASE)
    change(d)
    path = write(tmp_path, d, "bad-scenario.toml")
    with pytest.raises(ConfigError) as ei:
        load(path)
    err = ei.value
    assert err.path == str(path)
    assert err.field == field, str(err)
    assert reason in err.reason, str(err)
    assert str(err) == f"{path}: {field}: {err.reason}"
    assert isinstance(err, ValueError)
    # parse() of the same dict reports the same field
    with pytest.raises(ConfigError) as ei2:
        parse(d, "mem")
    assert ei2.value.field == field and str(ei2.value).startswith("mem: ")


def test_not_toml_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("[world\nbounds = = 3\n", encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load(p)
    assert ei.value.field == "<file>"
    assert "not valid TOML" in str(ei.value)
    assert str(ei.value).startswith(f"{p}: <file>: ")


def test_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError) as ei:
        load(p)
    assert str(ei.value) == f"{p}: <file>: no such file"


def test_k_rho_dt_above_one_names_k_rho(tmp_path: Path) -> None:
    d = copy.deepcopy(BASE)
    d["team"]["k_rho"] = 30.0
    with pytest.raises(ConfigError) as ei:
        load(write(tmp_path, d))
    assert "k_rho" in ei.value.reason
    assert ei.value.field == "team.k_rho"


def test_not_utf8_file_and_a_directory(tmp_path: Path) -> None:
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ConfigError) as ei:
        load(p)
    assert str(ei.value) == f"{p}: <file>: not UTF-8 text (byte 0xe9 at offset 11)"
    with pytest.raises(ConfigError) as ei:
        load(tmp_path)
    assert str(ei.value) == f"{tmp_path}: <file>: is a directory, not a scenario file"


def test_infinite_numbers_are_refused_anywhere(tmp_path: Path) -> None:
    for path, field, reason in (
            ("mission.time_limit", "mission.time_limit", "must be finite, got inf"),
            ("world.dt", "world.dt", "must be finite, got inf"),
            ("world.obstacles.1.circle.2", "world.obstacles[1].circle",
             "entries must be finite, got entry 2 = inf")):
        d = copy.deepcopy(BASE)
        mutate(path, math.inf)(d)
        with pytest.raises(ConfigError) as ei:
            load(write(tmp_path, d))
        assert (ei.value.field, ei.value.reason) == (field, reason)


@pytest.mark.parametrize("cmd", ["sim", "run"])
def test_the_commands_say_a_bad_scenario_in_one_line(tmp_path: Path, cmd: str) -> None:
    """``ringfence sim/run`` with a bad, missing, non-UTF-8 or directory config: exit 2 and
    one line naming the file, the field and why; no traceback."""
    import subprocess
    import sys

    bad = write(tmp_path, {**copy.deepcopy(BASE), "colour": "red"}, "bad.toml")
    latin = tmp_path / "latin1.toml"
    latin.write_bytes(b"name = \"caf\xe9\"\n")
    for config, says in ((bad, "colour: unknown key"), (tmp_path / "none.toml", "no such file"),
                         (latin, "not UTF-8 text"), (tmp_path, "is a directory")):
        p = subprocess.run([sys.executable, "-m", "ringfence.cli", cmd, str(config)],
                           capture_output=True, text=True, timeout=120, cwd=ROOT)
        # (the progress line of a slow start, on a cold cache or a loaded host, is not the error)
        lines = [ln for ln in p.stderr.strip().splitlines() if ln != COMPILE_NOTICE]
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert lines[0].startswith(f"ringfence: bad scenario: {config}: ") and says in lines[0]
