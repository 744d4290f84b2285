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

"""The localizer node on a building: one map per floor, real rclpy graphs, private contexts."""

import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from dialoc_ros.ros.localizer_node import latched_qos, LocalizerNode, StartupError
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
from test_node import occupancy_grid, Rig

DOMAIN = 40 + (os.getpid() + 75) % 150
FLOORS = ('ground', 'first')
FRAMES = {'ground': 'ground_map', 'first': 'first_map'}
UP = "Locator: which floor are you on?\nObserver: i'm upstairs, by a bed"
DOWN = 'Observer: sorry, I am on the ground floor, next to a sofa.'


def floor_grid(floor: str) -> OccupancyGrid:
    """Make one floor's map: the floors differ by their width."""
    return occupancy_grid(width=120 if floor == 'ground' else 100, frame='map')


def reliable(depth: int = 10, latched: bool = False) -> QoSProfile:
    """Return a reliable subscriber's QoS, transient_local when ``latched``."""
    qos = latched_qos() if latched else QoSProfile(depth=depth,
                                                   reliability=ReliabilityPolicy.RELIABLE)
    qos.depth = depth
    return qos


class Building(Rig):
    """The node on two floors and a probe that feeds both maps and reads every output."""

    WAIT_S = 20.0

    def __init__(self, ckpt, **params):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.executor = SingleThreadedExecutor(context=self.context)
        overrides = [Parameter('checkpoint', value=str(ckpt)),
                     Parameter('floors', value=list(FLOORS))]
        overrides += [Parameter(f'floors.{f}.frame', value=FRAMES[f]) for f in FLOORS]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = LocalizerNode(context=self.context, parameter_overrides=overrides)
        self.probe = rclpy.create_node('probe', context=self.context)
        self.got: dict[str, list] = {}
        listen = {'pose': PoseStamped, 'pose_with_covariance': PoseWithCovarianceStamped,
                  'hypotheses': PoseArray, 'belief_grid': OccupancyGrid, 'floor': String}
        for f in FLOORS:
            listen.update({f'{f}/heatmap': Image, f'{f}/belief_grid': OccupancyGrid,
                           f'{f}/hypotheses': PoseArray})
        for name, kind in listen.items():
            self.got[name] = []
            self.probe.create_subscription(kind, f'/dialoc_localizer/{name}',
                                           self.got[name].append,
                                           reliable(latched='heatmap' not in name))
        self.handed: list = []
        self.probe.create_subscription(PoseWithCovarianceStamped, '/initialpose',
                                       self.handed.append, reliable())
        self.maps = {f: self.probe.create_publisher(OccupancyGrid, f'floors/{f}/map',
                                                    latched_qos()) for f in FLOORS}
        self.dialog = self.probe.create_publisher(String, 'dialog', reliable(50))
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        topics = [p for f, p in self.maps.items() if not self.node.floor_specs[f].map_file]
        assert self.wait(lambda: self.dialog.get_subscription_count() > 0 and all(
            p.get_subscription_count() > 0 for p in topics))

    def publish_maps(self) -> None:
        for f in FLOORS:
            self.maps[f].publish(floor_grid(f))
        assert self.wait(lambda: not self.node.floors.missing)

    def say(self, text: str) -> None:
        """Send a turn and wait for every latched output and each floor's heatmap of it."""
        before = len(self.got['pose'])
        self.dialog.publish(String(data=text))
        assert self.wait(lambda: all(len(v) > before for v in self.got.values())), \
            {k: len(v) for k, v in self.got.items()}


@pytest.fixture
def building(tiny_checkpoint):
    """Start the node on the two floors ground and first, with their own frames."""
    b = Building(tiny_checkpoint)
    yield b
    b.close()


def test_upstairs_moves_the_pose_to_the_first_floors_frame(building):
    """Check a turn saying 'upstairs' picks the first floor: pose, floor and outputs there."""
    b = building
    b.publish_maps()
    b.say('Observer: I see a table and a chair.')
    b.say(UP)
    assert b.got['floor'][-1].data == 'first'
    assert b.node.floors.last.floor == 'first' and b.node.floors.last.named
    for name in ('pose', 'pose_with_covariance', 'hypotheses', 'belief_grid'):
        assert b.got[name][-1].header.frame_id == 'first_map', name
    grid = b.got['belief_grid'][-1]
    assert (grid.info.width, grid.info.height) == (100, 80)        # the first floor's map
    for f in FLOORS:                                                # each floor in its frame
        for name in ('heatmap', 'belief_grid', 'hypotheses'):
            assert all(m.header.frame_id == FRAMES[f] for m in b.got[f'{f}/{name}'])
        assert len(b.got[f'{f}/heatmap']) == 2
    # One belief over the building: the picked floor's heatmap peaks at 1, the other's lower.
    peaks = {f: float(np.frombuffer(bytes(b.got[f'{f}/heatmap'][-1].data), np.float32).max())
             for f in FLOORS}
    shares = b.node.floors.last.shares
    assert peaks['first'] == pytest.approx(1.0)
    assert peaks['ground'] == pytest.approx(shares['ground'] / shares['first'], rel=1e-4)
    b.say(DOWN)
    b.say(DOWN)
    assert b.got['floor'][-1].data == 'ground'
    assert b.got['pose'][-1].header.frame_id == 'ground_map'
    assert b.got['belief_grid'][-1].info.width == 120


def test_diagnostics_name_the_floor_and_each_share(building):
    """Check /diagnostics: maps missing before, then the picked floor and the shares."""
    b = building
    statuses = []
    b.probe.create_subscription(DiagnosticArray, '/diagnostics', statuses.append, 10)
    b.maps['ground'].publish(floor_grid('ground'))
    assert b.wait(lambda: b.node.floors['ground'].map is not None)
    b.dialog.publish(String(data='Observer: a sofa'))
    b.wait(lambda: False, 0.5)
    assert b.node.pending_turns() == ['Observer: a sofa']          # waits for the first floor
    assert b.wait(lambda: statuses)
    values = {kv.key: kv.value for kv in statuses[-1].status[0].values}
    assert values['floors_without_map'] == 'first' and values['map_received'] == 'False'
    assert 'first' in statuses[-1].status[0].message
    b.maps['first'].publish(floor_grid('first'))
    assert b.wait(lambda: len(b.got['pose']) == 1)
    count = len(statuses)
    assert b.wait(lambda: len(statuses) > count)
    values = {kv.key: kv.value for kv in statuses[-1].status[0].values}
    shares = b.node.floors.last.shares
    assert values['floor'] == b.node.floors.last.floor and values['amcl_floor'] == 'ground'
    assert values['floor_pick'] == b.node.floors.pick
    assert values['floors'] == 'ground, first' and values['floors_without_map'] == ''
    for f in FLOORS:
        assert float(values[f'floor_share.{f}']) == pytest.approx(shares[f], abs=1e-3)


def test_initialpose_only_for_the_amcl_floor(tiny_checkpoint):
    """Check /initialpose goes out while the picked floor is amcl_floor, and on a switch."""
    b = Building(tiny_checkpoint, **{'initialpose.publish': True,
                                     'initialpose.min_confidence': 0.0,
                                     'initialpose.min_move': 0.0, 'amcl_floor': 'ground'})
    try:
        b.publish_maps()
        b.say(DOWN)
        assert b.got['floor'][-1].data == 'ground'
        assert b.wait(lambda: len(b.handed) == 1)
        assert b.handed[0].header.frame_id == 'ground_map'
        for _ in range(3):
            b.say(UP)
        assert b.got['floor'][-1].data == 'first'
        b.wait(lambda: False, 0.5)
        assert len(b.handed) == 1 and b.node._initialposes == 1    # nothing for the first floor
        result, = b.node.set_parameters([Parameter('amcl_floor', value='roof')])
        assert not result.successful and 'ground, first' in result.reason
        # nav2's map switched to the first floor: the pose goes out for it at once.
        result, = b.node.set_parameters([Parameter('amcl_floor', value='first')])
        assert result.successful
        assert b.wait(lambda: len(b.handed) == 2)
        assert b.handed[1].header.frame_id == 'first_map'
        first = b.got['pose'][-1].pose.position
        assert (b.handed[1].pose.pose.position.x, b.handed[1].pose.pose.position.y) == \
            (first.x, first.y)
    finally:
        b.close()


def test_a_floor_from_a_map_file(tiny_checkpoint, tmp_path):
    """Check a floor given as a map_server YAML is read at start-up beside a topic floor."""
    from PIL import Image as PILImage

    grey = np.full((40, 60), 254, np.uint8)
    grey[0, :] = grey[-1, :] = grey[:, 0] = grey[:, -1] = 0
    PILImage.fromarray(grey).save(tmp_path / 'first.pgm')
    (tmp_path / 'first.yaml').write_text('image: first.pgm\nresolution: 0.1\n'
                                         'origin: [2.0, 3.0, 0.0]\nnegate: 0\n'
                                         'occupied_thresh: 0.65\nfree_thresh: 0.196\n')
    b = Building(tiny_checkpoint, **{'floors.first.map_file': str(tmp_path / 'first.yaml')})
    try:
        assert b.wait(lambda: b.node.floors['first'].map is not None)
        assert b.node.floors['first'].map.origin == (2.0, 3.0, 0.0)
        b.maps['ground'].publish(floor_grid('ground'))
        for _ in range(2):
            b.say(UP)
        assert b.got['floor'][-1].data == 'first'
        x, y = b.got['pose'][-1].pose.position.x, b.got['pose'][-1].pose.position.y
        assert 2.0 <= x <= 8.0 and 3.0 <= y <= 7.0                  # on the file's map
        assert b.got['first/belief_grid'][-1].info.width == 60
    finally:
        b.close()


@pytest.mark.parametrize('params, says', [
    ({'floors': ['ground', 'first'], 'floors.roof.map_topic': 'x'},
     "floors.roof.map_topic: 'roof' is not one of the floors (ground, first)"),
    ({'floors': ['ground', 'first'], 'amcl_floor': 'roof'},
     "amcl_floor: 'roof' is not one of the floors (ground, first)"),
    ({'floors': ['ground', '1st']}, "floors: '1st' is not a floor name"),
    ({'floors': ['ground', 'ground']}, 'names a floor twice'),
    ({'floors': ['ground'], 'floors.ground.origin': [1.0]}, 'floors.ground.origin: [1.0]'),
    ({'floors': ['ground'], 'floors.ground.resolution': 0.0},
     'floors.ground.resolution: expected a number from 0.0001'),
    ({'floors': ['ground'], 'floors.ground.mapp_topic': 'x'},
     'floors.ground.mapp_topic: unknown'),
    ({'floors': ['a', 'b'], 'floors.a.level': 1}, 'repeat a level'),
    ({'amcl_floor': 'ground'}, 'amcl_floor: given without floors'),
    ({'floor_pick': 'joint'}, 'floor_pick: given without floors'),
    ({'floors': ['ground', 'first'], 'floor_pick': 'peak'},
     "floor_pick: 'peak' is not one of likeliest, joint"),
    ({'floors': ['ground'], 'floors.ground.map_file': '/nonexistent/ground.yaml'},
     'floors.ground.map_file: /nonexistent/ground.yaml: map file not found'),
])
def test_bad_floor_parameters_name_the_parameter(tiny_checkpoint, params, says):
    """Check each bad floor parameter raises one StartupError line that names it."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        with pytest.raises(StartupError) as error:
            LocalizerNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(tiny_checkpoint))] + [
                Parameter(k, value=v) for k, v in params.items()])
        assert says in str(error.value) and '\n' not in str(error.value), str(error.value)
    finally:
        context.try_shutdown()


def test_main_exits_1_with_one_line_for_a_bad_floor_parameter(tiny_checkpoint):
    """Check the executable prints one line naming the floor parameter and exits 1."""
    code = 'import sys\nfrom dialoc_ros.ros.localizer_node import main\nsys.exit(main(sys.argv))\n'
    result = subprocess.run(
        [sys.executable, '-c', code, '--ros-args', '-p', f'checkpoint:={tiny_checkpoint}',
         '-p', 'floors:=[ground, first]', '-p', 'floors.roof.map_topic:=/roof/map'],
        capture_output=True, text=True, timeout=120,
        env={**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN)})
    assert result.returncode == 1
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert "floors.roof.map_topic: 'roof' is not one of the floors (ground, first)" in lines[0]


def test_one_floor_waypoints_come_on_its_own_topic(building):
    """Check a floor's waypoints (floors/<floor>/waypoints) are its candidates."""
    b = building
    waypoints = PoseArray()
    waypoints.header.frame_id = 'map'                 # the map header's frame is accepted
    for x, y in ((2.0, -1.0), (4.0, 0.5)):
        pose = Pose()
        pose.position.x, pose.position.y = x, y
        waypoints.poses.append(pose)
    pub = b.probe.create_publisher(PoseArray, 'floors/first/waypoints', latched_qos())
    pub.publish(waypoints)
    b.publish_maps()
    assert b.wait(lambda: len(b.node.floors['first'].waypoints_xy) == 2)
    for _ in range(2):
        b.say(UP)
    hypotheses = {(round(p.position.x, 6), round(p.position.y, 6))
                  for p in b.got['first/hypotheses'][-1].poses}
    assert hypotheses <= {(2.0, -1.0), (4.0, 0.5)}
    assert len(b.node.floors['ground'].waypoints_xy) > 2           # grid waypoints there


def test_suggested_question_on_the_picked_floor(building):
    """Check ~/suggested_question comes after a turn, from the picked floor's map."""
    b = building
    asked = []
    b.probe.create_subscription(String, '/dialoc_localizer/suggested_question', asked.append,
                                reliable(latched=True))
    assert b.wait(lambda: b.node.pub_question.get_subscription_count() > 0)
    b.publish_maps()
    b.say(UP)
    assert b.wait(lambda: len(asked) == 1, 60.0)
    picked = b.node.floors.last.floor
    assert b.node.chooser.session is b.node.floors[picked]
    # Every floor's bank is read in the node's idle time, the picked floor's first.
    assert b.wait(lambda: all(b.node._prepared(n) is not None for n in b.node.floors.names),
                  60.0)
    assert {b.node._prepared(n).session for n in b.node.floors.names} == \
        {b.node.floors[n] for n in b.node.floors.names}


def test_a_params_file_gives_the_floors(tiny_checkpoint, tmp_path):
    """Check the floors of a params file as docs/ros.md writes it, levels and amcl_floor too."""
    import yaml

    block = {'checkpoint': str(tiny_checkpoint), 'floors': ['basement', 'ground'],
             'floors.basement.level': -1, 'floors.ground.level': 0,
             'floors.ground.map_topic': '/ground/map', 'floors.basement.frame': 'basement_map',
             'amcl_floor': 'ground'}
    path = tmp_path / 'floors.yaml'
    path.write_text(yaml.safe_dump({'/**/dialoc_localizer': {'ros__parameters': block}}))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN, args=['--ros-args', '--params-file', str(path)])
    try:
        node = LocalizerNode(context=context, namespace='robot')
        specs = node.floor_specs
        assert list(specs) == ['basement', 'ground'] and node.floors.mass.levels == [-1, 0]
        assert specs['ground'].map_topic == '/ground/map'
        assert specs['basement'].map_topic == 'floors/basement/map'
        assert specs['basement'].frame == 'basement_map'
        assert node.get_parameter('amcl_floor').value == 'ground'
        topics = {sub.topic_name for sub in node.subscriptions}
        assert {'/ground/map', '/robot/floors/basement/map', '/robot/floors/ground/waypoints',
                '/robot/dialog'} <= topics and '/robot/map' not in topics
        node.destroy_node()
    finally:
        context.try_shutdown()
