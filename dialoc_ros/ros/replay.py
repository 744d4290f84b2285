"""
Replay episode bags into the localizer node, in-process, and score what it says.

Lock-step (the default): for each bag, set ``/clock`` to the bag's time, reset the node, publish
the latched map, map image and waypoints (their recorded CDR bytes), then for each turn set the
clock, publish the turn and wait for the pose it causes. The node runs with ``use_sim_time``, so
its outputs carry bag time and two replays give the same bytes. The node's pose, pose with
covariance, hypotheses and belief grid (and with ``images`` its heatmap and overlay, which it
builds only for subscribers) are recorded into ``OUT/episode_<id>/`` (MCAP);
``OUT/results.json`` has, per episode and per turn, the predicted waypoint, the Euclidean error
to ``/ground_truth/pose``, the geodesic LE from the ``/episode`` record and the latency;
``OUT/strips/`` has the belief over the map after each turn.
:func:`play_realtime` instead publishes the bags with their own timing (and ``/clock``) onto
the live ROS graph, for a localizer, RViz or Foxglove running elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Sequence

from dialoc_ros.ros.bags import BagError, LATCHED, qos, read_bag, TOPIC_TYPES, typestore
from dialoc_ros.ros.spin import spin_until
import numpy as np

OUTPUT_TOPICS = {
    'pose': 'geometry_msgs/msg/PoseStamped',
    'pose_with_covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'hypotheses': 'geometry_msgs/msg/PoseArray', 'heatmap': 'sensor_msgs/msg/Image',
    'heatmap_overlay': 'sensor_msgs/msg/Image', 'belief_grid': 'nav_msgs/msg/OccupancyGrid',
}
IMAGE_OUTPUTS = ('heatmap', 'heatmap_overlay')
ACC_M = (0, 3, 5)


@dataclass
class EpisodeBag:
    """The messages of one episode bag, by role."""

    path: Path
    latched: list[tuple[str, str, int, bytes]]
    turns: list[tuple[int, bytes]]                 # (time ns, dialog CDR)
    ground_truth: list[tuple[float, float]]
    episode: dict[str, Any]
    waypoints: np.ndarray


def load_episode_bag(path: Path) -> EpisodeBag:
    """Read an episode bag written by ``dialoc bag convert`` and check its parts."""
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseArray, PoseStamped
    from std_msgs.msg import String

    latched, turns, truth, episode, waypoints = [], [], [], None, None
    for topic, msgtype, ns, raw in read_bag(path):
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
    return EpisodeBag(Path(path), latched, turns, truth, episode, waypoints)


@dataclass
class TurnResult:
    """What the node said after one turn, and how far off it was."""

    turn: int
    waypoint: str
    pose_xy: tuple[float, float]
    euclidean_error_m: float
    geodesic_le_m: float
    latency_ms: float


@dataclass
class Recorder:
    """Raw messages the node published: (topic, time ns, CDR bytes), in arrival order."""

    messages: list[tuple[str, int, bytes]] = field(default_factory=list)
    poses: int = 0


class _Graph:
    """A private context with the localizer node and a player node in one executor."""

    def __init__(self, checkpoint: str, domain_id: int, map_source: str, images: bool,
                 decode: str | None = None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        from dialoc_ros.ros.localizer_node import latched_qos, LocalizerNode

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = LocalizerNode(context=self.context, parameter_overrides=[
            Parameter('checkpoint', value=checkpoint), Parameter('use_sim_time', value=True),
            Parameter('map_source', value=map_source)]
            + ([Parameter('decode', value=decode)] if decode else []))
        self.player = rclpy.create_node('dialoc_bag_player', context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.player)
        self.clock_pub = self.player.create_publisher(Clock, '/clock', 10)
        self.Clock = Clock
        self.publishers: dict[str, Any] = {}
        self.recorder = Recorder()
        # The node builds its two full-resolution images only for subscribers: without
        # ``images`` the replay records the pose, hypotheses and belief grid, and is fast.
        self.outputs = {k: v for k, v in OUTPUT_TOPICS.items()
                        if images or k not in IMAGE_OUTPUTS}
        self.latched_qos = latched_qos
        self.turn_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.reset_client = self.player.create_client(Trigger, '/dialoc_localizer/reset')
        self.Trigger = Trigger
        self.now_ns = 0
        self._subscribe_outputs()

    def _subscribe_outputs(self) -> None:
        from importlib import import_module

        for name, msgtype in self.outputs.items():
            package, _, kind = msgtype.split('/')
            cls = getattr(import_module(f'{package}.msg'), kind)
            qos_profile = self.latched_qos() if name not in IMAGE_OUTPUTS \
                else self.turn_qos
            qos_profile.depth = 50

            def on_message(raw: bytes, topic: str = f'/dialoc_localizer/{name}') -> None:
                self.recorder.messages.append((topic, self.now_ns, raw))
                if topic.endswith('/pose'):
                    self.recorder.poses += 1
            self.player.create_subscription(cls, f'/dialoc_localizer/{name}', on_message,
                                            qos_profile, raw=True)

    def publisher(self, topic: str, msgtype: str):
        if topic not in self.publishers:
            from importlib import import_module

            package, _, kind = msgtype.split('/')
            cls = getattr(import_module(f'{package}.msg'), kind)
            qos_profile = self.latched_qos() if topic in LATCHED else self.turn_qos
            self.publishers[topic] = self.player.create_publisher(cls, topic, qos_profile)
        return self.publishers[topic]

    def spin_until(self, condition, timeout_s: float = 30.0) -> bool:
        return spin_until(self.executor, condition, timeout_s)

    def set_clock(self, ns: int) -> None:
        from builtin_interfaces.msg import Time

        self.now_ns = ns
        self.clock_pub.publish(self.Clock(clock=Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))
        if not self.spin_until(lambda: self.node.get_clock().now().nanoseconds == ns, 10.0):
            raise RuntimeError('the node did not follow /clock')

    def reset(self) -> None:
        if not self.reset_client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('the node offers no ~/reset service')
        future = self.reset_client.call_async(self.Trigger.Request())
        self.spin_until(future.done, 10.0)

    def close(self) -> None:
        self.node.destroy_node()
        self.player.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


def _play_episode(graph: _Graph, bag: EpisodeBag) -> list[TurnResult]:
    graph.recorder.messages.clear()
    start_ns = bag.latched[0][2] if bag.latched else bag.turns[0][0]
    graph.set_clock(start_ns)
    graph.reset()
    # An Image carries no scale: give the node the episode's, as a user would by parameter.
    from rclpy.parameter import Parameter

    graph.node.set_parameters([
        Parameter('map_image.resolution', value=1.0 / float(bag.episode['px_per_m'])),
        Parameter('map_image.origin', value=[0.0, 0.0, 0.0])])
    before = graph.node.maps_received
    # Wait for matching only on what the node listens to (with map_source 'image' it has no
    # /map subscription, and waiting for one cost the full timeout per bag).
    listened = {s.topic_name for s in graph.node.subscriptions}
    for topic, msgtype, _, raw in bag.latched:
        pub = graph.publisher(topic, msgtype)
        if topic in listened:
            graph.spin_until(lambda p=pub: p.get_subscription_count() > 0, 10.0)
        pub.publish(raw)
    expected_maps = sum(t in ('/map', '/map_image') and t in listened for t, *_ in bag.latched)
    if not graph.spin_until(lambda: graph.node.maps_received >= before + expected_maps, 30.0):
        raise RuntimeError(f'{bag.path}: the node did not take the map')
    graph.spin_until(lambda: graph.node.waypoints_received > 0, 5.0)
    dialog = graph.publisher('/dialog', 'std_msgs/msg/String')
    graph.spin_until(lambda: dialog.get_subscription_count() > 0, 10.0)
    results = []
    for t, (ns, raw) in enumerate(bag.turns):
        graph.set_clock(ns)
        poses_before = graph.recorder.poses
        sent = time.perf_counter()
        dialog.publish(raw)
        if not graph.spin_until(lambda: graph.recorder.poses > poses_before, 60.0):
            raise RuntimeError(f'{bag.path}: no pose after turn {t + 1}')
        latency_ms = (time.perf_counter() - sent) * 1000.0
        graph.spin_until(lambda: sum(1 for m in graph.recorder.messages if m[1] == ns)
                         >= len(graph.outputs), 5.0)
        results.append(_score_turn(graph, bag, t, latency_ms))
    return results


def _score_turn(graph: _Graph, bag: EpisodeBag, t: int, latency_ms: float) -> TurnResult:
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message

    raw = [r for topic, _, r in graph.recorder.messages if topic.endswith('/pose')][-1]
    p = deserialize_message(raw, PoseStamped).pose.position
    i = int(np.argmin(((bag.waypoints - [p.x, p.y]) ** 2).sum(1)))
    gx, gy = bag.ground_truth[t]
    return TurnResult(t + 1, bag.episode['waypoint_ids'][i], (round(p.x, 4), round(p.y, 4)),
                      round(math.hypot(p.x - gx, p.y - gy), 4),
                      float(bag.episode['geodesic_m'][t][i]), round(latency_ms, 2))


def _write_outputs(bag: EpisodeBag, messages: Sequence[tuple[str, int, bytes]], out: Path
                   ) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        recorded = {topic for topic, _, _ in messages}
        for name, msgtype in OUTPUT_TOPICS.items():
            topic = f'/dialoc_localizer/{name}'
            if topic not in recorded:
                continue
            connections[topic] = writer.add_connection(
                topic, msgtype, typestore=store,
                offered_qos_profiles=[qos(name not in IMAGE_OUTPUTS)])
        for topic, ns, raw in messages:
            writer.write(connections[topic], ns, raw)


def _write_strip(messages: Sequence[tuple[str, int, bytes]], path: Path,
                 map_rgb: np.ndarray) -> None:
    """One tile per turn: the node's overlay, or its belief grid drawn over ``map_rgb``."""
    from PIL import Image as PILImage
    from rclpy.serialization import deserialize_message

    from dialoc_ros.localizer.maps import overlay_rgb
    from dialoc_ros.ros.conversions import heatmap_from_belief_grid
    from nav_msgs.msg import OccupancyGrid
    from sensor_msgs.msg import Image

    overlays = [raw for topic, _, raw in messages if topic.endswith('/heatmap_overlay')]
    frames = []
    for raw in overlays:
        m = deserialize_message(raw, Image)
        frames.append(np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width, 3))
    if not overlays:
        for topic, _, raw in messages:
            if topic.endswith('/belief_grid'):
                heat = heatmap_from_belief_grid(deserialize_message(raw, OccupancyGrid))
                frames.append(overlay_rgb(map_rgb, heat))
    tiles = []
    for rgb in frames:
        scale = 360.0 / max(rgb.shape[1], 1)
        tiles.append(PILImage.fromarray(rgb).resize((360, max(1, int(rgb.shape[0] * scale)))))
    if tiles:
        size = (sum(t.width + 6 for t in tiles), max(t.height for t in tiles))
        strip = PILImage.new('RGB', size, (255, 255, 255))
        x = 0
        for tile in tiles:
            strip.paste(tile, (x, 0))
            x += tile.width + 6
        strip.save(path)


def summarize(episodes: dict[str, list[TurnResult]]) -> dict[str, Any]:
    """LE and Acc@0/3/5 per turn index and after the last turn of each episode."""
    def stats(values: list[float]) -> dict[str, Any]:
        v = np.asarray(values, dtype=float)
        return {'count': int(v.size), 'le_m': round(float(v.mean()), 4) if v.size else None,
                'acc_pct': {str(k): round(100.0 * float((v <= k).mean()), 4) if v.size else None
                            for k in ACC_M}}
    longest = max((len(r) for r in episodes.values()), default=0)
    per_turn = [{'turn': t + 1,
                 **stats([r[t].geodesic_le_m for r in episodes.values() if len(r) > t])}
                for t in range(longest)]
    latencies = [x.latency_ms for r in episodes.values() for x in r]
    return {'episodes': len(episodes), 'final': stats([r[-1].geodesic_le_m
                                                       for r in episodes.values() if r]),
            'per_turn': per_turn,
            'latency_ms': {'median': round(float(np.median(latencies)), 2) if latencies
                           else None}}


def format_summary(summary: dict[str, Any]) -> str:
    """Format the replay summary as a table."""
    lines = [f'{"":<14}{"n":>5}{"LE (m)":>9}' + ''.join(f'{"Acc@" + str(k):>8}' for k in ACC_M)]
    rows = [('final', summary['final'])] + [(f'after turn {r["turn"]}', r)
                                            for r in summary['per_turn']]
    for name, s in rows:
        if s['count']:
            lines.append(f'{name:<14}{s["count"]:>5}{s["le_m"]:9.2f}'
                         + ''.join(f'{s["acc_pct"][str(k)]:8.2f}' for k in ACC_M))
    lines.append(f'median latency, turn published to pose received: '
                 f'{summary["latency_ms"]["median"]} ms')
    return '\n'.join(lines)


def replay(bags: Sequence[Path | str], out: Path | str, checkpoint: str = 'default',
           domain_id: int | None = None, map_source: str = 'image',
           progress: bool = True, images: bool = False, decode: str | None = None
           ) -> dict[str, Any]:
    """
    Replay ``bags`` into a localizer node; write output bags, results and strips.

    ``decode`` is the node's rule from belief to pose (its default when None).

    ``map_source`` picks the node's map input when a bag has both: 'image' (the floor plan,
    the default) or 'grid' (the occupancy map); the graph runs on its own DDS domain.
    ``images`` also records the node's full-resolution heatmap and overlay images.
    """
    from tqdm import tqdm

    out = Path(out)
    loaded, errors = [], {}
    for path in (Path(b) for b in bags):                # a bad bag is reported, not fatal
        try:
            loaded.append(load_episode_bag(path))
        except BagError as e:
            errors[str(path)] = str(e)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'strips').mkdir(exist_ok=True)
    domain = domain_id if domain_id is not None else 100 + os.getpid() % 100
    graph = _Graph(str(checkpoint), domain, map_source, images, decode)
    results: dict[str, list[TurnResult]] = {}
    maps_used: dict[str, dict[str, Any]] = {}
    try:
        for bag in tqdm(loaded, desc='replay', unit='bag', disable=not progress):
            episode_id = str(bag.episode['episodeId'])
            turns = _play_episode(graph, bag)
            results[episode_id] = turns
            used = graph.node.session.map
            maps_used[episode_id] = {'cols': used.cols, 'rows': used.rows,
                                     'resolution_m': round(used.resolution_m, 9)}
            target = out / f'episode_{episode_id}'
            if target.exists():
                import shutil

                shutil.rmtree(target)
            _write_outputs(bag, graph.recorder.messages, target)
            _write_strip(graph.recorder.messages, out / 'strips' / f'episode_{episode_id}.png',
                         used.rgb)
    finally:
        graph.close()
    summary = summarize(results)
    payload = {'checkpoint': str(checkpoint), 'mode': 'lock-step', 'map_source': map_source,
               'images': images,
               'errors': errors,
               'summary': summary,
               'episodes': {k: {'bag': str(b.path), 'scan': b.episode['scanName'],
                                'map': maps_used[k], 'turns': [vars(x) for x in v]}
                            for (k, v), b in zip(results.items(), loaded)}}
    (out / 'results.json').write_text(json.dumps(payload, indent=1) + '\n', encoding='utf-8')
    return payload


def play_realtime(bags: Sequence[Path | str], rate: float = 1.0, clock_hz: float = 20.0,
                  wait_s: float = 5.0, progress: bool = True) -> int:
    """
    Publish episode bags onto the live ROS graph with their own timing; return messages sent.

    Topics keep their recorded names and offered QoS (latched ones transient_local);
    ``/clock`` ticks at ``clock_hz`` in bag time, so nodes with ``use_sim_time`` follow the
    bag. The domain is the environment's (``ROS_DOMAIN_ID``). Playing starts once something
    subscribes to ``/dialog``, or after ``wait_s`` seconds (discovery takes a moment). Before
    it leaves the graph it waits, again up to ``wait_s``, for subscribers to acknowledge the
    last messages.
    """
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.duration import Duration
    from rosgraph_msgs.msg import Clock

    from dialoc_ros.ros.localizer_node import latched_qos

    if rate <= 0:
        raise ValueError(f'--rate must be positive, got {rate}')
    loaded = [(Path(b), list(read_bag(b))) for b in bags]
    rclpy.init()
    node = rclpy.create_node('dialoc_bag_player')
    clock = node.create_publisher(Clock, '/clock', 10)
    publishers: dict[str, Any] = {}
    sent = 0
    offset_ns = 0                                   # episodes follow one another in bag time
    try:
        for _, messages in loaded:                  # publishers first, so discovery can start
            for topic, msgtype, _, _ in messages:
                if topic not in publishers:
                    from importlib import import_module

                    package, _, kind = msgtype.split('/')
                    cls = getattr(import_module(f'{package}.msg'), kind)
                    qos_profile = latched_qos() if topic in LATCHED else 10
                    publishers[topic] = node.create_publisher(cls, topic, qos_profile)
        deadline = time.monotonic() + wait_s
        dialog = publishers.get('/dialog')
        while time.monotonic() < deadline and (dialog is None
                                               or dialog.get_subscription_count() == 0):
            time.sleep(0.05)
        # Matching is seen here before the subscriber's side has always finished it (DDS
        # discovery is not symmetric): a moment more so that the first turn is not lost.
        time.sleep(0.5)
        for path, messages in loaded:
            if progress:
                print(f'playing {path} ({len(messages)} messages)', flush=True)
            start = messages[0][2]
            wall0 = time.perf_counter()
            for topic, msgtype, ns, raw in messages:
                due = (ns - start) / 1e9 / rate
                while True:
                    elapsed = time.perf_counter() - wall0
                    now_ns = offset_ns + start + int(min(elapsed, due) * rate * 1e9)
                    clock.publish(Clock(clock=Time(sec=now_ns // 10 ** 9,
                                                   nanosec=now_ns % 10 ** 9)))
                    if elapsed >= due:
                        break
                    time.sleep(min(1.0 / clock_hz, due - elapsed))
                publishers[topic].publish(raw)
                sent += 1
            offset_ns += messages[-1][2] - start + 2 * 10 ** 9
        # Publishing is asynchronous: leaving now could drop the last turn on its way out.
        # Reliable topics wait until every subscriber has acknowledged what was sent, all of
        # them within one wait_s.
        deadline = time.monotonic() + wait_s
        for topic, publisher in publishers.items():
            left_s = max(0.0, deadline - time.monotonic())
            if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left_s * 1e9))):
                print(f'warning: {topic}: not every subscriber acknowledged within {wait_s} s',
                      file=sys.stderr, flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return sent
