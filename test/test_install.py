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

"""The installed layout that ``ros2 run dialoc_ros localizer`` resolves, run for real."""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from dialoc_ros.ros.localizer_node import latched_qos
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String
from test_node import DOMAIN, occupancy_grid

ROOT = Path(__file__).resolve().parents[1]
SITE = f'lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages'


@pytest.fixture(scope='module')
def prefix(tmp_path_factory) -> Path:
    """Install the package into a fresh prefix the way colcon's ament_python build does."""
    work = tmp_path_factory.mktemp('install')
    source = work / 'src'
    source.mkdir()
    for name in ('setup.py', 'setup.cfg', 'package.xml', 'README.md'):
        shutil.copy(ROOT / name, source / name)
    for name in ('dialoc_ros', 'resource'):
        shutil.copytree(ROOT / name, source / name,
                        ignore=shutil.ignore_patterns('__pycache__'))
    target = work / 'install' / 'dialoc_ros'
    subprocess.run([sys.executable, 'setup.py', '-q', 'install', '--prefix', str(target),
                    '--single-version-externally-managed', '--record', str(work / 'rec.txt')],
                   cwd=source, check=True, capture_output=True)
    return target


def _env(prefix: Path) -> dict[str, str]:
    return {**os.environ, 'AMENT_PREFIX_PATH': str(prefix), 'ROS_DOMAIN_ID': str(DOMAIN),
            'PYTHONPATH': str(prefix / SITE)}


def test_layout_is_what_ros2_run_resolves(prefix):
    """Check the index marker, package.xml and lib/dialoc_ros/localizer, via ament_index."""
    assert (prefix / 'share/ament_index/resource_index/packages/dialoc_ros').is_file()
    assert (prefix / 'share/dialoc_ros/package.xml').is_file()
    exe = prefix / 'lib/dialoc_ros/localizer'
    assert exe.is_file() and os.access(exe, os.X_OK)
    code = ('from ament_index_python.packages import get_package_prefix; '
            "print(get_package_prefix('dialoc_ros'))")
    # cwd outside the repository: python -c puts the working directory first on sys.path.
    out = subprocess.run([sys.executable, '-c', code], env=_env(prefix), check=True,
                         capture_output=True, text=True, cwd=prefix)
    assert Path(out.stdout.strip()) == prefix
    where = subprocess.run([sys.executable, '-c',
                            'import dialoc_ros; print(dialoc_ros.__file__)'],
                           env=_env(prefix), check=True, capture_output=True, text=True,
                           cwd=prefix)
    assert where.stdout.strip().startswith(str(prefix))


def test_installed_executable_talks_over_a_real_graph(prefix, tiny_checkpoint):
    """Run lib/dialoc_ros/localizer in a namespace, feed it a map and a turn, stop it."""
    exe = prefix / 'lib/dialoc_ros/localizer'
    proc = subprocess.Popen([str(exe), '--ros-args', '-r', '__ns:=/robot', '-p',
                             f'checkpoint:={tiny_checkpoint}'], env=_env(prefix), cwd=prefix,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = rclpy.create_node('outside_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    poses = []
    node.create_subscription(PoseStamped, '/robot/dialoc_localizer/pose', poses.append,
                             latched_qos())
    map_pub = node.create_publisher(OccupancyGrid, '/robot/map', latched_qos())
    dialog_pub = node.create_publisher(String, '/robot/dialog', 10)
    try:
        deadline = time.monotonic() + 90
        while dialog_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert dialog_pub.get_subscription_count() == 1, 'the installed node never came up'
        map_pub.publish(occupancy_grid())
        executor.spin_once(timeout_sec=0.5)
        dialog_pub.publish(String(data='Locator: where are you?\nObserver: by the table'))
        while not poses and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert poses and poses[0].header.frame_id == 'map'
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        node.destroy_node()
        executor.shutdown()
        context.try_shutdown()
    assert proc.returncode == 0, output[-2000:]
    assert 'Traceback' not in output
