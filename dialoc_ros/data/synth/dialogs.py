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
Dialogs for synthetic episodes: what the observer says, planned from the true scene.

An episode is planned as facts first and worded second. Facts are predicates that can be checked
against any room (room type, an object and its colour, windows, doors, what is through a door,
the floor) or any waypoint of a room (what is near, what is left or right of a heading anchored
on something visible, corner or middle). Because the planner can check every fact against every
room, it knows how many rooms are still consistent after each turn; it starts with an ambiguous
fact and then picks facts that narrow the set down, as a helpful observer would. The wording
step turns the facts into varied text (synonyms, filler, lower case, the odd typo); the
paraphrase of a dialog words the same facts again in the other register.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import math

from dialoc_ros.data.synth.buildings import Building, is_corridor, Item
from dialoc_ros.data.synth.graph import NavGraph
import numpy as np

TURN_COUNT_P = {1: 0.07, 2: 0.24, 3: 0.31, 4: 0.22, 5: 0.10, 6: 0.06}
MOVE_P = 0.2
NEAR_M = 1.6
# In a room, a spot is in a corner when two walls are nearer than CORNER_M, in the middle when
# every wall is farther than MIDDLE_M (the hallway has no corners).
CORNER_M = 1.3
MIDDLE_M = 1.8

ROOM_WORDS = {
    'bedroom': ('bedroom', 'bed room', 'bedroom', 'sleeping room'),
    'bathroom': ('bathroom', 'restroom', 'washroom', 'bathroom'),
    'kitchen': ('kitchen', 'kitchen', 'kitchen area'),
    'living room': ('living room', 'lounge', 'family room', 'sitting room'),
    'dining room': ('dining room', 'dining area', 'dining room'),
    'office': ('office', 'study', 'home office'),
    'laundry room': ('laundry room', 'laundry', 'utility room'),
    'closet': ('closet', 'walk-in closet', 'storage room'),
    'gym': ('gym', 'home gym', 'workout room'),
    'hallway': ('hallway', 'corridor', 'hall'),
}
# The room types only the other building families have (data.synth.families), kept apart so
# that ROOM_WORDS stays the vocabulary the bundled model and the answer spaces were built on.
FAMILY_ROOM_WORDS = {
    'open office': ('open office', 'open-plan office', 'office floor'),
    'meeting room': ('meeting room', 'conference room', 'boardroom'),
    'classroom': ('classroom', 'class room', 'lecture room'),
    'canteen': ('canteen', 'cafeteria', 'lunch room'),
    'ward room': ('ward room', 'patient room', 'ward'),
    'storage hall': ('storage hall', 'warehouse floor', 'stockroom'),
    'loading dock': ('loading dock', 'loading bay', 'dock'),
}
ITEM_WORDS = {
    'bed': ('bed',), 'nightstand': ('nightstand', 'bedside table', 'night stand'),
    'wardrobe': ('wardrobe', 'armoire'), 'desk': ('desk', 'work desk'),
    'toilet': ('toilet', 'loo'), 'sink': ('sink', 'basin'),
    'bathtub': ('bathtub', 'bath tub', 'tub'), 'shower': ('shower', 'shower stall'),
    'stove': ('stove', 'cooker', 'oven'), 'fridge': ('fridge', 'refrigerator'),
    'counter': ('counter', 'countertop', 'kitchen counter'), 'sofa': ('sofa', 'couch'),
    'armchair': ('armchair', 'arm chair', 'recliner'),
    'coffee table': ('coffee table', 'low table'), 'tv': ('tv', 'television', 'tv screen'),
    'rug': ('rug', 'carpet'), 'fireplace': ('fireplace', 'fire place'),
    'piano': ('piano',), 'bookshelf': ('bookshelf', 'bookcase', 'book shelf'),
    'plant': ('plant', 'potted plant', 'houseplant'),
    'dining table': ('dining table', 'big table with chairs'),
    'kitchen table': ('kitchen table', 'small table with chairs'),
    'cabinet': ('cabinet', 'cupboard'), 'washing machine': ('washing machine', 'washer'),
    'dryer': ('dryer', 'tumble dryer'), 'shelves': ('shelves', 'shelving', 'storage shelves'),
    'treadmill': ('treadmill', 'running machine'),
    'weight bench': ('weight bench', 'bench press'),
    'exercise mat': ('exercise mat', 'yoga mat'), 'bench': ('bench', 'wooden bench'),
    'stairs': ('stairs', 'staircase', 'steps'),
}
SIDES = ('ahead of me', 'on my right', 'behind me', 'on my left')


def room_words(room_type: str) -> tuple[str, ...]:
    """Return the words for a room type, of any building family."""
    return ROOM_WORDS.get(room_type) or FAMILY_ROOM_WORDS[room_type]


@dataclass(frozen=True)
class RoomInfo:
    """What an observer can say about a room; the key is (floor, room index)."""

    key: tuple[int, int]
    room_type: str
    objects: frozenset[tuple[str, str]]
    num_doors: int
    has_window: bool
    through: frozenset[str]
    num_floors: int


@dataclass(frozen=True)
class Fact:
    """One statement: ``kind`` plus its values. Room facts test rooms, position facts nodes."""

    kind: str
    values: tuple = ()

    @property
    def is_room_fact(self) -> bool:
        return self.kind in ('type', 'object', 'window', 'doors', 'through', 'floor')


def room_facts(info: RoomInfo) -> list[Fact]:
    """Every room-level fact true of ``info``."""
    facts = [Fact('type', (info.room_type,)), Fact('window', (info.has_window,)),
             Fact('doors', (info.num_doors,))]
    facts += [Fact('object', (k, c)) for k, c in sorted(info.objects) if k != 'stairs']
    facts += [Fact('object', (k, '')) for k in sorted({k for k, _ in info.objects})]
    facts += [Fact('through', (t,)) for t in sorted(info.through)]
    if info.num_floors > 1:
        facts.append(Fact('floor', (info.key[0],)))
    return facts


def room_holds(fact: Fact, info: RoomInfo) -> bool:
    """Whether room ``info`` is consistent with room fact ``fact``."""
    k, v = fact.kind, fact.values
    if k == 'type':
        return info.room_type == v[0]
    if k == 'object':
        return any(o == v[0] and (not v[1] or c == v[1]) for o, c in info.objects)
    if k == 'window':
        return info.has_window == v[0]
    if k == 'doors':
        return info.num_doors == v[0]
    if k == 'through':
        return v[0] in info.through
    if k == 'floor':
        return info.key[0] == v[0]
    raise ValueError(f'not a room fact: {fact}')


class Scene:
    """A building with its graph, seen as rooms and waypoints an observer can talk about."""

    def __init__(self, building: Building, graph: NavGraph):
        self.building = building
        self.graph = graph
        n_floors = len(building.floors)
        self.rooms: dict[tuple[int, int], RoomInfo] = {}
        self.adjacent: dict[tuple[int, int], set[tuple[int, int]]] = {}
        for floor in building.floors:
            for room in floor.rooms:
                doors = floor.doors_of(room.index)
                others = [d.b if d.a == room.index else d.a for d in doors]
                key = (floor.level, room.index)
                self.adjacent[key] = {(floor.level, o) for o in others}
                self.rooms[key] = RoomInfo(
                    key, room.room_type, frozenset((i.kind, i.colour) for i in room.items),
                    len(doors), any(w.room == room.index for w in floor.windows),
                    frozenset(floor.rooms[o].room_type for o in others), n_floors)
        stairs = [(f.level, f.stairs_room) for f in building.floors if f.stairs_room >= 0]
        if len(stairs) == 2:               # the floors meet at the stairs
            self.adjacent[stairs[0]].add(stairs[1])
            self.adjacent[stairs[1]].add(stairs[0])
        self._position_cache: dict[int, frozenset[Fact]] = {}
        self.room_nodes: dict[tuple[int, int], list[int]] = {}
        for i, node in enumerate(graph.nodes):
            if node.door < 0:
                self.room_nodes.setdefault((node.floor, node.room), []).append(i)

    def room_of(self, node: int) -> tuple[int, int]:
        n = self.graph.nodes[node]
        return n.floor, n.room

    def items(self, key: tuple[int, int]) -> list[Item]:
        return self.building.floors[key[0]].rooms[key[1]].items

    def consistent(self, facts: list[Fact], within: set[tuple[int, int]] | None = None
                   ) -> set[tuple[int, int]]:
        keys = within if within is not None else set(self.rooms)
        return {k for k in keys if all(room_holds(f, self.rooms[k]) for f in facts)}

    def waypoints_where(self, facts: list[Fact], within: set[tuple[int, int]] | None = None
                        ) -> list[int]:
        """Return the waypoints (of rooms ``within``, default all) where all ``facts`` hold."""
        rooms = self.consistent([f for f in facts if f.is_room_fact], within)
        position = [f for f in facts if not f.is_room_fact]
        return sorted(i for k in rooms for i in self.room_nodes.get(k, [])
                      if all(self.node_holds(f, i) for f in position))

    # -- position facts -----------------------------------------------------------------

    def nearest_item(self, node: int) -> Item | None:
        """Return the furniture nearest ``node`` within NEAR_M (footprint distance), or None."""
        x, y = self.graph.nodes[node].xy
        best, best_d = None, NEAR_M
        for item in self.items(self.room_of(node)):
            if item.kind == 'rug' or item.kind == 'exercise mat':
                continue
            r = item.rect
            d = math.hypot(max(r.x0 - x, 0, x - r.x1), max(r.y0 - y, 0, y - r.y1))
            if d < best_d:
                best, best_d = item, d
        return best

    def side_of(self, node: int, heading_xy: tuple[float, float],
                target_xy: tuple[float, float]) -> int:
        """0 ahead, 1 right, 2 behind, 3 left of a heading (y down, so clockwise is right)."""
        x, y = self.graph.nodes[node].xy
        a = math.atan2(heading_xy[1] - y, heading_xy[0] - x)
        b = math.atan2(target_xy[1] - y, target_xy[0] - x)
        turn = (math.degrees(b - a) + 45.0) % 360.0
        return int(turn // 90.0)

    def landmarks(self, key: tuple[int, int]) -> list[tuple[str, tuple[float, float]]]:
        """Named things of a room with a position: its furniture, doors and windows."""
        floor = self.building.floors[key[0]]
        marks = [(i.kind, i.rect.center) for i in self.items(key) if i.kind != 'rug']
        marks += [('door', d.xy) for d in floor.doors_of(key[1])]
        marks += [('window', ((w.p0[0] + w.p1[0]) / 2, (w.p0[1] + w.p1[1]) / 2))
                  for w in floor.windows if w.room == key[1]]
        return marks

    def position_facts(self, node: int) -> list[Fact]:
        """Position facts true at ``node``."""
        key = self.room_of(node)
        x, y = self.graph.nodes[node].xy
        facts = []
        near = self.nearest_item(node)
        if near is not None:
            facts.append(Fact('near', (near.kind,)))
        for item in self.items(key):
            if not item.obstacle and item.rect.contains(x, y):
                facts.append(Fact('on', (item.kind, item.colour)))
        marks = self.landmarks(key)
        unique = [m for m in marks if sum(1 for n, _ in marks if n == m[0]) == 1]
        for anchor, a_xy in unique:
            for other, o_xy in unique:
                if other != anchor:
                    side = self.side_of(node, a_xy, o_xy)
                    if side != 0:
                        facts.append(Fact('facing', (anchor, other, side)))
        floor = self.building.floors[key[0]]
        r = floor.rooms[key[1]].rect
        corridor = is_corridor(floor.rooms[key[1]].room_type)
        walls = sorted((x - r.x0, r.x1 - x, y - r.y0, r.y1 - y))
        if walls[1] < CORNER_M and not corridor:
            facts.append(Fact('corner', ()))
        elif walls[0] > MIDDLE_M:
            facts.append(Fact('middle', ()))
        if corridor and floor.doors_of(key[1]):
            best = min(floor.doors_of(key[1]),
                       key=lambda d: math.hypot(d.xy[0] - x, d.xy[1] - y))
            if math.hypot(best.xy[0] - x, best.xy[1] - y) < 1.8:
                other = best.b if best.a == key[1] else best.a
                facts.append(Fact('hall_door', (floor.rooms[other].room_type,)))
        return facts

    def node_holds(self, fact: Fact, node: int) -> bool:
        """Whether ``node`` is consistent with position fact ``fact``."""
        facts = self._position_cache.get(node)
        if facts is None:
            facts = self._position_cache[node] = frozenset(self.position_facts(node))
        return fact in facts


@dataclass
class Turn:
    """A planned turn: the locator's intent, the observer's facts, the path walked."""

    intent: str
    facts: list[Fact]
    path: list[int]
    moved: str = ''                 # '', 'room' or 'within'
    candidates: int = 0             # rooms still consistent after this turn
    candidate_nodes: int = 0        # waypoints still consistent after this turn
    consistent: list[int] = field(default_factory=list)   # those waypoints (node indices)
    alone: list[int] = field(default_factory=list)   # waypoints where this turn's facts hold


@dataclass
class EpisodePlan:
    """An episode before wording: the start node and the turns."""

    start: int
    turns: list[Turn] = field(default_factory=list)
    closing: bool = False           # the dialog ends on a Locator message


def _pick(rng: np.random.Generator, options: list, scores: list[float], greedy: float) -> object:
    """Pick the lowest-score option with probability ``greedy``, otherwise uniformly."""
    if rng.random() < greedy:
        best = min(scores)
        options = [o for o, s in zip(options, scores) if s == best]
    return options[int(rng.integers(len(options)))]


def plan_episode(rng: np.random.Generator, scene: Scene) -> EpisodePlan:
    """Plan one episode: a start waypoint, 1 to 6 turns of facts, sometimes a move."""
    starts = [i for nodes in scene.room_nodes.values() for i in nodes]
    node = starts[int(rng.integers(len(starts)))]
    plan = EpisodePlan(node)
    n_turns = int(rng.choice(list(TURN_COUNT_P), p=list(TURN_COUNT_P.values())))
    room_said: list[Fact] = []
    pos_said: list[Fact] = []
    candidates = set(scene.rooms)
    for t in range(n_turns):
        path = [node]
        moved = ''
        if t > 0 and rng.random() < MOVE_P:
            node, path, moved = _move(rng, scene, node)
            pos_said = []
            if moved == 'room':
                room_said = []
                candidates = set().union(*(scene.adjacent[k] for k in candidates))
        key = scene.room_of(node)
        true_room = [f for f in room_facts(scene.rooms[key]) if f not in room_said]
        true_pos = [f for f in scene.position_facts(node) if f not in pos_said]
        facts: list[Fact] = []
        if t == 0 or moved == 'room':
            # Open ambiguous: the room type, or one thing seen, mostly without its colour.
            first = [f for f in true_room if f.kind == 'type'] if rng.random() < 0.65 else \
                [f for f in true_room
                 if f.kind == 'object' and (not f.values[1] or rng.random() < 0.3)]
            first = first or [f for f in true_room if f.kind == 'type']
            facts.append(first[int(rng.integers(len(first)))])
            intent = 'open' if t == 0 else 'move_room'
        else:
            intent = ''
        if moved == 'within':
            intent = 'move_within'
        n_facts = 1 if t == 0 else int(rng.choice([1, 2, 3], p=[0.45, 0.4, 0.15]))
        while len(facts) < n_facts:
            remaining = candidates & scene.consistent(
                room_said + [f for f in facts if f.is_room_fact])
            room_options = [f for f in true_room if f not in facts]
            pos_options = [f for f in true_pos if f not in facts and not (
                f.kind == 'facing' and any(g.kind == 'facing' for g in facts))]
            if room_options and (not pos_options or (len(remaining) > 1 and rng.random() < 0.8)):
                scores = [len(scene.consistent([f], remaining)) for f in room_options]
                facts.append(_pick(rng, room_options, scores, greedy=0.7))
            elif pos_options:
                nodes = [i for k in remaining for i in scene.room_nodes.get(k, [])]
                scores = [sum(scene.node_holds(f, i) for i in nodes) for f in pos_options]
                facts.append(_pick(rng, pos_options, scores, greedy=0.6))
            else:
                break
        if not facts:   # everything true has been said: the observer repeats the room type
            facts.append(Fact('type', (scene.rooms[key].room_type,)))
        room_said += [f for f in facts if f.is_room_fact]
        pos_said += [f for f in facts if not f.is_room_fact]
        candidates = candidates & scene.consistent(room_said)
        alive = scene.waypoints_where(room_said + pos_said, candidates)
        plan.turns.append(Turn(intent or facts[0].kind, facts, path, moved,
                               len(candidates), len(alive), alive,
                               scene.waypoints_where(facts)))
    plan.closing = rng.random() < 0.12
    return plan


def _move(rng: np.random.Generator, scene: Scene, node: int) -> tuple[int, list[int], str]:
    """Walk through a door into a neighbouring room, or to another spot of the same room."""
    key = scene.room_of(node)
    geo = scene.graph.geodesic_m
    if rng.random() < 0.6:
        rooms = sorted(k for k in scene.adjacent[key] if k[0] == key[0] and k in scene.room_nodes)
        if rooms:
            target_room = rooms[int(rng.integers(len(rooms)))]
            near = sorted(scene.room_nodes[target_room], key=lambda i: geo[node, i])
            goal = near[int(rng.integers(min(2, len(near))))]
            return goal, _shortest_path(scene.graph, node, goal), 'room'
    others = [i for i in scene.room_nodes[key] if i != node]
    if not others:
        return node, [node], ''
    goal = others[int(rng.integers(len(others)))]
    return goal, _shortest_path(scene.graph, node, goal), 'within'


def _shortest_path(graph: NavGraph, a: int, b: int) -> list[int]:
    """Node sequence from ``a`` to ``b`` following decreasing geodesic distance to ``b``."""
    path = [a]
    while path[-1] != b:
        here = path[-1]
        step = min(graph.neighbours(here), key=lambda n: graph.geodesic_m[n, b] +
                   math.dist(graph.nodes[here].xy, graph.nodes[n].xy))
        path.append(step)
    return path


# -- wording ------------------------------------------------------------------------------

OPEN_Q = ('hi! what do you see around you?', 'hello, can you describe where you are?',
          'hey there. what can you see?', 'hi, tell me about the room you are in.',
          'hello! where are you right now?', 'what do you see?')
QUESTIONS = {
    'type': ('what kind of room is it?', 'which room are you in?',
             'do you know what room that is?'),
    'object': ('what furniture is around you?', 'anything distinctive in the room?',
               'what else can you see in there?', 'can you describe the furniture?',
               'is there anything big in the room?'),
    'window': ('are there any windows?', 'do you see a window?', 'any windows in that room?'),
    'doors': ('how many doors does the room have?', 'how many doorways can you see?'),
    'through': ('what can you see through the door?', 'what is on the other side of the doorway?',
                'can you peek through the door? what room is next to you?'),
    'floor': ('are you upstairs or downstairs?', 'which floor are you on?'),
    'near': ('what are you standing next to?', 'what is closest to you?',
             'what is right beside you?'),
    'on': ('what is under your feet?', 'what are you standing on?'),
    'facing': ('which way are you facing? what is on your left and right?',
               'if you face something you can name, what is to your sides?',
               'tell me what is around you, left and right.'),
    'corner': ('where in the room are you standing?', 'are you near a wall or in the middle?'),
    'middle': ('where in the room are you standing?', 'are you near a wall or in the middle?'),
    'hall_door': ('which doors are close to you?', 'what room is the closest door to?'),
    'move_room': ('can you walk through the nearest door and tell me what you see?',
                  'please step out of the room, where do you end up?',
                  'could you go through a doorway and describe the next room?'),
    'move_within': ('can you walk a few steps across the room and tell me what is near you?',
                    'please move to another spot in the room. what do you see now?'),
}
CLOSING = ('ok, i think i know where you are.', 'great, thanks! i have a guess.',
           'got it, thank you.', 'alright, that helps a lot.')
FILLER = ('um, ', 'ok so ', 'yeah, ', 'hmm ', 'well, ', 'so ', 'uh ', 'okay, ')


def _a(phrase: str) -> str:
    """Return the indefinite article for ``phrase``."""
    return 'an' if phrase[0] in 'aeio' or phrase.startswith(('un', 'up')) else 'a'


def _c(rng: np.random.Generator, options) -> str:
    return options[int(rng.integers(len(options)))]


def _thing(rng: np.random.Generator, kind: str, colour: str = '') -> str:
    word = _c(rng, ITEM_WORDS.get(kind, (kind,)))
    return f'{colour} {word}' if colour else word


def word_fact(rng: np.random.Generator, fact: Fact, written: bool) -> str:
    """One fact as a clause; ``written`` picks full sentences over spoken fragments."""
    k, v = fact.kind, fact.values
    if k == 'type':
        room = _c(rng, room_words(v[0]))
        a = _a(room)
        return _c(rng, (f'I am in {a} {room}.', f'This looks like {a} {room}.',
                        f'I believe I am standing in {a} {room}.') if written else
                  (f"i'm in {a} {room}", f'looks like {a} {room}', f'{a} {room} i think',
                   f'im in the {room}', f'pretty sure this is {a} {room}'))
    if k == 'object':
        thing = _thing(rng, v[0], v[1])
        a = _a(thing)
        if v[0] == 'stairs' or v[0] == 'shelves':
            a = 'some'
        return _c(rng, (f'There is {a} {thing} here.', f'I can see {a} {thing}.',
                        f'The room contains {a} {thing}.') if written else
                  (f'there is {a} {thing}', f'i see {a} {thing}', f"there's {a} {thing} here",
                   f'i can see {a} {thing}', f'{a} {thing}'))
    if k == 'window':
        if v[0]:
            return _c(rng, ('There is a window in this room.', 'I can see a window.')
                      if written else ('there is a window', 'i see a window', 'got a window'))
        return _c(rng, ('There are no windows here.', 'The room has no windows.')
                  if written else ('no windows', "there's no window", 'no windows at all'))
    if k == 'doors':
        n = v[0]
        word = {1: 'one', 2: 'two', 3: 'three', 4: 'four'}.get(n, str(n))
        plural = 'door' if n == 1 else 'doors'
        return _c(rng, (f'The room has {word} {plural}.', f'I count {word} {plural}.')
                  if written else (f'{word} {plural}', f'there are {word} {plural}',
                                   f'i see {word} {plural}'))
    if k == 'through':
        room = _c(rng, room_words(v[0]))
        a = _a(room)
        return _c(rng, (f'Through the doorway I can see {a} {room}.',
                        f'One door leads to {a} {room}.') if written else
                  (f'through the door i see {a} {room}', f'theres {a} {room} through the door',
                   f'one door goes to {a} {room}'))
    if k == 'floor':
        up = v[0] > 0
        return _c(rng, ('I am on the upper floor.', 'I am upstairs.') if up else
                  ('I am on the ground floor.', 'I am downstairs.')) if written else \
            _c(rng, ("i'm upstairs", 'upper floor') if up else ("i'm downstairs", 'ground floor'))
    if k == 'near':
        thing = _thing(rng, v[0])
        return _c(rng, (f'I am standing next to the {thing}.', f'The {thing} is right beside me.')
                  if written else (f"i'm next to the {thing}", f'right by the {thing}',
                                   f'standing near the {thing}', f'the {thing} is beside me'))
    if k == 'on':
        thing = _thing(rng, v[0], v[1])
        return _c(rng, (f'I am standing on {_a(thing)} {thing}.',
                        f'There is {_a(thing)} {thing} under my feet.') if written else
                  (f"i'm standing on {_a(thing)} {thing}", f'on the {thing}'))
    if k == 'facing':
        anchor = 'the ' + (v[0] if v[0] in ('door', 'window') else _thing(rng, v[0]))
        other = 'the ' + (v[1] if v[1] in ('door', 'window') else _thing(rng, v[1]))
        side = SIDES[v[2]]
        return _c(rng, (f'I am facing {anchor}, and {other} is {side}.',
                        f'Facing {anchor}, I have {other} {side}.') if written else
                  (f"i'm facing {anchor}, {other} is {side}", f'facing {anchor}. {other} {side}',
                   f'if i look at {anchor}, {other} is {side}'))
    if k == 'corner':
        return _c(rng, ('I am in a corner of the room.', 'I am standing in the corner.')
                  if written else ("i'm in the corner", 'in a corner', 'kind of in the corner'))
    if k == 'middle':
        return _c(rng, ('I am in the middle of the room.', 'I am standing in the centre.')
                  if written else ("i'm in the middle of the room", 'middle of the room'))
    if k == 'hall_door':
        room = _c(rng, room_words(v[0]))
        a = _a(room)
        return _c(rng, (f'I am next to the door of {a} {room}.',
                        f'The closest door leads to {a} {room}.') if written else
                  (f"i'm by the door to {a} {room}", f'the closest door goes into {a} {room}'))
    raise ValueError(f'no wording for {fact}')


def _typo(rng: np.random.Generator, text: str) -> str:
    words = text.split(' ')
    long_words = [i for i, w in enumerate(words) if len(w) > 4 and w.isalpha()]
    if not long_words:
        return text
    i = long_words[int(rng.integers(len(long_words)))]
    w = words[i]
    j = int(rng.integers(1, len(w) - 2))
    words[i] = w[:j] + w[j + 1] + w[j] + w[j + 2:]
    return ' '.join(words)


def word_turn(rng: np.random.Generator, turn: Turn, first: bool,
              written: bool) -> tuple[str, str]:
    """Word a planned turn as its (locator, observer) messages."""
    if first:
        question = _c(rng, OPEN_Q)
    else:
        question = _c(rng, QUESTIONS.get(turn.intent, QUESTIONS['object']))
    clauses = [word_fact(rng, f, written) for f in turn.facts]
    if turn.moved == 'room':
        clauses.insert(0, _c(rng, ('I walked through the door.', 'I went into the next room.'))
                       if written else _c(rng, ('ok i walked through the door', 'walked out',
                                                'went through the doorway')))
    elif turn.moved == 'within':
        clauses.insert(0, 'I moved to another spot.' if written else
                       _c(rng, ('ok i moved', 'walked over a bit', 'moved a few steps')))
    if written:
        answer = ' '.join(c[0].upper() + c[1:] for c in clauses)
        question = question[0].upper() + question[1:]
    else:
        answer = ', '.join(clauses)
        if rng.random() < 0.3:
            answer = _c(rng, FILLER) + answer
        if rng.random() < 0.08:
            answer = _typo(rng, answer)
        if rng.random() < 0.06:
            question = _typo(rng, question)
        if rng.random() < 0.35:
            answer = answer[0].upper() + answer[1:]
    return question, answer


def word_plan(rng: np.random.Generator, plan: EpisodePlan, paraphrase_of: list[bool] | None = None,
              said: EpisodePlan | None = None, say=None,
              closings: tuple[str, ...] = CLOSING) -> tuple[list[str], list[bool]]:
    """
    Word a plan as a dialogArray; also return the register (written or not) per turn.

    Given ``paraphrase_of`` (the registers of the original), each turn is worded in the other
    register, so the paraphrase says the same facts in different words. Given ``said`` (the
    plan with a wrong fact, ``wrong.said_plan``), a turn that differs is answered with its
    facts, worded from a copy of the random state, and the rest of the dialog stays the same.
    ``say(rng, turn, first, written)`` words a turn (default :func:`word_turn`; a phrase bank's
    is ``banks.say_turn``), ``closings`` the Locator's last messages.
    """
    say = say or word_turn
    registers = [not r for r in paraphrase_of] if paraphrase_of is not None else \
        [bool(rng.random() < 0.25) for _ in plan.turns]
    messages: list[str] = []
    for t, (turn, written) in enumerate(zip(plan.turns, registers)):
        if said is not None and said.turns[t] is not turn:
            twin = copy.deepcopy(rng)
            question, _ = say(rng, turn, t == 0, written)
            messages.extend((question, say(twin, said.turns[t], t == 0, written)[1]))
            continue
        messages.extend(say(rng, turn, t == 0, written))
    if plan.closing:
        messages.append(_c(rng, closings))
    return messages, registers
