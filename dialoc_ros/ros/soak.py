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
``dialoc soak``: one localizer node process serves hundreds of episodes back to back.

The node runs as its own process (``python -m dialoc_ros.ros.localizer_node``, what ``ros2 run
dialoc_ros localizer`` starts), on a private ROS domain. A driver node in this process plays
each episode as a robot stack would: ``~/reset``, the floor's occupancy map on ``/map`` (a
different floor replaces the map), its waypoints, then the turns on ``/dialog``, each one
waiting for its pose. The run checks that every turn yields exactly one pose, that the node
never logs an error or dies, and samples the node's resident memory (``VmRSS``) after every
episode: the figure that matters is the growth from episode ``warmup`` to the end.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Iterator

from dialoc_ros.data.way import Episode, WayDataset
from dialoc_ros.ros.spin import spin_until
import numpy as np


class SoakError(RuntimeError):
    """The node broke a soak rule; the message says which episode and turn."""


@dataclass
class SoakResult:
    """What a soak run measured."""

    episodes: int = 0
    turns: int = 0
    poses: int = 0
    extra_poses: int = 0
    node_errors: list[str] = field(default_factory=list)
    rss_mb: list[float] = field(default_factory=list)       # node VmRSS after each episode
    warmup: int = 20
    seconds: float = 0.0
    latency_ms: dict[str, float] = field(default_factory=dict)
    exit_code: int | None = None

    @property
    def rss_growth_mb(self) -> float:
        """Resident memory at the end minus after the warm-up episodes."""
        if not self.rss_mb:
            return 0.0
        base = self.rss_mb[min(self.warmup, len(self.rss_mb)) - 1]
        return round(self.rss_mb[-1] - base, 1)

    @property
    def ok(self) -> bool:
        """Every turn gave exactly one pose, no error was logged, memory stayed bounded."""
        return (self.poses == self.turns and self.extra_poses == 0 and not self.node_errors
                and self.exit_code == 0 and self.rss_growth_mb <= 100.0)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON, with the derived figures."""
        return {**asdict(self), 'rss_growth_mb': self.rss_growth_mb, 'ok': self.ok}


def vm_rss_mb(pid: int, field: str = 'VmRSS') -> float:
    """Resident memory (``VmRSS``, or the peak ``VmHWM``) of process ``pid`` in MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith(f'{field}:'):
            return round(int(line.split()[1]) / 1024.0, 1)
    raise SoakError(f'process {pid}: no {field} in /proc/{pid}/status')


def start_node(checkpoint: str, domain_id: int, namespace: str, log, map_source: str = 'grid'
               ) -> subprocess.Popen:
    """Start the localizer as its own process, as ``ros2 run dialoc_ros localizer`` does."""
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'PYTHONUNBUFFERED': '1'}
    return subprocess.Popen(
        [sys.executable, '-m', 'dialoc_ros.ros.localizer_node', '--ros-args',
         '-r', f'__ns:={namespace}', '-p', f'checkpoint:={checkpoint}',
         '-p', f'map_source:={map_source}'], env=env, stdout=log, stderr=subprocess.STDOUT)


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


def _episodes(dataset: WayDataset, count: int) -> Iterator[Episode]:
    """Episodes with ground truth from every split, repeated if there are fewer than needed."""
    pool = [e for split in ('valUnseen', 'valSeen', 'train') if split in dataset.split_files()
            for e in dataset.episodes(split)]
    if not pool:
        raise SoakError(f'{dataset.root}: no episodes to play')
    for i in range(count):
        yield pool[i % len(pool)]


class Driver:
    """Publishes maps, waypoints and turns; counts the poses that come back."""

    def __init__(self, domain_id: int, namespace: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import OccupancyGrid
        from rcl_interfaces.msg import Log
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from dialoc_ros.ros.localizer_node import latched_qos

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('dialoc_soak_driver', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pose_times: list[float] = []
        self.errors: list[str] = []
        self.maps_taken = 0
        self.node.create_subscription(PoseStamped, 'dialoc_localizer/pose',
                                      lambda _: self.pose_times.append(time.perf_counter()),
                                      latched_qos())
        # The node's own log, as every ROS node publishes it: errors and fatals count.
        self.node.create_subscription(Log, '/rosout', self._on_log, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'map', latched_qos())
        self.waypoints_pub = self.node.create_publisher(PoseArray, 'waypoints', latched_qos())
        self.dialog_pub = self.node.create_publisher(String, 'dialog', QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.reset_client = self.node.create_client(Trigger, 'dialoc_localizer/reset')
        self.Trigger, self.String = Trigger, String

    def _on_log(self, msg) -> None:
        if not msg.name.endswith('dialoc_localizer'):
            return
        if msg.level >= 40:                                         # ERROR, FATAL
            self.errors.append(msg.msg)
        elif msg.msg.startswith('map ') and 'encoded in' in msg.msg:
            self.maps_taken += 1

    def spin_until(self, condition, timeout_s: float) -> bool:
        return spin_until(self.executor, condition, timeout_s)

    def wait_for_node(self, proc: subprocess.Popen, timeout_s: float) -> None:
        def up() -> bool:
            if proc.poll() is not None:
                raise SoakError(f'the node exited with code {proc.returncode} while starting')
            return (self.dialog_pub.get_subscription_count() > 0 and
                    self.map_pub.get_subscription_count() > 0 and
                    self.reset_client.service_is_ready())
        if not self.spin_until(up, timeout_s):
            raise SoakError(f'the node did not come up within {timeout_s:.0f} s')

    def reset(self) -> None:
        future = self.reset_client.call_async(self.Trigger.Request())
        if not self.spin_until(future.done, 10.0) or not future.result().success:
            raise SoakError('~/reset did not answer')

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


def _map_message(dataset: WayDataset, episode: Episode):
    """Build the episode's floor as an OccupancyGrid, and its waypoints, in frame ``map``."""
    from dialoc_ros.data.geometry import occupancy_values, pixels_to_map_m
    from dialoc_ros.ros import conversions
    from std_msgs.msg import Header

    floor = episode.final.floor
    px_per_m = dataset.px_per_m(episode.scan, floor)
    grey = dataset.load_map(episode.scan, floor, 'occupancy')
    grey = grey[..., 0] if grey.ndim == 3 else grey
    header = Header(frame_id='map')
    grid = conversions.occupancy_grid(header, occupancy_values(grey), 1.0 / px_per_m,
                                      (0.0, 0.0, 0.0))
    nodes = dataset.scan_nodes(episode.scan)
    px = nodes.pixels_xy[nodes.on_floor(floor)]
    xy = pixels_to_map_m(px, grey.shape[0], px_per_m)
    return grid, conversions.pose_array(header, xy)


def soak(data: Path | str | None = None, episodes: int = 300, checkpoint: str = 'default',
         warmup: int = 20, domain_id: int = 71, progress: bool = True,
         turn_timeout_s: float = 60.0) -> SoakResult:
    """Play ``episodes`` episodes through one node process; see the module docstring."""
    from tqdm import tqdm

    tmp = tempfile.TemporaryDirectory(prefix='dialoc_soak_')
    if data is None:
        from dialoc_ros.data.synth.generate import generate, PRESETS

        data = Path(tmp.name) / 'synth'
        generate(data, seed=7, config=PRESETS['small'], progress=False)
    dataset = WayDataset(data)
    plan = list(_episodes(dataset, episodes))
    log_path = Path(tmp.name) / 'node.log'
    namespace = '/soak'
    result = SoakResult(warmup=warmup)
    driver = Driver(domain_id, namespace)
    with log_path.open('w') as log:
        proc = start_node(checkpoint, domain_id, namespace, log)
    latencies = []
    started = time.perf_counter()
    try:
        driver.wait_for_node(proc, 120.0)
        current_map = None
        for n, episode in enumerate(tqdm(plan, desc='soak', unit='episode',
                                         disable=not progress)):
            driver.reset()
            key = (episode.scan, episode.final.floor)
            if key != current_map:
                grid, waypoints = _map_message(dataset, episode)
                taken = driver.maps_taken
                driver.waypoints_pub.publish(waypoints)
                driver.map_pub.publish(grid)
                current_map = key
                # Topics are not ordered against each other: a turn sent now could be applied
                # before the map. Wait for the node's log line that it encoded the map.
                if not driver.spin_until(lambda: driver.maps_taken > taken, turn_timeout_s):
                    raise SoakError(f'episode {episode.episode_id}: the node did not take the '
                                    f'map of {episode.scan} floor {episode.final.floor}')
            for t, text in enumerate(episode.turn_texts()):
                before = len(driver.pose_times)
                sent = time.perf_counter()
                driver.dialog_pub.publish(driver.String(data=text))
                if not driver.spin_until(lambda: len(driver.pose_times) > before,
                                         turn_timeout_s):
                    if proc.poll() is not None:
                        raise SoakError(f'episode {episode.episode_id} turn {t + 1}: the node '
                                        f'died with code {proc.returncode}')
                    raise SoakError(f'episode {episode.episode_id} turn {t + 1}: no pose '
                                    f'within {turn_timeout_s:.0f} s')
                latencies.append(driver.pose_times[before] - sent)
                result.turns += 1
            # Exactly one pose per turn: give a duplicate the time to show up.
            driver.spin_until(lambda: False, 0.02)
            result.poses = len(driver.pose_times)
            result.extra_poses = max(0, result.poses - result.turns)
            result.episodes = n + 1
            result.rss_mb.append(vm_rss_mb(proc.pid))
    finally:
        result.seconds = round(time.perf_counter() - started, 1)
        driver.spin_until(lambda: False, 0.2)
        result.node_errors = list(driver.errors)
        driver.close()
        result.exit_code = stop_node(proc)
        text = log_path.read_text(errors='replace')
        if 'Traceback' in text:
            result.node_errors.append(text[text.index('Traceback'):][:2000])
        tmp.cleanup()
    if latencies:
        from dialoc_ros.bench import percentile

        ms = [1000.0 * x for x in latencies]
        result.latency_ms = {'median': round(float(np.median(ms)), 2),
                             'p95': round(percentile(ms, 95), 2)}
    return result


def format_soak(result: SoakResult) -> str:
    """Summarise a soak run in a few lines."""
    r = result
    rss = (f'node RSS after episode {min(r.warmup, len(r.rss_mb))}: '
           f'{r.rss_mb[min(r.warmup, len(r.rss_mb)) - 1]} MB, at the end: {r.rss_mb[-1]} MB '
           f'(growth {r.rss_growth_mb} MB, limit 100)') if r.rss_mb else 'no RSS sample'
    lines = [f'{r.episodes} episodes, {r.turns} turns, {r.poses} poses '
             f'({r.extra_poses} extra) in {r.seconds} s; node exit code {r.exit_code}',
             rss,
             f'turn to pose: median {r.latency_ms.get("median")} ms, '
             f'p95 {r.latency_ms.get("p95")} ms',
             f'node errors: {len(r.node_errors)}' + (f' (first: {r.node_errors[0][:300]})'
                                                     if r.node_errors else ''),
             'PASS' if r.ok else 'FAIL']
    return '\n'.join(lines)


def write_soak(result: SoakResult, path: Path | str) -> None:
    """Write the result as JSON."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.to_dict(), indent=1) + '\n')
