"""The robot's side of its report (``agent-<id>.json``; the shell adds the process and the
network): its token, plan, failures, counters and a sample of its tree."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from core.team.stats import FAILSAFES

if TYPE_CHECKING:
    from core.team.robot import RobotCore


def robot_report(core: RobotCore) -> dict[str, Any]:
    """What ``core`` holds as its mission ends (or now)."""
    team, stats = core.team, core.stats
    proto, book, tree = team.proto, team.book, team.rounds.tree
    return {
        "robot": core.me,
        "initial_holder": team.holder == core.me,
        "token": {"epoch": proto.epoch, "holder": proto.holder, "stale": proto.stale},
        "stop_reason": core.stop_reason,
        "plan": None if book.id is None else book.id.to_wire(),
        "plan_digest": None if book.plan is None else book.plan.digest(),
        "failed": sorted(team.failed),
        "stats": {**{k: v for k, v in vars(stats).items()
                     if k not in ("rejected", "refused", "failsafes")},
                  "failsafes": {name: stats.failsafes[name] for name in FAILSAFES},
                  "rejected": dict(stats.rejected),
                  "refused": {str(k): v for k, v in stats.refused.items()},
                  "tree_backoffs": core.clock.backoffs,  # (realtime: late ticks)
                  "tree_refills": tree.stats.refills,
                  "tree_refills_reused": tree.stats.refills_reused},
        "tree": tree.edge_sample().round(3).tolist(),  # (x, y) edges, for reports
    }
