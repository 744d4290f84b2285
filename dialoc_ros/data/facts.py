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
The synthetic benchmark's own facts: what each turn said, and where that is true.

The generator plans every episode as facts before it words them, so it knows after every turn
which waypoints are consistent with everything said so far (the *consistent set*). It writes
that knowledge beside the WAY layout, in files the WAY reader never opens::

    facts/scans.json            {scan: {"viewpoints": [...], "rooms": [[floor, room, type], ...]}}
    facts/{split}_facts.json    {"format": ..., "split": ..., "episodes": {id: [turn, ...]}}

where a turn is ``{"facts": [[kind, *values], ...], "moved": ""|"room"|"within",
"consistent": [node index, ...], "alone": [node index, ...]}`` with node indices into that
scan's ``viewpoints``. ``alone`` (optional: benchmarks written before it lack it) holds the
waypoints where that turn's own facts hold, whatever was said before: the turn's evidence.
``rooms[i]`` is the room of viewpoint ``i`` (a corridor's type is ``hallway``). A scan of a
building family other than ``hallway`` also has ``"family": name``.
A benchmark written with ``wrong_answer_share`` keeps the true facts and sets in every turn; the
turn whose answer stated a wrong fact adds ``"wrong": {"fact": index into facts, "said": [kind,
*values]}``, so the ceiling, built on the true sets, is what the truth allows.

The facts serve scoring (the ceiling, :mod:`dialoc_ros.data.ceiling`) and training targets
only: a model's predictions use nothing but the map and the dialog. A real WAY root simply has
no ``facts/`` folder, and everything that needs it says so in one line. Dialogs edited or
replaced after the benchmark was written may no longer fit their facts (an episode missing, another
number of turns): :meth:`BenchmarkFacts.mismatch` says which episode and how.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
from typing import Any, Iterable

from dialoc_ros.data.synth.buildings import is_corridor
from dialoc_ros.data.way import Episode, WayFormatError

FACTS_FORMAT = 'dialoc-synth-facts/1'
FACTS_DIR = 'facts'
# What kind of statement a fact is, for reporting the change a turn makes by kind.
FACT_GROUPS = {
    'type': 'room type', 'object': 'object', 'window': 'window', 'doors': 'doors',
    'through': 'through a door', 'floor': 'floor', 'near': 'near an object',
    'on': 'standing on', 'facing': 'left/right', 'corner': 'corner/middle',
    'middle': 'corner/middle', 'hall_door': 'hallway door'}


class FactsMissing(WayFormatError):
    """The root has no facts (a real WAY root, or a benchmark written before facts existed)."""


class FactsMismatch(WayFormatError):
    """The facts do not describe these dialogs (edited or replaced after the benchmark was)."""


@dataclass(frozen=True)
class TurnFacts:
    """One turn: its facts, whether the observer moved, and the consistent viewpoints."""

    facts: tuple[tuple, ...]
    moved: str
    consistent: tuple[str, ...]
    alone: tuple[str, ...] | None = None     # where this turn's facts hold (None: not written)
    wrong: tuple[int, tuple] | None = None    # (fact index, the fact said instead), if wrong

    @property
    def kinds(self) -> tuple[str, ...]:
        """Each fact's kind (``type``, ``object``, ``facing``, ...), in order."""
        return tuple(f[0] for f in self.facts)


@dataclass(frozen=True)
class Room:
    """The room a viewpoint stands in."""

    floor: int
    index: int
    room_type: str

    @property
    def is_hallway(self) -> bool:
        """Whether this is a corridor (a floor may have several, or none)."""
        return is_corridor(self.room_type)


class BenchmarkFacts:
    """The facts of one split of a synthetic benchmark root."""

    def __init__(self, root: Path | str, split: str):
        self.root, self.split = Path(root), split
        path = self.path
        scans_path = self.root / FACTS_DIR / 'scans.json'
        if not path.is_file() or not scans_path.is_file():
            raise FactsMissing(f'{self.root}: no {FACTS_DIR}/{split}_facts.json; only a '
                               'synthetic benchmark written by `dialoc synth` has the facts '
                               'this needs (a real WAY root has none)')
        data = _read(path)
        if not isinstance(data, dict) or data.get('format') != FACTS_FORMAT:
            raise WayFormatError(f'{path}: expected "format": "{FACTS_FORMAT}"; written by '
                                 'another version of `dialoc synth`?')
        scans = _read(scans_path)
        self.rooms: dict[str, dict[str, Room]] = {}
        self.family: dict[str, str] = {}          # each scan's building family
        viewpoints: dict[str, list[str]] = {}
        for scan, entry in scans.items():
            viewpoints[scan] = entry['viewpoints']
            self.family[scan] = str(entry.get('family', 'hallway'))
            self.rooms[scan] = {vp: Room(int(r[0]), int(r[1]), str(r[2]))
                                for vp, r in zip(entry['viewpoints'], entry['rooms'])}
        self.scan_of: dict[str, str] = {}
        self.turns: dict[str, list[TurnFacts]] = {}
        for episode_id, record in data['episodes'].items():
            scan = record['scan']
            if scan not in viewpoints:
                raise WayFormatError(f'{path}: episode {episode_id}: scan {scan} is not in '
                                     f'{scans_path}')
            vps = viewpoints[scan]
            self.scan_of[episode_id] = scan
            self.turns[episode_id] = [
                TurnFacts(tuple(tuple(f) for f in t['facts']), t['moved'],
                          tuple(vps[i] for i in t['consistent']),
                          tuple(vps[i] for i in t['alone']) if 'alone' in t else None,
                          (int(t['wrong']['fact']), tuple(t['wrong']['said']))
                          if 'wrong' in t else None)
                for t in record['turns']]

    def __contains__(self, episode_id: str) -> bool:
        return episode_id in self.turns

    @property
    def path(self) -> Path:
        """Return the split's facts file."""
        return self.root / FACTS_DIR / f'{self.split}_facts.json'

    def mismatch(self, episodes: Iterable[Episode]) -> str | None:
        """
        Say in one line which of ``episodes`` these facts do not describe; None if they all fit.

        An episode fits when the facts hold it, in the same scan, with one entry per turn of its
        dialog: a dialog edited or replaced after the benchmark was written may not.
        """
        bad = []
        for e in episodes:
            turns = self.turns.get(e.episode_id)
            if turns is None:
                bad.append(f'episode {e.episode_id} is not in it')
            elif self.scan_of[e.episode_id] != e.scan:
                bad.append(f'episode {e.episode_id} is in scan {e.scan} in its dialog, '
                           f'{self.scan_of[e.episode_id]} in the facts')
            elif len(turns) != e.num_turns:
                bad.append(f'episode {e.episode_id} has {e.num_turns} turns in its dialog, '
                           f'{len(turns)} in the facts')
        if not bad:
            return None
        more = f' (and {len(bad) - 1} more episodes)' if len(bad) > 1 else ''
        return f'{self.path} does not match the dialogs of {self.split}: {bad[0]}{more}'

    def check(self, episodes: Iterable[Episode]) -> None:
        """Raise :class:`FactsMismatch` (the message of :meth:`mismatch`) unless all fit."""
        reason = self.mismatch(episodes)
        if reason is not None:
            raise FactsMismatch(reason)

    def room(self, scan: str, viewpoint: str) -> Room:
        """Return the room of ``viewpoint`` in ``scan``."""
        return self.rooms[scan][viewpoint]

    def consistent_on_floor(self, episode_id: str, turn: int, floor: int) -> list[str]:
        """Return the consistent viewpoints after ``turn`` (0-based) that lie on ``floor``."""
        scan = self.scan_of[episode_id]
        return [vp for vp in self.turns[episode_id][turn].consistent
                if self.rooms[scan][vp].floor == floor]

    def has_alone(self) -> bool:
        """Whether every turn carries its ``alone`` set (benchmarks written before lack them)."""
        return all(t.alone is not None for turns in self.turns.values() for t in turns)

    def alone_on_floor(self, episode_id: str, turn: int, floor: int) -> list[str]:
        """
        Return the viewpoints on ``floor`` where the facts of ``turn`` (0-based) alone hold.

        Raises :class:`FactsMissing` for a benchmark written before these sets were.
        """
        alone = self.turns[episode_id][turn].alone
        if alone is None:
            raise FactsMissing(f'{self.root}: {self.split}_facts.json has no per-turn "alone" '
                               'sets; write the benchmark again with this `dialoc synth`')
        scan = self.scan_of[episode_id]
        return [vp for vp in alone if self.rooms[scan][vp].floor == floor]


def has_facts(root: Path | str, split: str) -> bool:
    """Whether ``root`` carries the facts of ``split``."""
    return (Path(root) / FACTS_DIR / f'{split}_facts.json').is_file()


def _read(path: Path) -> Any:
    try:
        with path.open('rb') as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise WayFormatError(f'{path}: cannot read facts ({e})') from None
