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
The localizer node and a player node in one private context, driven in lock-step.

For each episode bag: set ``/clock`` to the bag's time, reset the node, publish the latched
map, map image and waypoints (their recorded CDR bytes), then for each turn set the clock,
publish the turn and wait for the pose it causes. The node runs with ``use_sim_time``, so its
outputs carry bag time and two runs give the same bytes. What the node publishes on
``OUTPUT_TOPICS`` is recorded as (topic, time ns, CDR bytes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Any, Callable, Mapping

from dialoc_ros.ros.bags import EpisodeBag, LATCHED, message_class
from dialoc_ros.ros.spin import spin_until

NODE = '/dialoc_localizer'
OUTPUT_TOPICS = {
    'pose': 'geometry_msgs/msg/PoseStamped',
    'pose_with_covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'hypotheses': 'geometry_msgs/msg/PoseArray', 'heatmap': 'sensor_msgs/msg/Image',
    'heatmap_overlay': 'sensor_msgs/msg/Image', 'belief_grid': 'nav_msgs/msg/OccupancyGrid',
}
IMAGE_OUTPUTS = ('heatmap', 'heatmap_overlay')


@dataclass
class Recorder:
    """Raw messages the node published: (topic, time ns, CDR bytes), in arrival order."""

    messages: list[tuple[str, int, bytes]] = field(default_factory=list)
    poses: int = 0


class LockstepGraph:
    """
    A private context with the localizer node and a player node in one executor.

    ``parameters`` are given to the node beside the checkpoint, ``use_sim_time`` and
    ``map_source``. Without ``images`` the node's two full-resolution images are not
    subscribed to (it builds them only for subscribers), which keeps the replay fast.
    """

    def __init__(self, checkpoint: str, domain_id: int, map_source: str, images: bool,
                 parameters: Mapping[str, Any] | None = None):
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
        overrides = {'checkpoint': checkpoint, 'use_sim_time': True, 'map_source': map_source,
                     **(parameters or {})}
        self.node = LocalizerNode(context=self.context, parameter_overrides=[
            Parameter(name, value=value) for name, value in overrides.items()])
        self.player = rclpy.create_node('dialoc_bag_player', context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.player)
        self.clock_pub = self.player.create_publisher(Clock, '/clock', 10)
        self.Clock = Clock
        self.publishers: dict[str, Any] = {}
        self.recorder = Recorder()
        self.outputs = {k: v for k, v in OUTPUT_TOPICS.items()
                        if images or k not in IMAGE_OUTPUTS}
        self.latched_qos = latched_qos
        self.turn_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.reset_client = self.player.create_client(Trigger, f'{NODE}/reset')
        self.Trigger = Trigger
        self.now_ns = 0
        self._subscribe_outputs()

    def _subscribe_outputs(self) -> None:
        for name, msgtype in self.outputs.items():
            qos_profile = self.latched_qos() if name not in IMAGE_OUTPUTS else self.turn_qos
            qos_profile.depth = 50

            def on_message(raw: bytes, topic: str = f'{NODE}/{name}') -> None:
                self.recorder.messages.append((topic, self.now_ns, raw))
                if topic.endswith('/pose'):
                    self.recorder.poses += 1
            self.player.create_subscription(message_class(msgtype), f'{NODE}/{name}',
                                            on_message, qos_profile, raw=True)

    def publisher(self, topic: str, msgtype: str):
        """Return the player's publisher of ``topic`` (latched QoS for the latched topics)."""
        if topic not in self.publishers:
            qos_profile = self.latched_qos() if topic in LATCHED else self.turn_qos
            self.publishers[topic] = self.player.create_publisher(
                message_class(msgtype), topic, qos_profile)
        return self.publishers[topic]

    def spin_until(self, condition: Callable[[], bool], timeout_s: float = 30.0) -> bool:
        """Spin the executor until ``condition()`` holds; False after ``timeout_s``."""
        return spin_until(self.executor, condition, timeout_s)

    def set_clock(self, ns: int) -> None:
        """Publish ``/clock`` at ``ns`` and wait until the node's clock reads it."""
        from builtin_interfaces.msg import Time

        self.now_ns = ns
        self.clock_pub.publish(self.Clock(clock=Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))
        if not self.spin_until(lambda: self.node.get_clock().now().nanoseconds == ns, 10.0):
            raise RuntimeError('the node did not follow /clock')

    def reset(self) -> None:
        """Call the node's ``~/reset``."""
        if not self.reset_client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('the node offers no ~/reset service')
        future = self.reset_client.call_async(self.Trigger.Request())
        self.spin_until(future.done, 10.0)

    def close(self) -> None:
        """Destroy both nodes and shut the private context down."""
        self.node.destroy_node()
        self.player.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


def play_episode(graph: LockstepGraph, bag: EpisodeBag) -> list[float]:
    """
    Play one episode bag into the node, turn by turn; return each turn's latency (ms).

    ``graph.recorder.messages`` holds what the node published during the episode.
    """
    from rclpy.parameter import Parameter

    graph.recorder.messages.clear()
    start_ns = bag.latched[0][2] if bag.latched else bag.turns[0][0]
    graph.set_clock(start_ns)
    graph.reset()
    # An Image carries no scale: give the node the episode's, as a user would by parameter.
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
    return play_turns(graph, bag, len(graph.outputs), 5.0)


def play_turns(graph: LockstepGraph, bag: EpisodeBag, expected: int, settle_s: float
               ) -> list[float]:
    """
    Publish the bag's turns on bag time, each once the last one's outputs are in.

    After a turn's pose it waits up to ``settle_s`` for ``expected`` messages stamped with the
    turn's time. Returns each turn's latency, publication to pose, in ms.
    """
    dialog = graph.publisher('/dialog', 'std_msgs/msg/String')
    graph.spin_until(lambda: dialog.get_subscription_count() > 0, 10.0)
    latencies = []
    for t, (ns, raw) in enumerate(bag.turns):
        graph.set_clock(ns)
        poses_before = graph.recorder.poses
        sent = time.perf_counter()
        dialog.publish(raw)
        if not graph.spin_until(lambda: graph.recorder.poses > poses_before, 60.0):
            raise RuntimeError(f'{bag.path}: no pose after turn {t + 1}')
        latencies.append((time.perf_counter() - sent) * 1000.0)
        graph.spin_until(lambda: sum(1 for m in graph.recorder.messages if m[1] == ns)
                         >= expected, settle_s)
    return latencies
