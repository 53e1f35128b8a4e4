"""Every kind of event a run records, declared once.

Robots send their events to the world (``msg.EVENT``); the world adds its own and the
referee's; the in-process sim records the same kinds. Summaries, the terminal view, the report
and the tests match on these names. A :class:`StrEnum` member equals its string, so an event
dict that carries the plain string matches a member, and JSON holds the plain string.
"""

from __future__ import annotations

from enum import StrEnum, unique


@unique
class EventKind(StrEnum):
    """One line of meaning per kind: who emits it and when."""

    # --- the world
    TEAM_READY = "team_ready"  # every robot said hello and is linked: the ring is up
    MISSION_STARTED = "mission_started"  # the first plan is everywhere: mission time runs
    GOAL_REACHED = "goal_reached"  # the referee: the plan is at the goal, the true robots ring it
    PLAN_AT_GOAL = "plan_at_goal"  # the referee: the committed plan is over, within goal tolerance
    PLAN_UNFOLLOWED = "plan_unfollowed"  # the referee: a plan reported that no live robot follows
    TIME_LIMIT = "time_limit"  # mission time ran past the limit
    MISSION_END = "mission_end"  # the world stops the robots (with the reason)
    TICK_DEADLINE = "tick_deadline"  # lockstep: a tick's answers did not all come in time
    ROBOT_BEHIND = "robot_behind"  # realtime: a robot's answers keep coming late
    ROBOT_CAUGHT_UP = "robot_caught_up"  # realtime: a late robot answers on time again
    PLAN_EVERYWHERE = "plan_everywhere"  # every live robot reported holding a committed plan
    PLAN_UNREPORTED = "plan_unreported"  # lockstep: a plan robots follow was never reported
    PLAN_BARRIER_TIMEOUT = "plan_barrier_timeout"  # lockstep: gave up waiting for a plan's spread
    OBSTACLE_GATE_TIMEOUT = "obstacle_gate_timeout"  # lockstep: gave up on an O_new's spread
    FAULT_SKIPPED = "fault_skipped"  # a scripted fault could not be applied (why)
    ROBOT_KILLED = "robot_killed"  # the world SIGKILLed a robot (a scripted fault)
    ROBOT_FROZEN = "robot_frozen"  # the world SIGSTOPped a robot (a scripted fault)
    ROBOT_LOST = "robot_lost"  # a robot's liveliness token vanished
    ROBOT_MISSING = "robot_missing"  # a robot's token never appeared
    COLLISION = "collision"  # the referee: the true shape touches an obstacle or the bounds
    CONTACT = "contact"  # the referee: a true robot touches an obstacle or another robot
    INTRUDER_DETECTED = "intruder_detected"  # the referee: a robot came within watch of one
    INTRUDER_BREACHED = "intruder_breached"  # the referee: one crossed the boundary unseen
    # --- the in-process sim
    ROBOT_FAILED = "robot_failed"  # the sim removed a robot (a scenario fault)
    # --- a robot: planning and plans
    PLANNING = "planning"  # a search for the first plan: iterations, nodes, elapsed s
    NO_PLAN = "no_plan"  # the first-plan budget ran out: the team holds x_0, searching on
    PLAN_COMMITTED = "plan_committed"  # a robot committed a plan (first, improvement, e-stop)
    PLAN_INVALID = "plan_invalid"  # a plan failed the robot's own checks and was not committed
    PLAN_LATE = "plan_late"  # a plan arrived after its switch time
    CANDIDATE_DROPPED = "candidate_dropped"  # a round's won candidate was not committed (why)
    ESTOP = "estop"  # a robot committed an emergency stop (the plan is blocked)
    COLLISION_UNAVOIDABLE = "collision_unavoidable"  # no stop from τ stays clear (its time)
    OBSTACLE_SENSED = "obstacle_sensed"  # a robot sensed an unknown obstacle
    OBSTACLE_LEARNT = "obstacle_learnt"  # a robot learnt obstacles by relay
    OBSTACLE_FORGOTTEN = "obstacle_forgotten"  # learnt by relay, absent where a robot senses
    PLAN_REFUSED = "plan_refused"  # a robot refused another's newer plan (why; what blocks it)
    RELAY_REFUSED = "relay_refused"  # a robot refused a winner, bid, failure or O_new (why)
    SEND_REFUSED = "send_refused"  # a message of a robot's own failed the others' checks
    # --- a robot: the ring and the token
    NB_TIMEOUT = "nb_timeout"  # lockstep: a neighbour's state of the tick did not come in time
    REWIRE = "rewire"  # a robot routed its ring links around a failed neighbour
    ROUND = "round"  # the token holder closed a round (the bids and the winner)
    TOKEN_PASSED = "token_passed"  # the holder passed the token to a round's winner
    TOKEN_TAKEN = "token_taken"  # a winner took the token
    TOKEN_YIELDED = "token_yielded"  # a robot gave up a token a newer winner holds
    TOKEN_RESENT = "token_resent"  # the holder resent a winner announcement not yet taken
    TOKEN_REGENERATED = "token_regenerated"  # the token was lost with its holder: a new epoch
    NO_QUORUM = "no_quorum"  # the holder's round answers are no majority: it commits nothing


#: Robot failures as the world (signals, liveliness) and the sim report them.
FAILURE_KINDS = frozenset({EventKind.ROBOT_KILLED, EventKind.ROBOT_FROZEN, EventKind.ROBOT_LOST,
                           EventKind.ROBOT_MISSING, EventKind.ROBOT_FAILED})


def declared(kind: object) -> bool:
    """Whether ``kind`` names a declared event kind."""
    return isinstance(kind, str) and kind in EventKind._value2member_map_


#: A lockstep robot's failsafe waits (``core.team.clock.RobotConfig``), by the name its
#: report's ``stats.failsafes`` counts each firing under (the summaries' ``failsafes`` add the
#: world's, ``world.summary.WORLD_FAILSAFES``).
ROBOT_FAILSAFES = ("state_wait", "bundle_wait", "bid_wait", "winner_wait")

