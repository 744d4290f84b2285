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

"""Timing statistics, one rule for every figure: the median and the nearest-rank p95."""

from __future__ import annotations

import math
import statistics
from typing import Iterable


def percentile(values: Iterable[float], q: float) -> float:
    """Return the nearest-rank percentile ``q`` of the values (the largest when there are few)."""
    v = sorted(values)
    return float(v[min(len(v) - 1, max(0, math.ceil(q / 100.0 * len(v)) - 1))])


def stats_ms(values: list[float]) -> dict[str, float]:
    """Median and nearest-rank p95 of durations in seconds, in milliseconds: every timing's."""
    return {'median_ms': round(1000 * statistics.median(values), 2),
            'p95_ms': round(1000 * percentile(values, 95), 2)}
