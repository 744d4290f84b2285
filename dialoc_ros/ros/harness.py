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
The localizer node in its own process and a driver node that talks to it, for soak and bench.

The node runs as ``python -m dialoc_ros.ros.localizer_node`` (what ``ros2 run dialoc_ros
localizer`` starts) on a private ROS domain. The :class:`Driver` publishes maps, waypoints and
turns as a robot stack would, and counts what comes back: every output of the node, its
``/initialpose`` hand-off as nav2 AMCL subscribes to it, and the node's own log lines.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Mapping

from dialoc_ros.ros.spin import spin_until

# The node's outputs and their message types (package, name).
OUTPUTS = {'pose': ('geometry_msgs', 'PoseStamped'),
           'pose_with_covariance': ('geometry_msgs', 'PoseWithCovarianceStamped'),
           'hypotheses': ('geometry_msgs', 'PoseArray'),
           'heatmap': ('sensor_msgs', 'Image'), 'heatmap_overlay': ('sensor_msgs', 'Image'),
           'belief_grid': ('nav_msgs', 'OccupancyGrid'), 'confidence': ('std_msgs', 'Float32')}


class NodeProcessError(RuntimeError):
    """The node process did not come up, died, or did not answer; the message says which."""


def vm_rss_mb(pid: int, field: str = 'VmRSS') -> float:
    """Resident memory (``VmRSS``, or the peak ``VmHWM``) of process ``pid`` in MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith(f'{field}:'):
            return round(int(line.split()[1]) / 1024.0, 1)
    raise NodeProcessError(f'process {pid}: no {field} in /proc/{pid}/status')


def start_node(checkpoint: str, domain_id: int, namespace: str, log, map_source: str = 'grid',
               params: Mapping[str, Any] | None = None) -> subprocess.Popen:
    """Start the localizer as its own process, as ``ros2 run dialoc_ros localizer`` does."""
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'PYTHONUNBUFFERED': '1'}
    extra = []
    for name, value in (params or {}).items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        extra += ['-p', f'{name}:={text}']
    return subprocess.Popen(
        [sys.executable, '-m', 'dialoc_ros.ros.localizer_node', '--ros-args',
         '-r', f'__ns:={namespace}', '-p', f'checkpoint:={checkpoint}',
         '-p', f'map_source:={map_source}', *extra], env=env, stdout=log,
        stderr=subprocess.STDOUT)


def stop_node(proc: subprocess.Popen) -> int:
    """Stop the node with SIGINT (as Ctrl-C does) and return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def initialpose_problem(msg) -> str | None:
    """Say what nav2 AMCL would refuse or misread in an ``/initialpose`` message (or None)."""
    if msg.header.frame_id != 'map':
        return f'frame {msg.header.frame_id!r}, AMCL expects its global frame map'
    cov = list(msg.pose.covariance)
    if len(cov) != 36 or not all(math.isfinite(c) for c in cov):
        return 'covariance is not 36 finite numbers'
    if not (cov[0] > 0 and cov[7] > 0 and cov[0] * cov[7] > cov[1] * cov[6]
            and math.isclose(cov[1], cov[6], rel_tol=1e-9, abs_tol=1e-12)):
        return 'x/y covariance is not symmetric positive definite'
    if cov[35] <= 1.0:
        return f'yaw variance {cov[35]} is small, but a dialog gives no heading'
    q = msg.pose.pose.orientation
    if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 1e-6:
        return 'orientation is not a unit quaternion'
    return None


class Driver:
    """Publishes maps, waypoints and turns; counts what the node sends back."""

    def __init__(self, domain_id: int, namespace: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
        from nav_msgs.msg import OccupancyGrid
        from rcl_interfaces.msg import Log
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from dialoc_ros.ros.localizer_node import latched_qos

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('dialoc_driver', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pose_times: list[float] = []
        self.output_counts: dict[str, int] = {}
        self.confidences: list[float] = []
        self.initial_poses: list[Any] = []
        self.errors: list[str] = []
        self.maps_taken = 0
        self._output_subscriptions: list[Any] = []
        # Default depth: a depth-1 subscriber loses poses that come back to back (a burst).
        self.node.create_subscription(PoseStamped, 'dialoc_localizer/pose',
                                      lambda _: self.pose_times.append(time.perf_counter()),
                                      QoSProfile(depth=10,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        # What nav2 AMCL subscribes with: rclcpp::SystemDefaultsQoS (reliable, volatile, 10).
        self.node.create_subscription(PoseWithCovarianceStamped, '/initialpose',
                                      self.initial_poses.append, QoSProfile(
                                          depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # The node's own log, as every ROS node publishes it: errors and fatals count.
        self.node.create_subscription(Log, '/rosout', self._on_log, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'map', latched_qos())
        self.waypoints_pub = self.node.create_publisher(PoseArray, 'waypoints', latched_qos())
        self.dialog_pub = self.node.create_publisher(String, 'dialog', QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.reset_client = self.node.create_client(Trigger, 'dialoc_localizer/reset')
        self.Trigger, self.String = Trigger, String

    def _on_log(self, msg) -> None:
        if not msg.name.endswith('dialoc_localizer'):
            return
        if msg.level >= 40:                                         # ERROR, FATAL
            self.errors.append(msg.msg)
        elif msg.msg.startswith('map ') and 'encoded in' in msg.msg:
            self.maps_taken += 1

    def subscribe_outputs(self, names=tuple(OUTPUTS)) -> None:
        """Count every message of these outputs, as a reliable subscriber of default depth."""
        from importlib import import_module

        from rclpy.qos import QoSProfile, ReliabilityPolicy

        for name in names:
            package, kind = OUTPUTS[name]
            cls = getattr(import_module(f'{package}.msg'), kind)
            self.output_counts.setdefault(name, 0)

            def count(msg, name=name) -> None:
                self.output_counts[name] += 1
                if name == 'confidence':
                    self.confidences.append(float(msg.data))
            self._output_subscriptions.append(self.node.create_subscription(
                cls, f'dialoc_localizer/{name}', count,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)))

    def unsubscribe_outputs(self) -> None:
        """Stop counting the outputs (the node then stops building the images)."""
        for subscription in self._output_subscriptions:
            self.node.destroy_subscription(subscription)
        self._output_subscriptions = []

    def outputs_matched(self) -> bool:
        """Tell whether the node's publishers of the counted outputs are all matched."""
        return all(self.node.count_publishers(s.topic_name) > 0
                   for s in self._output_subscriptions)

    def spin_until(self, condition, timeout_s: float) -> bool:
        """Spin the driver until ``condition()`` holds or ``timeout_s`` passes."""
        return spin_until(self.executor, condition, timeout_s)

    def wait_for_node(self, proc: subprocess.Popen, timeout_s: float) -> None:
        """Wait until the node listens and offers ~/reset (or say it died or did not)."""
        def up() -> bool:
            if proc.poll() is not None:
                raise NodeProcessError(f'the node exited with code {proc.returncode} while '
                                       'starting')
            return (self.dialog_pub.get_subscription_count() > 0 and
                    self.map_pub.get_subscription_count() > 0 and
                    self.reset_client.service_is_ready())
        if not self.spin_until(up, timeout_s):
            raise NodeProcessError(f'the node did not come up within {timeout_s:.0f} s')

    def reset(self) -> None:
        """Call ~/reset and wait for its answer."""
        future = self.reset_client.call_async(self.Trigger.Request())
        if not self.spin_until(future.done, 30.0) or not future.result().success:
            raise NodeProcessError('~/reset did not answer')

    def publish_map(self, grid, waypoints=None, timeout_s: float = 60.0) -> None:
        """Publish a map (and its waypoints first) and wait for the node's log that it took it."""
        taken = self.maps_taken
        if waypoints is not None:
            self.waypoints_pub.publish(waypoints)
        self.map_pub.publish(grid)
        # Topics are not ordered against each other: a turn sent now could be applied before
        # the map. Wait for the node's log line that it encoded the map.
        if not self.spin_until(lambda: self.maps_taken > taken, timeout_s):
            raise NodeProcessError('the node did not take the map')

    def close(self) -> None:
        """Leave the graph."""
        self.node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()
