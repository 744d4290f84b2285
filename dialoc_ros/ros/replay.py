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

With ``floors`` a bag of a building of several floors goes into a node started on every floor
(its ``floors`` parameters from the bag's ``/episode`` record, one node per bag): every floor's
map and waypoints, then the turns; the output bag also holds ``~/floor`` and each floor's
``~/<floor>/belief_grid`` and ``~/<floor>/hypotheses``, and each turn is scored on the floor the
node picked, with the geodesic distance across floors (Graph_LED's all-floors setting).
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import shutil
from typing import Any, Sequence

from dialoc_ros.ros.bags import (
    BagError, EpisodeBag, floor_topic, load_episode_bag, message_class, write_bag)
from dialoc_ros.ros.lockstep import (
    IMAGE_OUTPUTS, LockstepGraph, NODE, OUTPUT_TOPICS, play_episode, play_turns)
from dialoc_ros.ros.play import play_realtime
from dialoc_ros.ros.replay_outputs import write_outputs, write_strip
from dialoc_ros.ros.replay_results import format_summary, score_turns, summarize, TurnResult

__all__ = ['EpisodeBag', 'format_summary', 'IMAGE_OUTPUTS', 'load_episode_bag', 'OUTPUT_TOPICS',
           'play_realtime', 'replay', 'summarize', 'TurnResult']


def replay(bags: Sequence[Path | str], out: Path | str, checkpoint: str = 'default',
           domain_id: int | None = None, map_source: str = 'image',
           progress: bool = True, images: bool = False, decode: str | None = None,
           floors: bool = False) -> dict[str, Any]:
    """
    Replay ``bags`` into a localizer node; write output bags, results and strips.

    ``decode`` is the node's rule from belief to pose (its default when None). With
    ``floors`` the bags of buildings of several floors are replayed on every floor
    (:func:`replay_floors`); the others as without.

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
    if floors:
        return replay_floors(loaded, errors, out, checkpoint, domain, map_source, progress,
                             images, decode)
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


# -- a building's every floor ------------------------------------------------------------------


@dataclass
class FloorTurnResult(TurnResult):
    """A turn's result with the floor the node picked (LE across floors; inf if unknown)."""

    floor: str


def floor_parameters(bag: EpisodeBag, map_source: str) -> dict[str, Any]:
    """Return the node's ``floors`` parameters for ``bag``'s building (topics of the bag)."""
    recorded = {t for t, *_ in bag.floor_maps}
    params: dict[str, Any] = {'floors': bag.floors}
    for f in bag.episode['floors']:
        name = f['name']
        image = floor_topic(name, 'map_image')
        if image in recorded and (map_source == 'image' or
                                  floor_topic(name, 'map') not in recorded):
            params[f'floors.{name}.map_image_topic'] = image
            params[f'floors.{name}.resolution'] = 1.0 / float(f['px_per_m'])
        else:
            params[f'floors.{name}.map_topic'] = floor_topic(name, 'map')
        params[f'floors.{name}.waypoints_topic'] = floor_topic(name, 'waypoints')
        params[f'floors.{name}.level'] = int(f['level'])
    return params


def _floor_outputs(bag: EpisodeBag) -> dict[str, tuple[str, bool]]:
    """Return the outputs recorded beside ``OUTPUT_TOPICS`` in floors mode: (type, latched)."""
    outputs = {f'{NODE}/floor': ('std_msgs/msg/String', True)}
    for name in bag.floors:
        outputs[f'{NODE}/{name}/belief_grid'] = (OUTPUT_TOPICS['belief_grid'], True)
        outputs[f'{NODE}/{name}/hypotheses'] = (OUTPUT_TOPICS['hypotheses'], True)
    return outputs


def play_floor_episode(graph: LockstepGraph, bag: EpisodeBag,
                       extra: dict[str, tuple[str, bool]]) -> list[float]:
    """
    Play one building's bag into a node started on its floors, turn by turn, in lock-step.

    Every floor's map and waypoints go in first, and each turn waits for the node's pose and
    for all its outputs (``graph.outputs`` and ``extra``), so two runs record the same.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    graph.recorder.messages.clear()
    subscribed = {s.topic_name for s in graph.player.subscriptions}
    for topic, (msgtype, latched) in extra.items():
        if topic in subscribed:                  # a second episode on the same graph
            continue

        def on_message(raw: bytes, name: str = topic) -> None:
            graph.recorder.messages.append((name, graph.now_ns, raw))
        qos = graph.latched_qos() if latched else QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE)
        qos.depth = 50
        graph.player.create_subscription(message_class(msgtype), topic, on_message, qos,
                                         raw=True)
    graph.set_clock(bag.latched[0][2] if bag.latched else bag.turns[0][0])
    graph.reset()
    listened = {s.topic_name for s in graph.node.subscriptions}
    maps, waypoints = graph.node.maps_received, graph.node.waypoints_received
    sent_maps = sent_waypoints = 0
    for topic, msgtype, _, raw in bag.floor_maps:
        if topic not in listened:
            continue
        pub = graph.publishers.get(topic)
        if pub is None:                          # latched: the node subscribes transient_local
            pub = graph.publishers[topic] = graph.player.create_publisher(
                message_class(msgtype), topic, graph.latched_qos())
        graph.spin_until(lambda p=pub: p.get_subscription_count() > 0, 10.0)
        pub.publish(raw)
        if topic.endswith('/waypoints'):
            sent_waypoints += 1
        else:
            sent_maps += 1
    if not graph.spin_until(lambda: graph.node.maps_received >= maps + sent_maps and
                            graph.node.waypoints_received >= waypoints + sent_waypoints, 30.0):
        raise RuntimeError(f"{bag.path}: the node did not take every floor's map")
    return play_turns(graph, bag, len(graph.outputs) + len(extra), 10.0)


def score_floor_turns(bag: EpisodeBag, messages: Sequence[tuple[str, int, bytes]],
                      latencies_ms: Sequence[float]) -> list[FloorTurnResult]:
    """Score each turn's pose on the floor the node picked, by the geodesic across floors."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message
    import numpy as np
    from std_msgs.msg import String

    floors = {f['name']: f for f in bag.episode['floors']}
    waypoints = {name: bag.floor_waypoints(name) for name in floors}
    results = []
    for t, ((ns, _), latency_ms) in enumerate(zip(bag.turns, latencies_ms)):
        at = [(topic, raw) for topic, when, raw in messages if when == ns]
        floor = deserialize_message([r for topic, r in at if topic == f'{NODE}/floor'][-1],
                                    String).data
        p = deserialize_message([r for topic, r in at if topic == f'{NODE}/pose'][-1],
                                PoseStamped).pose.position
        i = int(np.argmin(((waypoints[floor] - [p.x, p.y]) ** 2).sum(1)))
        geodesic = floors[floor]['geodesic_m'][t][i]
        gx, gy = bag.ground_truth[t]
        same = floor == bag.episode['floor_name']
        results.append(FloorTurnResult(
            t + 1, floors[floor]['waypoint_ids'][i], (round(p.x, 4), round(p.y, 4)),
            round(math.hypot(p.x - gx, p.y - gy), 4) if same else math.inf,
            math.inf if geodesic is None else float(geodesic), round(latency_ms, 2), floor))
    return results


def replay_floors(loaded: Sequence[EpisodeBag], errors: dict[str, str], out: Path,
                  checkpoint: str, domain: int, map_source: str, progress: bool,
                  images: bool, decode: str | None) -> dict[str, Any]:
    """Replay ``loaded`` on every floor of their buildings (one node per bag); see replay."""
    from tqdm import tqdm

    results: dict[str, list[TurnResult]] = {}
    floors_of: dict[str, dict[str, Any]] = {}
    for bag in tqdm(loaded, desc='replay', unit='bag', disable=not progress):
        episode_id = str(bag.episode['episodeId'])
        params = dict(floor_parameters(bag, map_source) if bag.floors else {},
                      **({'decode': decode} if decode else {}))
        graph = LockstepGraph(str(checkpoint), domain, map_source, images, params)
        try:
            if bag.floors:
                extra = _floor_outputs(bag)
                latencies = play_floor_episode(graph, bag, extra)
                messages = sorted(graph.recorder.messages, key=lambda m: (m[1], m[0]))
                turns: list[TurnResult] = score_floor_turns(bag, messages, latencies)
                floors_of[episode_id] = {'floors': bag.floors,
                                         'floor': bag.episode['floor_name'],
                                         'picked': [x.floor for x in turns]}
            else:
                extra = {}
                latencies = play_episode(graph, bag)
                messages = list(graph.recorder.messages)
                turns = score_turns(bag, messages, latencies)
        finally:
            graph.close()
        results[episode_id] = turns
        target = out / f'episode_{episode_id}'
        if target.exists():
            shutil.rmtree(target)
        topics = {f'{NODE}/{name}': (msgtype, name not in IMAGE_OUTPUTS)
                  for name, msgtype in OUTPUT_TOPICS.items()}
        write_bag(target, {**topics, **extra}, messages)
    several = list(floors_of.values())
    right = [v['picked'][-1] == v['floor'] for v in several if v['picked']]
    payload = {'checkpoint': str(checkpoint), 'mode': 'lock-step', 'map_source': map_source,
               'images': images, 'floors': 'all', 'errors': errors,
               'summary': {**summarize(results), 'floors': {
                   'episodes_with_floors': len(several),
                   'final_floor_right_pct': round(100.0 * sum(right) / len(right), 2)
                   if right else None}},
               'episodes': {k: {'bag': str(b.path), 'scan': b.episode['scanName'],
                                **floors_of.get(k, {}), 'turns': [vars(x) for x in v]}
                            for (k, v), b in zip(results.items(), loaded)}}
    (out / 'results.json').write_text(json.dumps(payload, indent=1) + '\n', encoding='utf-8')
    return payload
