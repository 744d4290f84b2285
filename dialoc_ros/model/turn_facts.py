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
What a turn said, as a vector in the map labels' vocabulary (``train.oracle_turn_facts``).

That setting is a diagnostic. The generator plans each turn as facts
(:mod:`dialoc_ros.data.facts`) before it words them. :func:`turn_vector` writes a turn's facts
as one multi-hot vector whose slots use the names of :mod:`~dialoc_ros.model.map_labels` (room
types, furniture, colours, a window, the door count, corner or middle) and a few of their own
(left/right's objects and side, the room seen through a door, the hallway's doors, the
floor). :class:`TurnFactWriter` maps it linearly onto the
text encoder's width, starting at zero, and the training loop adds it to every token of that
turn. A model handed it is told exactly what each turn says, so what it still fails to use is
the fusion's part, not the words'. No localizer has these facts: every command that localizes
refuses such a checkpoint, and ``scripts/oracle_map_facts.py`` scores it.
"""

from __future__ import annotations

from typing import Sequence

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.model.map_labels import COLOUR_CLASSES, DOOR_CLASSES, ITEM_CLASSES, ROOM_CLASSES
import numpy as np
import torch
from torch import nn

ROOMS = ROOM_CLASSES[1:]
ITEMS = ITEM_CLASSES[1:]
COLOURS = COLOUR_CLASSES[1:]
LANDMARKS = ITEMS + ('door', 'window')        # what a left/right turn faces or sees
SIDES = (1, 2, 3)
# Slot groups, in order: (name, size). An object's kind and colour also take one joint slot,
# so that two objects of one turn keep their colours apart.
SLOTS = (('type', len(ROOMS)), ('through', len(ROOMS)), ('hall_door', len(ROOMS)),
         ('object', len(ITEMS)), ('object_colour', len(ITEMS) * len(COLOURS)),
         ('near', len(ITEMS)), ('on', len(ITEMS) * len(COLOURS)),
         ('facing_anchor', len(LANDMARKS)), ('facing_other', len(LANDMARKS) * len(SIDES)),
         ('window', 2), ('doors', len(DOOR_CLASSES) - 1), ('corner', 1), ('middle', 1),
         ('floor', 2))
OFFSETS = dict(zip((n for n, _ in SLOTS), np.cumsum([0] + [s for _, s in SLOTS[:-1]])))
TURN_FACT_SIZE = int(sum(s for _, s in SLOTS))


def _index(values: Sequence, value) -> int | None:
    return values.index(value) if value in values else None


def _pair(kind: str, colour: str) -> int | None:
    k, c = _index(ITEMS, kind), _index(COLOURS, colour)
    return None if k is None or c is None else k * len(COLOURS) + c


def turn_slots(facts: Sequence[tuple]) -> list[int]:
    """
    Return the slots of one turn's ``facts`` in the vector of :func:`turn_vector`.

    The facts are as :class:`~dialoc_ros.data.facts.TurnFacts` holds them; a value outside the
    vocabulary has no slot.
    """
    slots = []

    def put(group: str, i: int | None) -> None:
        if i is not None:
            slots.append(int(OFFSETS[group]) + i)

    for fact in facts:
        kind, values = fact[0], fact[1:]
        if kind in ('type', 'through', 'hall_door'):
            put(kind, _index(ROOMS, values[0]))
        elif kind == 'object':
            put('object', _index(ITEMS, values[0]))
            put('object_colour', _pair(values[0], values[1]))
        elif kind == 'near':
            put('near', _index(ITEMS, values[0]))
        elif kind == 'on':
            put('on', _pair(values[0], values[1]))
        elif kind == 'facing':
            put('facing_anchor', _index(LANDMARKS, values[0]))
            other, side = _index(LANDMARKS, values[1]), _index(SIDES, int(values[2]))
            put('facing_other', None if other is None or side is None
                else other * len(SIDES) + side)
        elif kind == 'window':
            put('window', int(bool(values[0])))
        elif kind == 'doors':
            put('doors', min(int(values[0]), len(DOOR_CLASSES) - 1) - 1)
        elif kind in ('corner', 'middle'):
            put(kind, 0)
        elif kind == 'floor':
            put('floor', min(int(values[0]), 1))
    return slots


def turn_vector(facts: Sequence[tuple]) -> np.ndarray:
    """Return one turn's facts as a multi-hot float32 vector of ``TURN_FACT_SIZE``."""
    out = np.zeros(TURN_FACT_SIZE, np.float32)
    out[turn_slots(facts)] = 1.0
    return out


class TurnFactWriter(nn.Module):
    """A turn's fact vector mapped onto the text width; zero at the start."""

    def __init__(self, text_dim: int):
        super().__init__()
        self.linear = nn.Linear(TURN_FACT_SIZE, text_dim)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, vectors: torch.Tensor) -> torch.Tensor:
        """Map fact vectors [B, T, F] to additions [B, T, 1, text_dim], one for each turn."""
        return self.linear(vectors).unsqueeze(2)


class TurnFactVectors:
    """
    The fact vectors of a batch's turns, for an :class:`~dialoc_ros.model.data.EpisodeDataset`.

    A batch names its episodes by their index in ``episodes`` (the dataset's list) and keeps each
    episode's last ``num_turns`` turns; a padded turn gets zeros.
    """

    def __init__(self, facts: BenchmarkFacts, episodes: Sequence):
        self.facts, self.episodes = facts, list(episodes)
        self._vectors: dict[str, np.ndarray] = {}

    def of_episode(self, episode) -> np.ndarray:
        """Return the vectors [turns, F] of every turn of ``episode``."""
        eid = episode.episode_id
        if eid not in self._vectors:
            if eid not in self.facts:
                raise ValueError(f'episode {eid} has no facts in {self.facts.root}')
            turns = self.facts.turns[eid]
            if len(turns) != episode.num_turns:
                raise ValueError(f'episode {eid}: {len(turns)} turns of facts in '
                                 f'{self.facts.root} for {episode.num_turns} dialog turns')
            self._vectors[eid] = np.stack([turn_vector(t.facts) for t in turns])
        return self._vectors[eid]

    def __call__(self, index: torch.Tensor, num_turns: torch.Tensor, turns: int) -> torch.Tensor:
        """Return vectors [B, turns, F] of the episodes ``index`` [B] keeping ``num_turns``."""
        out = torch.zeros(len(index), turns, TURN_FACT_SIZE)
        for row, (i, n) in enumerate(zip(index.tolist(), num_turns.tolist())):
            vectors = self.of_episode(self.episodes[i])
            out[row, :n] = torch.from_numpy(vectors[len(vectors) - n:])
        return out
