"""OMPL's control-space planners on a ringfence scenario, for bench/bench_planner.py --suite.

The same problem as our DIMT-RRT: state ``x = (q, q̇)`` in ``[q_min, q_max] × [−v_max, v_max]``,
control the acceleration ``q̈ ∈ [−a_max, a_max]`` held for a whole number of propagation
steps, velocity saturated at ``±v_max`` (exact double integrator). The state validity checker
is our :class:`~core.model.collision.CollisionChecker` (the inflated shape against every
obstacle and the world bounds), called at every propagation step; the step is the checker's
sweep step ``δt`` at full speed (``sweep_step(v_max)``), the resolution our swept checks use,
so the geometry and its resolution are the same. The goal is a region: every coordinate of
``q`` within ``GOAL_TOLERANCE`` of its range from ``q_f``, every speed within
``SPEED_TOLERANCE·v_max`` of rest (ours must reach ``x_f`` exactly, at rest; this favours
OMPL, whose random controls almost never end at rest: with 2% of the range and of v_max, RRT
solved 0 of 2 seeds of configs/small.toml in 10 s). A run
stops on this process's CPU time (``time.process_time``), as ours does. Cost is the path's
duration, against the same lower bound.

The ``ompl`` wheel 2.0.1 (``pip install .[bench]``) binds ``control.RRT``, ``EST`` and
``KPIECE1`` with constructors, but ``control.SST`` and ``PDST`` without one (``TypeError:
ompl._ompl.control.SST: no constructor defined!``): SST cannot be run from Python with it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from core.model.collision import CollisionChecker
from core.model.config import Scenario

GOAL_TOLERANCE = 0.05  # the goal region: each q within this fraction of its range of q_f
SPEED_TOLERANCE = 0.5  # ... and each speed within this fraction of v_max of rest
MAX_STEPS = 20  # a control is held for 1..MAX_STEPS propagation steps

_PLANNERS = {"rrt": "RRT", "est": "EST", "kpiece": "KPIECE1", "sst": "SST"}


def _integrate(q0: np.ndarray, v0: np.ndarray, u: np.ndarray, d: float,
               v_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant acceleration ``u`` for ``d`` from ``(q0, v0)``, speed saturated at v_max."""
    v1 = v0 + u * d
    bound = np.where(u >= 0, v_max, -v_max)
    t_c = np.where(u != 0, (bound - v0) / np.where(u != 0, u, 1.0), math.inf)
    sat = (t_c < d) & (t_c >= 0)
    t_c = np.where(sat, t_c, d)
    q1 = q0 + v0 * t_c + 0.5 * u * t_c**2 + np.where(sat, bound * (d - t_c), 0.0)
    return q1, np.where(sat, bound, np.clip(v1, -v_max, v_max))


def run_ompl(name: str, scen: Scenario, checker: CollisionChecker, seed: int, cap: float):
    """One seed of OMPL planner ``name`` (rrt, est, kpiece) for ``cap`` CPU seconds."""
    from ompl import base as ob
    from ompl import control as oc
    from ompl import util as ou

    from bench.bench_planner import Run

    ou.setLogLevel(ou.LOG_NONE) if hasattr(ou, "setLogLevel") else None
    ou.RNG.setSeed(seed + 1) if hasattr(ou, "RNG") else None
    sc = scen.shape
    n = sc.shape.n
    v_max, a_max = np.asarray(sc.v_max, float), np.asarray(sc.a_max, float)
    space = ob.RealVectorStateSpace(2 * n)
    b = ob.RealVectorBounds(2 * n)
    for i in range(n):
        b.setLow(i, float(sc.q_min[i]))
        b.setHigh(i, float(sc.q_max[i]))
        b.setLow(n + i, -float(v_max[i]))
        b.setHigh(n + i, float(v_max[i]))
    space.setBounds(b)
    cspace = oc.RealVectorControlSpace(space, n)
    cb = ob.RealVectorBounds(n)
    for i in range(n):
        cb.setLow(i, -float(a_max[i]))
        cb.setHigh(i, float(a_max[i]))
    cspace.setBounds(cb)
    ss = oc.SimpleSetup(cspace)

    def valid(s) -> bool:
        return not bool(checker.collides(np.array([s[i] for i in range(n)])))

    def propagate(start, control, duration, result) -> None:
        q0 = np.array([start[i] for i in range(n)])
        v0 = np.array([start[n + i] for i in range(n)])
        u = np.array([control[i] for i in range(n)])
        q1, v1 = _integrate(q0, v0, u, duration, v_max)
        for i in range(n):
            result[i] = float(q1[i])
            result[n + i] = float(v1[i])

    ss.setStateValidityChecker(valid)
    ss.setStatePropagator(propagate)
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], start[n + i] = float(sc.start[i]), 0.0
        goal[i], goal[n + i] = float(sc.goal[i]), 0.0
    scale = np.concatenate([(sc.q_max - sc.q_min) * GOAL_TOLERANCE, v_max * SPEED_TOLERANCE])
    si = ss.getSpaceInformation()

    class Goal(ob.GoalRegion):
        def distanceGoal(self, s) -> float:  # noqa: N802 (OMPL's name)
            x = np.array([s[i] for i in range(2 * n)])
            ref = np.concatenate([sc.goal, np.zeros(n)])
            return float(np.max(np.abs(x - ref) / scale))

    g = Goal(si)
    g.setThreshold(1.0)
    ss.addStartState(start) if hasattr(ss, "addStartState") else ss.setStartState(start)
    ss.setGoal(g)
    si.setPropagationStepSize(float(checker.sweep_step(np.concatenate([v_max]))))
    si.setMinMaxControlDuration(1, MAX_STEPS)
    planner = getattr(oc, _PLANNERS[name])(si)
    ss.setPlanner(planner)
    t0 = time.process_time()
    stop = ob.PlannerTerminationCondition(
        lambda: time.process_time() - t0 >= cap)
    ss.solve(stop)
    r = Run(cpu=time.process_time() - t0)
    if ss.haveExactSolutionPath():
        path = ss.getSolutionPath()
        r.first_s = r.cpu
        r.first_cost = r.best_cost = float(sum(path.getControlDuration(i)
                                               for i in range(path.getControlCount())))
    return r
