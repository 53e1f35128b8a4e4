"""``map.png``, the analogue of the paper's Fig. 3.

The bounds, known obstacles (black) and unknown ones (blue), the start and goal shapes, the
committed trajectory ``τ`` (the newest plan: its shape-centre path red dashed and outlines along
it; earlier plans faint), one robot's true path (gray), every robot's final position, and the
RRT trees (each robot's in its colour).
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from core.model.geometry import Obstacle
from core.wire.events import EventKind
from ringfence.report.data import RunData

OUTLINES = 8  # shape outlines drawn along the committed trajectory
KNOWN, UNKNOWN = "black", "tab:blue"


def robot_colour(label: str, k: int) -> str:
    """Colour of robot ``label`` (``robot <id>``: tab10 by id; else by position ``k``)."""
    tail = label.rsplit(" ", 1)[-1]
    n = int(tail) if tail.isdigit() else k
    return f"C{n % 10}"


def _obstacle(ax: Axes, o: Obstacle) -> None:
    colour = KNOWN if o.known else UNKNOWN
    if o.kind == "circle":
        ax.add_patch(Circle(tuple(o.center), o.radius, color=colour, zorder=2))
    else:
        ax.add_patch(Polygon(o.vertices, closed=True, color=colour, zorder=2))


def _outline(ax: Axes, run: RunData, q: np.ndarray, **kw: object) -> None:
    b = run.scen.shape.shape.boundary(q, 128)
    ax.plot(*np.vstack([b, b[:1]]).T, **kw)


def _trajectory(ax: Axes, run: RunData) -> None:
    nc = run.scen.shape.shape.n_c
    for p in run.plans[:-1]:
        ts = np.linspace(p.plan.t0, p.plan.tf, 200)
        c = p.plan.state(ts)[0][:, nc:nc + 2]
        ax.plot(c[:, 0], c[:, 1], color="tab:red", lw=0.8, ls=":", alpha=0.5, zorder=4)
    if not run.plans:
        return
    plan = run.plans[-1].plan
    ts = np.linspace(plan.t0, plan.tf, 400)
    q = plan.state(ts)[0]
    ax.plot(q[:, nc], q[:, nc + 1], color="tab:red", lw=1.8, ls="--", zorder=6,
            label=f"committed τ (cost {plan.cost():.1f} s)")
    for qk in plan.state(np.linspace(plan.t0, plan.tf, OUTLINES + 2)[1:-1])[0]:
        _outline(ax, run, qk, color="tab:red", lw=0.6, alpha=0.45, zorder=5)


def _trees(ax: Axes, run: RunData) -> None:
    for k, (label, edges) in enumerate(sorted(run.trees.items())):
        if len(edges):
            ax.add_collection(LineCollection(edges, colors=robot_colour(label, k), lw=0.4,
                                             alpha=0.55, zorder=3, label=f"tree, {label}"))


def _robots(ax: Axes, run: RunData) -> None:
    m = run.metrics
    if len(m["t"]) == 0:
        return
    robots = run.robots
    counts = {r: int(np.sum(m["robot"] == r)) for r in robots}
    traced = max(robots, key=lambda r: (counts[r], -r))  # the longest-lived, lowest id
    sel = m["robot"] == traced
    ax.plot(m["x"][sel], m["y"][sel], color="0.45", lw=1.0, zorder=7,
            label=f"robot {traced}, true path")
    t_end = float(m["t"].max())
    for k, r in enumerate(robots):
        s = np.flatnonzero(m["robot"] == r)
        gone = m["t"][s[-1]] < t_end  # failed: its last measured position
        ax.plot(m["x"][s[-1]], m["y"][s[-1]], "X" if gone else "o", ms=7 if gone else 5,
                mec="k", mew=0.5, zorder=8, color=robot_colour(f"robot {r}", k))
    ax.plot([], [], "o", color="0.6", mec="k", mew=0.5, label="robots at the end")
    if any(m["t"][np.flatnonzero(m["robot"] == r)[-1]] < t_end for r in robots):
        ax.plot([], [], "X", color="0.6", mec="k", mew=0.5, label="failed robot (last seen)")
    hits = [e["xy"] for e in run.summary.get("events", [])
            if e.get("kind") == EventKind.CONTACT and isinstance(e.get("xy"), list)]
    if hits:  # the referee's robot contacts, where they began
        ax.plot(*np.array(hits, float).T, "x", color="tab:pink", ms=8, mew=2, zorder=9,
                label=f"robot contact ({len(hits)})")
    plan = run.plans[-1].plan if run.plans else None
    if plan is not None:
        _outline(ax, run, plan.state(np.array(t_end))[0], color="darkred", lw=1.4, zorder=7,
                 label=f"shape at t = {t_end:.1f} s")


def draw_map(run: RunData) -> Figure:
    """The Fig. 3 analogue of one run."""
    scen = run.scen
    x0, y0, x1, y1 = scen.world.bounds
    fig = Figure(figsize=(10, 10 * (y1 - y0) / (x1 - x0) + 0.8), dpi=110)
    ax = fig.add_subplot()
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5, color="k"))
    for o in scen.world.obstacles:
        _obstacle(ax, o)
    _outline(ax, run, scen.shape.start, color="tab:green", lw=2, zorder=6, label="start")
    _outline(ax, run, scen.shape.goal, color="tab:purple", lw=2, zorder=6, label="goal")
    _trees(ax, run)
    _trajectory(ax, run)
    _robots(ax, run)
    ax.plot([], [], "s", color=KNOWN, label="known obstacle")
    if any(not o.known for o in scen.world.obstacles):
        ax.plot([], [], "s", color=UNKNOWN, label="unknown obstacle")
    pad = 0.02 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    s = run.summary
    status = "goal reached" if s.get("reached_goal") else "goal NOT reached"
    ax.set_title(f"{scen.name} ({s.get('mode', '?')}): {status}, t = "
                 f"{_num(s.get('mission_time'))} s")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    return fig


def _num(x: object) -> str:
    return f"{x:.1f}" if isinstance(x, (int, float)) else "?"
