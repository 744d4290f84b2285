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
Give a checkpoint the fact filter: a turn reader and its weight, every model weight kept.

    python scripts/add_fact_filter.py CHECKPOINT READER OUT [WEIGHT] [--floors]

READER is ``scripts/fact_filter.py train``'s output; WEIGHT (default 1) becomes
``model.fact_weight``. The session, the node and ``dialoc eval`` then add the filter's log
evidence to the model's belief after each turn (:mod:`dialoc_ros.model.fact_filter`).
``--floors`` sets ``model.fact_floors``: with the floor unknown, the filter weighs the floors'
shares too.
"""

from dataclasses import replace
from pathlib import Path
import sys

from dialoc_ros.model import checkpoint
from dialoc_ros.model.fact_filter import load_reader, PAYLOAD_KEY, reader_entry


def main(argv: list[str]) -> int:
    """Write OUT: CHECKPOINT with READER at WEIGHT (and the floors' shares with --floors)."""
    floors = '--floors' in argv
    argv = [a for a in argv if a != '--floors']
    if len(argv) not in (3, 4):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    source, reader_path, out = argv[:3]
    weight = float(argv[3]) if len(argv) == 4 else 1.0
    try:
        reader = load_reader(reader_path)
    except ValueError as e:
        print(e, file=sys.stderr)
        return 2
    model, config, payload = checkpoint.load(source)
    kept = ('format', 'config', 'versions', 'model', PAYLOAD_KEY)
    extra = {k: v for k, v in payload.items() if k not in kept}
    saved = replace(config, model=replace(config.model, fact_weight=weight, fact_floors=floors))
    checkpoint.save(Path(out), model, saved, **extra, **{PAYLOAD_KEY: reader_entry(reader)})
    print(f'wrote {out}: {source} with the turn reader {reader_path} at weight {weight}'
          + (', weighing the floors' if floors else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
