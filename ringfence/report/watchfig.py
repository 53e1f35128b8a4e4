"""``watch.png``: how well the fence watched its boundary over mission time (docs/watch.md).

The longest any boundary sample had gone unwatched at each tick against the ideal refresh
time ``P / (N v)`` of the robots alive then, the widest unwatched arc beneath, with the
e-stops and the robot failures marked; the intruders detected and breached on the time axis.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from core.wire.events import EventKind as K
from ringfence.report.data import RunData
from ringfence.report.timefigs import _t, event_row


def watch_series(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``t, age max, ideal, unwatched arc`` per tick (empty: a run without the columns)."""
    m = run.metrics
    if "watch_age_max" not in m or not len(m["t"]):
        return (np.zeros(0),) * 4
    t, first = np.unique(m["t"], return_index=True)
    return t, m["watch_age_max"][first], m["watch_ideal"][first], m["unwatched_arc"][first]


def draw_watch(run: RunData) -> Figure:
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    t, age, ideal, arc = watch_series(run)
    if len(t):
        top.plot(t, age, color="tab:red", lw=1.2, label="longest unwatched (s)")
        top.plot(t, np.where(np.isfinite(ideal), ideal, np.nan), color="k", ls="--", lw=1,
                 label="ideal refresh P / (N v)")
        bottom.plot(t, arc, color="tab:purple", lw=1)
    else:
        top.text(0.5, 0.5, "no watch columns in metrics.csv (an older run)",
                 ha="center", va="center", transform=top.transAxes)
    for ev in run.summary.get("events", []):
        row, at = event_row(ev), _t(ev)
        if at is None:
            continue
        if row in ("e-stop", "robot failure"):
            colour = "darkred" if row == "e-stop" else "k"
            for ax in (top, bottom):
                ax.axvline(at, color=colour, ls=":", lw=1)
        elif ev.get("kind") in (K.INTRUDER_DETECTED, K.INTRUDER_BREACHED):
            ok = ev["kind"] == K.INTRUDER_DETECTED
            top.plot([at], [0], marker="^" if ok else "x",
                     color="tab:green" if ok else "darkred", ms=7, clip_on=False)
    w = run.summary.get("watch") or {}
    top.set_title(f"boundary watch (radius {w.get('radius_m', float('nan')):.2f} m; dotted: "
                  "e-stops dark red, failures black; intruders ▲ seen, × breached)", fontsize=9)
    top.set_ylabel("s")
    top.legend(loc="upper right", fontsize=8)
    bottom.set_ylabel("widest unwatched arc (m)")
    bottom.set_xlabel("mission time (s)")
    return fig
