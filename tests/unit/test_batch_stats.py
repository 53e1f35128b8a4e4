"""The batch's pure parts after the cases: a row from a summary, the results file's lines
(a torn last line dropped), the Wilson interval, quantiles, the worst cases and the report's
text."""

from __future__ import annotations

from pathlib import Path

import pytest

from ringfence.batch import report, results, stats
from ringfence.batch.cases import Case

CASE = Case(id="small:k:3:sim", config="configs/small.toml", map="small", seed=3,
            schedule="k", kind="Kill", engine="sim", timeout=60.0, kill=("2@12.5",))
SUMMARY = {"reached_goal": True, "mission_time": 30.0, "plan_cost": 31.0, "lower_bound": 29.0,
           "min_clearance": 1.2, "collisions": 0, "contacts": {"obstacle": 1, "robot": 2},
           "estops": 1, "improvements": 4, "robots_alive": 4, "injected_drops": 3,
           "failsafes": {"tick_deadline": 1, "state_wait": 2}, "no_plan": False,
           "events": [{"kind": "robot_failed", "robot": 2},
                      {"kind": "rewire", "latency": 0.1}, {"kind": "rewire", "latency": 0.3}]}


def test_a_row_has_the_summary_figures_and_the_replay_command() -> None:
    r = results.row_of(CASE, SUMMARY, 7.5)
    assert r["status"] == "ok" and r["reached_goal"] and r["collision_free"]
    assert r["cost_lb"] == pytest.approx(31 / 29)
    assert (r["contacts"], r["failures"], r["rewires"], r["rewire_latency_max"]) == (3, 1, 2, 0.3)
    assert (r["drops"], r["failsafes"], r["estops"]) == (3, 3, 1)
    assert r["faults"] == "kill 2@12.5"
    assert r["replay"] == "ringfence sim configs/small.toml --seed 3 --kill 2@12.5"
    run = results.row_of(CASE, {**SUMMARY, "injected_drops": 0, "drops_total": 5,
                                "agents": {"0": {"injected_drops": 2}}}, 1.0)
    assert run["drops"] == 7


def test_rows_read_back_as_written_and_a_torn_line_is_dropped(tmp_path: Path) -> None:
    rows = [results.row_of(CASE, SUMMARY, 7.5),
            results.error_row(CASE, "timeout", "no end\nwithin 60 s, \"killed\"", 60.0)]
    path = tmp_path / "results.csv"
    app = results.Appender(path)
    for r in rows:
        app.add(r)
    app.close()
    got = results.read_rows(path)
    assert got[0] == {c: rows[0].get(c, "" if k is str else None)
                      for c, k in results.COLUMNS.items()}
    assert got[1]["error"] == "no end within 60 s, \"killed\"" and got[1]["status"] == "timeout"
    with path.open("a") as f:  # (a batch killed in the middle of a write)
        f.write(results.line_of(rows[0])[:40])
    assert len(results.read_rows(path)) == 2
    results.Appender(path).close()  # (the torn line is cut before the next row)
    assert path.read_text().endswith("\n") and len(results.read_rows(path)) == 2
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a batch results file"):
        results.Appender(other)


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    (8, 10, 0.4902, 0.9433), (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (50, 100, 0.4038,
                                                                          0.5962)])
def test_wilson_interval(k: int, n: int, lo: float, hi: float) -> None:
    got = stats.wilson(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_wilson_edges_and_quantiles() -> None:
    assert stats.wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        stats.wilson(3, 2)
    assert stats.quantile([3.0, 1.0, 2.0, 4.0], 0.5) == 2.5
    assert stats.quantile([], 0.5) is None
    assert stats.quantile([5.0], 0.9) == 5.0


def _row(case: str, m: str, s: str, **kw: object) -> dict[str, object]:
    base = {"case": case, "map": m, "schedule": s, "engine": "sim", "status": "ok",
            "reached_goal": True, "collisions": 0, "mission_time": 30.0, "cost_lb": 1.05,
            "min_clearance": 1.0, "error": "", "replay": f"ringfence sim {m} --seed 1"}
    return {**base, **kw}


ROWS = [_row("a1", "a", "none"), _row("a2", "a", "none", cost_lb=1.4),
        _row("a3", "a", "none", reached_goal=False), _row("a4", "a", "kill", collisions=2),
        _row("a5", "a", "kill", status="timeout", reached_goal=False, collisions=None,
             mission_time=None, cost_lb=None, min_clearance=None, error="no end within 60 s"),
        _row("b1", "b", "none")]


def test_groups_worst_cases_and_the_table() -> None:
    gs = {(g.map, g.schedule): g for g in stats.groups(ROWS)}
    a = gs["a", "none"]
    assert (a.n, a.ok, a.errors) == (3, 2, 0) and (a.lo, a.hi) == stats.wilson(2, 3)
    assert a.cost_lb_median == 1.05 and a.time_median == 30.0
    k = gs["a", "kill"]
    assert (k.n, k.ok, k.errors, k.collisions) == (2, 0, 1, 1)
    assert [r["case"] for r in stats.worst(ROWS, 4)] == ["a5", "a3", "a4", "a2"]
    assert stats.table(list(gs.values()), ["a", "b"], ["none", "kill"]) == [
        ["a", "67% [21, 94] (3)", "0% [0, 66] (2)"], ["b", "100% [21, 100] (1)", ""],
        ["all maps", "75% [30, 95] (4)", "0% [0, 66] (2)"]]
    assert stats.pooled(list(gs.values()), "none") == (3, 4, *stats.wilson(3, 4))


def test_the_report_text() -> None:
    md = report.markdown(ROWS, title="T", command="ringfence batch x.toml", date="2026-12-25")
    assert "6 cases, 3 successes (goal reached, no collision), 1 crashed or timed out; " \
           "2026-12-25, `ringfence batch x.toml`." in md
    assert "| a | 67% [21, 94] (3) | 0% [0, 66] (2) |" in md
    assert "| a5 | timeout | no |  |  |  |  | no end within 60 s | `ringfence sim a --seed 1` |" \
        in md
    assert "![mission time" in md and "(cost_lb.png)" in md
