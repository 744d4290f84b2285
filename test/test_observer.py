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

"""The question bank and the simulated observer: every answer is true of the building."""

import json
import math
import subprocess
import sys

from dialoc_ros.data.synth.dialogs import (
    Fact, ITEM_WORDS, OPEN_Q, QUESTIONS, room_holds, ROOM_WORDS, SIDES)
from dialoc_ros.data.synth.observer import (
    answer_frequencies, answer_space, load_scenes, NEGATIVE_KINDS, node_of, Observer,
    true_answers)
from dialoc_ros.data.way import WayDataset, WayFormatError
from dialoc_ros.localizer.questions import bank, choosable, match_question
import numpy as np
import pytest

ROOM_KINDS = ('type', 'object', 'window', 'doors', 'through', 'floor')
NUMBERS = {1: 'one', 2: 'two', 3: 'three', 4: 'four'}


@pytest.fixture(scope='module')
def scenes(tiny_synth):
    """Make the tiny benchmark's buildings again from its summary."""
    return load_scenes(tiny_synth)


def _landmark_counts(scene, key):
    names = [n for n, _ in scene.landmarks(key)]
    return {n: names.count(n) for n in names}


def _holds(scene, node: int, fact: Fact) -> bool:
    """Check a fact against the building itself, negatives included."""
    key = scene.room_of(node)
    info = scene.rooms[key]
    items = scene.items(key)
    x, y = scene.graph.nodes[node].xy
    k, v = fact.kind, fact.values
    if k in ROOM_KINDS:
        return room_holds(fact, info)
    if k == 'no_object':
        return all(i.kind != v[0] for i in items)
    if k == 'nothing':
        return not items
    if k == 'no_near':
        return scene.nearest_item(node) is None
    if k == 'no_on':
        return not any(not i.obstacle and i.rect.contains(x, y) for i in items)
    if k == 'no_facing':
        counts = _landmark_counts(scene, key)
        marks = [(n, xy) for n, xy in scene.landmarks(key) if counts[n] == 1]
        anchors = [(n, xy) for n, xy in marks if v[0] in ('', n)]
        return not any(scene.side_of(node, a_xy, o_xy) != 0
                       for a, a_xy in anchors for o, o_xy in marks if o != a)
    if k == 'between':
        return not (scene.node_holds(Fact('corner'), node) or
                    scene.node_holds(Fact('middle'), node))
    return scene.node_holds(fact, node)


def _words(kind: str) -> tuple[str, ...]:
    return ITEM_WORDS.get(kind, (kind,)) if kind not in ('door', 'window') else (kind,)


def _mentions(text: str, fact: Fact) -> bool:
    """Check the wording says the fact: its room, object, colour, number or side."""
    t = text.lower()
    k, v = fact.kind, fact.values
    if k in ('type', 'through', 'hall_door'):
        return any(w in t for w in ROOM_WORDS[v[0]])
    if k in ('object', 'on'):
        return any(w in t for w in _words(v[0])) and v[1] in t
    if k in ('near', 'no_object'):
        return any(w in t for w in _words(v[0]))
    if k == 'window':
        return 'window' in t and (('no' in t.split() or 'no ' in t) != v[0])
    if k == 'doors':
        return NUMBERS.get(v[0], str(v[0])) in t
    if k == 'facing':
        return all(any(w in t for w in _words(n)) for n in v[:2]) and SIDES[v[2]] in t
    if k == 'floor':
        return ('up' in t or 'upper' in t) == (v[0] > 0)
    if k in ('corner', 'middle'):
        return k in t or 'centre' in t
    return k in NEGATIVE_KINDS


def test_every_bank_answer_is_true_of_the_building(scenes):
    """Check each question's answers at every room waypoint against the building's facts."""
    checked = 0
    for s, scene in enumerate(scenes.values()):
        nodes = [i for ids in scene.room_nodes.values() for i in ids]
        for node in nodes:
            observer = Observer(scene, node, np.random.default_rng([s, node]))
            for q in bank():
                space = set(answer_space(q.kind, q.subject))
                truth = true_answers(scene, node, q.kind, q.subject)
                assert truth and set(truth) <= space, (q.qid, truth)
                assert all(_holds(scene, node, f) for f in truth), (q.qid, node, truth)
                for _ in range(2):
                    fact, text = observer.answer(q.kind, q.subject)
                    assert fact in truth and _holds(scene, node, fact), (q.qid, fact)
                    assert _mentions(text, fact), (q.qid, fact, text)
                    if q.kind == 'has':
                        assert q.subject in (fact.values[0],)
                    checked += 1
    assert checked > 5000


def test_answers_that_are_false_are_not_true_answers(scenes):
    """Check a room fact of another room type is not among a room's true answers."""
    scene = next(iter(scenes.values()))
    for ids in scene.room_nodes.values():
        node = ids[0]
        info = scene.rooms[scene.room_of(node)]
        others = [f for f in answer_space('type') if f.values[0] != info.room_type]
        assert not set(others) & set(true_answers(scene, node, 'type'))
        missing = [k for k in ITEM_WORDS if all(o != k for o, _ in info.objects)]
        assert true_answers(scene, node, 'has', missing[0]) == [Fact('no_object',
                                                                     (missing[0],))]


def test_open_questions_vary_and_avoid_repeats(scenes):
    """Check "what else do you see" names something new while something new is left."""
    scene = next(iter(scenes.values()))
    node = max((i for ids in scene.room_nodes.values() for i in ids),
               key=lambda i: len(scene.rooms[scene.room_of(i)].objects))
    n = len(scene.rooms[scene.room_of(node)].objects)
    observer = Observer(scene, node, np.random.default_rng(0))
    said = [observer.answer('object')[0] for _ in range(n)]
    assert len(set(said)) == n >= 2


def test_open_question_after_the_room_type_names_something_else(scenes):
    """Check "describe where you are" after the room type was said names an object instead."""
    scene = next(iter(scenes.values()))
    nodes = [i for ids in scene.room_nodes.values() for i in ids
             if scene.rooms[scene.room_of(i)].objects]
    for node in nodes:
        for seed in range(5):
            observer = Observer(scene, node, np.random.default_rng([seed, node]))
            first, _ = observer.answer('type')
            again, _ = observer.answer('open')
            assert first.kind == 'type' and again.kind != 'type', (node, seed, again)


def test_scenes_are_the_benchmark_buildings(tiny_synth, scenes):
    """Check the rebuilt buildings carry the root's waypoints, and a wrong seed is refused."""
    dataset = WayDataset(tiny_synth)
    assert sorted(scenes) == sorted(dataset.scans)
    for e in dataset.episodes('valUnseen'):
        scene = scenes[e.scan]
        start = node_of(scene, e.nav_path[0])
        pixel = dataset.node_pixels(e.scan)[e.nav_path[0]].pixel_xy
        x, y = scene.graph.nodes[start].xy
        px = scene.building.px_per_m
        assert math.dist(pixel, (x * px, y * px)) <= 1.0
    summary = json.loads((tiny_synth / 'summary.json').read_text())
    wrong = tiny_synth.parent / 'wrong'
    wrong.mkdir(exist_ok=True)
    for name in ('floorplans',):
        (wrong / name).symlink_to(tiny_synth / name)
    (wrong / 'summary.json').write_text(json.dumps({**summary, 'seed': summary['seed'] + 1}))
    with pytest.raises(WayFormatError, match='another version'):
        load_scenes(wrong)


def test_dataset_questions_map_onto_the_bank(tiny_synth):
    """Check every Locator message of the benchmark names a bank question of its intent."""
    expected = {'type': 'type', 'object': 'object', 'window': 'window', 'doors': 'doors',
                'through': 'through', 'floor': 'floor', 'near': 'near', 'on': 'on',
                'facing': 'facing', 'corner': 'position', 'middle': 'position',
                'hall_door': 'through', 'move_room': 'through', 'move_within': 'near'}
    for intent, wordings in QUESTIONS.items():
        for w in wordings:
            assert match_question(w.capitalize()).qid == expected[intent], w
    assert all(match_question(w).qid == 'open' for w in OPEN_Q)
    dataset = WayDataset(tiny_synth)
    for split in ('train', 'valUnseen'):
        for e in dataset.episodes(split):
            for locator, _ in e.turns:
                assert match_question(locator) is not None, locator


def test_bank_covers_what_people_ask():
    """Check the bank's coverage: kinds, subjects, several wordings, unique ids."""
    questions = bank()
    assert len({q.qid for q in questions}) == len(questions)
    kinds = {q.kind for q in choosable()}
    assert {'open', 'type', 'object', 'has', 'window', 'doors', 'through', 'facing',
            'position', 'near', 'on'} <= kinds
    assert {'door', 'window'} <= {q.subject for q in questions if q.kind == 'facing'}
    assert all(len(q.wordings) >= 2 for q in questions)
    colours = [a for a in answer_space('has', 'sofa') if a.kind == 'object']
    assert len(colours) >= 5 and all(a.values[1] for a in colours)
    assert not any(q.kind == 'floor' for q in choosable()), 'one map is one floor'


def test_answer_frequencies_are_distributions(scenes):
    """Check the frequencies: positive, summing to 1, larger for the common answer."""
    window, piano = answer_frequencies(list(scenes.values()), [('window', ''), ('has', 'piano')])
    assert np.allclose([window.sum(), piano.sum()], 1.0) and (piano > 0).all()
    assert piano[-1] > 0.5, 'most rooms have no piano'


def test_the_bank_and_the_observer_import_no_torch():
    """Check the question bank and the observer stay free of torch and rclpy."""
    code = ('import sys, dialoc_ros.localizer.questions, dialoc_ros.data.synth.observer; '
            'print(sorted(m for m in ("torch", "rclpy") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == '[]'
