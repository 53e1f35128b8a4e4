"""Issue 25: what a plan relay costs a receiver before and after the plan bounds, on
``configs/paper.toml``: the largest honest plan of its sim, the issue's plan (72,682 s over
4096 segments) and the worst plan the bounds still allow (4096 segments over the longest span).

    python bench/bench_authority.py [--config configs/paper.toml] [--reps 3] [--only memory]

Per plan, the best of ``--reps`` (CPU time): reading the relay's body with the wire's checks
(schema, limits, the scenario's bounds or not, digest), then, if it passed, the receipt's
collision sweep against the robot's knowledge (what a plan that is adopted costs every robot).
``--only memory``: the world's intake under one robot's flood (2000 reports of 4096-segment
plans, half under its own ids and half under the others', then 5000 events of ~3.5 KB), its
memory as ``tracemalloc`` counts it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import Plan
from core.planner.knowledge import Knowledge
from core.wire import messages as msg
from core.wire.codec import WireError
from ringfence.sim import Simulation


def endless(start: np.ndarray, span: float, n: int) -> Plan:
    """At rest at ``start``, rotating to and fro in place over ``n`` segments, at rest at the
    end (in the wire's limits)."""
    a = np.zeros((n, len(start)))
    a[0::4, -1] = a[3::4, -1] = 1e-6
    a[1::4, -1] = a[2::4, -1] = -1e-6
    return Plan.from_controls(0.0, start, np.zeros(len(start)), [span / n] * n, a)


def cost(plan: Plan, ctx: msg.Ctx, checker, reps: int) -> tuple[int, float, str]:
    body = msg.PlanMsg(msg.PlanId(0, 1, 1), plan.digest(), None, 0.0, plan.cost(), "first",
                       plan, 1)
    raw = msg.pack_body(body)
    best, out = float("inf"), ""
    for _ in range(reps):
        t0 = time.process_time()
        try:
            pm = msg.read(msg.PlanMsg, raw, ctx)
            checker.first_collision(pm.plan, t_from=0.0)
            out = "read and swept"
        except WireError as err:
            out = f"dropped: {err.reason.value}"
        best = min(best, time.process_time() - t0)
    return len(raw), best, out


def memory(scen) -> None:
    import tracemalloc

    from core.wire import codec as wire
    from world.intake import Intake

    it = Intake(scen, list(range(scen.team.robots)), holder=0)
    plan = endless(np.asarray(scen.shape.start, float), 600.0, 4096)
    tracemalloc.start()
    drops = 0
    fields = {f"f{j}": ["x" * 120] * 2 for j in range(14)}

    def bodies():  # (made one at a time: only what the world keeps is counted)
        for i in range(2000):
            yield msg.PLAN_REPORT, msg.PlanReport(msg.PlanId(0, i, 1 if i % 2 else 2), plan,
                                                  0.0, 0.0, 1, plan.digest()).to_body()
        for _ in range(5000):
            yield msg.EVENT, msg.Event("note", 1.0, fields).to_body()

    for seq, (kind, body) in enumerate(bodies()):
        try:
            for note in it.receive(1, wire.encode(kind, body, sender=1, seq=seq), k=1, t=0.0,
                                   now=0.0):
                it.ledger.events.append(note.ev)
        except WireError:
            drops += 1
    now, peak = tracemalloc.get_traced_memory()
    print(f"plans kept {len(it.ledger.plans)} (evicted {it.ledger.evicted}), events kept "
          f"{len(it.ledger.events)}, dropped {drops}: {now / 1e6:.1f} MB held, peak "
          f"{peak / 1e6:.1f} MB")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/paper.toml")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--only", choices=["cost", "memory"])
    a = p.parse_args()
    scen = load(a.config)
    if a.only == "memory":
        memory(scen)
        return
    roster = list(range(scen.team.robots))
    lim = msg.PlanLimits.of_scenario(scen)
    ctxs = {"before": msg.Ctx(roster, msg.PlanLimits.of(scen.shape)), "after": msg.Ctx(roster, lim)}
    checker = Knowledge(team_view(scen)).checker
    sim = Simulation(scen)
    sim.run()
    honest = max(sim.plans, key=lambda e: e.plan.m).plan
    print(f"largest honest plan: {honest.m} segments over {honest.duration:.1f} s; bounds: "
          f"span <= {lim.max_span:.1f} s, {lim.max_segments(honest.duration)} segments there")
    start = np.asarray(scen.shape.start, float)
    for name, plan in [("largest honest", honest),
                       ("issue 25: 72682 s, 4096 seg", endless(start, 72682.0, 4096)),
                       ("worst allowed: max span, 4096 seg", endless(start, lim.max_span, 4096))]:
        for when, ctx in ctxs.items():
            size, t, out = cost(plan, ctx, checker, a.reps)
            print(f"{name:34s} {when:6s} {size / 1e3:7.1f} KB {t * 1e3:8.1f} ms  {out}")


if __name__ == "__main__":
    main()
