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

"""The synthetic navigation graph: geodesics that agree with the connectivity files."""

from pathlib import Path

from dialoc_ros.data.synth.buildings import make_building
from dialoc_ros.data.synth.generate import generate, PRESETS
from dialoc_ros.data.synth.graph import build_graph, edge_length_m
from dialoc_ros.data.way import WayDataset
import numpy as np
import pytest


@pytest.fixture(scope='module')
def two_floors(tmp_path_factory) -> Path:
    """Generate a tiny benchmark where every building has two floors."""
    from dataclasses import replace

    root = tmp_path_factory.mktemp('graph') / 'tiny'
    generate(root, seed=2, config=replace(PRESETS['tiny'], two_floor_share=1.0), progress=False)
    return root


def test_geodesics_agree_with_the_connectivity_files(two_floors):
    """Check each edge of a connectivity file is as long as its poses are apart, stairs too."""
    ds = WayDataset(two_floors)
    stairs = 0
    for scan in ds.scans:
        nodes = ds.scan_nodes(scan)
        entries = ds.connectivity(scan)
        xyz = {e['image_id']: np.array(e['pose'])[[3, 7, 11]] for e in entries}
        for a, entry in enumerate(entries):
            for b, joined in enumerate(entry['unobstructed']):
                if not joined:
                    continue
                va, vb = entry['image_id'], entries[b]['image_id']
                apart = float(np.linalg.norm(xyz[va] - xyz[vb]))
                geo = nodes.geodesic_m[nodes.index[va], nodes.index[vb]]
                assert geo == pytest.approx(apart, abs=0.011), (scan, va, vb)
                stairs += nodes.floors[nodes.index[va]] != nodes.floors[nodes.index[vb]]
    assert stairs > 0, 'the benchmark has stairs to check'


def test_paths_follow_edges_and_sum_to_the_geodesic():
    """Check NavGraph.path walks along edges and its length is the geodesic distance."""
    rng = np.random.default_rng(4)
    building = make_building(rng, 'scan_graph_test', 2)
    graph = build_graph(rng, building)
    edges = set(graph.edges)
    n = len(graph.nodes)
    for a, b in [(0, n - 1), (n // 3, 2 * n // 3), (5, 5)]:
        path = graph.path(a, b)
        assert path[0] == a and path[-1] == b
        assert all((min(p, q), max(p, q)) in edges for p, q in zip(path, path[1:]))
        length = sum(edge_length_m(graph.nodes[p], graph.nodes[q]) for p, q in zip(path, path[1:]))
        assert length == pytest.approx(graph.geodesic_m[a, b])
    assert {node.floor for node in graph.nodes} == {0, 1}
    assert np.isfinite(graph.geodesic_m).all()
