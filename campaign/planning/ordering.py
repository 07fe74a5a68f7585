"""Reordering the points of a run to shorten the total move time.

The cost of a move is the synchronised move time (cts_core.motion), which is
symmetric and obeys the triangle inequality (each mover's trapezoid time is
subadditive in distance, and so is their maximum). The route starts where the
rig is and may end anywhere: nearest neighbour to start, then 2-opt until no
reversal helps or the time budget runs out. A CSV trajectory is one node,
entered at its first point and left at its last, which makes the costs between
nodes asymmetric; the 2-opt prices a reversed stretch with its edges run backwards.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from cts_core.motion import move_time_s
from cts_core.rig import Rig
from schemas.expand import ExpandedMatrix


def route_cost(cost: np.ndarray, route: list[int]) -> float:
    """Cost of visiting `route` (indices into the targets) from node 0, the start."""
    path = [0, *(r + 1 for r in route)]
    return float(sum(cost[a, b] for a, b in pairwise(path)))


def _nearest_neighbour(cost: np.ndarray) -> list[int]:
    n = len(cost)
    unvisited = np.ones(n, dtype=bool)
    unvisited[0] = False
    path, here = [0], 0
    for _ in range(n - 1):
        row = np.where(unvisited, cost[here], np.inf)
        here = int(np.argmin(row))
        unvisited[here] = False
        path.append(here)
    return path


def _two_opt(cost: np.ndarray, path: list[int], deadline: float) -> list[int]:
    """Reverse stretches of the path while that shortens it. The cost may be asymmetric
    (a node that is a trajectory is entered at its first point and left at its last), so
    a reversed stretch is priced with its edges run backwards."""
    p = np.array(path)
    n = len(p)
    improved = True
    symmetric = bool(np.array_equal(cost, cost.T))
    inside = np.zeros(n)
    while improved and time.perf_counter() < deadline:
        improved = False
        for i in range(1, n - 1):
            # Reverse p[i..j]: edges (i-1, i) and (j, j+1) become (i-1, j) and (i, j+1),
            # and every edge inside runs the other way (a change only if asymmetric).
            j = np.arange(i + 1, n)
            a, b = p[i - 1], p[i]
            c = p[j]
            after = np.where(j + 1 < n, p[np.minimum(j + 1, n - 1)], -1)
            has_next = after >= 0
            old = cost[a, b] + np.where(has_next, cost[c, np.maximum(after, 0)], 0.0)
            new = cost[a, c] + np.where(has_next, cost[b, np.maximum(after, 0)], 0.0)
            if not symmetric:
                inside = _reversal_costs(cost, p, i)
            delta = new - old + inside[i + 1 :]
            k = int(np.argmin(delta))
            if delta[k] < -1e-9:
                jj = int(j[k])
                p[i : jj + 1] = p[i : jj + 1][::-1]
                improved = True
        if time.perf_counter() >= deadline:
            break
    order: list[int] = p.tolist()
    return order


def _reversal_costs(cost: np.ndarray, p: np.ndarray, i: int) -> np.ndarray:
    """For every j, what running the edges of p[i..j] backwards adds (index j)."""
    gain = cost[p[1:], p[:-1]] - cost[p[:-1], p[1:]]  # edge k runs p[k] -> p[k+1]
    total = np.concatenate([[0.0], np.cumsum(gain)])
    added: np.ndarray = total - total[i]
    return added


def shortest_order(
    start_mm: np.ndarray,
    targets_mm: np.ndarray,
    max_speed_mm_s: np.ndarray,
    max_accel_mm_s2: np.ndarray,
    budget_s: float = 4.0,
    blocks: Sequence[tuple[int, int]] = (),
) -> list[int]:
    """A visiting order of `targets_mm` (K, 3) from `start_mm` with a short total move time.

    Each of `blocks` (ranges [start, stop) of the targets, disjoint) is visited
    whole and in its own order, entered at its first target and left at its last.
    Never worse than the order given: if the search does not beat it, the
    given order is returned.
    """
    k = len(targets_mm)
    nodes = _nodes(k, blocks)
    if len(nodes) < 3:
        return list(range(k))
    targets = np.asarray(targets_mm, dtype=float)
    start = np.asarray(start_mm, dtype=float)[None, :]
    exits = np.vstack([start, targets[[stop - 1 for _, stop in nodes]]])
    entries = np.vstack([start, targets[[first for first, _ in nodes]]])
    delta = entries[None, :, :] - exits[:, None, :]
    cost = move_time_s(delta.reshape(-1, 3), max_speed_mm_s, max_accel_mm_s2).reshape(
        len(exits), -1
    )
    deadline = time.perf_counter() + budget_s
    path = _two_opt(cost, _nearest_neighbour(cost), deadline)
    route = [i - 1 for i in path[1:]]
    written = list(range(len(nodes)))
    best = route if route_cost(cost, route) < route_cost(cost, written) else written
    return [t for node in best for t in range(*nodes[node])]


def _nodes(count: int, blocks: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """The targets as ranges to visit whole: each block, and every other target alone."""
    starts = {first: stop for first, stop in blocks if stop > first}
    nodes: list[tuple[int, int]] = []
    i = 0
    while i < count:
        stop = starts.get(i, i + 1)
        nodes.append((i, stop))
        i = stop
    return nodes


def shortest_sequence(
    matrix: ExpandedMatrix, rig: Rig, targets_mm: np.ndarray, ok: np.ndarray
) -> list[int]:
    """`--order shortest`: the visiting sequence, indices into the expanded points.

    Written order of runs; within each run one pass is reordered from where the
    previous run ended (park after a theta change), and every pass follows it. A
    CSV trajectory keeps its order and moves as one block; a run written with
    `order: as-written` is not reordered.
    """
    points = matrix.points
    v, a = np.array(rig.speed_limits_mm_s), np.array(rig.accel_limits_mm_s2)
    targets = targets_mm
    park = np.array(rig.park_mm)
    sequence: list[int] = []
    start = 0
    position = park
    previous_theta: float | None = None
    for run in matrix.runs:
        run_idx = list(range(start, start + len(run.points)))
        start += len(run.points)
        if run.theta_deg != previous_theta:
            position = park
        previous_theta = run.theta_deg
        per_pass = len(run.points) // run.repeat
        first = run_idx[:per_pass]
        reachable = [i for i in first if ok[i]]
        if run.pinned:
            best = list(range(len(reachable)))
        else:
            best = shortest_order(
                position,
                targets[reachable],
                v,
                a,
                blocks=_blocks_among(run.blocks, run_idx[0], reachable),
            )
        offsets = [
            i - run_idx[0] for i in [reachable[k] for k in best] + [i for i in first if not ok[i]]
        ]
        sequence += [
            run_idx[0] + rep * per_pass + off for rep in range(run.repeat) for off in offsets
        ]
        kept = [i for i in sequence[-len(run_idx) :] if ok[i]]
        if kept:
            position = targets[kept[-1]]
    assert sorted(sequence) == list(range(len(points)))
    return sequence


def _blocks_among(
    blocks: Sequence[tuple[int, int]], offset: int, reachable: list[int]
) -> list[tuple[int, int]]:
    """The run's trajectory blocks as ranges of the `reachable` list (its unreachable
    points are left out, so a block is the reachable rest of it, still in order)."""
    position = {index: k for k, index in enumerate(reachable)}
    ranges = []
    for first, stop in blocks:
        kept = [position[offset + i] for i in range(first, stop) if offset + i in position]
        if kept:
            ranges.append((kept[0], kept[-1] + 1))
    return ranges
