"""What a DIMT-RRT tree is told (:class:`RRTSettings`) and what it counts (:class:`RRTStats`).

Every heuristic of the planner is a named setting here with its default, so a scenario can set
it and a test can vary it; the parts of the tree (sampler, nearest neighbours, extender,
termination) each read the settings they need and add to the one shared tally.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RRTSettings:
    """The tree's parameters: ``step`` is ``Δt`` of ``sat``; the rest have defaults."""

    step: float  # Δt of sat (s)
    goal_bias: float = 0.05  # probability that x_rand is the goal x_f
    max_nodes: int = 20000  # node cap: growth stops when the tree is full
    goal_tolerance: float = 1e-6  # a node within this of x_f (each coordinate) reached it
    velocity_scale: float = 0.25  # sampled q̇ uniform in ±velocity_scale·v_max
    bridge_bias: float = 0.5  # fraction of Q_free samples drawn by the bridge test
    bridge_spread: float = 0.05  # bridge length (std per dimension) / configuration range
    bridge_draws: int = 4  # candidate bridges drawn per configuration of a refill batch
    domain: float = 2.0  # dynamic-domain radius after a failed extension, in units of Δt
    domain_growth: float = 2.0  # shrunk domains grow by this when most of a batch is rejected
    pool: int = 256  # configurations drawn per vectorized rejection-sampling batch
    batch: int = 16  # samples screened together (lines 5–8 vectorized over the batch)
    chunk: int = 8  # most nodes checked per vectorized collision call while extending
    shape_candidates: int = 32  # (q_C, θ) candidates per sampled position, clearest kept
    clearance_levels: int = 4  # clearance levels ρ_min·2^(j−L), j = 1..L, that rank them
    along_axis: bool = True  # passage samples also moved along their long axis
    bidirectional: bool = False  # also grow a goal-rooted tree, joined exactly (connect.py)
    connect_bias: float = 0.1  # share of start-tree samples that are goal-tree states
    rewire: bool = True  # choose-parent and rewiring after each extension (rewire.py)
    shortcut_share: float = 0.25  # shortcut tries of a plan per iteration grown (shortcut.py)


@dataclass
class RRTStats:
    """Counters of one tree over its life (re-roots included)."""

    iterations: int = 0
    extensions: int = 0
    blocked: int = 0
    pruned: int = 0
    solutions: int = 0
    resets: int = 0
    restarts: int = 0  # full trees restarted at their root, the best kept (rrt.py)
    rejected: int = 0  # samples outside every node's dynamic domain
    refills: int = 0  # rejection-sampling batches drawn and checked
    parents_chosen: int = 0  # new nodes given a cheaper parent (rewire.py)
    rewired: int = 0  # nodes given a new node as a cheaper parent
    rewire_checks: int = 0  # segments checked for either
    goal_tries: int = 0  # nodes tried by their direct segment to x_f (goal_connect.py)
    goal_joins: int = 0  # ... that gave a better plan
    shortcuts_tried: int = 0  # pairs of a plan's states tried (core.planner.shortcut)
    shortcuts_taken: int = 0  # ... joined: free and shorter
    refills_reused: int = 0  # ... taken from the stream's last first batch (Sampler.refill)
