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
Add map styles to an existing synthetic root without regenerating its episodes.

The buildings are deterministic from the seed and the config in ``summary.json``: they are made
again, checked against the root (the scan names, and the first floor plan pixel for pixel), and
only the maps of the asked styles are written.
"""

from __future__ import annotations

from dataclasses import fields
import json
from pathlib import Path
from typing import Sequence

from dialoc_ros.data.synth.generate import synth_buildings, SynthConfig, write_maps
from dialoc_ros.data.synth.styles import render_style
from dialoc_ros.data.way import WayDataset
import numpy as np


class RestyleError(ValueError):
    """The root cannot be restyled; the message names the file and what is wrong."""


def restyle(root: Path | str, styles: Sequence[str], progress: bool = True) -> int:
    """Write ``styles`` for every building of the synthetic ``root``; return the floors drawn."""
    root = Path(root)
    where = root / 'summary.json'
    try:
        summary = json.loads(where.read_text(encoding='utf-8'))
        seed, saved = int(summary['seed']), summary['config']
        scans = [s for split in ('train', 'valUnseen', 'test')
                 for s in summary['buildings'][split]]
    except FileNotFoundError:
        raise RestyleError(f'{where}: not found (is {root} a `dialoc synth` root?)') from None
    except (ValueError, KeyError, TypeError) as e:
        raise RestyleError(f'{where}: not a synthetic benchmark summary ({e})') from None
    known = {f.name for f in fields(SynthConfig)}
    unknown = sorted(set(saved) - known)
    if unknown:
        raise RestyleError(f'{where}: config fields {", ".join(unknown)} are not known to this '
                           'version of the generator')
    try:
        config = SynthConfig(**saved)
    except (TypeError, ValueError) as e:
        raise RestyleError(f'{where}: config: {e}') from None
    dataset = WayDataset(root)
    floors = 0
    for i, (sb, scan) in enumerate(zip(synth_buildings(seed, config, progress), scans)):
        b = sb.building
        if b.scan != scan:
            raise RestyleError(f'{where}: building {i} is {scan}, but seed {seed} makes '
                               f'{b.scan}: the root was written by another generator')
        if i == 0:
            floor = b.floors[0]
            path = dataset.map_path(scan, floor.level, 'floorplan')
            if path.is_file() and not np.array_equal(
                    dataset.load_map(scan, floor.level, 'floorplan'),
                    render_style('floorplan', b, floor, sb.scene.graph)):
                raise RestyleError(f'{path}: differs from the render of seed {seed}: the root '
                                   'was written by another version of the generator')
        write_maps(root, sb, styles)
        floors += len(b.floors)
    return floors
