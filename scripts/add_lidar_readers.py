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
Give a checkpoint readers for lidar maps (``model.lidar_readers``), every other weight kept.

    python scripts/add_lidar_readers.py CHECKPOINT TYPE_READER OBJECT_READER OUT

TYPE_READER and OBJECT_READER are ``dialoc room-reader`` outputs (``reader.pt``, ``--target
type`` and ``--target objects``), trained on lidar-SLAM rooms; the model then reads the maps
``rooms.is_lidar_map`` calls lidar maps with them, and every other map as before. Nothing is
trained: the fusion and the head are the checkpoint's.
"""

from dataclasses import replace
from pathlib import Path
import sys

from dialoc_ros.model import checkpoint
from dialoc_ros.model.factory import build_model


def main(argv: list[str]) -> int:
    """Write OUT: CHECKPOINT with the two lidar readers."""
    if len(argv) != 4:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    source, type_reader, object_reader, out = argv
    model, config, payload = checkpoint.load(source)
    if config.model.lidar_readers:
        print(f'{source}: has lidar readers already', file=sys.stderr)
        return 1
    readers = {'lidar_readers': True, 'lidar_room_reader': type_reader,
               'lidar_object_reader': object_reader if config.model.room_objects else ''}
    # The checkpoint's own weight files need not exist here; the lidar readers' files are read.
    grown = build_model(replace(checkpoint.without_weight_files(config.model), **readers))
    state = model.state_dict()
    state.update({k: v for k, v in grown.state_dict().items() if k.startswith('lidar_')})
    grown.load_state_dict(state)
    kept = ('format', 'config', 'versions', 'model')
    extra = {k: v for k, v in payload.items() if k not in kept}
    # The files it was made from are named, as the other readers' are (loading never reads them).
    saved = replace(config, model=replace(config.model, **readers))
    checkpoint.save(Path(out), grown, saved, **extra)
    print(f'wrote {out}: {source} with the lidar readers {type_reader}, {object_reader}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
