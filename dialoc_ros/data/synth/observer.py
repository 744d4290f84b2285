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
A simulated observer for cooperative localization: answers the locator's questions truthfully.

The observer stands at a waypoint of a synthetic building and answers one question at a time
from the building's facts (:mod:`dialoc_ros.data.synth.dialogs`), worded as the generator words
them (``word_fact``), in either register (the paraphrase file's other register), sometimes with
filler. A question is named by its ``kind`` and ``subject`` (the object of "is there a sofa?",
the anchor of "facing the door, what is on your left?"); :func:`answer_space` lists every answer
a question can get, so that a locator can reason over them.

Answers are facts. Where the generator has no fact for the truthful answer ("no, there is no
piano"), the answer is a negative fact of a kind the generator never plans (``NEGATIVE_KINDS``),
worded here. The buildings of a benchmark root are made again from its ``summary.json`` (the
seed, the config and the building order), so the facts need no extra file. No torch, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path

from dialoc_ros.data.synth.buildings import KINDS
from dialoc_ros.data.synth.dialogs import (
    Fact, FILLER, ITEM_WORDS, room_facts, ROOM_WORDS, Scene, word_fact)
from dialoc_ros.data.way import WayFormatError
import numpy as np

ROOM_TYPES = tuple(sorted(ROOM_WORDS))
OBJECT_KINDS = tuple(sorted(KINDS))
# Landmarks a facing answer can name: furniture (rugs lie under it) and doors and windows.
LANDMARKS = tuple(k for k in OBJECT_KINDS if k != 'rug') + ('door', 'window')
MAX_DOORS = 16
SIDE_NAMES = {1: 'right', 2: 'behind', 3: 'left'}
NEGATIVE_KINDS = ('no_object', 'nothing', 'no_near', 'no_on', 'no_facing', 'between')
QUESTION_KINDS = ('open', 'type', 'object', 'has', 'window', 'doors', 'through', 'floor',
                  'near', 'on', 'facing', 'position')
WRITTEN_P = 0.25            # the generator's share of the written register
OPEN_TYPE_P = 0.65          # an open question gets the room type this often, else an object


def _object_fact(kind: str, colour: str) -> Fact:
    """Return the object fact the generator says for an item: stairs without their colour."""
    return Fact('object', (kind, '' if kind == 'stairs' else colour))


def answer_space(kind: str, subject: str = '') -> list[Fact]:
    """
    Every answer a question of ``kind`` (about ``subject``) can get, in a fixed order.

    The space is the benchmark's vocabulary, not one building's: a locator that knows only the
    map reasons over all of it.
    """
    if kind == 'open':
        return [Fact('type', (t,)) for t in ROOM_TYPES] + \
            [Fact('object', (k, '')) for k in OBJECT_KINDS]
    if kind == 'type':
        return [Fact('type', (t,)) for t in ROOM_TYPES]
    if kind == 'object':
        return [_object_fact(k, c) for k in OBJECT_KINDS
                for c in (KINDS[k].colours[:1] if k == 'stairs' else KINDS[k].colours)] + \
            [Fact('nothing', ())]
    if kind == 'has':
        if subject not in KINDS:
            raise ValueError(f'question has:{subject}: not an object kind')
        colours = KINDS[subject].colours[:1] if subject == 'stairs' else KINDS[subject].colours
        return [_object_fact(subject, c) for c in colours] + [Fact('no_object', (subject,))]
    if kind == 'window':
        return [Fact('window', (True,)), Fact('window', (False,))]
    if kind == 'doors':
        return [Fact('doors', (n,)) for n in range(1, MAX_DOORS + 1)]
    if kind == 'through':
        return [Fact('through', (t,)) for t in ROOM_TYPES]
    if kind == 'floor':
        return [Fact('floor', (0,)), Fact('floor', (1,))]
    if kind == 'near':
        return [Fact('near', (k,)) for k in OBJECT_KINDS if k not in ('rug', 'exercise mat')] + \
            [Fact('no_near', ())]
    if kind == 'on':
        return [Fact('on', (k, c)) for k in OBJECT_KINDS if not KINDS[k].obstacle
                for c in KINDS[k].colours] + [Fact('no_on', ())]
    if kind == 'facing':
        anchors = LANDMARKS if subject == '' else (subject,)
        if not set(anchors) <= set(LANDMARKS):
            raise ValueError(f'question facing:{subject}: not a landmark')
        return [Fact('facing', (a, o, s)) for a in anchors for o in LANDMARKS if o != a
                for s in SIDE_NAMES] + [Fact('no_facing', (subject,))]
    if kind == 'position':
        return [Fact('corner', ()), Fact('middle', ()), Fact('between', ())]
    raise ValueError(f'question kind {kind!r}: expected one of {", ".join(QUESTION_KINDS)}')


def true_answers(scene: Scene, node: int, kind: str, subject: str = '') -> list[Fact]:
    """Every answer to the question that is true at waypoint ``node`` (at least one)."""
    info = scene.rooms[scene.room_of(node)]
    room = room_facts(info) if kind == 'open' else []
    position = scene.position_facts(node) if kind in ('near', 'on', 'facing', 'position') \
        else []
    objects = sorted(info.objects)
    if kind == 'open':
        return [f for f in room if f.kind == 'type' or (f.kind == 'object' and not f.values[1])]
    if kind == 'type':
        return [Fact('type', (info.room_type,))]
    if kind == 'object':
        return [_object_fact(k, c) for k, c in objects] or [Fact('nothing', ())]
    if kind == 'has':
        return [_object_fact(k, c) for k, c in objects if k == subject] or \
            [Fact('no_object', (subject,))]
    if kind == 'window':
        return [Fact('window', (info.has_window,))]
    if kind == 'doors':
        return [Fact('doors', (info.num_doors,))]
    if kind == 'through':
        return [Fact('through', (t,)) for t in sorted(info.through)]
    if kind == 'floor':
        return [Fact('floor', (info.key[0],))]
    if kind == 'near':
        return [f for f in position if f.kind == 'near'] or [Fact('no_near', ())]
    if kind == 'on':
        return [f for f in position if f.kind == 'on'] or [Fact('no_on', ())]
    if kind == 'facing':
        return [f for f in position if f.kind == 'facing' and subject in ('', f.values[0])] or \
            [Fact('no_facing', (subject,))]
    if kind == 'position':
        return [f for f in position if f.kind in ('corner', 'middle')] or [Fact('between', ())]
    raise ValueError(f'question kind {kind!r}: expected one of {", ".join(QUESTION_KINDS)}')


def _choice(rng: np.random.Generator, options: tuple[str, ...] | list[str]) -> str:
    return options[int(rng.integers(len(options)))]


def word_answer(rng: np.random.Generator, fact: Fact, written: bool) -> str:
    """One answer as a clause: the generator's wording for its facts, ours for negatives."""
    k, v = fact.kind, fact.values
    if k not in NEGATIVE_KINDS:
        return word_fact(rng, fact, written)
    if k == 'no_object':
        thing = _choice(rng, ITEM_WORDS.get(v[0], (v[0],)))
        return _choice(rng, (f'There is no {thing} here.', f'I do not see any {thing}.')
                       if written else (f'no {thing} here', f"i don't see a {thing}",
                                        f"there's no {thing}"))
    if k == 'nothing':
        return _choice(rng, ('The room is empty.', 'There is no furniture here.') if written
                       else ('nothing really, it is empty', 'no furniture at all'))
    if k == 'no_near':
        return _choice(rng, ('Nothing is right next to me.', 'I am not next to anything.')
                       if written else ('nothing right next to me', "i'm not next to anything"))
    if k == 'no_on':
        return _choice(rng, ('I am standing on the bare floor.', 'Just the floor.') if written
                       else ('just the floor', 'bare floor, no rug'))
    if k == 'no_facing':
        if v[0] in ('door', 'window'):
            thing = v[0]
        else:
            thing = _choice(rng, ITEM_WORDS.get(v[0], (v[0],))) if v[0] else 'thing'
        return _choice(rng, (f'I cannot pick out a single {thing} to face.',
                             f'There is not just one {thing} I could face.') if written else
                       (f"can't pick out one {thing} to face", f'no single {thing} to face'))
    return _choice(rng, ('I am near a wall, not in a corner.', 'I am between the wall and the '
                         'middle of the room.') if written else
                   ('near a wall, not really a corner', 'somewhere between the wall and the '
                    'middle'))


def word_answers(rng: np.random.Generator, facts: list[Fact], written: bool) -> str:
    """Join the clauses of several facts in one register, as the generator's observer does."""
    clauses = [word_answer(rng, f, written) for f in facts]
    if written:
        return ' '.join(c[0].upper() + c[1:] for c in clauses)
    return ', '.join(clauses)


@dataclass
class Observer:
    """
    An observer at waypoint ``node`` of ``scene`` who answers one question at a time.

    Among the true answers it picks at random one not said yet (an open question gets the room
    type with the generator's odds); it is truthful, not helpful: it does not pick the answer
    that narrows the locator's guess most, which is the locator's job here.
    """

    scene: Scene
    node: int
    rng: np.random.Generator
    said: set[Fact] = field(default_factory=set)

    def answer(self, kind: str, subject: str = '') -> tuple[Fact, str]:
        """Answer a question: the fact said and its wording."""
        options = true_answers(self.scene, self.node, kind, subject)
        # Something not said yet, while there is one; an open question then gets the room
        # type with the generator's odds (once it has been said, something else).
        fresh = [f for f in options if f not in self.said] or options
        if kind == 'open' and len(fresh) > 1:
            types = [f for f in fresh if f.kind == 'type']
            objects = [f for f in fresh if f.kind != 'type']
            fresh = types if types and (self.rng.random() < OPEN_TYPE_P or not objects) \
                else objects
        fact = fresh[int(self.rng.integers(len(fresh)))]
        self.said.add(fact)
        written = bool(self.rng.random() < WRITTEN_P)
        text = word_answer(self.rng, fact, written)
        if written:
            text = text[0].upper() + text[1:]
        elif self.rng.random() < 0.3:
            text = _choice(self.rng, FILLER) + text
        return fact, text


def answer_frequencies(scenes: list[Scene], questions: list[tuple[str, str]]
                       ) -> list[np.ndarray]:
    """
    How often each answer of each question (``(kind, subject)``) is given, over all waypoints.

    At every room waypoint of ``scenes`` the observer's answer is one of the true ones at
    random, so each true answer counts 1 / (their number). One count is added to every answer
    of the space (Laplace), so no answer has probability 0. Each array sums to 1.
    """
    out = []
    for kind, subject in questions:
        space = {repr(f): i for i, f in enumerate(answer_space(kind, subject))}
        counts = np.ones(len(space))
        for scene in scenes:
            for nodes in scene.room_nodes.values():
                for node in nodes:
                    true = true_answers(scene, node, kind, subject)
                    for f in true:
                        counts[space[repr(f)]] += 1.0 / len(true)
        out.append(counts / counts.sum())
    return out


def reference_scenes(seed: int = 100, count: int = 12) -> list[Scene]:
    """
    Make buildings for statistics only (the answer frequencies), from a seed of their own.

    They are not part of any benchmark root; what they give is the generator's vocabulary in
    use (how often rooms have a window, how many have a piano), never a test building's facts.
    """
    from dialoc_ros.data.synth.generate import make_synth_building, PRESETS

    names: set[str] = set()
    return [make_synth_building(seed, i, PRESETS['default'].two_floor_share, names).scene
            for i in range(count)]


def load_scenes(root: Path | str, scans: list[str] | None = None) -> dict[str, Scene]:
    """
    Make the scenes of a synthetic benchmark root again, from its ``summary.json``.

    ``scans`` limits which are made (default: all). The buildings come out of
    ``make_synth_building`` with the root's seed in the summary's order; the waypoints are
    checked against the root's ``allScans_Node2pix.json``, so a root that another generator
    version wrote is refused rather than answered wrongly.
    """
    from dialoc_ros.data.synth.families import DEFAULT_FAMILY, family_of
    from dialoc_ros.data.synth.generate import make_synth_building

    root = Path(root)
    path = root / 'summary.json'
    if not path.is_file():
        raise WayFormatError(f'{path}: not found; the simulated observer needs a synthetic '
                             'benchmark root (dialoc synth), whose summary gives its seed')
    summary = json.loads(path.read_text(encoding='utf-8'))
    order = [s for split in ('train', 'valUnseen', 'test')
             for s in summary['buildings'][split]]
    wanted = set(order if scans is None else scans)
    unknown = wanted - set(order)
    if unknown:
        raise WayFormatError(f'{path}: scans {", ".join(sorted(unknown))} are not buildings '
                             'of this benchmark')
    node2pix = json.loads((root / 'floorplans' / 'allScans_Node2pix.json').read_text())
    families = tuple(summary['config'].get('families', (DEFAULT_FAMILY,)))
    sizes = tuple(len(summary['buildings'][split]) for split in ('train', 'valUnseen', 'test'))
    scenes = {}
    for index, scan in enumerate(order):
        if scan not in wanted:
            continue
        sb = make_synth_building(int(summary['seed']), index,
                                 float(summary['config']['two_floor_share']), set(order[:index]),
                                 family_of(families, index, sizes))
        ids = [n.viewpoint for n in sb.scene.graph.nodes]
        if sb.building.scan != scan or set(ids) != set(node2pix.get(scan, {})):
            raise WayFormatError(f'{root}: building {index} made again from the summary is '
                                 f'not scan {scan} as written; was the root written by another '
                                 'version of the generator?')
        scenes[scan] = sb.scene
    return scenes


def node_of(scene: Scene, viewpoint: str) -> int:
    """Return the index in ``scene``'s graph of the waypoint ``viewpoint``."""
    for i, n in enumerate(scene.graph.nodes):
        if n.viewpoint == viewpoint:
            return i
    raise WayFormatError(f'scan {scene.building.scan}: no waypoint {viewpoint}')
