"""How large a team this machine can run: a cap on ``robots`` from the machine and the scenario.

A run is ``robots + 1`` processes on one host (the launcher's ``ring`` and ``mesh`` alike):

- memory: each process holds ``PROCESS_RSS`` (numpy, Zenoh and the planner's compiled kernels,
  docs/measured.md) and all of them together must fit in the memory available now;
- file descriptors: in the ``mesh`` every process has a link to every other, so ``robots``
  plus the few a process needs of its own (``PROCESS_FDS``) must fit in the soft
  ``RLIMIT_NOFILE`` (the ``ring``'s links do not grow with the team);
- cores, in ``realtime``: every tick of ``world.dt`` each robot needs ``ROBOT_CPU_PER_TICK`` of
  CPU and the world ``WORLD_CPU_PER_TICK`` (measured, docs/measured.md); together they must
  fit in the machine's cores over ``dt``, or every tick is late. A lockstep run waits for the
  slowest instead: it only runs slower.
"""

from __future__ import annotations

import os
import resource
from dataclasses import dataclass

PROCESS_RSS = 170 * 2**20  # bytes, a robot or the world with the planner's kernels loaded
PROCESS_FDS = 256  # a process's own descriptors besides its links (Zenoh's runtime, logs)
ROBOT_CPU_PER_TICK = 1.25e-3  # s, a robot in the mission (docs/measured.md, CPU per tick)
WORLD_CPU_PER_TICK = 1.7e-3  # s, the world


@dataclass(frozen=True)
class Machine:
    """What this host offers a run."""

    cores: int
    mem_available: int  # bytes
    nofile: int  # soft RLIMIT_NOFILE


def this_machine() -> Machine:
    mem = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    mem = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return Machine(cores=cores or 1, mem_available=mem if mem is not None else 2**62,
                   nofile=soft if soft != resource.RLIM_INFINITY else 2**31)


def max_robots(machine: Machine, *, topology: str, clock: str, dt: float) -> tuple[int, str]:
    """The largest team this machine runs, and what sets it."""
    caps = [(machine.mem_available // PROCESS_RSS - 1,
             f"{machine.mem_available / 2**30:.1f} GiB of memory available, "
             f"~{PROCESS_RSS // 2**20} MB per process")]
    if topology == "mesh":
        caps.append((machine.nofile - PROCESS_FDS - 1,
                     f"a file descriptor limit of {machine.nofile} (ulimit -n) and a link to "
                     "every process in the mesh"))
    if clock == "realtime":
        fit = int((machine.cores * dt - WORLD_CPU_PER_TICK) // ROBOT_CPU_PER_TICK)
        caps.append((fit, f"{machine.cores} cores and {ROBOT_CPU_PER_TICK * 1e3:.2f} ms of CPU "
                          f"per robot per tick of dt = {dt:g} s (realtime)"))
    return min(caps)
