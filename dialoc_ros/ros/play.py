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
``dialoc bag replay --realtime``: episode bags onto the live ROS graph, with their own timing.

For a localizer, RViz or Foxglove running elsewhere; nothing is scored here.
"""

from __future__ import annotations

from pathlib import Path
import sys
import time
from typing import Any, Sequence

from dialoc_ros.ros.bags import LATCHED, message_class, read_bag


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
                    qos_profile = latched_qos() if topic in LATCHED else 10
                    publishers[topic] = node.create_publisher(message_class(msgtype), topic,
                                                              qos_profile)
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
