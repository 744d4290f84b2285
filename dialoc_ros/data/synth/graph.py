# Copyright 2026 dialoc_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The navigation graph of a synthetic building: waypoints, edges, geodesic distances.

Waypoints sit on a jittered grid (about 2 m apart) in each room's free space and one in every
doorway; edges join mutually visible neighbours in a room and each doorway to the nearest
waypoints on both sides; a corridor gets one row of waypoints along its long axis instead; the
two floors meet at the stairs (the waypoint of each floor's stairs room nearest them). An edge
is as long as the distance between its two waypoints in 3-D (floors ``FLOOR_HEIGHT_M`` apart),
the geometry the connectivity files record, so the stairs edge is the climb from one stair
foot to the other.
Geodesic distances are shortest paths along the edges, in metres (``scipy.sparse.csgraph``).
"""

from __future__ import annotations

from dataclasses import dataclass

from dialoc_ros.data.synth.buildings import Building, is_corridor, Rect
import numpy as np

FLOOR_HEIGHT_M = 3.0            # floor to floor; the connectivity files' z is floor * this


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
    predecessors: np.ndarray | None = None      # [n, n] of the shortest paths, -9999 = none

    def neighbours(self, i: int) -> list[int]:
        """Return the nodes that share an edge with node ``i``."""
        return [b if a == i else a for a, b in self.edges if i in (a, b)]

    def path(self, a: int, b: int) -> list[int]:
        """Return a shortest path from node ``a`` to node ``b`` (both included)."""
        if self.predecessors is None or not np.isfinite(self.geodesic_m[a, b]):
            raise ValueError(f'no path from node {a} to node {b}')
        out = [b]
        while out[-1] != a:
            out.append(int(self.predecessors[a, out[-1]]))
        return out[::-1]


def edge_length_m(p: Node, q: Node) -> float:
    """Return the 3-D distance between two waypoints: the length of the edge joining them."""
    return float(np.sqrt((p.xy[0] - q.xy[0]) ** 2 + (p.xy[1] - q.xy[1]) ** 2
                         + ((p.floor - q.floor) * FLOOR_HEIGHT_M) ** 2))


def _adjacency(n: int, edges: list[tuple[int, int]], weights: list[float]) -> np.ndarray:
    """Return the dense [n, n] edge-length matrix, inf where there is no edge."""
    d = np.full((n, n), np.inf)
    for (a, b), w in zip(edges, weights):
        d[a, b] = d[b, a] = w
    return d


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
            if is_corridor(room.room_type) and room.rect.w >= room.rect.h:
                # One row along the corridor's centre line, with its own spacing.
                cy = room.rect.center[1]
                xs = np.arange(room.rect.x0 + 0.7, room.rect.x1 - 0.5, spacing_m)
                points = [(float(x + rng.uniform(-0.15, 0.15)), float(cy + rng.uniform(-.1, .1)))
                          for x in xs]
                points = [p for p in points if not any(o.grow(0.3).contains(*p)
                                                       for o in obstacles)]
            elif is_corridor(room.room_type):       # a corridor running down the plate
                cx = room.rect.center[0]
                ys = np.arange(room.rect.y0 + 0.7, room.rect.y1 - 0.5, spacing_m)
                points = [(float(cx + rng.uniform(-.1, .1)), float(y + rng.uniform(-0.15, 0.15)))
                          for y in ys]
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
        stairs = [i.rect for i in floor.rooms[floor.stairs_room].items if i.kind == 'stairs'] \
            if floor.stairs_room >= 0 else []
        if stairs:                          # the foot: the stairs room's waypoint nearest them
            sx, sy = stairs[0].center
            stairs_nodes.append(min(by_room[floor.stairs_room], key=lambda i: np.hypot(
                nodes[i].xy[0] - sx, nodes[i].xy[1] - sy)))
    if len(stairs_nodes) == 2:
        edges.add(tuple(sorted(stairs_nodes)))  # type: ignore[arg-type]
    edge_list = sorted(edges)
    geodesic_m, predecessors = _geodesics(nodes, edge_list)
    return NavGraph(nodes, edge_list, geodesic_m, predecessors)


def _connect_components(ids: list[int], nodes: list[Node], edges: set[tuple[int, int]]) -> None:
    """Join the pieces of a room's graph that furniture cut apart, by their closest pair."""
    from scipy.sparse import csgraph     # here, so that importing the generator stays quick

    local = {i: k for k, i in enumerate(ids)}
    while True:
        inside = [(local[a], local[b]) for a, b in edges if a in local and b in local]
        graph = csgraph.csgraph_from_dense(
            _adjacency(len(ids), inside, [1.0] * len(inside)), null_value=np.inf)
        _, labels = csgraph.connected_components(graph, directed=False)
        comp = [i for i in ids if labels[local[i]] == labels[0]]
        rest = [i for i in ids if labels[local[i]] != labels[0]]
        if not rest:
            return
        a, b = min(((a, b) for a in comp for b in rest),
                   key=lambda ab: edge_length_m(nodes[ab[0]], nodes[ab[1]]))
        edges.add((min(a, b), max(a, b)))


def _geodesics(nodes: list[Node], edges: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Return all-pairs shortest path lengths (metres) and predecessors along the edges."""
    from scipy.sparse import csgraph

    lengths = [edge_length_m(nodes[a], nodes[b]) for a, b in edges]
    # From a dense matrix with inf as "no edge", so that a zero-length edge stays an edge.
    graph = csgraph.csgraph_from_dense(_adjacency(len(nodes), edges, lengths),
                                       null_value=np.inf)
    return csgraph.shortest_path(graph, method='D', directed=False, return_predecessors=True)
