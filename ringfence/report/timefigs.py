"""``replanning.png`` (the paper's Fig. 4 analogue) and ``errors.png`` (Fig. 5 analogue).

Replanning: the committed plan's cost over mission time (from the ``plan_committed`` events,
marked first / improve / e-stop) against the lower bound, the robots alive over time (from the
metrics), and a raster of the moments that matter: commits, e-stops, robot failures, rewires,
obstacles sensed, collisions, the goal. Errors: ``e_ρ``, ``e_δρ``, ``e_φ`` (Eq. 11) per robot
over time with the localization noise level drawn as a reference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from core.wire.events import FAILURE_KINDS
from core.wire.events import EventKind as K
from ringfence.report.data import RunData
from ringfence.report.mapfig import robot_colour
from ringfence.report.recovery import recoveries

RASTER: tuple[tuple[str, str, str], ...] = (  # row label, marker, colour
    ("plan committed", "o", "tab:red"),
    ("e-stop", "X", "darkred"),
    ("robot failure", "v", "k"),
    ("rewire", "|", "tab:orange"),
    ("obstacle sensed", "D", "tab:blue"),
    ("collision", "*", "magenta"),
    ("contact", "x", "tab:pink"),
    ("collision unavoidable", "s", "purple"),
    ("goal reached", "P", "tab:green"),
)


def event_row(ev: dict[str, Any]) -> str | None:
    """The raster row of an event, or None when it is not drawn."""
    kind = ev.get("kind")
    if kind == K.PLAN_COMMITTED:  # (an e-stop is drawn once, at its commit)
        return "e-stop" if ev.get("reason") == "estop" else "plan committed"
    if kind in FAILURE_KINDS:
        return "robot failure"
    if kind == K.REWIRE:
        return None if ev.get("after_end") else "rewire"
    return {K.OBSTACLE_SENSED: "obstacle sensed", K.COLLISION: "collision",
            K.CONTACT: "contact", K.COLLISION_UNAVOIDABLE: "collision unavoidable",
            K.GOAL_REACHED: "goal reached"}.get(str(kind))


def _t(ev: dict[str, Any]) -> float | None:
    t = ev.get("t")
    return float(t) if isinstance(t, (int, float)) and math.isfinite(t) and t >= 0 else None


def commits(run: RunData) -> list[tuple[float, float, str, int]]:
    """``(t, cost, reason, author)`` per committed plan (author -1: not known), from the
    events (else from ``plans.json``)."""
    out = []
    for ev in run.summary["events"]:
        t, cost = _t(ev), ev.get("cost")
        if ev.get("kind") == K.PLAN_COMMITTED and t is not None and isinstance(cost, (int,
                                                                                    float)):
            who = ev.get("author")
            out.append((t, float(cost), str(ev.get("reason") or "?"),
                        who if isinstance(who, int) else -1))
    if not out:
        out = [(p.t_switch, p.cost, p.reason or "?",
                p.id[2] if len(p.id) > 2 and isinstance(p.id[2], int) else -1)
               for p in run.plans]
    return sorted(out)


def _end(run: RunData) -> float:
    t = run.metrics["t"]
    mt = run.summary.get("mission_time")
    return max(float(t.max()) if len(t) else 0.0, float(mt) if isinstance(mt, (int, float))
               else 0.0, 1.0)


def draw_replanning(run: RunData) -> Figure:
    """Cost of τ, robots alive and the event raster over mission time."""
    fig = Figure(figsize=(11, 8), dpi=110)
    ax_cost, ax_alive, ax_ev = fig.subplots(3, 1, sharex=True,
                                            gridspec_kw={"height_ratios": [3, 1.4, 2.4]})
    end = _end(run)
    cs = commits(run)
    if cs:
        # after an e-stop τ stops short of the goal: cost(τ) is infinite, the line breaks
        # there (the marker sits at the cost of the plan it stopped)
        ts = [c[0] for c in cs] + [end]
        costs = [math.nan if r == "estop" else c for _, c, r, _ in cs]
        costs.append(costs[-1])
        ax_cost.step(ts, costs, where="post", color="tab:red", lw=1.5, label="cost(τ)")
        shown = [(t, (cs[i - 1][1] if i and r == "estop" else c), r, who)
                 for i, (t, c, r, who) in enumerate(cs)]
        for reason, marker in (("first", "o"), ("improve", "^"), ("estop", "X")):
            pts = [(t, c) for t, c, r, _ in shown if r == reason]
            if pts:
                ax_cost.plot(*zip(*pts, strict=True), marker, color="tab:red", ls="none",
                             label=f"commit: {reason}")
        for t, c, _, who in shown:  # each commit's author (the paper's Fig. 4(a))
            if who >= 0 and math.isfinite(c):
                ax_cost.annotate(str(who), (t, c), xytext=(0, 5), textcoords="offset points",
                                 ha="center", fontsize=6, color="0.25")
        ax_cost.plot([], [], " ", label="digits: each commit's author")
    lb = run.summary.get("lower_bound")
    if isinstance(lb, (int, float)):
        ax_cost.axhline(lb, color="0.4", ls="--", lw=1, label=f"lower bound {lb:.1f} s")
    ax_cost.set_ylabel("plan cost (s)")
    ax_cost.legend(loc="upper right", fontsize=8)
    ax_cost.set_title(f"{run.scen.name}: replanning and failures over mission time")

    m = run.metrics
    if len(m["t"]):
        t_u, n_u = np.unique(m["t"], return_counts=True)
        ax_alive.step(t_u, n_u, where="post", color="k", lw=1.2)
        ax_alive.set_ylim(0, max(int(n_u.max()), run.scen.team.robots) + 1)
    ax_alive.set_ylabel("robots alive")

    rows = [r[0] for r in RASTER]
    for k, (label, marker, colour) in enumerate(RASTER):
        ts = [t for ev in run.summary["events"]
              if event_row(ev) == label and (t := _t(ev)) is not None]
        if ts:
            ax_ev.plot(ts, [k] * len(ts), marker, color=colour, ls="none", ms=8, mew=2)
            if label in ("robot failure", "e-stop"):
                for t in ts:
                    for ax in (ax_cost, ax_alive, ax_ev):
                        ax.axvline(t, color=colour, lw=0.7, ls=":", alpha=0.7)
        ax_ev.text(end * 1.005, k, f" {len(ts)}", va="center", fontsize=8)
    ax_ev.set_yticks(range(len(rows)), rows)
    ax_ev.set_ylim(-0.6, len(rows) - 0.4)
    ax_ev.invert_yaxis()
    ax_ev.set_xlim(0, end * 1.04)
    ax_ev.set_xlabel("mission time (s)")
    ax_ev.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def draw_errors(run: RunData) -> Figure:
    """``e_ρ``, ``e_δρ``, ``e_φ`` per robot over time, with the noise level indicated."""
    fig = Figure(figsize=(11, 8), dpi=110)
    axes = fig.subplots(3, 1, sharex=True)
    m = run.metrics
    for k, r in enumerate(run.robots):
        sel = m["robot"] == r
        for ax, col in zip(axes, ("e_rho", "e_drho", "e_phi"), strict=True):
            ax.plot(m["t"][sel], m[col][sel], lw=0.8, color=robot_colour(f"robot {r}", k),
                    label=f"robot {r}")
    nz = run.scen.noise
    sh = run.scen.shape
    rho_bar = float(np.mean(sh.shape.g(np.linspace(0, 2 * np.pi, 64, endpoint=False),
                                       sh.start[: sh.shape.n_c])))
    if nz.mean_error > 0:
        axes[0].axhline(0.5 * nz.mean_error**2, color="0.3", ls="--", lw=1,
                        label=f"½·(mean noise)² = {0.5 * nz.mean_error**2:.2f} m²")
        for s in (1, -1):
            axes[1].axhline(s * nz.mean_error / rho_bar, color="0.3", ls="--", lw=1,
                            label=None if s < 0 else
                            f"±mean noise / ρ̄ = ±{nz.mean_error / rho_bar:.2f}")
    axes[0].set_ylabel("e_ρ = ½(ρ−ρ*)² (m²)")
    axes[1].set_ylabel("e_δρ = (ρ−ρ*)/ρ*")
    axes[2].set_ylabel("e_φ (rad)")
    axes[2].set_xlabel("mission time (s)")
    noise = (f"localization noise: mean {nz.mean_error:g} m, max {nz.max_error:g} m "
             f"(N(0, σ²) per axis, σ = {nz.sigma:.2f} m)" if nz.mean_error > 0
             else "no localization noise")
    axes[0].set_title(f"{run.scen.name}: ring errors (Eq. 11) per robot; {noise}")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
    for r in recoveries(run.summary, run.metrics):  # Fig. 4(b): the rewiring and re-spread
        axes[2].axvline(r.t_fail, color="k", lw=1, ls=":")
        axes[2].axhline(r.floor, color="0.3", ls="--", lw=0.8)
        if r.t_back is not None:
            axes[2].axvspan(r.t_fail, r.t_back, color="tab:orange", alpha=0.15,
                            label=f"robot {r.robot} fails: re-spread in {r.seconds:.1f} s")
            axes[2].legend(loc="upper right", fontsize=7)
    if len(m["t"]) == 0:
        axes[1].text(0.5, 0.5, "no metrics rows (the mission never started)",
                     transform=axes[1].transAxes, ha="center")
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[1].legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    return fig
