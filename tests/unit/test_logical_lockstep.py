"""Lockstep is logical: every wait of a healthy team ends by a message or a death, never by a
wall-clock deadline (those are failsafes for a frozen robot, each firing counted), so which
bids a round counts does not depend on how loaded the host is (docs/protocol.md, "Clocks")."""

from __future__ import annotations

import dataclasses
import math

import pytest

from core.model.config import Fault, load
from core.team.convergecast import Convergecast, TellBids
from core.team.protocol import Say, SendWinner, TokenState
from core.wire.events import EventKind
from core.wire.messages import PlanId
from ringfence.sim import Simulation
from world.summary import failsafes

R7 = list(range(7))
NEVER = math.inf  # a deadline that never fires: the waits below end without it


# ---------------------------------------------------------------------- convergecast


def test_a_bundle_told_to_a_robot_that_died_is_told_again_to_its_replacement() -> None:
    cc = Convergecast(3, R7)  # holder 0: robot 3's way is 2, 1, 0; nobody's passes 3
    assert cc.send(5, 0, {"me": 3}, (2, 4), deadline=NEVER) == [TellBids(2, 0, {3: {"me": 3}})]
    assert cc.rewired((1, 4), {2}) == [TellBids(1, 0, {3: {"me": 3}})]
    assert cc.retold == 1
    assert cc.rewired((1, 4), {2}) == []  # (once)


def test_a_bid_held_for_a_dead_neighbour_waits_for_the_new_one_behind() -> None:
    cc = Convergecast(1, R7)  # holder 0: robot 2's way to 0 passes 1
    assert cc.send(5, 0, {"me": 1}, (0, 2), deadline=NEVER) == []  # held for robot 2's
    assert cc.rewired((0, 3), {2}) == []  # now robot 3's come through me
    out = cc.on_bundle(0, {3: {"me": 3}}, {5}, 3, (0, 3), deadline=NEVER)
    assert out == [TellBids(0, 0, {3: {"me": 3}, 1: {"me": 1}})]
    assert cc.expire(NEVER, (0, 3)) == [] and cc.timeouts == 0


def test_a_held_bid_goes_on_when_nobody_is_behind_any_more() -> None:
    cc = Convergecast(1, list(range(5)))  # holder 0: robot 2's way is 1, 0; robot 3's 4, 0
    assert cc.send(5, 0, {"me": 1}, (0, 2), deadline=NEVER) == []
    assert cc.rewired((0, 3), {2}) == [TellBids(0, 0, {1: {"me": 1}})]


def test_a_bid_goes_the_way_the_robot_ahead_expects_it_when_the_holder_is_also_adjacent() -> None:
    """Roster 0..4, robots 2 and 3 dead, holder 1: robot 4's neighbours are 1 (across the
    gap) and 0. Its way to 1 is the shorter arc of the roster, through 0, and robot 0 holds
    its own bid for 4's: 4 tells 0, not 1 (before, 4 told the holder directly and robot 0's
    bundle waited for its failsafe every round)."""
    r5 = list(range(5))
    assert Convergecast(0, r5).behind(1, (4, 1)) == 4
    assert Convergecast(4, r5).send(5, 1, {"me": 4}, (1, 0), deadline=NEVER) == [
        TellBids(0, 1, {4: {"me": 4}})]


def test_bids_for_a_dead_holder_are_dropped() -> None:
    cc = Convergecast(1, R7)
    cc.send(5, 0, {"me": 1}, (0, 2), deadline=NEVER)
    assert cc.rewired((6, 2), {0}) == [] and cc.expire(NEVER, (6, 2)) == []


def test_a_bundle_that_came_first_still_waits_for_my_own_bid_after_a_rewire() -> None:
    cc = Convergecast(1, R7)
    assert cc.on_bundle(0, {2: {"me": 2}}, {5}, 2, (0, 2), deadline=NEVER) == []
    assert cc.rewired((0, 3), {2}) == []  # (robot 2 died after its bids came)
    out = cc.send(5, 0, {"me": 1}, (0, 3), deadline=NEVER)
    assert out == [TellBids(0, 0, {2: {"me": 2}})]  # theirs on; mine waits for robot 3's
    assert cc.on_bundle(0, {3: {"me": 3}}, {5}, 3, (0, 3), deadline=NEVER) == [
        TellBids(0, 0, {3: {"me": 3}, 1: {"me": 1}})]


# ---------------------------------------------------------------------- the holder's wait


def _holder_collecting() -> TokenState:
    ts = TokenState(0, range(5), holder=0)
    base = PlanId(0, 0, 0)
    assert not [a for a in ts.end_round(3, base, None, 10.0, range(5), t=3.0,
                                        deadline=NEVER) if isinstance(a, SendWinner)]
    return ts


def test_a_death_closes_the_holders_wait_for_its_bid() -> None:
    ts = _holder_collecting()
    assert ts.lost([]) == [] and ts.collecting
    acts = ts.lost([4, 3, 2, 1])
    assert not ts.collecting
    (ev,) = [a for a in acts if isinstance(a, Say) and a.kind == EventKind.ROUND]
    assert ev.fields["expected"] == 0 and not ev.fields["timed_out"]


# ---------------------------------------------------------------------- whole missions


@pytest.mark.parametrize("faults", [(Fault(at=12.0, kill=2), Fault(at=12.0, kill=3)),
                                    (Fault(at=10.0, kill=1),)])
def test_kills_mid_round_fire_no_failsafe_in_the_sim(faults: tuple[Fault, ...]) -> None:
    """Before: the round after each kill was decided by the holder's deadline (``timed_out``):
    the dead robot's bid, or a bundle told to it, never came."""
    scen = load("configs/small.toml")
    s = Simulation(dataclasses.replace(scen, faults=faults)).run()
    assert s["reached_goal"] and s["robots_alive"] == 5 - len(faults)
    assert not any(v for v in s["failsafes"].values()), s["failsafes"]
    rounds = [e for e in s["events"] if e["kind"] == EventKind.ROUND]
    assert rounds and not any(e["timed_out"] for e in rounds)


def test_failsafes_count_the_worlds_events_and_the_robots_own() -> None:
    events = [{"kind": EventKind.TICK_DEADLINE}, {"kind": EventKind.PLAN_BARRIER_TIMEOUT},
              {"kind": EventKind.ROUND}]
    got = failsafes(events, [{"state_wait": 2, "bid_wait": 0}, None, {"state_wait": 1}])
    assert got == {"tick_deadline": 1, "obstacle_gate": 0, "plan_gate": 1, "state_wait": 3,
                   "bundle_wait": 0, "bid_wait": 0, "winner_wait": 0}


def test_a_bundle_told_again_waits_until_the_new_neighbour_is_wired_to_me() -> None:
    """(Its subscription to my keys may not be up yet: a bundle told then would be lost.)"""
    cc = Convergecast(3, R7)
    cc.send(5, 0, {"me": 3}, (2, 4), deadline=NEVER)
    assert cc.rewired((1, 4), {2}, wired=lambda nb: False) == []
    assert cc.retell((1, 4), lambda nb: False) == []
    assert cc.retell((1, 4), lambda nb: nb == 1) == [TellBids(1, 0, {3: {"me": 3}})]
    assert cc.retell((1, 4), lambda nb: True) == []  # (once)
