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

"""Tests for the building families: layout invariants, the room parse, the family report."""

from dataclasses import replace
import json
from pathlib import Path
import re

from dialoc_ros.data.ceiling import oracle_predictions
from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.report import format_report, generalization_report
from dialoc_ros.data.rooms import parse_rooms
from dialoc_ros.data.scoring import write_predictions
from dialoc_ros.data.synth.buildings import is_corridor
from dialoc_ros.data.synth.dialogs import room_words
from dialoc_ros.data.synth.families import (
    ALL_FURNITURE, check_families, FAMILIES, FAMILY_NAMES, family_of, HELD_OUT_FAMILIES)
from dialoc_ros.data.synth.generate import generate, make_synth_building, PRESETS, SynthConfig
from dialoc_ros.data.synth.observer import load_scenes
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.way import map_to_rgb, WayDataset
import numpy as np
import pytest

PLATE_FILLED = set(FAMILY_NAMES) - {'lplate'}     # the L/T plate leaves a notch outside


def _reached(floor) -> set[int]:
    seen, todo = {0}, [0]
    while todo:
        r = todo.pop()
        for d in floor.doors_of(r):
            o = d.b if d.a == r else d.a
            if o not in seen:
                seen.add(o)
                todo.append(o)
    return seen


@pytest.mark.parametrize('family', FAMILY_NAMES)
def test_family_layout_invariants(family):
    """Rooms tile the plate, doors join neighbours, all is reachable, stairs line up."""
    for index in range(2):
        sb = make_synth_building(11, index, 1.0, set(), family)
        b, graph = sb.building, sb.scene.graph
        assert b.family == family and len(b.floors) == 2
        for floor in b.floors:
            rooms = floor.rooms
            for r in rooms:
                assert floor.plate.grow(1e-6).contains(r.rect.x0, r.rect.y0)
                assert floor.plate.grow(1e-6).contains(r.rect.x1, r.rect.y1)
                assert r.rect.w >= 1.6 and r.rect.h >= 1.6, (family, r)
                assert r.room_type in ALL_FURNITURE and room_words(r.room_type)
            for i, a in enumerate(rooms):
                assert all(not a.rect.overlaps(c.rect) for c in rooms[i + 1:]), family
            area = sum(r.rect.area for r in rooms)
            if family in PLATE_FILLED:
                assert area == pytest.approx(floor.plate.area)
            else:
                assert area < floor.plate.area
            assert _reached(floor) == set(range(len(rooms))), family
            for d in floor.doors:                # in the wall the two rooms share
                for room in (rooms[d.a], rooms[d.b]):
                    assert room.rect.grow(1e-6).contains(*d.xy)
            stairs = [i for i in rooms[floor.stairs_room].items if i.kind == 'stairs']
            assert len(stairs) == 1 and floor.stairs_room >= 0
            assert sum(i.kind == 'stairs' for r in rooms for i in r.items) == 1
        s0, s1 = ([i.rect for i in f.rooms[f.stairs_room].items if i.kind == 'stairs'][0]
                  for f in b.floors)
        assert s0 == s1                           # the same stairs on both floors
        assert np.isfinite(graph.geodesic_m).all()      # one graph across both floors
        across = [(a, c) for a, c in graph.edges if graph.nodes[a].floor != graph.nodes[c].floor]
        assert len(across) == 1
        for a in across[0]:
            n = graph.nodes[a]
            assert n.room == b.floors[n.floor].stairs_room
        for n in graph.nodes:                     # waypoints in free space of their room
            room = b.floors[n.floor].rooms[n.room]
            if n.door < 0:
                assert room.rect.contains(*n.xy)
                assert not any(i.obstacle and i.rect.contains(*n.xy) for i in room.items)


@pytest.mark.parametrize('family', FAMILY_NAMES)
def test_room_parse_finds_corridors_by_shape(family):
    """The parse marks the long narrow corridors, and never a family's big open room."""
    sb = make_synth_building(11, 0, 0.0, set(), family)
    b = sb.building
    floor = b.floors[0]
    for image in (render_floorplan(b, floor), render_occupancy(b, floor)):
        rooms = parse_rooms(map_to_rgb(image), b.px_per_m)

        def parsed(room):
            x, y = room.rect.center
            return rooms.member[int(y * b.px_per_m), int(x * b.px_per_m)]

        for room in floor.rooms:
            long_and_narrow = is_corridor(room.room_type) and \
                max(room.rect.w, room.rect.h) >= 3.5 * min(room.rect.w, room.rect.h)
            if long_and_narrow:
                assert rooms.hallways[parsed(room)], (family, room)
            elif not is_corridor(room.room_type):
                assert not rooms.hallways[parsed(room)], (family, room.room_type)
    if family in ('office', 'warehouse', 'apartment'):
        assert not rooms.hallways.any() and rooms.hallway == 0


def test_family_names_are_checked_and_cycle_within_splits():
    """An unknown family is refused in one line; each split gets every family in turn."""
    with pytest.raises(ValueError, match="families: unknown family 'igloo'"):
        SynthConfig(families=('hallway', 'igloo'))
    with pytest.raises(ValueError, match='families'):
        check_families(())
    assert set(FAMILIES) | {'hallway'} == set(FAMILY_NAMES) and len(FAMILIES) >= 6
    sizes = (3, 2, 1)
    got = [family_of(('a', 'b'), i, sizes) for i in range(6)]
    assert got == ['a', 'b', 'a', 'a', 'b', 'a']


def test_held_out_families_are_in_no_training_mixture():
    """The mixtures' script draws only registered families, and never a held-out one."""
    script = (Path(__file__).resolve().parents[1] / 'scripts' / 'mixture_data.sh').read_text()
    mixture = re.search(r'^FAMILIES=(\S+)$', script, re.M).group(1).split(',')
    assert set(mixture) <= set(FAMILY_NAMES) and len(mixture) == 8
    assert set(HELD_OUT_FAMILIES) <= set(FAMILY_NAMES)
    assert not set(HELD_OUT_FAMILIES) & set(mixture)
    lists = [line.split()[1].strip('"') for line in re.findall(r'--families \S+', script)]
    lists += re.findall(r'^BRANCHED=(\S+)', script, re.M)       # a list the cases share
    assert len(lists) > 5 and any('branch' in names for names in lists)
    for names in lists:
        assert not set(HELD_OUT_FAMILIES) & set(names.split(','))


@pytest.fixture(scope='module')
def family_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('families') / 'root'
    config = replace(PRESETS['tiny'], val_unseen_buildings=3, families=('hallway', 'ward',
                                                                        'office'))
    generate(root, seed=4, config=config, progress=False)
    return root


def test_root_records_families_and_scenes_come_back(family_root):
    """facts/scans.json names the families; the observer makes the same buildings again."""
    summary = json.loads((family_root / 'summary.json').read_text())
    assert summary['config']['families'] == ['hallway', 'ward', 'office']
    facts = BenchmarkFacts(family_root, 'valUnseen')
    unseen = summary['buildings']['valUnseen']
    assert [facts.family[s] for s in unseen] == ['hallway', 'ward', 'office']
    scans = json.loads((family_root / 'facts' / 'scans.json').read_text())
    assert 'family' not in scans[unseen[0]] and scans[unseen[1]]['family'] == 'ward'
    scenes = load_scenes(family_root, unseen)
    assert [scenes[s].building.family for s in unseen] == ['hallway', 'ward', 'office']


def test_default_family_writes_no_family_fields(tmp_path):
    """The default configuration's summary has no families entry (roots stay as before)."""
    generate(tmp_path / 'r', seed=1, config=replace(PRESETS['tiny'], train_buildings=1,
                                                    val_unseen_buildings=1, test_buildings=1),
             progress=False)
    summary = json.loads((tmp_path / 'r' / 'summary.json').read_text())
    scans = json.loads((tmp_path / 'r' / 'facts' / 'scans.json').read_text())
    assert 'families' not in summary['config']
    assert all('family' not in v for v in scans.values())


def test_report_groups_by_family_and_style(family_root, tmp_path, capsys):
    """The ceiling's own answers score a share of 1 in every family; styles get rows."""
    dataset = WayDataset(family_root)
    episodes = dataset.episodes('valUnseen')
    facts = BenchmarkFacts(family_root, 'valUnseen')
    runs = []
    for style in ('floorplan', 'occupancy'):
        run = tmp_path / style
        run.mkdir()
        write_predictions(run / 'predictions.json',
                          oracle_predictions(dataset, episodes, facts))
        (run / 'metrics.json').write_text(json.dumps({'split': 'valUnseen',
                                                      'map_style': style}))
        runs.append(run)
    report = generalization_report(family_root, runs)
    assert [r['map_style'] for r in report['runs']] == ['floorplan', 'occupancy']
    rows = report['runs'][0]['families']
    assert list(rows) == ['hallway', 'office', 'ward', 'all']
    assert sum(rows[f]['episodes'] for f in ('hallway', 'office', 'ward')) == len(episodes)
    assert rows['all']['episodes'] == len(episodes)
    assert all(r['share_of_ceiling'] == 1.0 for r in rows.values() if r['ceiling_acc5_pct'])
    text = format_report(report)
    assert 'occupancy   ward' in text and 'floorplan   all' in text and '*' not in text
    # A run made with the floor unknown is read against the all-floors ceiling, and marked.
    unknown = tmp_path / 'unknown'
    unknown.mkdir()
    write_predictions(unknown / 'predictions.json',
                      oracle_predictions(dataset, episodes, facts, 'all'))
    (unknown / 'metrics.json').write_text(json.dumps({
        'split': 'valUnseen', 'map_style': 'slam', 'floors': {'pick': 'likeliest'}}))
    report = generalization_report(family_root, [runs[0], unknown])
    assert [r['floors'] for r in report['runs']] == ['given', 'all']
    rows = report['runs'][1]['families']
    assert all(r['share_of_ceiling'] == 1.0 for r in rows.values() if r['ceiling_acc5_pct'])
    text = format_report(report)
    assert 'slam*       all' in text and text.endswith('ceiling not told it')
    missing = tmp_path / 'nothing'
    missing.mkdir()
    with pytest.raises(ValueError, match='no metrics.json'):
        generalization_report(family_root, [missing])
