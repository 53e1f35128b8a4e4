"""The CPU cost of the receipt checks (core/team/receipt.py) per message, beside the cost of
reading the same message off the wire (decode and validate), on a real first plan.

    python bench/bench_receipt.py [--configs configs/small.toml,configs/paper.toml] [--n 200]

Per config: the first plan (grown as the token holder grows it), then, timed over ``--n``
repetitions each (CPU time): reading a plan relay (``msg.read``: schema, limits, digest), the
receipt check of an honest newer plan on it (C1, collisions against the robot's knowledge), of
an honest e-stop of it (maximum braking checked, C1), and of a bid (its cost bound).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from core.model.config import load
from core.model.mission import team_view
from core.model.trajectory import emergency_stop
from core.planner.knowledge import Knowledge
from core.planner.planning import first_plan
from core.planner.rounds import RoundPlanner
from core.team.receipt import Receipt
from core.wire import messages as msg
from core.wire.messages import PlanId


def per_call(fn, n: int) -> float:
    """CPU µs per call of ``fn`` over ``n`` calls."""
    fn()
    t0 = time.process_time()
    for _ in range(n):
        fn()
    return 1e6 * (time.process_time() - t0) / n


def bench(path: str, n: int) -> None:
    scen = team_view(load(path))
    know = Knowledge(scen)
    rounds = RoundPlanner(scen, 0, know)
    plan, _, _ = first_plan(rounds.tree, scen, 0.0, lambda _d: None)
    if plan is None:
        print(f"{path}: no first plan")
        return
    ctx = msg.Ctx(list(range(scen.team.robots)), msg.PlanLimits.of(scen.shape))
    mine, missed, theirs = PlanId(0, 0, 1), PlanId(0, 1, 3), PlanId(0, 2, 2)
    t, ts = 1.0, 1.0 + 2 * scen.world.dt
    rec = Receipt(scen, scen.team.robots, lead_max=scen.planner.round)
    # (grown on a plan I missed: the same trajectory passes as an improvement of it)
    body = msg.PlanMsg(theirs, plan.digest(), missed, ts, plan.cost(), "improve", plan, 20)
    wire = body.to_body()
    stop = emergency_stop(plan, ts, scen.shape.a_max)
    estop = msg.PlanMsg(theirs, stop.digest(), mine, ts, stop.cost(), "estop", stop, 20)
    bid = msg.Bid(0, 1, mine, 1.0, plan.cost() + 1.0, None)
    lead = 2 * scen.world.dt
    rows = [
        ("read a plan relay (decode, validate)", per_call(
            lambda: msg.read(msg.PlanMsg, wire, ctx), n)),
        ("check a newer plan (C1, collisions)", per_call(
            lambda: rec.check_plan(body, plan, mine, t, lead, know.checker), n)),
        ("check an e-stop (braking, C1)", per_call(
            lambda: rec.check_plan(estop, plan, mine, t, lead, know.checker), n)),
        ("check a bid (cost bound)", per_call(lambda: rec.bid(bid, plan, mine, 0, t), n)),
    ]
    assert rec.check_plan(body, plan, mine, t, lead, know.checker) is None
    assert rec.check_plan(estop, plan, mine, t, lead, know.checker) is None
    print(f"{scen.name}: first plan of {plan.m} segments, {len(know.obstacles)} known "
          f"obstacles, {len(np.atleast_1d(know.checker.sweep_times(plan)))} sweep times")
    for what, us in rows:
        print(f"  {what:40s} {us:9.1f} µs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="configs/small.toml,configs/paper.toml")
    ap.add_argument("--n", type=int, default=200)
    a = ap.parse_args()
    for path in a.configs.split(","):
        bench(path, a.n)


if __name__ == "__main__":
    main()
