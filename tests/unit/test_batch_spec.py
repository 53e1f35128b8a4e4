"""``ringfence batch``'s spec and cases: the errors name file, field and why (exit 2 before
anything runs), the expansion is every config × schedule × seed once, and each case's faults
are drawn from its seed alone, within their window, with a replay command that says them."""

from __future__ import annotations

from pathlib import Path

import pytest

from ringfence.batch.cases import Case, draw_faults, expand, map_names
from ringfence.batch.spec import AdjacentKill, Drop, HolderKill, Kill, SpecError, parse
from ringfence.cli import main

FAULTS = """
[[faults]]
name = "one-kill"
kind = "kill"
window = [10.0, 60.0]
[[faults]]
name = "double"
kind = "adjacent_kill"
window = [5.0, 6.0]
[[faults]]
name = "holder"
kind = "holder_kill"
window = [1.0, 2.0]
[[faults]]
name = "loss"
kind = "drop"
rate = 0.1
"""


def group(body: str) -> str:
    return f"{FAULTS}\n[[cases]]\n{body}\n"


@pytest.mark.parametrize(("text", "where", "why"), [
    ("cases = 3", "cases", "Expected `array`"),
    ("name = 'x'", "", "missing required field `cases`"),
    ("cases = [{configs = ['a'], seeds = {start = -1}}]", "cases[0].seeds.start", ">= 0"),
    ("cases = [{configs = ['a'], seeds = []}]", "cases[0].seeds", "length >= 1"),
    ("cases = [{configs = ['a'], seeds = 'x'}]", "cases[0].seeds", "`object | array`"),
    ("cases = [{configs = [], seeds = [1]}]", "cases[0].configs", "length >= 1"),
    ("cases = [{configs = ['a'], seeds = [1], engine = 'x'}]", "cases[0].engine", "'x'"),
    ("cases = [{configs = ['a'], seeds = [1], faults = ['nope']}]", "cases[0].faults[0]",
     "no schedule 'nope' (known: none)"),
    ("cases = [{configs = ['a'], seeds = [1], extra = 1}]", "cases[0]", "unknown field"),
    ("timeout = 0\ncases = [{configs = ['a'], seeds = [1]}]", "timeout", "> 0"),
    ("[[faults]]\nname = 'k'\nkind = 'kill'\nwindow = [3]\n"
     "[[cases]]\nconfigs = ['a']\nseeds = [1]", "faults[0].window", "length >= 2"),
    ("[[faults]]\nname = 'k'\nkind = 'kill'\nwindow = [9, 3]\n"
     "[[cases]]\nconfigs = ['a']\nseeds = [1]", "faults[0].window", "from <= to"),
    ("[[faults]]\nname = 'k'\nkind = 'boom'\n[[cases]]\nconfigs = ['a']\nseeds = [1]",
     "faults[0].kind", "'boom'"),
    ("[[faults]]\nname = 'k'\nkind = 'drop'\nrate = 1.0\n[[cases]]\nconfigs = ['a']\n"
     "seeds = [1]", "faults[0].rate", "< 1"),
    ("[[faults]]\nname = 'k'\nkind = 'drop'\nrate = 0.1\n[[faults]]\nname = 'k'\nkind = "
     "'none'\n[[cases]]\nconfigs = ['a']\nseeds = [1]", "faults[1].name", "already"),
    ("[[faults]]\nname = 'f'\nkind = 'freeze'\nwindow = [1, 2]\n[[cases]]\nconfigs = ['a']\n"
     "seeds = [1]\nfaults = ['f']", "cases[0].faults[0]", "engine = \"run\""),
    ("cases = [", "", "not TOML"),
])
def test_a_bad_spec_names_the_file_the_field_and_why(text: str, where: str, why: str) -> None:
    with pytest.raises(SpecError) as err:
        parse(text, "my.toml")
    assert err.value.path == "my.toml"
    assert err.value.where == where, str(err.value)
    assert why in err.value.why, str(err.value)
    assert str(err.value).startswith(f"my.toml: {where + ': ' if where else ''}")


def test_a_freeze_runs_under_the_run_engine() -> None:
    spec = parse("[[faults]]\nname = 'f'\nkind = 'freeze'\nwindow = [1, 2]\n[[cases]]\n"
                 "configs = ['a']\nseeds = [1]\nfaults = ['f']\nengine = 'run'")
    (case,) = expand(spec, lambda p: [p], lambda c: 5)
    assert case.freeze and case.args()[:2] == ["run", "a"] and "--freeze" in case.args()


def test_the_command_exits_2_on_a_bad_spec_and_a_missing_file(tmp_path: Path,
                                                               caplog: pytest.LogCaptureFixture
                                                               ) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("cases = [{configs = ['a'], seeds = {count = 0}}]")
    assert main(["batch", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert f"{bad}: cases[0].seeds.count: Expected `int` >= 1" in caplog.text
    assert main(["batch", str(tmp_path / "none.toml")]) == 2
    assert "cannot read it" in caplog.text
    nomatch = tmp_path / "nomatch.toml"
    nomatch.write_text("cases = [{configs = ['nothing/*.toml'], seeds = [1]}]")
    assert main(["batch", str(nomatch), "--out", str(tmp_path / "o")]) == 2
    assert "cases[0].configs[0]: 'nothing/*.toml' matches no file" in caplog.text
    assert not (tmp_path / "o").exists()


def test_every_config_schedule_and_seed_once_seed_by_seed() -> None:
    spec = parse(group("configs = ['x/a.toml', 'g*']\nseeds = {start = 3, count = 2}\n"
                       "faults = ['none', 'loss']\n[[cases]]\nconfigs = ['x/a.toml']\n"
                       "seeds = [4, 9]"))
    globs = {"x/a.toml": ["x/a.toml"], "g*": ["y/a.toml", "x/a.toml"]}
    cases = expand(spec, globs.__getitem__, lambda c: 5)
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)) == 2 * 2 * 2 + 1  # (x/a:none:4 is the first group's)
    assert ids[:5] == ["x/a:none:3:sim", "x/a:loss:3:sim", "y/a:none:3:sim", "y/a:loss:3:sim",
                       "x/a:none:4:sim"]
    assert ids[-1] == "x/a:none:9:sim"
    assert {c.map for c in cases} == {"x/a", "y/a"}
    assert map_names(["configs/paper.toml", "bench/maps/maze3.toml"]) == {
        "configs/paper.toml": "paper", "bench/maps/maze3.toml": "maze3"}


def test_faults_are_drawn_from_the_seed_within_their_window() -> None:
    kill = Kill("k", [10.0, 60.0])
    draws = [draw_faults(kill, s, 5)["kill"] for s in range(200)]
    assert draws == [draw_faults(kill, s, 5)["kill"] for s in range(200)]  # (determined)
    robots = {int(k[0].split("@")[0]) for k in draws}
    times = [float(k[0].split("@")[1]) for k in draws]
    assert robots == set(range(5)) and all(10.0 <= t <= 60.0 for t in times)
    assert len(set(times)) > 190
    (a, b) = draw_faults(AdjacentKill("d", [5.0, 6.0], gap=0.5), 7, 5)["kill"]
    ra, ta = a.split("@")
    rb, tb = b.split("@")
    assert int(rb) == (int(ra) + 1) % 5 and float(tb) == pytest.approx(float(ta) + 0.5)
    (h,) = draw_faults(HolderKill("h", [1.0, 2.0]), 7, 5)["kill"]
    assert h.startswith("holder@") and 1.0 <= float(h.split("@")[1]) <= 2.0
    assert draw_faults(Drop("l", 0.1), 7, 5) == {"drop_rate": 0.1}


def test_a_case_is_what_its_replay_command_runs() -> None:
    spec = parse(group("configs = ['configs/small.toml']\nseeds = [4]\n"
                       "faults = ['double', 'loss', 'holder']"))
    double, loss, holder = expand(spec, lambda p: [p], lambda c: 5)
    assert isinstance(double, Case) and double.kind == "AdjacentKill"
    k1, k2 = double.kill
    assert double.replay() == f"ringfence sim configs/small.toml --seed 4 --kill {k1} --kill {k2}"
    assert loss.replay() == "ringfence sim configs/small.toml --seed 4 --drop-rate 0.1"
    assert holder.faults_text().startswith("kill holder@")
    assert double.timeout == 600.0


def test_no_scheduler_at_the_address_is_said() -> None:
    pytest.importorskip("distributed", reason="the 'dask' extra is not installed")
    from ringfence.batch import pool
    from ringfence.procs import free_port

    addr = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(pool.PoolError, match="no Dask scheduler at"):
        pool.run_dask([], addr, lambda r: None, connect_timeout=1)


def test_configs_are_found_from_the_spec_and_shown_from_here(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    from ringfence.batch.shell import cases_of
    from ringfence.batch.spec import load

    root = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(root)
    (tmp_path / "sub").mkdir()
    (tmp_path / "bad.toml").write_text("name = 'bad'\ncolour = 1\n")
    sp = tmp_path / "sub" / "spec.toml"
    sp.write_text(f"cases = [{{configs = ['{root}/configs/s*.toml', '../bad.toml'], "
                  "seeds = [2]}]")
    with pytest.raises(SpecError, match=r"spec.toml: cases: config .*bad.toml: .*colour"):
        cases_of(load(sp), str(sp))
    sp.write_text(f"cases = [{{configs = ['{root}/configs/s*.toml'], seeds = [2]}}]")
    assert [c.replay() for c in cases_of(load(sp), str(sp))] == [
        "ringfence sim configs/small.toml --seed 2", "ringfence sim configs/star.toml --seed 2"]
