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
Observers who are wrong once: one fact of one answer replaced by a realistic wrong one.

A wrong fact is of a kind people get wrong: the colour of a named thing (a blue sofa that is
grey), left for right, a room type taken for a similar one (a kitchen for a dining room), or
what is through a door. Each candidate is checked against the scene, so the wrong fact really
contradicts where the observer stands. The generator (``SynthConfig.wrong_answer_share``) draws
the episodes and the fact from its own random stream, so the dialog is the clean dialog with
that one answer changed; the facts file keeps the truth and notes the wrong fact beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from dialoc_ros.data.synth.buildings import KINDS
from dialoc_ros.data.synth.dialogs import EpisodePlan, Fact, room_holds, Scene
import numpy as np

# Room types an observer may take a room for (the first of each is the likeliest mistake).
CONFUSED_ROOMS = {
    'dining room': ('kitchen', 'living room'), 'kitchen': ('dining room', 'laundry room'),
    'living room': ('dining room', 'office'), 'bedroom': ('office', 'living room'),
    'bathroom': ('laundry room', 'closet'), 'laundry room': ('bathroom', 'closet'),
    'closet': ('laundry room', 'bathroom'), 'office': ('bedroom', 'living room'),
    'gym': ('office', 'living room'), 'hallway': ('living room', 'dining room'),
}
# Which kinds of fact can be said wrong, and how the report names the mistake.
WRONG_KINDS = {'object': 'colour', 'on': 'colour', 'facing': 'side', 'type': 'room',
               'through': 'room', 'hall_door': 'room'}


@dataclass(frozen=True)
class WrongFact:
    """The one wrong fact of an episode: turn ``turn``'s fact ``index`` said as ``said``."""

    turn: int
    index: int
    said: Fact

    def as_json(self) -> dict:
        """Return the entry a turn of the facts file carries beside its true facts."""
        return {'fact': self.index, 'said': [self.said.kind, *self.said.values]}


def wrong_versions(scene: Scene, node: int, fact: Fact) -> list[Fact]:
    """
    Return the realistic wrong versions of ``fact`` (true at ``node``), each false there.

    Empty where the fact has none (a window, a count of doors, an object without its colour).
    """
    k, v = fact.kind, fact.values
    info = scene.rooms[scene.room_of(node)]
    if k in ('object', 'on') and v[1] and v[0] in KINDS and v[0] != 'stairs':
        options = [replace(fact, values=(v[0], c)) for c in KINDS[v[0]].colours if c != v[1]]
    elif k == 'facing' and v[2] in (1, 3):
        options = [replace(fact, values=(v[0], v[1], 4 - v[2]))]
    elif k in ('type', 'through', 'hall_door'):
        options = [replace(fact, values=(t,)) for t in CONFUSED_ROOMS.get(v[0], ())]
    else:
        return []
    if k in ('type', 'object', 'through'):
        return [f for f in options if not room_holds(f, info)]
    return [f for f in options if not scene.node_holds(f, node)]


def choose_wrong(rng: np.random.Generator, scene: Scene, plan: EpisodePlan) -> WrongFact | None:
    """Pick one fact of the plan uniformly among those with a wrong version, and that version."""
    candidates = []
    for t, turn in enumerate(plan.turns):
        for i, fact in enumerate(turn.facts):
            versions = wrong_versions(scene, turn.path[-1], fact)
            if versions:
                candidates.append((t, i, versions))
    if not candidates:
        return None
    t, i, versions = candidates[int(rng.integers(len(candidates)))]
    return WrongFact(t, i, versions[int(rng.integers(len(versions)))])


def said_plan(plan: EpisodePlan, wrong: WrongFact) -> EpisodePlan:
    """Return ``plan`` with the wrong fact in place of the true one (the plan itself is kept)."""
    turns = list(plan.turns)
    facts = list(turns[wrong.turn].facts)
    facts[wrong.index] = wrong.said
    turns[wrong.turn] = replace(turns[wrong.turn], facts=facts)
    return replace(plan, turns=turns)
