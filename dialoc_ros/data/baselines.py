"""Chance-level baselines: a random node and the node nearest the map centre (floor given)."""

from __future__ import annotations

from typing import Sequence

from dialoc_ros.data.scoring import Prediction, snap_to_node
from dialoc_ros.data.way import Episode, MAP_HEIGHT_PX, MAP_WIDTH_PX, WayDataset
import numpy as np

BASELINES = ('random', 'center')


def _floor_of(episode: Episode, dataset: WayDataset, rng: np.random.Generator) -> int:
    # Scoring assumes the floor is given; the test split has no ground truth, so a floor is drawn.
    if episode.final is not None:
        return episode.final.floor
    floors = [f for f in dataset.floors(episode.scan)
              if dataset.scan_nodes(episode.scan).on_floor(f).size]
    return int(rng.choice(floors))


def baseline_predictions(dataset: WayDataset, episodes: Sequence[Episode], name: str,
                         seed: int = 0) -> dict[str, Prediction]:
    """
    Predictions of baseline ``name`` (random or center), one viewpoint per turn as well.

    ``random`` draws a node of the episode's floor uniformly at every turn (seeded);
    ``center`` snaps the centre of the 1200 x 700 map to the nearest node of the floor.
    """
    if name not in BASELINES:
        raise ValueError(f'baseline {name!r}: expected one of {", ".join(BASELINES)}')
    rng = np.random.default_rng(seed)
    out = {}
    for episode in episodes:
        nodes = dataset.scan_nodes(episode.scan)
        floor = _floor_of(episode, dataset, rng)
        turns = max(episode.num_turns, 1)
        if name == 'random':
            choice = rng.choice(nodes.on_floor(floor), size=turns)
            vps = [nodes.viewpoints[int(i)] for i in choice]
        else:
            vps = [snap_to_node(nodes, floor, (MAP_WIDTH_PX / 2, MAP_HEIGHT_PX / 2))] * turns
        out[episode.episode_id] = Prediction(vps[-1], vps[:episode.num_turns])
    return out
