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
The installed layouts that ``ros2 run dialoc_ros localizer`` resolves, run for real.

Two routes: colcon's (``setup.py install`` into an ament prefix, as an ament_python build on a
ROS 2 Jazzy machine does) and the README's (``scripts/install.sh``, whose venv is the prefix).
"""

import ast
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
    for name in ('dialoc_ros', 'resource', 'config', 'launch'):
        shutil.copytree(ROOT / name, source / name,
                        ignore=shutil.ignore_patterns('__pycache__'))
    target = work / 'install' / 'dialoc_ros'
    subprocess.run([sys.executable, 'setup.py', '-q', 'install', '--prefix', str(target),
                    '--single-version-externally-managed', '--record', str(work / 'rec.txt')],
                   cwd=source, check=True, capture_output=True)
    return target


@pytest.fixture(scope='module')
def venv_prefix(tmp_path_factory) -> Path:
    """
    Run the README's install (``scripts/install.sh``) in a copy of the checkout.

    The pip steps need the network and minutes, so the copy's .venv is a fresh venv that sees
    this interpreter's packages (a .pth file) and the copy's own source, as ``pip install -e``
    makes it; ``scripts/install.sh --layout`` then runs the step that lays the venv out.
    """
    import site

    root = tmp_path_factory.mktemp('readme') / 'dialoc_ros'
    root.mkdir()
    for name in ('package.xml', 'setup.py', 'setup.cfg'):
        shutil.copy(ROOT / name, root / name)
    for name in ('dialoc_ros', 'resource', 'config', 'launch', 'scripts'):
        shutil.copytree(ROOT / name, root / name, ignore=shutil.ignore_patterns('__pycache__'))
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(root / '.venv')],
                   check=True, capture_output=True)
    (root / '.venv' / SITE / 'dialoc_under_test.pth').write_text(
        '\n'.join([str(root)] + site.getsitepackages()) + '\n')
    result = subprocess.run(['bash', 'scripts/install.sh', '--layout'], cwd=root, text=True,
                            capture_output=True, env=_clean_env())
    assert result.returncode == 0, result.stderr
    return root / '.venv'


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'VIRTUAL_ENV')}


def _env(prefix: Path) -> dict[str, str]:
    env = {**_clean_env(), 'AMENT_PREFIX_PATH': str(prefix), 'ROS_DOMAIN_ID': str(DOMAIN)}
    if not (prefix / 'pyvenv.cfg').is_file():                # colcon's prefix: its site dir
        env['PYTHONPATH'] = str(prefix / SITE)
    return env


def _python(prefix: Path) -> str:
    venv_python = prefix / 'bin' / 'python'
    return str(venv_python) if (prefix / 'pyvenv.cfg').is_file() else sys.executable


@pytest.fixture(params=['colcon', 'readme'])
def installed(request) -> Path:
    """Each install route's prefix in turn."""
    return request.getfixturevalue('prefix' if request.param == 'colcon' else 'venv_prefix')


def test_layout_is_what_ros2_run_resolves(installed):
    """Check the index marker, package.xml and lib/dialoc_ros/localizer, via ament_index."""
    prefix = installed
    assert (prefix / 'share/ament_index/resource_index/packages/dialoc_ros').is_file()
    assert (prefix / 'share/dialoc_ros/package.xml').is_file()
    exe = prefix / 'lib/dialoc_ros/localizer'
    assert exe.is_file() and os.access(exe, os.X_OK)
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory; '
            "print(get_package_prefix('dialoc_ros')); "
            "print(get_package_share_directory('dialoc_ros'))")
    # cwd outside the repository: python -c puts the working directory first on sys.path.
    out = subprocess.run([_python(prefix), '-c', code], env=_env(prefix), check=True,
                         capture_output=True, text=True, cwd=prefix)
    found, share = out.stdout.split()
    assert Path(found) == prefix
    # ros2 run: lib/<package>/<executable> under the package's prefix.
    assert (Path(found) / 'lib/dialoc_ros/localizer').is_file()
    assert (Path(share) / 'config/localizer.yaml').is_file()
    assert (Path(share) / 'config/fastdds_profile.xml').is_file()
    assert (Path(share) / 'config/localizer.rviz').is_file()            # docs/ros.md, Views
    assert (Path(share) / 'config/localizer_foxglove.json').is_file()
    assert (Path(share) / 'launch/localizer.launch.py').is_file()
    where = subprocess.run([_python(prefix), '-c',
                            'import dialoc_ros; print(dialoc_ros.__file__)'],
                           env=_env(prefix), check=True, capture_output=True, text=True,
                           cwd=prefix)
    assert where.stdout.strip().startswith(str(prefix.parent if prefix.name == '.venv'
                                               else prefix))


def test_launch_file_names_what_setup_installs(prefix):
    """Read launch/localizer.launch.py: package, executable and parameters file resolve."""
    from dialoc_ros.ros.localizer_node import NODE_NAME

    tree = ast.parse((ROOT / 'launch/localizer.launch.py').read_text())
    constants = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
                 for t in n.targets if isinstance(n.value, ast.Constant)}
    setup = (ROOT / 'setup.py').read_text()
    assert constants['PACKAGE'] == 'dialoc_ros' and f"PACKAGE = '{constants['PACKAGE']}'" in setup
    assert f"'{constants['EXECUTABLE']} = dialoc_ros.ros.localizer_node:main'" in setup
    node_call = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and getattr(n.func, 'id', '') == 'Node']
    keywords = {k.arg: k.value for k in node_call[0].keywords}
    assert keywords['name'].value == NODE_NAME
    assert keywords['package'].id == 'PACKAGE' and keywords['executable'].id == 'EXECUTABLE'
    # PARAMS = os.path.join(get_package_share_directory(PACKAGE), 'config', 'localizer.yaml')
    params = [n for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == 'PARAMS']
    parts = [a.value for a in params[0].value.args if isinstance(a, ast.Constant)]
    assert (prefix / 'share/dialoc_ros' / Path(*parts)).is_file()


def test_installed_executable_talks_over_a_real_graph(installed, tiny_checkpoint):
    """Run lib/dialoc_ros/localizer with the installed params file, a map and a turn, stop it."""
    prefix = installed
    exe = prefix / 'lib/dialoc_ros/localizer'
    params = prefix / 'share/dialoc_ros/config/localizer.yaml'
    proc = subprocess.Popen([str(exe), '--ros-args', '-r', '__ns:=/robot', '--params-file',
                             str(params), '-p', f'checkpoint:={tiny_checkpoint}'],
                            env=_env(prefix), cwd=prefix,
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
