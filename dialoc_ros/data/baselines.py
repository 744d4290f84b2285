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
Baselines, floor given: chance level and the synthetic benchmark's ceiling.

The chance level is a random node and the node nearest the map centre; the ceiling is the
synthetic benchmark's ceiling, the medoid of the waypoints consistent with the dialog so far
(:mod:`dialoc_ros.data.ceiling`; it reads the benchmark's facts, which a real WAY root lacks).
"""

from __future__ import annotations

from typing import Sequence

from dialoc_ros.data.scoring import Prediction, snap_to_node
from dialoc_ros.data.way import Episode, MAP_HEIGHT_PX, MAP_WIDTH_PX, ScanNodes, WayDataset
import numpy as np

BASELINES = ('random', 'center', 'oracle')


def _floors(episode: Episode, dataset: WayDataset, rng: np.random.Generator
            ) -> tuple[list[int], int]:
    """Return the floor given at each turn and at the end of ``episode``."""
    if episode.final is not None:
        return ([episode.turn_location(t).floor for t in range(episode.num_turns)],
                episode.final.floor)
    # The test split has no ground truth: one floor with nodes is drawn for the whole dialog.
    nodes = dataset.scan_nodes(episode.scan)
    floors = [f for f in dataset.floors(episode.scan) if nodes.on_floor(f).size]
    floor = int(rng.choice(floors))
    return [floor] * episode.num_turns, floor


def baseline_predictions(dataset: WayDataset, episodes: Sequence[Episode], name: str,
                         seed: int = 0, split: str = '') -> dict[str, Prediction]:
    """
    Predict with baseline ``name`` (random, center or oracle), one viewpoint per turn as well.

    ``random`` draws a node of the given floor uniformly at every turn (seeded); ``center``
    snaps the centre of the 1200 x 700 map to the nearest node of the given floor. The floor
    given is the ground truth's at that turn, as in the scoring. ``oracle`` answers the medoid
    of the consistent set after each turn, read from the facts of ``split``.
    """
    if name not in BASELINES:
        raise ValueError(f'baseline {name!r}: expected one of {", ".join(BASELINES)}')
    if name == 'oracle':
        from dialoc_ros.data.ceiling import oracle_predictions
        from dialoc_ros.data.facts import BenchmarkFacts

        if not split:
            raise ValueError('the oracle baseline needs the split, to read its facts')
        return oracle_predictions(dataset, episodes, BenchmarkFacts(dataset.root, split))
    rng = np.random.default_rng(seed)
    centre_xy = (MAP_WIDTH_PX / 2, MAP_HEIGHT_PX / 2)

    def pick(nodes: ScanNodes, floor: int) -> str:
        if name == 'random':
            return nodes.viewpoints[int(rng.choice(nodes.on_floor(floor)))]
        return snap_to_node(nodes, floor, centre_xy)

    out = {}
    for episode in episodes:
        nodes = dataset.scan_nodes(episode.scan)
        turn_floors, final_floor = _floors(episode, dataset, rng)
        turns = [pick(nodes, f) for f in turn_floors]
        final = turns[-1] if turns and turn_floors[-1] == final_floor else \
            pick(nodes, final_floor)
        out[episode.episode_id] = Prediction(final, turns)
    return out
