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

"""Launch-free integration tests of the localizer node: real rclpy graphs, private contexts."""

import array
import os
import time

from dialoc_ros.localizer import DEFAULT_DECODE
from dialoc_ros.ros.localizer_node import latched_qos, LocalizerNode
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import String
from std_srvs.srv import Trigger

# One DDS domain per test process (pytest-xdist workers get their own), so graphs never mix.
DOMAIN = 40 + os.getpid() % 150
OUTPUTS = {'pose': PoseStamped, 'pose_with_covariance': PoseWithCovarianceStamped,
           'hypotheses': PoseArray, 'heatmap': Image, 'heatmap_overlay': Image,
           'belief_grid': OccupancyGrid}


def occupancy_grid(width=120, height=80, resolution=0.05, frame='map', origin=(1.0, -2.0)):
    """Make an OccupancyGrid of a room with walls and a table."""
    v = np.zeros((height, width), np.int8)
    v[0, :] = v[-1, :] = v[:, 0] = v[:, -1] = 100
    v[20:30, 40:60] = 100
    v[60:, 100:] = -1
    msg = OccupancyGrid()
    msg.header.frame_id = frame
    msg.info.width, msg.info.height, msg.info.resolution = width, height, resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array('b', v.tobytes())
    return msg


class Rig:
    """Spinning and closing for a node under test and its probe, in one executor and context."""

    WAIT_S = 10.0

    def spin(self, seconds: float = 0.3) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def wait(self, condition, timeout: float | None = None) -> bool:
        end = time.monotonic() + (self.WAIT_S if timeout is None else timeout)
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def close(self) -> None:
        self.node.destroy_node()
        self.probe.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


class Graph(Rig):
    """The node under test and a probe node in one executor, in a private context."""

    def __init__(self, ckpt, **params):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.executor = SingleThreadedExecutor(context=self.context)
        # Turns wait for a new map's waypoints only where a test asks: the probe always
        # offers a waypoints publisher.
        params = {'waypoints_wait_s': 0.0, **params}
        overrides = [Parameter('checkpoint', value=str(ckpt))]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = LocalizerNode(context=self.context, parameter_overrides=overrides)
        self.probe = rclpy.create_node('probe', context=self.context)
        self.received: dict[str, list] = {name: [] for name in OUTPUTS}
        for name, kind in OUTPUTS.items():
            # Depth 10 so that turns applied in one callback (queued ones) all arrive.
            qos = latched_qos() if name not in ('heatmap', 'heatmap_overlay') else \
                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            qos.depth = 10
            self.probe.create_subscription(kind, f'/dialoc_localizer/{name}',
                                           self.received[name].append, qos)
        self.map_pub = self.probe.create_publisher(OccupancyGrid, 'map', latched_qos())
        self.image_pub = self.probe.create_publisher(Image, 'map_image', latched_qos())
        self.waypoint_pub = self.probe.create_publisher(PoseArray, 'waypoints', latched_qos())
        self.dialog_pub = self.probe.create_publisher(String, 'dialog', QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.wait(lambda: self.dialog_pub.get_subscription_count() > 0 and
                  all(p.get_subscription_count() > 0 for p in
                      (self.map_pub, self.image_pub, self.waypoint_pub)))

    def say(self, text: str, expect_pose: bool = True) -> None:
        before = len(self.received['pose'])
        self.dialog_pub.publish(String(data=text))
        if expect_pose:
            assert self.wait(lambda: len(self.received['pose']) > before), 'no pose came'
            self.wait(lambda: all(len(v) > before for v in self.received.values()), 3.0)
        else:
            self.spin(0.5)


@pytest.fixture
def graph(tiny_checkpoint):
    """Start a graph with the default parameters."""
    g = Graph(tiny_checkpoint)
    yield g
    g.close()


def test_one_of_each_output_per_turn_in_the_map_frame(graph):
    """Check a map, waypoints and three turns give exactly one of each output per turn."""
    grid = occupancy_grid(frame='world')
    graph.map_pub.publish(grid)
    waypoints = PoseArray()
    waypoints.header.frame_id = 'world'
    for x, y in ((1.5, -1.5), (4.0, -0.5), (6.0, 1.0)):
        pose = Pose()
        pose.position.x, pose.position.y = x, y
        waypoints.poses.append(pose)
    graph.waypoint_pub.publish(waypoints)
    assert graph.wait(lambda: graph.node.session.map is not None)
    graph.spin(0.3)
    for t in range(3):
        graph.say(f'Locator: what do you see?\nObserver: a table, turn {t}')
    graph.spin(0.5)
    assert {k: len(v) for k, v in graph.received.items()} == dict.fromkeys(OUTPUTS, 3)
    for messages in graph.received.values():
        assert all(m.header.frame_id == 'world' for m in messages)
    pose = graph.received['pose'][-1].pose.position
    assert (round(pose.x, 6), round(pose.y, 6)) in {(1.5, -1.5), (4.0, -0.5), (6.0, 1.0)}
    cov = np.array(graph.received['pose_with_covariance'][-1].pose.covariance).reshape(6, 6)
    assert np.isfinite(cov).all() and cov[0, 0] > 0 and cov[5, 5] > 1.0
    belief = graph.received['belief_grid'][-1]
    assert (belief.info.width, belief.info.height) == (grid.info.width, grid.info.height)
    assert belief.info.resolution == pytest.approx(grid.info.resolution)
    assert (belief.info.origin.position.x, belief.info.origin.position.y) == (1.0, -2.0)
    assert 0 <= min(belief.data) and max(belief.data) <= 98
    heat = graph.received['heatmap'][-1]
    assert heat.encoding == '32FC1' and (heat.width, heat.height) == (120, 80)
    values = np.frombuffer(bytes(heat.data), np.float32)
    assert values.max() == pytest.approx(1.0) and values.min() >= 0
    assert graph.received['heatmap_overlay'][-1].encoding == 'rgb8'
    assert len(graph.received['hypotheses'][-1].poses) <= 3


def test_late_transient_local_subscriber_gets_the_last_pose(graph):
    """Check a subscriber joining after the turn still receives the latched pose."""
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    graph.say('Observer: a kitchen')
    late = []
    graph.probe.create_subscription(PoseStamped, '/dialoc_localizer/pose', late.append,
                                    latched_qos())
    assert graph.wait(lambda: len(late) == 1)


@pytest.mark.parametrize('side, size', [(64, (64, 43)), (0, (120, 80))])
def test_overlay_is_scaled_to_overlay_max_side(tiny_checkpoint, side, size):
    """Check the overlay's longest side is capped (0: the map's size); the heatmap is not."""
    g = Graph(tiny_checkpoint, overlay_max_side=side)
    try:
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.spin(0.3)
        g.say('Observer: I see a table.')
        overlay, heat = g.received['heatmap_overlay'][-1], g.received['heatmap'][-1]
        assert (overlay.width, overlay.height) == size and overlay.step == 3 * size[0]
        assert len(overlay.data) == 3 * size[0] * size[1]
        assert (heat.width, heat.height) == (120, 80)
    finally:
        g.close()


def test_turns_before_the_map_are_queued_and_bounded(tiny_checkpoint):
    """Check turns wait for the map (oldest dropped past max_pending_turns), then apply."""
    g = Graph(tiny_checkpoint, max_pending_turns=2)
    try:
        for t in range(4):
            g.say(f'Observer: turn {t}', expect_pose=False)
        assert g.node.pending_turns() == ['Observer: turn 2', 'Observer: turn 3']
        assert g.node._turns_dropped == 2
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: len(g.received['pose']) == 2)
        assert g.node.session.turns == 2
    finally:
        g.close()


def test_bad_input_is_ignored_and_the_node_keeps_working(graph):
    """Check each bad input is refused with the node still answering the next good turn."""
    bad_grid = occupancy_grid()
    bad_grid.data = array.array('b', [0] * 10)
    graph.map_pub.publish(bad_grid)
    empty = occupancy_grid()
    empty.info.width = 0
    empty.data = array.array('b', [])
    graph.map_pub.publish(empty)
    wrong_values = occupancy_grid(width=4, height=2)
    wrong_values.data = array.array('b', [0, 0, 0, 0, 0, 0, 0, -5])
    graph.map_pub.publish(wrong_values)
    graph.image_pub.publish(Image(height=2, width=2, encoding='yuv422', step=4, data=[0] * 8))
    graph.image_pub.publish(Image(height=2, width=2, encoding='rgb8', step=3, data=[0] * 6))
    graph.spin(0.5)
    assert graph.node.session.map is None
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    graph.say('   \n\t ', expect_pose=False)
    graph.say('\x00\x07\x1b', expect_pose=False)
    assert graph.node._turns_ignored == 2 and not graph.received['pose']
    graph.say('Observer: a bed \x00 with a \x1b[31mred\x1b[0m blanket \u200b\ufffd')
    graph.say('Observer: ' + 'very long turn ' * 70000)             # about 1 MB
    graph.say('Observer: 你好, je suis près du lit 🙂')
    assert len(graph.received['pose']) == 3


def test_waypoints_off_the_map_or_in_another_frame(graph):
    """Check waypoints off the map are dropped and ones in another frame ignored."""
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    waypoints = PoseArray()
    waypoints.header.frame_id = 'map'
    for x, y in ((2.0, -1.0), (500.0, 500.0), (float('nan'), 0.0)):
        pose = Pose()
        pose.position.x, pose.position.y = x, y
        waypoints.poses.append(pose)
    graph.waypoint_pub.publish(waypoints)
    assert graph.wait(lambda: graph.node.session.waypoints_xy.tolist() == [[2.0, -1.0]])
    assert 'waypoints_outside' not in graph.node._warned, 'said at the next turn'
    graph.say('Observer: a sofa')
    assert 'waypoints_outside' in graph.node._warned
    waypoints.header.frame_id = 'odom'
    graph.waypoint_pub.publish(waypoints)
    assert graph.wait(lambda: len(graph.node.session.waypoints_xy) > 1), \
        'grid waypoints, not the odom ones'


def test_waypoints_ahead_of_their_map_give_no_warning(graph):
    """Check waypoints that arrive just before their (larger) map are kept without a warning."""
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    waypoints = PoseArray()
    waypoints.header.frame_id = 'map'
    for x in (2.0, 9.0):                          # 9 m lies beyond the first 6 m wide map
        pose = Pose()
        pose.position.x, pose.position.y = x, -1.0
        waypoints.poses.append(pose)
    graph.waypoint_pub.publish(waypoints)
    assert graph.wait(lambda: graph.node.waypoints_received == 1)
    graph.map_pub.publish(occupancy_grid(width=240))
    assert graph.wait(lambda: graph.node.session.map.cols == 240)
    # The worker sets the map, then the waypoints that came ahead of it; a turn is answered
    # only after both, so the state is read after one.
    graph.say('Observer: a desk')
    assert graph.node.session.waypoints_xy.tolist() == [[2.0, -1.0], [9.0, -1.0]]
    assert 'waypoints_outside' not in graph.node._warned


def test_new_map_resets_and_reset_service_clears(graph):
    """Check a different map mid-dialog resets the state; the same map again does not."""
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    graph.say('Observer: one')
    graph.say('Observer: two')
    assert graph.node.session.turns == 2
    graph.map_pub.publish(occupancy_grid())                      # identical: kept
    graph.spin(0.4)
    assert graph.node.session.turns == 2
    graph.map_pub.publish(occupancy_grid(width=90))
    assert graph.wait(lambda: graph.node.session.map.cols == 90)
    assert graph.node.session.turns == 0
    graph.say('Observer: three')
    client = graph.probe.create_client(Trigger, '/dialoc_localizer/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert graph.wait(future.done)
    assert future.result().success and graph.node.session.turns == 0


def test_map_image_input(tiny_checkpoint):
    """Check a bgr8 floor plan with step padding and the map_image parameters."""
    params = {'map_image.resolution': 0.1, 'map_image.origin': [2.0, 3.0, 0.0]}
    g = Graph(tiny_checkpoint, map_source='image', **params)
    try:
        rows, cols, step = 40, 60, 60 * 3 + 4
        data = np.zeros((rows, step), np.uint8)
        data[:, :cols * 3] = 200
        msg = Image(height=rows, width=cols, encoding='bgr8', step=step, data=data.tobytes())
        msg.header.frame_id = 'map'
        g.image_pub.publish(msg)
        assert g.wait(lambda: g.node.session.map is not None)
        g.say('Observer: a sofa')
        x, y = (g.received['pose'][-1].pose.position.x, g.received['pose'][-1].pose.position.y)
        assert 2.0 <= x <= 8.0 and 3.0 <= y <= 7.0
        assert g.received['belief_grid'][-1].info.resolution == pytest.approx(0.1)
    finally:
        g.close()


def test_parameters_are_described_and_validated(graph):
    """Check read-only parameters refuse changes and numeric ranges are enforced."""
    node = graph.node
    descriptor = node.describe_parameter('top_k')
    assert descriptor.integer_range[0].from_value == 1
    assert node.describe_parameter('checkpoint').read_only
    assert not node.set_parameters([Parameter('checkpoint', value='x.pt')])[0].successful
    assert not node.set_parameters([Parameter('top_k', value=0)])[0].successful
    assert not node.set_parameters([Parameter('map_image.origin',
                                              value=[0.0, 1.0])])[0].successful
    assert node.set_parameters([Parameter('top_k', value=2)])[0].successful
    assert node.session.top_k == 2


def test_missing_or_incompatible_checkpoint_fails_at_start(tmp_path):
    """Check start-up fails with the file named, and main() exits non-zero."""
    import subprocess
    import sys

    bad = tmp_path / 'other.pt'
    bad.write_bytes(b'junk')
    code = ('import sys; from dialoc_ros.ros.localizer_node import main; '
            'sys.exit(main(sys.argv))')
    for path, expected in ((tmp_path / 'none.pt', 'file not found'),
                           (bad, 'not a readable torch file')):
        result = subprocess.run([sys.executable, '-c', code, '--ros-args', '-p',
                                 f'checkpoint:={path}'], capture_output=True, text=True,
                                timeout=120, env={**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN)})
        assert result.returncode == 1
        assert str(path) in result.stderr + result.stdout
        assert expected in result.stderr + result.stdout


def test_sigint_between_waits_ends_main_quietly(tiny_checkpoint):
    """
    Check main() exits 0 when SIGINT shuts the context down between the executor's waits.

    rclpy's spin checks ``context.ok()``, then builds a wait set; a shutdown in between raises
    RCLError instead of ExternalShutdownException (seen once in CI under load). The patched
    spin puts the shutdown exactly there.
    """
    import subprocess
    import sys

    code = ('import sys, rclpy\n'
            'from rclpy.executors import SingleThreadedExecutor\n'
            'from dialoc_ros.ros import localizer_node\n'
            'def spin(node):\n'
            '    executor = SingleThreadedExecutor(context=node.context)\n'
            '    executor.add_node(node)\n'
            '    rclpy.shutdown(context=node.context)\n'
            '    executor.spin_once(timeout_sec=0.1)\n'
            'localizer_node.rclpy.spin = spin\n'
            'sys.exit(localizer_node.main(sys.argv))\n')
    result = subprocess.run([sys.executable, '-c', code, '--ros-args', '-p',
                             f'checkpoint:={tiny_checkpoint}'], capture_output=True, text=True,
                            timeout=120, env={**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN)})
    assert result.returncode == 0, result.stderr[-2000:]
    assert 'Traceback' not in result.stderr


def test_use_sim_time_stamps_outputs_with_the_clock(tiny_checkpoint):
    """Check that with use_sim_time the outputs carry the /clock time."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    g = Graph(tiny_checkpoint, use_sim_time=True)
    try:
        clock_pub = g.probe.create_publisher(Clock, '/clock', 10)
        g.wait(lambda: clock_pub.get_subscription_count() > 0)
        clock_pub.publish(Clock(clock=Time(sec=1234, nanosec=5)))
        g.spin(0.3)
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.say('Observer: a desk')
        assert g.received['pose'][-1].header.stamp.sec == 1234
    finally:
        g.close()


def test_a_turn_in_flight_at_shutdown_ends_quietly(tiny_checkpoint):
    """Check a turn being published when SIGINT shuts the context down raises nothing."""
    g = Graph(tiny_checkpoint)
    try:
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.context.try_shutdown()                  # what rclpy's SIGINT handler does
        assert g.node._handle(('turn', 'Observer: a desk'))    # what the worker was doing
        g.node._publish_diagnostics()
    finally:
        g.close()


def _pose_array(points, frame='map'):
    msg = PoseArray()
    msg.header.frame_id = frame
    for x, y in points:
        pose = Pose()
        pose.position.x, pose.position.y = x, y
        msg.poses.append(pose)
    return msg


def _xy(msg):
    pose = msg.pose.pose if hasattr(msg.pose, 'pose') else msg.pose     # with covariance
    return (round(pose.position.x, 6), round(pose.position.y, 6))


# Inside both test maps and off the 2 m grid, so a pose on one of them cannot be a grid point.
OFF_GRID = ((1.37, -1.63), (3.91, -0.27), (5.13, 1.41))


def test_a_burst_of_turns_is_answered_once_each_in_order(tiny_checkpoint):
    """Check 100 turns published back to back all get a pose, in order (issue 19, bug 2)."""
    g = Graph(tiny_checkpoint)
    try:
        poses = []
        g.probe.create_subscription(PoseStamped, '/dialoc_localizer/pose', poses.append,
                                    QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
        burst = g.probe.create_publisher(String, 'dialog', QoSProfile(
            depth=200, reliability=ReliabilityPolicy.RELIABLE))
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        assert g.wait(lambda: burst.get_subscription_count() > 0)
        texts = [f'Observer: burst turn {t}' for t in range(100)]
        for text in texts:                       # no spinning in between: nothing drains
            burst.publish(String(data=text))
        assert g.wait(lambda: len(poses) == 100, 120.0), f'{len(poses)} poses of 100'
        assert g.node.session._turns == texts
        assert g.node._turns_dropped == 0 and g.node._turns_applied == 100
    finally:
        g.close()


def test_drops_past_the_limit_are_counted_in_diagnostics(tiny_checkpoint):
    """Check a turn dropped past max_pending_turns shows in /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    g = Graph(tiny_checkpoint, max_pending_turns=1)
    try:
        diagnostics = []
        g.probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        for t in range(3):
            g.say(f'Observer: turn {t}', expect_pose=False)

        def dropped():
            values = [{v.key: v.value for v in s.values} for d in diagnostics for s in d.status]
            return any(v.get('turns_dropped') == '2' for v in values)
        assert g.wait(dropped, 5.0)
    finally:
        g.close()


def test_every_output_publisher_is_deeper_than_one(graph):
    """Check no output's history overwrites a turn's sample before it was sent (bug 3)."""
    node = graph.node
    for pub in (node.pub_pose, node.pub_pose_cov, node.pub_hypotheses, node.pub_grid,
                node.pub_heatmap, node.pub_overlay, node.pub_confidence):
        assert pub.qos_profile.depth >= 10, pub.topic_name


def test_every_output_reaches_a_default_depth_subscriber_turn_after_turn(tiny_checkpoint):
    """Check all outputs of 20 turns, each sent as soon as the pose came, at default depth."""
    g = Graph(tiny_checkpoint)
    try:
        got = {name: [] for name in OUTPUTS}
        for name, kind in OUTPUTS.items():
            g.probe.create_subscription(kind, f'/dialoc_localizer/{name}', got[name].append,
                                        QoSProfile(depth=10,
                                                   reliability=ReliabilityPolicy.RELIABLE))
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.spin(0.3)
        for t in range(20):
            g.dialog_pub.publish(String(data=f'Observer: turn {t}'))
            assert g.wait(lambda: len(got['pose']) > t)
        assert g.wait(lambda: all(len(v) == 20 for v in got.values()), 10.0), \
            {k: len(v) for k, v in got.items()}
    finally:
        g.close()


def test_turns_before_the_map_use_the_waypoints_that_come_with_it(tiny_checkpoint):
    """Check queued turns are answered on the map's waypoints, not the grid (bug 4)."""
    g = Graph(tiny_checkpoint, waypoints_wait_s=10.0)
    try:
        for t in range(2):
            g.say(f'Observer: early turn {t}', expect_pose=False)
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.waypoint_pub.publish(_pose_array(OFF_GRID))
        assert g.wait(lambda: len(g.received['pose']) == 2)
        assert {_xy(m) for m in g.received['pose']} <= set(OFF_GRID)
    finally:
        g.close()


def test_a_new_map_without_waypoints_does_not_keep_the_old_ones(tiny_checkpoint):
    """Check the old map's waypoints are not used on a new map (bug 5)."""
    g = Graph(tiny_checkpoint, waypoints_wait_s=0.3)
    try:
        g.map_pub.publish(occupancy_grid())
        g.waypoint_pub.publish(_pose_array(OFF_GRID))
        assert g.wait(lambda: len(g.node.session.waypoints_xy) == 3)
        g.say('Observer: a sofa')
        assert _xy(g.received['pose'][-1]) in OFF_GRID
        g.map_pub.publish(occupancy_grid(width=130))
        assert g.wait(lambda: g.node.session.map.cols == 130)
        g.say('Observer: a table')
        assert _xy(g.received['pose'][-1]) not in OFF_GRID
        assert len(g.node.session.waypoints_xy) > 3
    finally:
        g.close()


@pytest.mark.parametrize('name, value, says', [
    ('map_source', 'foo', 'map_source'), ('frame_id', '', 'frame_id'),
    ('map_image.origin', [1.0], 'map_image.origin'), ('device', 'tpu', 'device'),
    ('top_k', 0, 'top_k: expected an integer from 1 to 100'),
    ('waypoint_spacing', -3.0, 'waypoint_spacing: expected a number from 0.1'),
    ('decode', 'median', 'decode'), ('top_k', 'many', 'top_k')])
def test_bad_start_up_values_name_the_parameter(tiny_checkpoint, name, value, says):
    """Check each bad start-up value raises one StartupError naming it (bug 6)."""
    from dialoc_ros.ros.localizer_node import StartupError

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        with pytest.raises(StartupError) as error:
            LocalizerNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(tiny_checkpoint)), Parameter(name, value=value)])
        assert says in str(error.value) and '\n' not in str(error.value)
    finally:
        context.try_shutdown()


def test_cuda_without_a_driver_is_a_start_up_error(tiny_checkpoint):
    """Check device cuda on a machine without CUDA says so in one line."""
    import torch

    from dialoc_ros.ros.localizer_node import StartupError

    if torch.cuda.is_available():
        pytest.skip('this machine has CUDA')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        with pytest.raises(StartupError, match='cuda.*device: one of cpu, cuda'):
            LocalizerNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(tiny_checkpoint)),
                Parameter('device', value='cuda')])
    finally:
        context.try_shutdown()


def _run_main(args, prelude=''):
    import subprocess
    import sys

    code = (f'import sys\n{prelude}\nfrom dialoc_ros.ros.localizer_node import main\n'
            'sys.exit(main(sys.argv))\n')
    return subprocess.run([sys.executable, '-c', code, '--ros-args', *args],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN)})


def test_main_exits_1_with_one_line_for_a_bad_value(tiny_checkpoint):
    """Check the executable prints one line naming the parameter and exits 1."""
    result = _run_main(['-p', f'checkpoint:={tiny_checkpoint}', '-p', 'map_source:=foo'])
    assert result.returncode == 1
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and 'map_source' in lines[0] and 'auto, grid, image' in lines[0]


def test_sigterm_during_start_up_ends_without_a_traceback(tiny_checkpoint):
    """Check SIGTERM while the checkpoint loads gives one line, no traceback, exit 1."""
    prelude = ('import os, signal\n'
               'from dialoc_ros.localizer import session\n'
               'original = session.LocalizerSession.__init__\n'
               'def loading(self, *a, **k):\n'
               '    os.kill(os.getpid(), signal.SIGTERM)\n'
               '    original(self, *a, **k)\n'
               'session.LocalizerSession.__init__ = loading\n')
    result = _run_main(['-p', f'checkpoint:={tiny_checkpoint}'], prelude)
    output = result.stdout + result.stderr
    assert 'Traceback' not in output, output[-3000:]
    assert result.returncode == 1 and 'stopped during start-up' in output


def test_a_prefix_only_turn_is_ignored(graph):
    """Check a turn of the two speaker prefixes only is no turn (bug 7)."""
    graph.map_pub.publish(occupancy_grid())
    assert graph.wait(lambda: graph.node.session.map is not None)
    graph.say('Locator:\nObserver:', expect_pose=False)
    assert graph.node._turns_ignored == 1 and not graph.received['pose']


def test_the_log_names_the_map_input(tiny_checkpoint, capfd):
    """Check the map line says which of map and map_image it came from (bug 7)."""
    # Read from the node's console output, what `ros2 run` shows. (/rosout is not used here:
    # in one test process, a logger name's rosout publisher is the first node's of that name.)
    g = Graph(tiny_checkpoint)
    try:
        g.map_pub.publish(occupancy_grid())
        seen = []

        def logged() -> bool:
            seen.append(capfd.readouterr().err)
            return 'encoded in' in ''.join(seen)
        assert g.wait(logged)
        assert 'from map (nav_msgs/OccupancyGrid)' in ''.join(seen)
    finally:
        g.close()


def test_confidence_after_every_turn(tiny_checkpoint):
    """Check ~/confidence comes once per turn, in [0, 1], and grows with the radius."""
    from std_msgs.msg import Float32

    g = Graph(tiny_checkpoint, confidence_radius=0.5)
    try:
        got = []
        g.probe.create_subscription(Float32, '/dialoc_localizer/confidence', got.append,
                                    QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.spin(0.3)
        g.say('Observer: a sofa')
        g.node.set_parameters([Parameter('confidence_radius', value=50.0)])
        g.say('Observer: a sofa')
        assert g.wait(lambda: len(got) == 2)
        assert 0.0 <= got[0].data < got[1].data and got[1].data == pytest.approx(1.0)
    finally:
        g.close()


def test_initialpose_as_amcl_reads_it(tiny_checkpoint):
    """Check the hand-off: once confident, again only after a move, in AMCL's terms."""
    g = Graph(tiny_checkpoint, **{'initialpose.publish': True,
                                  'initialpose.min_confidence': 0.0,
                                  'initialpose.min_move': 1.0})
    try:
        handed = []
        # nav2 AMCL: rclcpp::SystemDefaultsQoS() on "initialpose" (reliable, volatile, 10)
        g.probe.create_subscription(PoseWithCovarianceStamped, '/initialpose', handed.append,
                                    QoSProfile(depth=10,
                                               reliability=ReliabilityPolicy.RELIABLE))
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.waypoint_pub.publish(_pose_array(OFF_GRID))
        assert g.wait(lambda: len(g.node.session.waypoints_xy) == 3)
        g.spin(0.3)
        for t in range(6):
            g.say(f'Observer: turn {t} by a {"red sofa" if t % 2 else "white bathtub"}')
        g.spin(0.5)
        poses = [_xy(m) for m in g.received['pose']]
        expected, last = [], None
        for xy in poses:
            if last is None or np.hypot(xy[0] - last[0], xy[1] - last[1]) > 1.0:
                expected.append(xy)
                last = xy
        assert [_xy(m) for m in handed] == expected and len(handed) >= 1
        for m in handed:                      # what nav2 AMCL's handleInitialPose reads
            assert m.header.frame_id == 'map'
            q = m.pose.pose.orientation
            assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
            cov = np.array(m.pose.covariance).reshape(6, 6)
            assert np.allclose(cov, cov.T) and cov[0, 0] > 0 and cov[1, 1] > 0
            assert np.linalg.det(cov[:2, :2]) > 0 and cov[5, 5] > 1.0
    finally:
        g.close()


def test_no_initialpose_below_the_confidence(tiny_checkpoint):
    """Check nothing is handed to AMCL while the confidence stays below the threshold."""
    g = Graph(tiny_checkpoint, **{'initialpose.publish': True,
                                  'initialpose.min_confidence': 1.0,
                                  'confidence_radius': 0.1})
    try:
        handed = []
        g.probe.create_subscription(PoseWithCovarianceStamped, '/initialpose', handed.append,
                                    10)
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.say('Observer: a sofa')
        g.spin(0.3)
        assert handed == [] and g.node._initialposes == 0
    finally:
        g.close()


def test_lifecycle_through_the_lifecycle_services(tiny_checkpoint):
    """Check configure loads, activate answers, deactivate stops, cleanup frees the model."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    executor = SingleThreadedExecutor(context=context)
    node = LocalizerNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(tiny_checkpoint)), Parameter('lifecycle', value=True)])
    probe = rclpy.create_node('manager', context=context)
    executor.add_node(node)
    executor.add_node(probe)

    def wait(condition, timeout=20.0):
        end = time.monotonic() + timeout
        while not condition() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        return condition()
    change = probe.create_client(ChangeState, '/dialoc_localizer/change_state')
    get = probe.create_client(GetState, '/dialoc_localizer/get_state')

    def transition(transition_id):
        future = change.call_async(ChangeState.Request(
            transition=Transition(id=transition_id)))
        assert wait(future.done)
        return future.result().success

    def state():
        future = get.call_async(GetState.Request())
        assert wait(future.done)
        return future.result().current_state.id
    try:
        assert wait(lambda: change.service_is_ready() and get.service_is_ready())
        assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.session is None
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert state() == State.PRIMARY_STATE_INACTIVE and node.session is not None
        poses = []
        probe.create_subscription(PoseStamped, '/dialoc_localizer/pose', poses.append,
                                  latched_qos())
        map_pub = probe.create_publisher(OccupancyGrid, 'map', latched_qos())
        dialog = probe.create_publisher(String, 'dialog', 10)
        assert wait(lambda: dialog.get_subscription_count() > 0)
        map_pub.publish(occupancy_grid())
        assert wait(lambda: node.session.map is not None)
        dialog.publish(String(data='Observer: before activate'))
        assert wait(lambda: node._turns_dropped == 1) and not poses
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert state() == State.PRIMARY_STATE_ACTIVE
        dialog.publish(String(data='Observer: a sofa'))
        assert wait(lambda: len(poses) == 1)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        dialog.publish(String(data='Observer: after deactivate'))
        assert wait(lambda: node._turns_dropped == 2) and len(poses) == 1
        assert transition(Transition.TRANSITION_CLEANUP)
        assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.session is None
        assert dialog.get_subscription_count() == 0 or wait(
            lambda: dialog.get_subscription_count() == 0)
    finally:
        node.destroy_node()
        probe.destroy_node()
        executor.shutdown()
        context.try_shutdown()


def test_params_file_lists_every_parameter_with_its_default():
    """Check config/localizer.yaml has exactly the node's parameters, each at its default."""
    from pathlib import Path

    import yaml

    from dialoc_ros.ros.localizer_node import PARAMETERS

    path = Path(__file__).resolve().parents[1] / 'config' / 'localizer.yaml'
    (key, block), = yaml.safe_load(path.read_text()).items()
    assert key == '/**/dialoc_localizer'
    values = block['ros__parameters']
    assert values == {name: spec[0] for name, spec in PARAMETERS.items()}


def test_params_file_starts_the_node_in_a_namespace(tiny_checkpoint, tmp_path):
    """Check --ros-args --params-file sets the parameters, for a node in any namespace."""
    from pathlib import Path

    import yaml

    source = Path(__file__).resolve().parents[1] / 'config' / 'localizer.yaml'
    content = yaml.safe_load(source.read_text())
    block = content['/**/dialoc_localizer']['ros__parameters']
    block.update({'checkpoint': str(tiny_checkpoint), 'top_k': 7, 'decode': 'le',
                  'map_image.origin': [1.0, 2.0, 0.5]})
    path = tmp_path / 'localizer.yaml'
    path.write_text(yaml.safe_dump(content))
    for file in (source, path):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=DOMAIN,
                   args=['--ros-args', '--params-file', str(file)])
        try:
            overrides = [Parameter('checkpoint', value=str(tiny_checkpoint))]
            node = LocalizerNode(context=context, namespace='robot',
                                 parameter_overrides=overrides if file == source else [])
            got = {name: node.get_parameter(name).value for name in ('top_k', 'decode')}
            if file == source:
                assert got == {'top_k': 5, 'decode': DEFAULT_DECODE}
            else:
                assert got == {'top_k': 7, 'decode': 'le'} and node.session.decode == 'le'
                assert list(node.get_parameter('map_image.origin').value) == [1.0, 2.0, 0.5]
            node.destroy_node()
        finally:
            context.try_shutdown()
