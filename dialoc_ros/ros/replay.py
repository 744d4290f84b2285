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
Replay episode bags into the localizer node, in-process, and score what it says.

Lock-step (the default, :mod:`dialoc_ros.ros.lockstep`): each bag's map, waypoints and turns
go into the node on bag time, one turn at a time, and what it publishes is recorded. Then, per
bag: the node's pose, pose with covariance, hypotheses and belief grid (and with ``images`` its
heatmap and overlay, which it builds only for subscribers) go into ``OUT/episode_<id>/`` (MCAP);
``OUT/strips/`` gets the belief over the map after each turn with the ground truth and the
turn's text (:mod:`dialoc_ros.ros.replay_outputs`); ``OUT/results.json`` has, per episode and
per turn, the predicted waypoint, the Euclidean error to ``/ground_truth/pose``, the geodesic LE
from the ``/episode`` record and the latency, and the summary scored as ``dialoc score`` does
(:mod:`dialoc_ros.ros.replay_results`).
:func:`play_realtime` (:mod:`dialoc_ros.ros.play`) instead publishes the bags with their own
timing (and ``/clock``) onto the live ROS graph.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
from typing import Any, Sequence

from dialoc_ros.ros.bags import BagError, EpisodeBag, load_episode_bag
from dialoc_ros.ros.lockstep import IMAGE_OUTPUTS, LockstepGraph, OUTPUT_TOPICS, play_episode
from dialoc_ros.ros.play import play_realtime
from dialoc_ros.ros.replay_outputs import write_outputs, write_strip
from dialoc_ros.ros.replay_results import format_summary, score_turns, summarize, TurnResult

__all__ = ['EpisodeBag', 'format_summary', 'IMAGE_OUTPUTS', 'load_episode_bag', 'OUTPUT_TOPICS',
           'play_realtime', 'replay', 'summarize', 'TurnResult']


def replay(bags: Sequence[Path | str], out: Path | str, checkpoint: str = 'default',
           domain_id: int | None = None, map_source: str = 'image',
           progress: bool = True, images: bool = False, decode: str | None = None
           ) -> dict[str, Any]:
    """
    Replay ``bags`` into a localizer node; write output bags, results and strips.

    ``decode`` is the node's rule from belief to pose (its default when None).

    ``map_source`` picks the node's map input when a bag has both: 'image' (the floor plan,
    the default) or 'grid' (the occupancy map); the graph runs on its own DDS domain.
    ``images`` also records the node's full-resolution heatmap and overlay images. A bag that
    cannot be read is reported under ``errors`` and the others are replayed.
    """
    from tqdm import tqdm

    out = Path(out)
    loaded, errors = [], {}
    for path in (Path(b) for b in bags):
        try:
            loaded.append(load_episode_bag(path))
        except BagError as e:
            errors[str(path)] = str(e)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'strips').mkdir(exist_ok=True)
    domain = domain_id if domain_id is not None else 100 + os.getpid() % 100
    graph = LockstepGraph(str(checkpoint), domain, map_source, images,
                          {'decode': decode} if decode else None)
    results: dict[str, list[TurnResult]] = {}
    maps_used: dict[str, dict[str, Any]] = {}
    try:
        for bag in tqdm(loaded, desc='replay', unit='bag', disable=not progress):
            episode_id = str(bag.episode['episodeId'])
            latencies = play_episode(graph, bag)
            messages = list(graph.recorder.messages)
            turns = score_turns(bag, messages, latencies)
            results[episode_id] = turns
            used = graph.node.session.map
            maps_used[episode_id] = {'cols': used.cols, 'rows': used.rows,
                                     'resolution_m': round(used.resolution_m, 9)}
            target = out / f'episode_{episode_id}'
            if target.exists():
                shutil.rmtree(target)
            write_outputs(messages, target)
            write_strip(messages, out / 'strips' / f'episode_{episode_id}.png', used,
                        bag.ground_truth, bag.turn_texts(), turns)
    finally:
        graph.close()
    payload = {'checkpoint': str(checkpoint), 'mode': 'lock-step', 'map_source': map_source,
               'images': images,
               'errors': errors,
               'summary': summarize(results),
               'episodes': {k: {'bag': str(b.path), 'scan': b.episode['scanName'],
                                'map': maps_used[k], 'turns': [vars(x) for x in v]}
                            for (k, v), b in zip(results.items(), loaded)}}
    (out / 'results.json').write_text(json.dumps(payload, indent=1) + '\n', encoding='utf-8')
    return payload
