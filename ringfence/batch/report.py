"""The batch's report: ``report.md`` (success rate with its Wilson 95% interval per map × fault
schedule, each group's figures, the worst cases with the command that replays each) and two
figures, the distributions of mission time and of cost over the lower bound per group
(matplotlib, headless). :func:`markdown` is pure; :func:`write` draws and writes."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ringfence.batch import stats

FIGURES = {"mission_time": ("mission_time.png", "mission time of the cases that reached the "
                            "goal (s)"),
           "cost_lb": ("cost_lb.png", "committed plan's cost / lower bound")}


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "" if x is None else format(x, fmt)


def _short(text: str, n: int = 160) -> str:
    """The end of a long error (a traceback's last line is its exception)."""
    return text if len(text) <= n else "…" + text[-n:]


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(r) + " |" for r in rows])


def order(rows: list[dict[str, Any]], key: str) -> list[str]:
    return list(dict.fromkeys(r[key] for r in rows))


def markdown(rows: list[dict[str, Any]], *, title: str, command: str, date: str,
             worst_k: int = 10, figures: bool = True) -> str:
    """The report's text of ``rows`` (the results file's)."""
    gs = stats.groups(rows)
    maps, schedules = order(rows, "map"), order(rows, "schedule")
    errors = sum(1 for r in rows if r.get("status") != "ok")
    ok = sum(stats.success(r) for r in rows)
    out = [f"# {title}", "",
           f"{len(rows)} cases, {ok} successes (goal reached, no collision), {errors} crashed "
           f"or timed out; {date}, `{command}`.", "",
           "## Success rate (95% Wilson interval, cases)", "",
           *_md_table(["map", *schedules], stats.table(gs, maps, schedules)), "",
           "## Groups", "",
           *_md_table(["map", "schedule", "engine", "cases", "success", "95% interval",
                       "crashed/hung", "with collisions", "median time (s)",
                       "median cost/LB"],
                      [[g.map, g.schedule, g.engine, str(g.n), f"{100 * g.rate:.0f}%",
                        f"[{100 * g.lo:.0f}, {100 * g.hi:.0f}]%", str(g.errors),
                        str(g.collisions), _f(g.time_median, ".1f"),
                        _f(g.cost_lb_median, ".3f")] for g in gs]), ""]
    if figures:
        out += ["## Distributions", ""] + [f"![{what}]({name})" for name, what in
                                            FIGURES.values()] + [""]
    out += ["## Worst cases", "",
            *_md_table(["case", "status", "goal", "collisions", "time (s)", "cost/LB",
                        "min clearance (m)", "error", "replay"],
                       [[r["case"], r["status"], "yes" if r.get("reached_goal") else "no",
                         str(r.get("collisions") if r.get("collisions") is not None else ""),
                         _f(r.get("mission_time"), ".1f"), _f(r.get("cost_lb"), ".3f"),
                         _f(r.get("min_clearance")), _short(r.get("error") or ""),
                         f"`{r['replay']}`"] for r in stats.worst(rows, worst_k)]), ""]
    return "\n".join(out)


def _figure(rows: list[dict[str, Any]], key: str, label: str, path: Path) -> None:
    """Box plots of ``key`` per map, one panel per fault schedule."""
    from matplotlib.figure import Figure

    maps, schedules = order(rows, "map"), order(rows, "schedule")
    fig = Figure(figsize=(max(6.0, 0.55 * len(maps) + 2), 0.4 + 2.4 * len(schedules)),
                 layout="constrained")
    axes = fig.subplots(len(schedules), 1, sharex=True, squeeze=False)[:, 0]
    for ax, sched in zip(axes, schedules, strict=True):
        data = [[r[key] for r in rows if r["map"] == m and r["schedule"] == sched
                 and r.get("status") == "ok" and r.get(key) is not None
                 and (key != "mission_time" or r.get("reached_goal"))] for m in maps]
        ax.boxplot([d or [float("nan")] for d in data], showfliers=True)
        ax.set_title(f"{sched}", fontsize=9, loc="left")
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(range(1, len(maps) + 1), maps, rotation=45, fontsize=8, ha="right")
    fig.supylabel(label, fontsize=9)
    fig.savefig(path, dpi=100)


def write(rows: list[dict[str, Any]], out: str | os.PathLike, *, title: str, command: str,
          date: str) -> list[Path]:
    """``report.md`` and the figures in ``out``; returns the files written."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    files = []
    try:
        import matplotlib
    except ImportError:  # (the report extra missing: the text only)
        figures = False
    else:
        matplotlib.use("Agg")
        figures = True
        for key, (name, label) in FIGURES.items():
            _figure(rows, key, label, d / name)
            files.append(d / name)
    md = d / "report.md"
    md.write_text(markdown(rows, title=title, command=command, date=date, figures=figures))
    return [md, *files]
