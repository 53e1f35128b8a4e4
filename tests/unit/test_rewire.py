"""Choose-parent and rewiring (core.planner.rewire): a rewired tree stays a valid tree, its
costs only fall, its solutions are valid plans, and it is deterministic for a seed."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.model.trajectory import braking, validate
from core.planner.rewire import near_count
from core.planner.rrt import DimtRRT
from tests.unit.test_rrt import _check_solution, _open_field, _paper, _planner

TOL = 1e-6


def assert_valid_tree(p: DimtRRT, scen) -> None:
    """Every node is reached from its parent by its stored DIMT segment (start and end states,
    duration = the cost difference), within the limits, free with the margin (the sweep and
    the node's braking), and every chain ends at the root (no cycle)."""
    tree, sc = p.tree, scen.shape
    n = tree.size
    assert tree.parent[0] == -1 and tree.cost[0] == 0.0
    for k in range(1, n):
        par = int(tree.parent[k])
        assert 0 <= par < n and par != k
        edge = tree.edge(k)
        np.testing.assert_allclose(edge.q[0], tree.q[par], atol=TOL)
        np.testing.assert_allclose(edge.v[0], tree.v[par], atol=TOL)
        q_end, v_end = edge.end_state()
        np.testing.assert_allclose(q_end, tree.q[k], atol=TOL)
        np.testing.assert_allclose(v_end, tree.v[k], atol=TOL)
        assert abs(edge.duration - (tree.cost[k] - tree.cost[par])) < TOL
        validate(edge, n=sc.shape.n, v_max=sc.v_max, a_max=sc.a_max, q_min=sc.q_min,
                 q_max=sc.q_max)
        assert p.checker.plan_free(edge)
        assert p.checker.plan_free(braking(0.0, tree.q[k], tree.v[k], sc.a_max))
        seen, j = set(), k
        while j > 0:  # (no cycle: the chain reaches the root)
            assert j not in seen
            seen.add(j)
            j = int(tree.parent[j])


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**16), st.integers(100, 300), st.booleans())
def test_a_rewired_tree_stays_a_valid_tree(seed: int, iterations: int, fenced: bool) -> None:
    p, scen = _planner(_paper() if fenced else _open_field(), seed)
    p.grow(iterations)
    assert_valid_tree(p, scen)
    if p.best is not None:
        _check_solution(scen, p.best)


def test_rewiring_lowers_costs_and_is_deterministic() -> None:
    p, scen = _planner(_open_field(), 3)
    p.grow(600)
    assert p.stats.rewired > 0 and p.stats.parents_chosen > 0
    again, _ = _planner(_open_field(), 3)
    again.grow(600)
    np.testing.assert_array_equal(p.tree.cost[:p.size], again.tree.cost[:again.size])
    np.testing.assert_array_equal(p.tree.parent[:p.size], again.tree.parent[:again.size])
    plain, _ = _planner(_open_field(), 3, rewire=False)
    plain.grow(600)
    assert plain.stats.rewired == 0
    # the same samples reach cheaper: the rewired tree's best is no worse than the plain one's
    assert p.best is not None and plain.best is not None
    assert p.best.cost() <= plain.best.cost() + TOL
    assert_valid_tree(p, scen)


def test_the_neighbour_count_is_the_k_nearest_rrt_star_rule() -> None:
    assert near_count(1, 4) == near_count(2, 4) == 3  # ⌈e·(9/8)·ln 2⌉ = ⌈2.12⌉
    assert near_count(5000, 4) == 27  # ⌈e·(9/8)·ln 5000⌉ = ⌈26.04⌉
    assert near_count(5000, 2) > near_count(5000, 4)
