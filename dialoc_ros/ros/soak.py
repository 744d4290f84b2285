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

The node runs as its own process (:mod:`dialoc_ros.ros.harness`, what ``ros2 run dialoc_ros
localizer`` starts), on a private ROS domain, with the AMCL hand-off on. A driver node plays
each episode as a robot stack would: ``~/reset``, the floor's occupancy map on ``/map`` (a
different floor replaces the map), its waypoints, then the turns on ``/dialog``, each one
waiting for its pose. Then a burst: ``burst_turns`` turns published ``burst_gap_s`` apart
without waiting, with every output subscribed at default depth, and every output of every
turn must come back. The run checks that every turn yields exactly one pose, that the node
never logs an error or dies, that each ``/initialpose`` is one nav2 AMCL takes and that every
dialog whose confidence reached ``initialpose.min_confidence`` handed its pose over, and
samples the node's resident memory (``VmRSS``) after every episode: the figure that matters is
the growth from episode ``warmup`` to the end.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
import tempfile
import time
from typing import Any, Iterator

from dialoc_ros.data.way import Episode, WayDataset
from dialoc_ros.ros.harness import (
    Driver, initialpose_problem, NodeProcessError, OUTPUTS, start_node, stop_node, vm_rss_mb)

HANDOFF_CONFIDENCE = 0.5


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
    burst_turns: int = 0                                    # turns sent in the burst
    burst_outputs: dict[str, int] = field(default_factory=dict)   # messages per output
    confident_dialogs: int = 0                              # reached the hand-off confidence
    handed_dialogs: int = 0                                 # of those, handed to AMCL
    initial_poses: int = 0
    bad_initial_poses: list[str] = field(default_factory=list)

    @property
    def rss_growth_mb(self) -> float:
        """Resident memory at the end minus after the warm-up episodes."""
        if not self.rss_mb:
            return 0.0
        base = self.rss_mb[min(self.warmup, len(self.rss_mb)) - 1]
        return round(self.rss_mb[-1] - base, 1)

    @property
    def ok(self) -> bool:
        """Every turn answered once with every output, hand-offs right, memory bounded."""
        return (self.poses == self.turns and self.extra_poses == 0 and not self.node_errors
                and self.exit_code == 0 and self.rss_growth_mb <= 100.0
                and all(n == self.burst_turns for n in self.burst_outputs.values())
                and self.handed_dialogs == self.confident_dialogs
                and not self.bad_initial_poses)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON, with the derived figures."""
        return {**asdict(self), 'rss_growth_mb': self.rss_growth_mb, 'ok': self.ok}


def _episodes(dataset: WayDataset, count: int) -> Iterator[Episode]:
    """Episodes with ground truth from every split, repeated if there are fewer than needed."""
    pool = [e for split in ('valUnseen', 'valSeen', 'train') if split in dataset.split_files()
            for e in dataset.episodes(split)]
    if not pool:
        raise SoakError(f'{dataset.root}: no episodes to play')
    for i in range(count):
        yield pool[i % len(pool)]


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
         turn_timeout_s: float = 60.0, burst_turns: int = 100, burst_gap_s: float = 0.01,
         handoff_confidence: float = HANDOFF_CONFIDENCE) -> SoakResult:
    """Play ``episodes`` episodes, then a burst, through one node process; see the module."""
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
        proc = start_node(checkpoint, domain_id, namespace, log, params={
            'initialpose.publish': True, 'initialpose.min_confidence': handoff_confidence})
    latencies = []
    started = time.perf_counter()
    try:
        driver.wait_for_node(proc, 120.0)
        driver.subscribe_outputs(['confidence'])
        current_map = None
        for n, episode in enumerate(tqdm(plan, desc='soak', unit='episode',
                                         disable=not progress)):
            driver.reset()
            key = (episode.scan, episode.final.floor)
            if key != current_map:
                grid, waypoints = _map_message(dataset, episode)
                try:
                    driver.publish_map(grid, waypoints, turn_timeout_s)
                except NodeProcessError:
                    raise SoakError(f'episode {episode.episode_id}: the node did not take the '
                                    f'map of {episode.scan} floor {episode.final.floor}') from None
                current_map = key
            confidences = len(driver.confidences)
            handed = len(driver.initial_poses)
            for t, text in enumerate(episode.turn_texts()):
                before = len(driver.pose_times)
                sent = time.perf_counter()
                driver.dialog_pub.publish(driver.String(data=text))
                if not driver.spin_until(lambda: len(driver.pose_times) > before and
                                         len(driver.confidences) > confidences + t,
                                         turn_timeout_s):
                    _no_answer(proc, f'episode {episode.episode_id} turn {t + 1}',
                               turn_timeout_s)
                latencies.append(driver.pose_times[before] - sent)
                result.turns += 1
            # Exactly one pose per turn: give a duplicate (and a hand-off) the time to show up.
            driver.spin_until(lambda: False, 0.05)
            if max(driver.confidences[confidences:], default=0.0) >= handoff_confidence:
                result.confident_dialogs += 1
                result.handed_dialogs += len(driver.initial_poses) > handed
            result.poses = len(driver.pose_times)
            result.extra_poses = max(0, result.poses - result.turns)
            result.episodes = n + 1
            result.rss_mb.append(vm_rss_mb(proc.pid))
        if burst_turns:
            _burst(driver, proc, plan, burst_turns, burst_gap_s, turn_timeout_s, result)
    except NodeProcessError as e:
        raise SoakError(str(e)) from None
    finally:
        result.seconds = round(time.perf_counter() - started, 1)
        driver.spin_until(lambda: False, 0.2)
        result.node_errors = list(driver.errors)
        result.initial_poses = len(driver.initial_poses)
        result.bad_initial_poses = [p for p in map(initialpose_problem, driver.initial_poses)
                                    if p]
        driver.close()
        result.exit_code = stop_node(proc)
        text = log_path.read_text(errors='replace')
        if 'Traceback' in text:
            result.node_errors.append(text[text.index('Traceback'):][:2000])
        tmp.cleanup()
    if latencies:
        from dialoc_ros.data.timing import stats_ms

        stats = stats_ms(latencies)
        result.latency_ms = {'median': stats['median_ms'], 'p95': stats['p95_ms']}
    return result


def _no_answer(proc, where: str, timeout_s: float) -> None:
    if proc.poll() is not None:
        raise SoakError(f'{where}: the node died with code {proc.returncode}')
    raise SoakError(f'{where}: no answer within {timeout_s:.0f} s')


def _burst(driver: Driver, proc, plan: list[Episode], turns: int, gap_s: float,
           timeout_s: float, result: SoakResult) -> None:
    """Send ``turns`` turns ``gap_s`` apart without waiting; every output of each must come."""
    texts = [t for e in plan for t in e.turn_texts()] or ['Observer: a door']
    driver.reset()
    driver.subscribe_outputs([name for name in OUTPUTS if name != 'confidence'])
    if not driver.spin_until(driver.outputs_matched, 30.0):
        raise SoakError('burst: the node does not publish every output')
    counts = dict(driver.output_counts)
    for t in range(turns):
        driver.dialog_pub.publish(driver.String(data=texts[t % len(texts)]))
        driver.spin_until(lambda: False, gap_s)      # the gap, spent taking answers
    result.burst_turns = turns
    result.turns += turns
    done = driver.spin_until(lambda: all(driver.output_counts[k] - counts[k] >= turns
                                         for k in counts), timeout_s + turns * 1.0)
    driver.spin_until(lambda: False, 0.1)
    result.burst_outputs = {k: driver.output_counts[k] - counts[k] for k in counts}
    result.poses = len(driver.pose_times)
    result.extra_poses = max(0, result.poses - result.turns)
    driver.unsubscribe_outputs()
    if not done and proc.poll() is not None:
        raise SoakError(f'burst: the node died with code {proc.returncode}')


def format_soak(result: SoakResult) -> str:
    """Summarise a soak run in a few lines."""
    r = result
    rss = (f'node RSS after episode {min(r.warmup, len(r.rss_mb))}: '
           f'{r.rss_mb[min(r.warmup, len(r.rss_mb)) - 1]} MB, at the end: {r.rss_mb[-1]} MB '
           f'(growth {r.rss_growth_mb} MB, limit 100)') if r.rss_mb else 'no RSS sample'
    burst = ', '.join(f'{k} {v}' for k, v in r.burst_outputs.items())
    lines = [f'{r.episodes} episodes, {r.turns} turns, {r.poses} poses '
             f'({r.extra_poses} extra) in {r.seconds} s; node exit code {r.exit_code}',
             f'burst of {r.burst_turns} turns: {burst or "not run"}',
             f'AMCL hand-off: {r.handed_dialogs} of {r.confident_dialogs} confident dialogs, '
             f'{r.initial_poses} initial poses, {len(r.bad_initial_poses)} refused'
             + (f' (first: {r.bad_initial_poses[0]})' if r.bad_initial_poses else ''),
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
