"""Live terminal view of a distributed run (rich), fed by the world's progress lines."""

from __future__ import annotations

import time
from collections import deque
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from core.wire.events import EventKind as K

# events worth a line in the terminal (the summary keeps them all)
SHOWN = {K.TEAM_READY, K.MISSION_STARTED, K.PLAN_COMMITTED, K.PLAN_EVERYWHERE, K.REWIRE,
         K.ROBOT_KILLED, K.ROBOT_FROZEN, K.ROBOT_LOST, K.ROBOT_MISSING, K.OBSTACLE_SENSED,
         K.GOAL_REACHED, K.COLLISION, K.ROBOT_BEHIND, K.TICK_DEADLINE, K.PLAN_BARRIER_TIMEOUT,
         K.NO_PLAN, K.TIME_LIMIT, K.MISSION_END, K.FAULT_SKIPPED, K.ESTOP, K.COLLISION_UNAVOIDABLE,
         K.TOKEN_PASSED, K.TOKEN_REGENERATED, K.CANDIDATE_DROPPED, K.PLAN_LATE}


def shown(ev: dict[str, Any]) -> bool:
    """Whether an event gets a terminal line: the kinds above, and rounds that had bids."""
    if ev.get("after_end"):
        return False
    return ev.get("kind") in SHOWN or (ev.get("kind") == K.ROUND and bool(ev.get("bids")))


def describe(ev: dict[str, Any]) -> str:
    """One short line for an event."""
    kind = ev.get("kind", "?")
    who = ev.get("robot_from", ev.get("robot"))
    extra = []
    for key in ("robot", "cost", "improvement", "latency", "reason", "new", "obstacle",
                "obstacles", "robots", "plan", "clearance", "why", "to", "epoch", "lost",
                "round", "bids", "winner"):
        if key in ev and not (key == "robot" and ev.get("robot_from") is None):
            v = ev[key]
            extra.append(f"{key}={v:.3g}" if isinstance(v, float) else f"{key}={v}")
    head = f"t={float(ev.get('t', 0.0)):7.2f}s {kind}"
    if who is not None and "robot_from" in ev:
        head += f" (robot {who})"
    return head + ("  " + " ".join(extra) if extra else "")


class RunView:
    """Mission time, distance to goal, plan cost, robots alive and the latest events."""

    def __init__(self, title: str, *, headless: bool, quiet: bool = False,
                 console: Console | None = None) -> None:
        self.title = title
        self.headless = headless or quiet
        self.quiet = quiet
        self.console = console or Console(stderr=True)
        self.progress: dict[str, Any] = {}
        self.events: deque[str] = deque(maxlen=8)
        self._live: Live | None = None
        self._last_line = 0.0

    def __enter__(self) -> RunView:
        if not self.headless:
            self._live = Live(self._render(), console=self.console, refresh_per_second=4,
                              transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.update(self._render())
            self._live.__exit__(None, None, None)

    def update(self, item: dict[str, Any]) -> None:
        """Take one line of the world's output."""
        if "progress" in item:
            self.progress = item["progress"]
        elif "event" in item and shown(item["event"]):
            line = describe(item["event"])
            self.events.append(line)
            if self.headless and not self.quiet:
                self.console.print(line, highlight=False)
        if self._live is not None:
            self._live.update(self._render())
        elif (self.headless and not self.quiet and self.progress
              and time.monotonic() - self._last_line > 5.0):
            self._last_line = time.monotonic()
            self.console.print(self._status(), highlight=False)

    def _status(self) -> str:
        p = self.progress
        return (f"{p.get('phase', '-')}: t={p.get('t', 0.0):7.2f}s  to goal "
                f"{_num(p.get('dist'), 'm')}  plan cost {_num(p.get('cost'), 's')}  robots "
                f"{p.get('alive', '-')}/{p.get('robots', '-')}  min clearance "
                f"{_num(p.get('min_clearance'), 'm', 2)}")

    def _render(self) -> Group:
        t = Table(title=self.title, show_header=False, expand=False)
        t.add_column(style="bold")
        t.add_column()
        p = self.progress
        t.add_row("phase", str(p.get("phase", "starting")))
        t.add_row("mission time", f"{p.get('t', 0.0):.2f} s")
        t.add_row("distance to goal", _num(p.get("dist"), "m"))
        t.add_row("plan cost", _num(p.get("cost"), "s"))
        t.add_row("robots alive", f"{p.get('alive', '-')}/{p.get('robots', '-')}")
        t.add_row("min clearance", _num(p.get("min_clearance"), "m", 2))
        t.add_row("wall time", _num(p.get("wall"), "s"))
        return Group(t, Text("\n".join(self.events) or "(no events yet)"))


def _num(x: float | None, unit: str, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f} {unit}"
