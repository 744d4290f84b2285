"""
The navigation graph of a synthetic building: waypoints, edges, geodesic distances.

Waypoints sit on a jittered grid (about 2 m apart) in each room's free space and one in every
doorway; edges join mutually visible neighbours in a room and each doorway to the nearest
waypoints on both sides; the two floors meet at the stairs. Geodesic distances are shortest
paths along the edges, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

from dialoc_ros.data.synth.buildings import Building, Rect
import numpy as np

STAIRS_LENGTH_M = 4.5


@dataclass
class Node:
    """A waypoint: 32-hex viewpoint id, floor, room index on the floor, position in metres."""

    viewpoint: str
    floor: int
    room: int
    xy: tuple[float, float]
    door: int = -1                  # index of the door it stands in, or -1


@dataclass
class NavGraph:
    """Nodes, undirected edges (i, j) and the all-pairs geodesic matrix in metres."""

    nodes: list[Node]
    edges: list[tuple[int, int]]
    geodesic_m: np.ndarray

    def neighbours(self, i: int) -> list[int]:
        return [b if a == i else a for a, b in self.edges if i in (a, b)]


def _segment_clear(p: tuple[float, float], q: tuple[float, float], obstacles: list[Rect]) -> bool:
    n = max(2, int(np.hypot(q[0] - p[0], q[1] - p[1]) / 0.1))
    t = np.linspace(0.0, 1.0, n)
    xs = p[0] + (q[0] - p[0]) * t
    ys = p[1] + (q[1] - p[1]) * t
    for r in obstacles:
        if np.any((xs > r.x0) & (xs < r.x1) & (ys > r.y0) & (ys < r.y1)):
            return False
    return True


def _room_points(rng: np.random.Generator, rect: Rect, spacing_m: float,
                 obstacles: list[Rect]) -> list[tuple[float, float]]:
    inner = rect.grow(-0.6)
    nx = max(1, int(round(inner.w / spacing_m)) + 1)
    ny = max(1, int(round(inner.h / spacing_m)) + 1)
    xs = np.linspace(inner.x0, inner.x1, nx) if nx > 1 else np.array([rect.center[0]])
    ys = np.linspace(inner.y0, inner.y1, ny) if ny > 1 else np.array([rect.center[1]])
    points = []
    for y in ys:
        for x in xs:
            px = float(x + rng.uniform(-0.15, 0.15))
            py = float(y + rng.uniform(-0.15, 0.15))
            if not any(o.grow(0.3).contains(px, py) for o in obstacles):
                points.append((px, py))
    if not points:                  # a crowded room: the free spot nearest its centre
        grid = [(float(x), float(y)) for y in np.arange(rect.y0 + 0.4, rect.y1 - 0.3, 0.2)
                for x in np.arange(rect.x0 + 0.4, rect.x1 - 0.3, 0.2)]
        free = [g for g in grid if not any(o.grow(0.2).contains(*g) for o in obstacles)]
        cx, cy = rect.center
        free = free or [rect.center]
        points.append(min(free, key=lambda g: (g[0] - cx) ** 2 + (g[1] - cy) ** 2))
    return points


def _viewpoint_id(rng: np.random.Generator) -> str:
    return rng.bytes(16).hex()


def build_graph(rng: np.random.Generator, building: Building) -> NavGraph:
    """Waypoints, edges and geodesics for every floor of ``building``, drawn from ``rng``."""
    spacing_m = float(rng.uniform(1.8, 2.3))
    nodes: list[Node] = []
    edges: set[tuple[int, int]] = set()
    stairs_nodes = []
    for floor in building.floors:
        by_room: dict[int, list[int]] = {}
        for room in floor.rooms:
            obstacles = [i.rect for i in room.items if i.obstacle]
            if room.room_type == 'hallway':
                # One row along the hallway's centre line, with its own spacing.
                cy = room.rect.center[1]
                xs = np.arange(room.rect.x0 + 0.7, room.rect.x1 - 0.5, spacing_m)
                points = [(float(x + rng.uniform(-0.15, 0.15)), float(cy + rng.uniform(-.1, .1)))
                          for x in xs]
                points = [p for p in points if not any(o.grow(0.3).contains(*p)
                                                       for o in obstacles)]
            else:
                points = _room_points(rng, room.rect, spacing_m, obstacles)
            ids = []
            for p in points:
                ids.append(len(nodes))
                nodes.append(Node(_viewpoint_id(rng), floor.level, room.index, p))
            by_room[room.index] = ids
            for a in ids:                       # visible neighbours within the room
                for b in ids:
                    if a < b:
                        pa, pb = nodes[a].xy, nodes[b].xy
                        if np.hypot(pa[0] - pb[0], pa[1] - pb[1]) <= spacing_m * 1.55 and \
                                _segment_clear(pa, pb, obstacles):
                            edges.add((a, b))
            _connect_components(ids, nodes, edges)
        for d_index, door in enumerate(floor.doors):
            me = len(nodes)
            nodes.append(Node(_viewpoint_id(rng), floor.level, door.b, door.xy, door=d_index))
            for room in (door.a, door.b):
                near = sorted(by_room[room], key=lambda i: np.hypot(
                    nodes[i].xy[0] - door.xy[0], nodes[i].xy[1] - door.xy[1]))
                for i in near[:2]:
                    edges.add((min(i, me), max(i, me)))
        if building.stairs_end:
            hall = by_room[0]
            end_x = floor.plate.x0 if building.stairs_end == 'left' else floor.plate.x1
            foot = min(hall, key=lambda i: abs(nodes[i].xy[0] - end_x))
            stairs_nodes.append(foot)
    if len(stairs_nodes) == 2:
        edges.add(tuple(sorted(stairs_nodes)))  # type: ignore[arg-type]
    edge_list = sorted(edges)
    return NavGraph(nodes, edge_list, _geodesics(nodes, edge_list, set(stairs_nodes)))


def _connect_components(ids: list[int], nodes: list[Node], edges: set[tuple[int, int]]) -> None:
    """Join the pieces of a room's graph that furniture cut apart, by their closest pair."""
    while True:
        comp = {ids[0]}
        frontier = [ids[0]]
        while frontier:
            i = frontier.pop()
            for a, b in edges:
                for u, v in ((a, b), (b, a)):
                    if u == i and v in ids and v not in comp:
                        comp.add(v)
                        frontier.append(v)
        rest = [i for i in ids if i not in comp]
        if not rest:
            return
        a, b = min(((a, b) for a in comp for b in rest), key=lambda ab: np.hypot(
            nodes[ab[0]].xy[0] - nodes[ab[1]].xy[0], nodes[ab[0]].xy[1] - nodes[ab[1]].xy[1]))
        edges.add((min(a, b), max(a, b)))


def _geodesics(nodes: list[Node], edges: list[tuple[int, int]], stairs: set[int]) -> np.ndarray:
    """All-pairs shortest paths (Floyd-Warshall on numpy), metres."""
    n = len(nodes)
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    for a, b in edges:
        if nodes[a].floor != nodes[b].floor and a in stairs and b in stairs:
            w = STAIRS_LENGTH_M
        else:
            w = float(np.hypot(nodes[a].xy[0] - nodes[b].xy[0], nodes[a].xy[1] - nodes[b].xy[1]))
        d[a, b] = d[b, a] = w
    for k in range(n):
        np.minimum(d, d[:, k:k + 1] + d[k:k + 1, :], out=d)
    return d
