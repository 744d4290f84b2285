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
What a replay scores: per turn the node's pose against the bag's ground truth, and a summary.

The node's pose is snapped to the nearest waypoint of the bag; its geodesic LE comes from the
``/episode`` record, so no dataset is needed. The summary is :mod:`dialoc_ros.data.scoring`'s
(mean LE and Acc@0/3/5/10), over the last turn of each episode and per turn index.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Sequence

from dialoc_ros.data.scoring import format_metrics, summarize_errors
from dialoc_ros.ros.bags import EpisodeBag
import numpy as np


@dataclass
class TurnResult:
    """What the node said after one turn, and how far off it was."""

    turn: int
    waypoint: str
    pose_xy: tuple[float, float]
    euclidean_error_m: float
    geodesic_le_m: float
    latency_ms: float


def score_turns(bag: EpisodeBag, messages: Sequence[tuple[str, int, bytes]],
                latencies_ms: Sequence[float]) -> list[TurnResult]:
    """Score the node's ``~/pose`` of each turn (recorded at the turn's time) against ``bag``."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message

    results = []
    for t, ((ns, _), latency_ms) in enumerate(zip(bag.turns, latencies_ms)):
        raw = [r for topic, at, r in messages if at == ns and topic.endswith('/pose')][-1]
        p = deserialize_message(raw, PoseStamped).pose.position
        i = int(np.argmin(((bag.waypoints - [p.x, p.y]) ** 2).sum(1)))
        gx, gy = bag.ground_truth[t]
        results.append(TurnResult(
            t + 1, bag.episode['waypoint_ids'][i], (round(p.x, 4), round(p.y, 4)),
            round(math.hypot(p.x - gx, p.y - gy), 4), float(bag.episode['geodesic_m'][t][i]),
            round(latency_ms, 2)))
    return results


def summarize(episodes: dict[str, list[TurnResult]]) -> dict[str, Any]:
    """LE and Acc@k (``scoring.summarize_errors``) after the last turn and per turn index."""
    longest = max((len(r) for r in episodes.values()), default=0)
    per_turn = [{'turn': t + 1,
                 **summarize_errors([r[t].geodesic_le_m for r in episodes.values()
                                     if len(r) > t])}
                for t in range(longest)]
    latencies = [x.latency_ms for r in episodes.values() for x in r]
    return {'episodes': len(episodes),
            'final': summarize_errors([r[-1].geodesic_le_m for r in episodes.values() if r]),
            'per_turn': per_turn,
            'latency_ms': {'median': round(float(np.median(latencies)), 2) if latencies
                           else None}}


def format_summary(summary: dict[str, Any]) -> str:
    """Format the replay summary as ``dialoc score`` formats metrics, with the latency."""
    table = format_metrics({'final': summary['final'],
                            'per_turn': {'by_turn': summary['per_turn']}})
    return (f'{table}\nmedian latency, turn published to pose received: '
            f'{summary["latency_ms"]["median"]} ms')
