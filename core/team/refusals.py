"""A robot's refusals of what another robot says: each counted, told once (an event per
message), and the obstacles that block a refused plan relayed so its author learns them."""

from __future__ import annotations

import math
from collections.abc import Container
from typing import Any

from core.team.context import MemberContext
from core.team.receipt import Refusal
from core.wire import messages as msg
from core.wire.events import EventKind

MAX_TOLD = 256  # refusals remembered as told (a re-sent one is counted, not told again)


class Refusals:
    """Refusals of robot ``cx.me``; ``known``: the obstacles every robot knows from the start."""

    def __init__(self, cx: MemberContext, known: Container[int]) -> None:
        self.cx = cx
        self._known = known
        self._told: set[tuple[str, Any]] = set()  # refusals already told (an event each)
        self._told_obs: dict[int, float] = {}  # obstacles relayed for refused plans: when

    def refuse(self, kind: str, bad: Refusal, key: Any, **info: Any) -> None:
        """Count a refusal of a ``kind`` message; tell it once per ``key`` (None: every time),
        and relay the obstacles that block a refused plan, each at most once a round."""
        cx = self.cx
        cx.stats.refused[bad.why] += 1
        cx.stats.rejected[kind] += 1
        if key is not None and (kind, key) in self._told:
            return
        if key is not None:
            if len(self._told) >= MAX_TOLD:
                self._told.clear()
            self._told.add((kind, key))
        kind_ev = EventKind.PLAN_REFUSED if kind == msg.PLAN else EventKind.RELAY_REFUSED
        cx.event(kind_ev, message=kind, why=bad.why, detail=bad.detail[:120], **info,
                 **({"blocking": [o.id for o in bad.blocking]} if bad.blocking else {}))
        t = cx.tick.t or 0.0
        tell = [o for o in bad.blocking if o.id not in self._known  # (everyone knows those)
                and t >= self._told_obs.get(o.id, -math.inf) + cx.scen.planner.round]
        if tell:  # (at most once a round each: forged plans cannot make me flood the ring)
            self._told_obs.update((o.id, t) for o in tell)
            cx.net.relay(msg.ObstaclesMsg(tuple(tell), cx.tick.k))
