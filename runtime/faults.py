"""Scripted faults of a distributed run: SIGKILL or SIGSTOP of one robot at a mission time.

``ID@T`` on the command line (``--kill 2@12.5``, ``--freeze 1@8``) or ``[[faults]] at, kill``
in the scenario. The world applies them at the first tick with ``t >= T`` (so they repeat in
``lockstep``), to the pid the launcher started for that robot. ``holder@T`` names whichever
robot holds the token at ``T`` (as the robots' token events tell the world).
"""

from __future__ import annotations

import signal
from dataclasses import dataclass

from core.model.config import Scenario

SIGNALS = {"kill": signal.SIGKILL, "freeze": signal.SIGSTOP}
HOLDER = -1  # the robot id of "holder@T": the token holder at that time


@dataclass(frozen=True, order=True)
class FaultSpec:
    """Signal robot ``robot`` at mission time ``t`` (``kind``: "kill" or "freeze")."""

    t: float
    robot: int
    kind: str = "kill"

    @staticmethod
    def parse(text: str, kind: str) -> FaultSpec:
        """``"ID@T"`` -> FaultSpec; raises ValueError on anything else."""
        if kind not in SIGNALS:
            raise ValueError(f"unknown fault kind {kind!r}")
        rid, sep, t = text.partition("@")
        if not sep:
            raise ValueError(f"{text!r}: expected ID@T, e.g. 2@12.5")
        try:
            robot, at = (HOLDER if rid == "holder" else int(rid)), float(t)
        except ValueError:
            raise ValueError(f"{text!r}: expected ID@T (ID an integer or 'holder') and a "
                             "time") from None
        if (robot < 0 and rid != "holder") or not at >= 0 or at == float("inf"):
            raise ValueError(f"{text!r}: id must be >= 0 and time finite and >= 0")
        return FaultSpec(at, robot, kind)

    def arg(self) -> str:
        """The ``ID@T`` form."""
        who = "holder" if self.robot == HOLDER else str(self.robot)
        return f"{who}@{self.t!r}"


def scenario_faults(scen: Scenario) -> list[FaultSpec]:
    """The scenario's ``[[faults]]`` (kills)."""
    return [FaultSpec(f.at, f.kill, "kill") for f in scen.faults]
