"""The batch's statistics, pure: success rates with Wilson 95% intervals per map × fault
schedule, quantiles of the figures, and the worst cases.

A case succeeds when it ran (``status`` ok), reached the goal and had no collision; a case
that crashed or hung counts as a failure in its group (and is also counted apart).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (``(0, 1)`` when ``n == 0``)."""
    if n == 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def quantile(xs: Iterable[float], q: float) -> float | None:
    """The ``q`` quantile (linear between order statistics), None for no values."""
    v = sorted(xs)
    if not v:
        return None
    pos = q * (len(v) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def success(row: dict[str, Any]) -> bool:
    return (row.get("status") == "ok" and bool(row.get("reached_goal"))
            and row.get("collisions") == 0)


@dataclass(frozen=True)
class Group:
    """The cases of one map × fault schedule (× engine)."""

    map: str
    schedule: str
    engine: str
    n: int
    ok: int  # successes
    errors: int  # crashed or timed out
    lo: float
    hi: float
    collisions: int  # cases with any
    time_median: float | None
    cost_lb_median: float | None

    @property
    def rate(self) -> float:
        return self.ok / self.n if self.n else math.nan


def groups(rows: list[dict[str, Any]]) -> list[Group]:
    """One :class:`Group` per map × schedule × engine, in the order first met."""
    by: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["map"], r["schedule"], r["engine"]), []).append(r)
    out = []
    for (m, s, e), rs in by.items():
        k = sum(success(r) for r in rs)
        lo, hi = wilson(k, len(rs))
        ran = [r for r in rs if r.get("status") == "ok"]
        out.append(Group(
            m, s, e, len(rs), k, len(rs) - len(ran), lo, hi,
            sum(1 for r in ran if (r.get("collisions") or 0) > 0),
            quantile((r["mission_time"] for r in ran if r.get("reached_goal")
                      and r.get("mission_time") is not None), 0.5),
            quantile((r["cost_lb"] for r in ran if r.get("cost_lb") is not None), 0.5)))
    return out


def badness(row: dict[str, Any]) -> tuple[float, ...]:
    """A sort key, worst first: crashed or hung, then missed the goal, then collisions, then
    the highest cost over the lower bound, then the longest mission."""
    return (-float(row.get("status") != "ok"), -float(not row.get("reached_goal")),
            -float(row.get("collisions") or 0), -float(row.get("cost_lb") or 0.0),
            -float(row.get("mission_time") or 0.0))


def worst(rows: list[dict[str, Any]], k: int = 10) -> list[dict[str, Any]]:
    """The ``k`` worst cases (:func:`badness`), ties by case id."""
    return sorted(rows, key=lambda r: (badness(r), r["case"]))[:k]


def pooled(gs: list[Group], schedule: str) -> tuple[int, int, float, float]:
    """Successes, cases and the Wilson interval of one schedule over every map."""
    k = sum(g.ok for g in gs if g.schedule == schedule)
    n = sum(g.n for g in gs if g.schedule == schedule)
    return (k, n, *wilson(k, n))


def cell(k: int, n: int, lo: float, hi: float) -> str:
    return f"{100 * k / n:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}] ({n})" if n else ""


def table(gs: list[Group], maps: list[str], schedules: list[str]) -> list[list[str]]:
    """The headline table: a row per map and one of all maps pooled, a column per schedule,
    each cell ``rate [lo, hi] (n)`` in percent; empty where the batch has no case."""
    by = {(g.map, g.schedule): g for g in gs}
    out = []
    for m in maps:
        row = [m]
        for s in schedules:
            g = by.get((m, s))
            row.append("" if g is None else cell(g.ok, g.n, g.lo, g.hi))
        out.append(row)
    if len(maps) > 1:
        out.append(["all maps", *(cell(*pooled(gs, s)) for s in schedules)])
    return out
