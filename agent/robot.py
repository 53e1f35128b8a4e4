"""The robot process's shell: the decision core (:class:`core.team.robot.RobotCore`) over the
Zenoh :class:`~agent.net.RingNode`, with what only a process has (signals, the parent's
watchdog, the world's silence, the goodbye, ``agent-<id>.json``); see docs/protocol.md.
"""

from __future__ import annotations

import os
import signal
import time
from typing import Any

from agent.net import RingNode
from core.model.config import Scenario
from core.planner.rounds import RoundPlanner
from core.ports import AgentViz
from core.team.clock import RobotConfig, SystemTime
from core.team.robot import Hooks, RobotCore, neighbour_angles
from core.wire import messages as msg

__all__ = ["Robot", "RobotConfig", "neighbour_angles"]

EXIT_WAIT = 5.0  # s to wait, after bye, for the world's exit (every robot has stopped)
WATCHDOG_PERIOD = 0.5  # s between two looks at the parent and the world


class Robot:
    """Robot ``node.me`` as a process; drive it with :meth:`run`."""

    def __init__(self, scen: Scenario, node: RingNode, *, seed: int, planner_seed: int,
                 cfg: RobotConfig | None = None, viz: AgentViz | None = None) -> None:
        self.node = node
        self.cfg = cfg or RobotConfig()
        die = (lambda: os.kill(os.getpid(), signal.SIGKILL)) if self.cfg.die_on_win else None
        self.core = RobotCore(scen, node, seed=seed, planner_seed=planner_seed, cfg=self.cfg,
                              time=SystemTime(), viz=viz or AgentViz(), pid=os.getpid(),
                              hooks=Hooks(on_announced=die))
        self.terminate = False
        self.final_report: dict[str, Any] | None = None  # taken when the mission stops
        self._cpu_first_tick: float | None = None  # process CPU time at the first tick
        self._loop_first_tick = 0.0  # this (the loop's) thread's CPU time then
        self._next_watchdog = 0.0

    @property
    def rounds(self) -> RoundPlanner:
        return self.core.team.rounds

    def run(self) -> str:
        """Serve until the world says stop (or SIGTERM, or the world/launcher is gone)."""
        core = self.core
        while core.stop_reason is None:
            if self.terminate:
                core.stop("terminated")
                break
            core.step(self.node.poll(core.poll_timeout()))
            if core.ticking and self._cpu_first_tick is None:
                self._cpu_first_tick = time.process_time()
                self._loop_first_tick = time.thread_time()
            self._watchdog()
        reason = core.stop_reason
        self.final_report = self.report()
        if reason in ("orphaned", "terminated", "world_silent"):
            return reason
        self.node.send_world(msg.Bye())
        deadline = time.monotonic() + EXIT_WAIT
        exited = core.exit  # (the world's exit may have come with its stop)
        while not exited and not self.terminate and time.monotonic() < deadline:
            res = self.node.poll(0.05)
            exited = any(m.kind == msg.EXIT and m.sender == msg.WORLD for m in res.world)
        return reason

    def _watchdog(self) -> None:
        """Stop when the launcher is gone or the world has been silent too long."""
        now = time.monotonic()
        if now < self._next_watchdog or self.core.stop_reason is not None:
            return
        self._next_watchdog = now + WATCHDOG_PERIOD
        if self.cfg.parent_pid is not None and os.getppid() != self.cfg.parent_pid:
            self.core.stop("orphaned")
        elif (self.core.ticking
              and now - self.core.last_tick_wall > self.cfg.idle_timeout):
            self.core.stop("world_silent")

    def report(self) -> dict[str, Any]:
        """Everything worth keeping after the run (written to ``agent-<id>.json``)."""
        n = self.node
        return {
            **self.core.report(),
            "incarnation": n.incarnation, "pid": os.getpid(),
            "cpu_s": time.process_time(),
            "mission_cpu_s": (None if self._cpu_first_tick is None
                              else time.process_time() - self._cpu_first_tick),
            # (of it, the loop's thread: the rest is Zenoh's threads and their callbacks)
            "mission_loop_cpu_s": (None if self._cpu_first_tick is None
                                   else time.thread_time() - self._loop_first_tick),
            "neighbours": list(n.neighbours),
            "drops": n.drops.as_dict(), "injected_drops": n.injected_drops,
            "class_drops": n.class_drops,  # (dropped before decoding, by class and reason)
            "traffic": dict(n.traffic),
            "relay_hops": n.flood.hops(),  # (relays by the hops of their first/fewest copy)
            "rewires": [{"cause": e.cause, "robot": e.robot, "old": list(e.old),
                         "new": list(e.new), "latency": e.latency} for e in n.rewires],
            "declared_keys": [[d.t, d.op, d.role, d.key] for d in n.declared_keys],
            "queried_keys": [k for _, k in n.queried_keys],
        }

