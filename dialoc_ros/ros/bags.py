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
WAY episodes as rosbag2 MCAP bags (metadata version 9, the Jazzy typestore), one per episode.

A bag holds, in this order: ``/map`` (the occupancy-style render as nav_msgs/OccupancyGrid),
``/map_image`` (the floor plan as rgb8 sensor_msgs/Image), ``/waypoints`` (the floor's
navigation nodes as geometry_msgs/PoseArray), ``/episode`` (std_msgs/String, JSON: ids, scale,
waypoint ids and the geodesic distances needed to score the episode without the dataset), then
per turn ``/dialog`` (std_msgs/String) and ``/ground_truth/pose`` (PoseStamped). The latched
topics are recorded with offered QoS reliable + transient_local so that ``ros2 bag play``
latches them. Geometry and occupancy codes are those of :mod:`dialoc_ros.data.geometry`
(pixel (x=col, y=row) of a W x H map at ``x = col / px_per_m``, ``y = (H - row) / px_per_m``
in frame ``map``). Times are fixed (a turn every ``TURN_PERIOD_NS``), so the same episode
gives the same bytes.

A building of several floors also carries every floor's map, latched, after ``/episode``:
``/floors/<floor>/map``, ``/floors/<floor>/map_image`` and ``/floors/<floor>/waypoints`` (the
same renders, each floor in its own geometry, ``<floor>`` from :func:`floor_name`), and its
``/episode`` record lists the floors with their scale, waypoint ids and the geodesic distances
from each turn's ground truth to every waypoint of every floor (across the stairs), for the
node's ``floors`` mode. A one-floor building's bag is as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import re
from typing import Any, Iterable, Iterator, Mapping, Sequence

from dialoc_ros.data.geometry import occupancy_values, pixels_to_map_m
from dialoc_ros.data.way import (
    Episode, map_style_kind, MAP_STYLES as WAY_MAP_STYLES, map_to_rgb, WayDataset)
import numpy as np

START_NS = 1_700_000_000 * 10 ** 9          # bag time of the first message
TURN_PERIOD_NS = 4 * 10 ** 9                # a turn every 4 s, like a spoken dialog
FIRST_TURN_NS = 2 * 10 ** 9
FRAME = 'map'
MAP_STYLES = WAY_MAP_STYLES + ('both',)      # what a bag records: one render or both
LATCHED = ('/map', '/map_image', '/waypoints', '/episode')
TOPIC_TYPES = {
    '/map': 'nav_msgs/msg/OccupancyGrid', '/map_image': 'sensor_msgs/msg/Image',
    '/waypoints': 'geometry_msgs/msg/PoseArray', '/episode': 'std_msgs/msg/String',
    '/dialog': 'std_msgs/msg/String', '/ground_truth/pose': 'geometry_msgs/msg/PoseStamped',
}
# Every floor's map of a building of several floors: /floors/<floor>/<kind>, latched.
FLOOR_TOPIC = re.compile(r'/floors/([A-Za-z][A-Za-z0-9_]*)/(map|map_image|waypoints)\Z')
FLOOR_TOPIC_TYPES = {'map': TOPIC_TYPES['/map'], 'map_image': TOPIC_TYPES['/map_image'],
                     'waypoints': TOPIC_TYPES['/waypoints']}


def floor_name(level: int) -> str:
    """Name a WAY floor as the node's ``floors`` do: ``floor0``, ``floor1``, ``floor_minus1``."""
    return f'floor{level}' if level >= 0 else f'floor_minus{-level}'


def floor_topic(name: str, kind: str) -> str:
    """Return the bag topic of one floor's ``map``, ``map_image`` or ``waypoints``."""
    return f'/floors/{name}/{kind}'


class BagError(ValueError):
    """A bag that cannot be read or is not an episode bag; the message names the file."""


def typestore():
    """Return the ROS 2 Jazzy typestore of rosbags."""
    from rosbags.typesys import get_typestore, Stores

    return get_typestore(Stores.ROS2_JAZZY)


def qos(latched: bool):
    """Offered QoS: reliable + transient_local depth 1 for latched topics, else volatile."""
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1 if latched else 50, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def message_class(msgtype: str):
    """Return the rclpy message class of ``pkg/msg/Name`` (e.g. ``std_msgs/msg/String``)."""
    from importlib import import_module

    package, kind, name = msgtype.split('/')
    try:
        return getattr(import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise BagError(f'message type {msgtype}: not installed here') from None


def write_bag(out: Path, topics: Mapping[str, tuple[str, bool]],
              messages: Iterable[tuple[str, int, bytes]]) -> Path:
    """
    Write an MCAP bag (metadata version 9) at ``out``, which must not exist.

    ``topics`` maps each topic to (message type, latched): latched ones are offered
    reliable + transient_local, the rest reliable + volatile. ``messages`` are (topic, time ns,
    CDR bytes); the topics that have messages get a connection, in the order of ``topics``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    messages = list(messages)
    recorded = {topic for topic, _, _ in messages}
    store = typestore()
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=store,
                                         offered_qos_profiles=[qos(latched)])
            for topic, (msgtype, latched) in topics.items() if topic in recorded}
        for topic, ns, raw in messages:
            writer.write(connections[topic], ns, raw)
    return out


class _Messages:
    """Builds rosbags message objects for one episode."""

    def __init__(self, store):
        self.store = store
        self.t = store.types

    def header(self, ns: int):
        stamp = self.t['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
        return self.t['std_msgs/msg/Header'](stamp=stamp, frame_id=FRAME)

    def pose(self, x: float, y: float):
        t = self.t
        return t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))

    def grid(self, ns: int, values: np.ndarray, resolution: float):
        t = self.t
        rows, cols = values.shape
        info = t['nav_msgs/msg/MapMetaData'](
            map_load_time=self.header(ns).stamp, resolution=float(resolution), width=cols,
            height=rows, origin=self.pose(0.0, 0.0))
        return t['nav_msgs/msg/OccupancyGrid'](header=self.header(ns), info=info,
                                               data=values[::-1].ravel().copy())

    def image(self, ns: int, rgb: np.ndarray):
        rows, cols, _ = rgb.shape
        return self.t['sensor_msgs/msg/Image'](
            header=self.header(ns), height=rows, width=cols, encoding='rgb8', is_bigendian=0,
            step=cols * 3, data=np.ascontiguousarray(rgb).ravel())

    def string(self, text: str):
        return self.t['std_msgs/msg/String'](data=text)


def episode_record(dataset: WayDataset, episode: Episode, viewpoints: Sequence[str]
                   ) -> dict[str, Any]:
    """Build the ``/episode`` JSON: what scoring the episode needs, without the dataset."""
    nodes = dataset.scan_nodes(episode.scan)
    index = [nodes.index[v] for v in viewpoints]
    turns = [episode.turn_location(t).viewpoint for t in range(episode.num_turns)]
    geodesic = [[round(float(nodes.geodesic_m[nodes.index[gt], j]), 3) for j in index]
                for gt in turns]
    return {'episodeId': episode.episode_id, 'scanName': episode.scan,
            'floor': episode.final.floor,
            'px_per_m': dataset.px_per_m(episode.scan, episode.final.floor),
            'waypoint_ids': list(viewpoints), 'turn_viewpoints': turns,
            'final_viewpoint': episode.final.viewpoint, 'num_turns': episode.num_turns,
            'geodesic_m': geodesic}


def write_episode_bag(dataset: WayDataset, episode: Episode, out: Path,
                      map_style: str = 'both') -> Path:
    """Write one episode as an MCAP bag folder ``out`` (which must not exist)."""
    if episode.final is None:
        raise BagError(f'episode {episode.episode_id} has no ground truth (test split): '
                       'bags need it for /ground_truth/pose and /episode')
    if map_style not in MAP_STYLES:
        raise ValueError(f'map style {map_style!r}: expected one of {", ".join(MAP_STYLES)}')
    store = typestore()
    m = _Messages(store)
    floor = episode.final.floor
    px_per_m = dataset.px_per_m(episode.scan, floor)
    nodes = dataset.scan_nodes(episode.scan)
    t0 = START_NS
    # 'both': the clean occupancy map and the floor plan; an occupancy style goes on /map as
    # an OccupancyGrid, a floor-plan style on /map_image.
    styles = ('occupancy', 'floorplan') if map_style == 'both' else (map_style,)
    messages, height, on_floor = _floor_messages(dataset, episode.scan, floor, styles, m, t0,
                                                 {k: f'/{k}' for k in FLOOR_TOPIC_TYPES})
    viewpoints = [nodes.viewpoints[i] for i in on_floor]

    def to_map(pixel_xy) -> tuple[float, float]:
        x, y = pixels_to_map_m(pixel_xy, height, px_per_m)[0]
        return float(x), float(y)

    record = episode_record(dataset, episode, viewpoints)
    levels = sorted(dataset.floors(episode.scan))
    floor_messages: list[tuple[str, int, Any]] = []
    if len(levels) > 1:                           # a building: every floor's map as well
        record['floor_name'] = floor_name(floor)
        record['floors'] = []
        for level in levels:
            name = floor_name(level)
            more, _, indices = _floor_messages(
                dataset, episode.scan, level, styles, m, t0,
                {k: floor_topic(name, k) for k in FLOOR_TOPIC_TYPES})
            floor_messages += more
            record['floors'].append(_floor_record(dataset, episode, nodes, level, indices))
    messages.append(('/episode', t0, m.string(json.dumps(record, sort_keys=True))))
    messages += floor_messages
    for t, text in enumerate(episode.turn_texts()):
        ns = t0 + FIRST_TURN_NS + t * TURN_PERIOD_NS
        messages.append(('/dialog', ns, m.string(text)))
        location = episode.turn_location(t)
        messages.append(('/ground_truth/pose', ns, store.types['geometry_msgs/msg/PoseStamped'](
            header=m.header(ns), pose=m.pose(*to_map(location.pixel_xy)))))
    types = {t: (TOPIC_TYPES[t], t in LATCHED) for t in TOPIC_TYPES}
    types.update({topic: (FLOOR_TOPIC_TYPES[FLOOR_TOPIC.match(topic).group(2)], True)
                  for topic, _, _ in floor_messages})
    return write_bag(out, types, ((topic, ns, store.serialize_cdr(msg, types[topic][0]))
                                  for topic, ns, msg in messages))


def _floor_messages(dataset: WayDataset, scan: str, floor: int, styles: Sequence[str],
                    m: _Messages, t0: int, topics: Mapping[str, str]
                    ) -> tuple[list[tuple[str, int, Any]], int, np.ndarray]:
    """Return one floor's map, map image and waypoints messages, its height and node ids."""
    px_per_m = dataset.px_per_m(scan, floor)
    nodes = dataset.scan_nodes(scan)
    on_floor = nodes.on_floor(floor)
    height = None
    messages: list[tuple[str, int, Any]] = []
    for style in (s for s in styles if map_style_kind(s) == 'occupancy'):
        grey = dataset.load_map(scan, floor, style)
        height = grey.shape[0]
        messages.append((topics['map'], t0, m.grid(t0, occupancy_values(grey),
                                                   1.0 / px_per_m)))
    for style in (s for s in styles if map_style_kind(s) == 'floorplan'):
        rgb = map_to_rgb(dataset.load_map(scan, floor, style))
        height = rgb.shape[0]
        messages.append((topics['map_image'], t0, m.image(t0, rgb)))
    poses = []
    for i in on_floor:
        x, y = pixels_to_map_m(nodes.pixels_xy[i], height, px_per_m)[0]
        poses.append(m.pose(float(x), float(y)))
    messages.append((topics['waypoints'], t0, m.store.types['geometry_msgs/msg/PoseArray'](
        header=m.header(t0), poses=poses)))
    return messages, height, on_floor


def _floor_record(dataset: WayDataset, episode: Episode, nodes, level: int,
                  indices: np.ndarray) -> dict[str, Any]:
    """Describe one floor for ``/episode``: name, level, scale, waypoints, geodesic rows."""
    turns = [nodes.index[episode.turn_location(t).viewpoint] for t in range(episode.num_turns)]
    geodesic = [[round(float(d), 3) if math.isfinite(d) else None
                 for d in nodes.geodesic_m[gt, indices]] for gt in turns]
    return {'name': floor_name(level), 'level': int(level),
            'px_per_m': dataset.px_per_m(episode.scan, level),
            'waypoint_ids': [nodes.viewpoints[i] for i in indices], 'geodesic_m': geodesic}


def convert(data: Path | str, split: str, out: Path | str, limit: int = 0,
            map_style: str = 'both', episode_ids: Sequence[str] = (),
            progress: bool = True) -> list[Path]:
    """Write one bag per episode of ``split`` (or of ``episode_ids``) as ``out/episode_<id>``."""
    from tqdm import tqdm

    dataset = WayDataset(data)
    episodes = dataset.episodes(split)
    if episode_ids:
        by_id = {e.episode_id: e for e in episodes}
        missing = [i for i in episode_ids if i not in by_id]
        if missing:
            raise BagError(f'episodes {", ".join(missing)} are not in {split}')
        episodes = [by_id[i] for i in episode_ids]
    if limit:
        episodes = episodes[:limit]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for e in tqdm(episodes, desc='bags', unit='bag', disable=not progress):
        path = out / f'episode_{e.episode_id}'
        if path.exists():
            raise BagError(f'{path} exists already; choose an empty --out')
        paths.append(write_episode_bag(dataset, e, path, map_style))
    return paths


def read_bag(path: Path | str) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield (topic, msgtype, time ns, CDR bytes) of a rosbag2 bag in time order."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: bag not found')
    try:
        with Reader(path) as reader:
            for connection, ns, raw in reader.messages():
                yield connection.topic, connection.msgtype, ns, bytes(raw)
    except (ReaderError, ValueError, KeyError, OSError) as e:
        raise BagError(f'{path}: not a readable rosbag2 bag ({e})') from None


@dataclass
class EpisodeBag:
    """The messages of one episode bag, by role."""

    path: Path
    latched: list[tuple[str, str, int, bytes]]       # (topic, type, time ns, CDR), in order
    turns: list[tuple[int, bytes]]                   # (time ns, dialog CDR)
    ground_truth: list[tuple[float, float]]          # map frame, metres, one per turn
    episode: dict[str, Any]                          # the /episode record
    waypoints: np.ndarray                            # [N, 2] map frame, metres
    # A building of several floors: every floor's latched maps and waypoints, in order.
    floor_maps: list[tuple[str, str, int, bytes]] = field(default_factory=list)

    @property
    def floors(self) -> list[str]:
        """Return the building's floor names, lowest first ([] for a one-floor bag)."""
        return [f['name'] for f in self.episode.get('floors', [])]

    def floor_waypoints(self, name: str) -> np.ndarray:
        """Return one floor's waypoints ([N, 2] its map frame, metres)."""
        from rclpy.serialization import deserialize_message
        from geometry_msgs.msg import PoseArray

        raw = next(r for t, _, _, r in self.floor_maps if t == floor_topic(name, 'waypoints'))
        msg = deserialize_message(raw, PoseArray)
        return np.array([[q.position.x, q.position.y] for q in msg.poses]).reshape(-1, 2)

    def turn_texts(self) -> list[str]:
        """Return the text of each turn (the locator's question and the observer's answer)."""
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import String

        return [deserialize_message(raw, String).data for _, raw in self.turns]


def load_episode_bag(path: Path | str) -> EpisodeBag:
    """Read an episode bag written by ``dialoc bag convert`` and check its parts."""
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseArray, PoseStamped
    from std_msgs.msg import String

    latched, turns, truth, episode, waypoints = [], [], [], None, None
    floor_maps = []
    for topic, msgtype, ns, raw in read_bag(path):
        floor = FLOOR_TOPIC.match(topic)
        if floor:
            if msgtype != FLOOR_TOPIC_TYPES[floor.group(2)]:
                raise BagError(f'{path}: {topic} has type {msgtype}, expected '
                               f'{FLOOR_TOPIC_TYPES[floor.group(2)]}')
            floor_maps.append((topic, msgtype, ns, raw))
            continue
        expected = TOPIC_TYPES.get(topic)
        if expected is not None and msgtype != expected:
            raise BagError(f'{path}: {topic} has type {msgtype}, expected {expected}')
        if expected is None and msgtype not in TOPIC_TYPES.values():
            raise BagError(f'{path}: unknown message type {msgtype} on {topic}')
        if topic in LATCHED:
            latched.append((topic, msgtype, ns, raw))
            if topic == '/episode':
                try:
                    episode = json.loads(deserialize_message(raw, String).data)
                except (json.JSONDecodeError, ValueError) as e:
                    raise BagError(f'{path}: /episode is not valid JSON ({e})') from None
            if topic == '/waypoints':
                msg = deserialize_message(raw, PoseArray)
                waypoints = np.array([[p.position.x, p.position.y] for p in msg.poses])
        elif topic == '/dialog':
            turns.append((ns, raw))
        elif topic == '/ground_truth/pose':
            p = deserialize_message(raw, PoseStamped).pose.position
            truth.append((p.x, p.y))
    missing = [name for name, ok in (('/dialog', turns), ('/episode', episode is not None),
                                     ('/waypoints', waypoints is not None),
                                     ('/map or /map_image',
                                      any(t in ('/map', '/map_image') for t, *_ in latched)))
               if not ok]
    if missing:
        raise BagError(f'{path}: not an episode bag, missing {", ".join(missing)}')
    if len(truth) != len(turns) or len(episode.get('geodesic_m', [])) != len(turns):
        raise BagError(f'{path}: {len(turns)} turns but {len(truth)} ground-truth poses and '
                       f'{len(episode.get("geodesic_m", []))} geodesic rows')
    bag = EpisodeBag(Path(path), latched, turns, truth, episode, waypoints, floor_maps)
    recorded = {t for t, *_ in floor_maps}
    for name in bag.floors:
        if floor_topic(name, 'waypoints') not in recorded or not recorded & {
                floor_topic(name, 'map'), floor_topic(name, 'map_image')}:
            raise BagError(f'{path}: /episode lists floor {name} but the bag has not its map '
                           f'and waypoints ({floor_topic(name, "map")}, '
                           f'{floor_topic(name, "waypoints")})')
    return bag
