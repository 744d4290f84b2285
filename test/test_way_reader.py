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

"""Tests of the WAY dataset reader on a small hand-made dataset in the real layout."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dialoc_ros.data.way import (
    Episode, FinalLocation, Location, parse_episode, read_episodes, split_of_file,
    WayDataset, WayFormatError)
import numpy as np
from PIL import Image
import pytest


def _load(path: Path) -> Any:
    return json.loads(path.read_text(encoding='utf-8'))


def _dump(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(obj), encoding='utf-8')


def _split_path(way: dict[str, Any], name: str) -> Path:
    return way['root'] / 'way_splits' / name


def _by_id(episodes: list[Episode]) -> dict[str, Episode]:
    return {e.episode_id: e for e in episodes}


# -- splits and episodes --------------------------------------------------------------------

def test_split_of_file_is_the_name_before_the_first_underscore() -> None:
    """Map split file names to splits, train_expanded included."""
    assert split_of_file('way_splits/train_expanded_data.json') == 'train'
    assert split_of_file(Path('valUnseen_data.json')) == 'valUnseen'


def test_split_files_groups_train_expanded_under_train(way: dict[str, Any]) -> None:
    """List every split file, train_expanded_data.json under 'train'."""
    files = WayDataset(way['root']).split_files()
    assert sorted(files) == ['test', 'train', 'valSeen', 'valUnseen']
    assert [p.name for p in files['train']] == ['train_data.json', 'train_expanded_data.json']
    assert [p.name for p in files['valSeen']] == ['valSeen_data.json']


def test_episodes_of_each_split(way: dict[str, Any]) -> None:
    """Read every split with its episodes in file order."""
    ds = WayDataset(way['root'])
    assert [e.episode_id for e in ds.episodes('train')] == ['101', '102', '103']
    assert [e.episode_id for e in ds.episodes('train', expanded=True)] == [
        '101', '102', '103', '104']
    assert [e.episode_id for e in ds.episodes('valSeen')] == ['201', '202', '203']
    assert [e.episode_id for e in ds.episodes('valUnseen')] == ['301']
    assert [e.episode_id for e in ds.episodes('test')] == ['401', '402']


def test_missing_split_names_the_file_and_the_splits_present(way: dict[str, Any]) -> None:
    """Raise on an unknown split, naming the file looked for and the splits there."""
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match=r'valSeen_expanded_data\.json') as info:
        ds.episodes('valSeen', expanded=True)
    assert 'test, train, valSeen, valUnseen' in str(info.value)


def test_paraphrased_split_absent_in_the_real_layout(way: dict[str, Any]) -> None:
    """Raise for paraphrased episodes, which only the synthetic generator writes."""
    with pytest.raises(WayFormatError, match=r'paraphrased.*train_data\.json'):
        WayDataset(way['root']).episodes('train', paraphrased=True)


def test_episode_fields_are_typed(way: dict[str, Any]) -> None:
    """Turn one record into an Episode with typed locations and tuples."""
    vp = way['vp']
    e = _by_id(WayDataset(way['root']).episodes('train'))['101']
    assert e.scan == way['scan_one']
    assert e.dialog == ('tr101 locator message 0', 'tr101 observer message 1',
                        'tr101 locator message 2', 'tr101 observer message 3')
    assert e.final == FinalLocation(viewpoint=vp['A3'], floor=0, pixel_xy=(280.0, 350.0),
                                    mesh_xy=(9.25, -0.5))
    assert isinstance(e.final.pixel_xy[0], float)
    assert e.nav_path == (vp['A0'], vp['A1'], vp['A2'], vp['A3'])
    assert e.detailed_nav_path == (
        (Location(vp['A0'], 0, (100.0, 350.0)), Location(vp['A1'], 0, (160.0, 350.0))),
        (Location(vp['A1'], 0, (160.0, 350.0)), Location(vp['A2'], 0, (220.0, 350.0)),
         Location(vp['A3'], 0, (280.0, 350.0))))
    assert len(e.socket_id) == 40
    assert e.paraphrased_dialog is None


def test_turns_are_locator_observer_pairs(way: dict[str, Any]) -> None:
    """Pair messages 2t and 2t+1 into turn t."""
    e = _by_id(WayDataset(way['root']).episodes('train'))['103']
    assert e.num_turns == 3
    assert e.turns == [('tr103 locator message 0', 'tr103 observer message 1'),
                       ('tr103 locator message 2', 'tr103 observer message 3'),
                       ('tr103 locator message 4', 'tr103 observer message 5')]


def test_odd_dialog_drops_the_trailing_locator_message_from_turns(
        way: dict[str, Any]) -> None:
    """Keep the last Locator message in dialog but not in turns."""
    e = _by_id(WayDataset(way['root']).episodes('train'))[way['odd_episode']]
    assert len(e.dialog) == 5
    assert e.dialog[-1] == 'tr102 locator message 4'
    assert e.num_turns == 2
    assert e.turns == [('tr102 locator message 0', 'tr102 observer message 1'),
                       ('tr102 locator message 2', 'tr102 observer message 3')]
    assert e.turn_texts() == [
        'Locator: tr102 locator message 0\nObserver: tr102 observer message 1',
        'Locator: tr102 locator message 2\nObserver: tr102 observer message 3']


def test_turn_location_is_the_last_move_of_each_turn(way: dict[str, Any]) -> None:
    """Take the last detailedNavPath entry of a turn, across floors."""
    vp = way['vp']
    e = _by_id(WayDataset(way['root']).episodes('train'))['102']
    assert e.turn_location(0) == Location(vp['B0'], 0, (200.0, 300.0))
    assert e.turn_location(1) == Location(vp['B4'], 1, (560.0, 300.0))
    assert e.turn_location(1).viewpoint == e.final.viewpoint


def test_turn_location_falls_back_to_the_final_location(way: dict[str, Any]) -> None:
    """Use the final location for turns past the recorded path."""
    vp = way['vp']
    e = _by_id(WayDataset(way['root']).episodes('train'))['103']
    assert len(e.detailed_nav_path) == 2
    assert e.turn_location(0).viewpoint == vp['A3']
    assert e.turn_location(1).viewpoint == vp['A2']
    assert e.turn_location(2) is e.final


def test_test_split_has_no_ground_truth(way: dict[str, Any]) -> None:
    """Read test episodes without finalLocation, navPath or detailedNavPath."""
    episodes = WayDataset(way['root']).episodes('test')
    for e in episodes:
        assert e.final is None
        assert e.nav_path == ()
        assert e.detailed_nav_path == ()
    odd = _by_id(episodes)['402']
    assert len(odd.dialog) == 3 and odd.num_turns == 1
    with pytest.raises(ValueError, match='402'):
        odd.turn_location(0)


def test_read_episodes_reads_any_split_file(way: dict[str, Any]) -> None:
    """Read train_expanded_data.json directly, from a str path too."""
    episodes = read_episodes(str(_split_path(way, 'train_expanded_data.json')))
    assert [e.episode_id for e in episodes] == way['episodes']['train_expanded_data.json']


def test_parse_episode_accepts_an_integer_id_and_string_floor(way: dict[str, Any]) -> None:
    """Turn an int episodeId into a string and a string floor into an int."""
    record = _load(_split_path(way, 'valSeen_data.json'))[0]
    record['episodeId'] = 7
    record['finalLocation']['floor'] = '0'
    e = parse_episode(record, 'inline')
    assert e.episode_id == '7'
    assert e.final.floor == 0


# -- per-scan tables ------------------------------------------------------------------------

def test_scans_and_floors_from_string_keys(way: dict[str, Any]) -> None:
    """Read the floors of each scan from the string keys of pix2meshDistance.json."""
    raw = _load(way['root'] / 'floorplans' / 'pix2meshDistance.json')
    assert sorted(raw[way['scan_two']]) == ['0', '1']
    ds = WayDataset(way['root'])
    assert ds.scans == way['scans']
    assert ds.floors(way['scan_one']) == [0]
    assert ds.floors(way['scan_two']) == [0, 1]


def test_px_per_m_is_three_meter_radius_over_three(way: dict[str, Any]) -> None:
    """Divide threeMeterRadius by 3 per scan and floor."""
    ds = WayDataset(way['root'])
    assert ds.px_per_m(way['scan_one'], 0) == pytest.approx(20.0)
    assert ds.px_per_m(way['scan_two'], 0) == pytest.approx(15.0)
    assert ds.px_per_m(way['scan_two'], 1) == pytest.approx(30.0)
    with pytest.raises(WayFormatError, match=r'pix2meshDistance\.json.*floor 2 not found'):
        ds.px_per_m(way['scan_two'], 2)


def test_node_pixels(way: dict[str, Any]) -> None:
    """Give every node of allScans_Node2pix.json with its pixel and floor."""
    vp = way['vp']
    nodes = WayDataset(way['root']).node_pixels(way['scan_two'])
    assert len(nodes) == 5
    assert nodes[vp['B3']] == Location(vp['B3'], 1, (200.0, 300.0))
    assert nodes[vp['B1']] == Location(vp['B1'], 0, (350.0, 300.0))
    one = WayDataset(way['root']).node_pixels(way['scan_one'])
    assert way['vp'][way['unscored']] in one


def test_scan_nodes_keep_only_nodes_with_geodesic_distances(way: dict[str, Any]) -> None:
    """Build arrays of the nodes in geodistance_nodes.json only."""
    vp = way['vp']
    nodes = WayDataset(way['root']).scan_nodes(way['scan_one'])
    assert nodes.viewpoints == tuple(vp[f'A{i}'] for i in range(5))
    assert vp[way['unscored']] not in nodes.index
    np.testing.assert_array_equal(nodes.pixels_xy[:, 0], [100, 160, 220, 280, 400])
    np.testing.assert_array_equal(nodes.pixels_xy[:, 1], [350] * 5)
    np.testing.assert_array_equal(nodes.floors, [0] * 5)
    metres = np.array([0.0, 3.0, 6.0, 9.0, 15.0])
    np.testing.assert_array_equal(nodes.geodesic_m, np.abs(metres[:, None] - metres[None, :]))
    assert nodes.index[vp['A3']] == 3


def test_scan_nodes_of_two_floors(way: dict[str, Any]) -> None:
    """Give floors per node and the hand-chosen distances across floors."""
    vp = way['vp']
    nodes = WayDataset(way['root']).scan_nodes(way['scan_two'])
    np.testing.assert_array_equal(nodes.floors, [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(nodes.on_floor(1), [3, 4])
    np.testing.assert_array_equal(nodes.on_floor(0), [0, 1, 2])
    assert nodes.on_floor(5).size == 0
    i, j = nodes.index[vp['B2']], nodes.index[vp['B4']]
    assert nodes.geodesic_m[i, j] == 37.0 == nodes.geodesic_m[j, i]
    assert nodes.geodesic_m[nodes.index[vp['B0']], nodes.index[vp['B3']]] == 5.0
    np.testing.assert_array_equal(np.diag(nodes.geodesic_m), 0.0)


def test_scan_nodes_unknown_pair_is_inf(way: dict[str, Any]) -> None:
    """Leave inf where geodistance_nodes.json has no distance for a pair."""
    vp = way['vp']
    path = way['root'] / 'geodistance_nodes.json'
    table = _load(path)
    del table[way['scan_one']][vp['A0']][vp['A4']]
    _dump(path, table)
    nodes = WayDataset(way['root']).scan_nodes(way['scan_one'])
    assert nodes.geodesic_m[0, 4] == np.inf
    assert nodes.geodesic_m[4, 0] == 15.0


def test_geodesic_raw_table(way: dict[str, Any]) -> None:
    """Return the raw geodesic table of a scan."""
    vp = way['vp']
    table = WayDataset(way['root']).geodesic(way['scan_two'])
    assert table[vp['B1']][vp['B4']] == 27.0


def test_connectivity(way: dict[str, Any]) -> None:
    """Read the Matterport3D simulator graph with its required fields."""
    graph = WayDataset(way['root']).connectivity(way['scan_two'])
    assert [n['image_id'] for n in graph] == [way['vp'][f'B{i}'] for i in range(5)]
    for node in graph:
        assert len(node['pose']) == 16
        assert len(node['visible']) == len(node['unobstructed']) == 5
        assert node['height'] == 1.5
    assert graph[3]['pose'][11] == pytest.approx(4.5)


def test_load_map_is_rgba_uint8(way: dict[str, Any]) -> None:
    """Load a floor map as a (700, 1200, 4) uint8 array."""
    ds = WayDataset(way['root'])
    image = ds.load_map(way['scan_two'], 1)
    assert image.shape == (700, 1200, 4)
    assert image.dtype == np.uint8
    x, y = way['pixel']['B4']
    assert tuple(image[y, x]) == (30, 30, 30, 255)  # a node dot, indexed [row, col]
    assert tuple(image[10, 10]) == (255, 255, 255, 0)


def test_load_map_converts_other_modes_to_rgba(way: dict[str, Any]) -> None:
    """Convert a greyscale-stored floor plan to RGBA."""
    ds = WayDataset(way['root'])
    path = ds.map_path(way['scan_one'], 0)
    Image.new('L', (1200, 700), 128).save(path)
    image = ds.load_map(way['scan_one'], 0)
    assert image.shape == (700, 1200, 4)
    assert tuple(image[0, 0]) == (128, 128, 128, 255)


def test_map_paths_and_iter_maps(way: dict[str, Any]) -> None:
    """Name maps floor_{f}/{scan}_{f}.png and list the three of the fixture."""
    ds = WayDataset(way['root'])
    path = ds.map_path(way['scan_two'], 1)
    assert path == way['root'] / 'floorplans' / 'floor_1' / f'{way["scan_two"]}_1.png'
    found = sorted((scan, floor) for scan, floor, _ in ds.iter_maps())
    assert found == sorted([(way['scan_one'], 0), (way['scan_two'], 0), (way['scan_two'], 1)])
    assert list(ds.iter_maps('occupancy')) == []
    with pytest.raises(ValueError, match='map style'):
        ds.map_path(way['scan_one'], 0, style='satellite')


def test_missing_map_raises(way: dict[str, Any]) -> None:
    """Raise when a floor has no map, naming the path, scan and floor."""
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match=r'floor_3.*map not found.*floor 3'):
        ds.load_map(way['scan_one'], 3)
    with pytest.raises(WayFormatError, match='occupancy'):
        ds.load_map(way['scan_one'], 0, style='occupancy')


# -- lazy loading ---------------------------------------------------------------------------

def test_tables_are_not_read_until_used(way: dict[str, Any]) -> None:
    """Read episodes and other tables on a root without geodistance_nodes.json."""
    (way['root'] / 'geodistance_nodes.json').unlink()
    ds = WayDataset(way['root'])
    assert len(ds.episodes('valSeen')) == 3
    assert ds.floors(way['scan_two']) == [0, 1]
    assert len(ds.node_pixels(way['scan_one'])) == 6
    with pytest.raises(WayFormatError, match=r'geodistance_nodes\.json: file not found'):
        ds.scan_nodes(way['scan_one'])


def test_construction_reads_no_table(way: dict[str, Any]) -> None:
    """Construct a dataset whose tables are all broken; fail only when one is used."""
    for rel in ('floorplans/pix2meshDistance.json', 'floorplans/allScans_Node2pix.json',
                'geodistance_nodes.json'):
        (way['root'] / rel).write_text('{', encoding='utf-8')
    ds = WayDataset(way['root'])
    assert [e.episode_id for e in ds.episodes('test')] == ['401', '402']
    with pytest.raises(WayFormatError, match=r'pix2meshDistance\.json: malformed JSON'):
        ds.floors(way['scan_one'])


def test_tables_are_read_once(way: dict[str, Any]) -> None:
    """Keep using the tables read before, even once the files are gone."""
    ds = WayDataset(way['root'])
    assert ds.px_per_m(way['scan_one'], 0) == 20.0
    ds.geodesic(way['scan_one'])
    ds.node_pixels(way['scan_one'])
    (way['root'] / 'floorplans' / 'pix2meshDistance.json').unlink()
    (way['root'] / 'floorplans' / 'allScans_Node2pix.json').unlink()
    (way['root'] / 'geodistance_nodes.json').unlink()
    assert ds.floors(way['scan_two']) == [0, 1]
    assert len(ds.scan_nodes(way['scan_two']).viewpoints) == 5


# -- malformed input ------------------------------------------------------------------------

def test_missing_root_raises(tmp_path: Path) -> None:
    """Raise when the dataset root does not exist."""
    with pytest.raises(WayFormatError, match='dataset root not found'):
        WayDataset(tmp_path / 'nowhere')


def test_truncated_json_names_the_file(way: dict[str, Any]) -> None:
    """Raise on a truncated split file, naming it and the position."""
    path = _split_path(way, 'train_data.json')
    text = path.read_text(encoding='utf-8')
    path.write_text(text[:len(text) // 2], encoding='utf-8')
    with pytest.raises(WayFormatError, match=r'train_data\.json: malformed JSON at line \d+'):
        WayDataset(way['root']).episodes('train')


def test_non_utf8_json_names_the_file(way: dict[str, Any]) -> None:
    """Raise on a split file that is not UTF-8 text."""
    path = _split_path(way, 'valUnseen_data.json')
    path.write_bytes(b'[{"episodeId": "\xff\xfe"}]')
    with pytest.raises(WayFormatError, match=r'valUnseen_data\.json'):
        read_episodes(path)


def test_missing_split_file_names_it(way: dict[str, Any]) -> None:
    """Raise on a missing split file, naming it."""
    path = _split_path(way, 'valSeen_data.json')
    path.unlink()
    with pytest.raises(WayFormatError, match=r'valSeen_data\.json: split file not found'):
        WayDataset(way['root']).episodes('valSeen')
    with pytest.raises(WayFormatError, match=r'valSeen_data\.json: file not found'):
        read_episodes(path)


def _corrupt_record(way: dict[str, Any], name: str, index: int, change: Any) -> Path:
    path = _split_path(way, name)
    records = _load(path)
    change(records[index])
    _dump(path, records)
    return path


def test_record_missing_scan_name(way: dict[str, Any]) -> None:
    """Name the file, the record, the episode and 'scanName'."""
    path = _corrupt_record(way, 'train_data.json', 1, lambda r: r.pop('scanName'))
    with pytest.raises(WayFormatError) as info:
        read_episodes(path)
    message = str(info.value)
    assert 'train_data.json' in message
    assert '[1]' in message and 'episode 102' in message
    assert "'scanName' is missing" in message


def test_record_missing_episode_id(way: dict[str, Any]) -> None:
    """Name the file, the record index and 'episodeId'."""
    path = _corrupt_record(way, 'valSeen_data.json', 2, lambda r: r.pop('episodeId'))
    with pytest.raises(WayFormatError, match=r"valSeen_data\.json: \[2\]: field 'episodeId'"):
        read_episodes(path)


def test_record_not_an_object(way: dict[str, Any]) -> None:
    """Raise on a record that is not a JSON object."""
    path = _split_path(way, 'test_data.json')
    _dump(path, _load(path) + ['not a record'])
    with pytest.raises(WayFormatError, match=r'test_data\.json: \[2\]: expected an object'):
        read_episodes(path)


@pytest.mark.parametrize('dialog', [['hello', 3], 'hello there', ['only one message']])
def test_bad_dialog_array(way: dict[str, Any], dialog: Any) -> None:
    """Raise on a dialogArray that is not a list of at least two strings."""
    def change(record: dict[str, Any]) -> None:
        record['dialogArray'] = dialog

    path = _corrupt_record(way, 'valSeen_data.json', 1, change)
    with pytest.raises(WayFormatError) as info:
        read_episodes(path)
    message = str(info.value)
    assert 'valSeen_data.json' in message and 'episode 202' in message
    assert 'dialogArray' in message


@pytest.mark.parametrize('pixel', ['388, 353', ['388', '353'], [388], {'x': 1, 'y': 2}])
def test_bad_pixel_coord(way: dict[str, Any], pixel: Any) -> None:
    """Raise on a finalLocation.pixel_coord that is not [x, y] numbers."""
    def change(record: dict[str, Any]) -> None:
        record['finalLocation']['pixel_coord'] = pixel

    path = _corrupt_record(way, 'train_data.json', 0, change)
    with pytest.raises(WayFormatError) as info:
        read_episodes(path)
    message = str(info.value)
    assert 'train_data.json' in message and 'episode 101' in message
    assert 'pixel_coord' in message and 'finalLocation' in message


def test_bad_floor(way: dict[str, Any]) -> None:
    """Raise on a finalLocation.floor that is not a floor number."""
    def change(record: dict[str, Any]) -> None:
        record['finalLocation']['floor'] = 'ground'

    path = _corrupt_record(way, 'train_data.json', 2, change)
    with pytest.raises(WayFormatError, match=r'episode 103.*finalLocation\.floor.*ground'):
        read_episodes(path)


def test_bad_detailed_nav_path_step(way: dict[str, Any]) -> None:
    """Raise on a detailedNavPath step that is not [viewpoint, [x, y], floor]."""
    def change(record: dict[str, Any]) -> None:
        record['detailedNavPath'][1][2] = record['detailedNavPath'][1][2][:2]

    path = _corrupt_record(way, 'valSeen_data.json', 2, change)
    with pytest.raises(WayFormatError, match=r'episode 203.*detailedNavPath\[1\]\[2\]'):
        read_episodes(path)


def test_duplicate_episode_id(way: dict[str, Any]) -> None:
    """Raise on an episodeId used twice, naming it."""
    path = _corrupt_record(way, 'valSeen_data.json', 2,
                           lambda r: r.__setitem__('episodeId', '201'))
    with pytest.raises(WayFormatError,
                       match=r'valSeen_data\.json: episode 201: episodeId is not unique'):
        read_episodes(path)


def test_top_level_object_instead_of_list(way: dict[str, Any]) -> None:
    """Raise on a split file holding an object instead of a list."""
    path = _split_path(way, 'valUnseen_data.json')
    _dump(path, {'episodes': _load(path)})
    with pytest.raises(WayFormatError,
                       match=r'valUnseen_data\.json: expected a JSON list of episodes, got dict'):
        read_episodes(path)


def test_scan_missing_from_the_tables(way: dict[str, Any]) -> None:
    """Raise on a scan absent from each table, naming the table."""
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match=r"pix2meshDistance\.json: scan 'nope' not found"):
        ds.floors('nope')
    with pytest.raises(WayFormatError, match=r"pix2meshDistance\.json: scan 'nope' not found"):
        ds.px_per_m('nope', 0)
    with pytest.raises(WayFormatError, match=r"allScans_Node2pix\.json: scan 'nope' not found"):
        ds.node_pixels('nope')
    with pytest.raises(WayFormatError, match=r"geodistance_nodes\.json: scan 'nope' not found"):
        ds.geodesic('nope')


def test_scan_missing_from_geodistance_only(way: dict[str, Any]) -> None:
    """Raise in scan_nodes for a scan with pixels but no geodesic distances."""
    path = way['root'] / 'geodistance_nodes.json'
    table = _load(path)
    del table[way['scan_two']]
    _dump(path, table)
    scan = way['scan_two']
    with pytest.raises(WayFormatError, match=rf"geodistance_nodes\.json: scan '{scan}'"):
        WayDataset(way['root']).scan_nodes(way['scan_two'])


def test_table_not_an_object(way: dict[str, Any]) -> None:
    """Raise on a table that is a list instead of an object keyed by scan."""
    _dump(way['root'] / 'floorplans' / 'allScans_Node2pix.json', [])
    with pytest.raises(WayFormatError, match=r'allScans_Node2pix\.json: expected an object'):
        WayDataset(way['root']).node_pixels(way['scan_one'])


def test_bad_node2pix_entry(way: dict[str, Any]) -> None:
    """Raise on a node entry that is not [[x, y], unused, floor], naming the node."""
    path = way['root'] / 'floorplans' / 'allScans_Node2pix.json'
    table = _load(path)
    vp = way['vp']['B2']
    table[way['scan_two']][vp] = [[500, 300], 1.5]
    _dump(path, table)
    with pytest.raises(WayFormatError, match=rf'allScans_Node2pix\.json: scan \w+ node {vp}'):
        WayDataset(way['root']).node_pixels(way['scan_two'])


def test_non_positive_three_meter_radius(way: dict[str, Any]) -> None:
    """Raise on a threeMeterRadius that is not a positive number."""
    path = way['root'] / 'floorplans' / 'pix2meshDistance.json'
    table = _load(path)
    table[way['scan_two']]['1']['threeMeterRadius'] = 0
    table[way['scan_two']]['0']['threeMeterRadius'] = '45'
    _dump(path, table)
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match='threeMeterRadius must be positive'):
        ds.px_per_m(way['scan_two'], 1)
    with pytest.raises(WayFormatError, match=r"floor 0: field 'threeMeterRadius' should be"):
        ds.px_per_m(way['scan_two'], 0)


def test_pix2mesh_scan_entry_not_an_object(way: dict[str, Any]) -> None:
    """Raise when a scan of pix2meshDistance.json is not an object keyed by floor."""
    path = way['root'] / 'floorplans' / 'pix2meshDistance.json'
    table = _load(path)
    table[way['scan_one']] = [60.0]
    _dump(path, table)
    ds = WayDataset(way['root'])
    message = rf'pix2meshDistance\.json: scan {way["scan_one"]}: expected an object keyed by floor'
    with pytest.raises(WayFormatError, match=message):
        ds.floors(way['scan_one'])
    with pytest.raises(WayFormatError, match=message):
        ds.px_per_m(way['scan_one'], 0)


def test_non_numeric_distance(way: dict[str, Any]) -> None:
    """Raise on a distance that is not a number, naming the scan and the pair."""
    vp = way['vp']
    path = way['root'] / 'geodistance_nodes.json'
    table = _load(path)
    table[way['scan_one']][vp['A1']][vp['A2']] = '3.0'
    _dump(path, table)
    with pytest.raises(WayFormatError) as info:
        WayDataset(way['root']).scan_nodes(way['scan_one'])
    message = str(info.value)
    assert 'geodistance_nodes.json' in message and way['scan_one'] in message
    assert f'{vp["A1"]}->{vp["A2"]}' in message and "'3.0'" in message


@pytest.mark.parametrize('content', [b'\x89PNG\r\n\x1a\n' + b'\x00' * 64, b'not an image'])
def test_corrupt_png(way: dict[str, Any], content: bytes) -> None:
    """Raise on a map file that is no readable image, naming the file."""
    ds = WayDataset(way['root'])
    path = ds.map_path(way['scan_two'], 0)
    path.write_bytes(content)
    with pytest.raises(WayFormatError, match=rf'{path.name}: not a readable image'):
        ds.load_map(way['scan_two'], 0)


def test_truncated_png(way: dict[str, Any]) -> None:
    """Raise on a map file cut short."""
    ds = WayDataset(way['root'])
    path = ds.map_path(way['scan_one'], 0)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(WayFormatError, match=rf'{path.name}: not a readable image'):
        ds.load_map(way['scan_one'], 0)


def _corrupt_connectivity(way: dict[str, Any], change: Any) -> None:
    path = way['root'] / 'connectivity' / f'{way["scan_two"]}_connectivity.json'
    graph = _load(path)
    change(graph)
    _dump(path, graph)


def test_connectivity_pose_of_15_numbers(way: dict[str, Any]) -> None:
    """Raise on a pose that is not 16 numbers, naming the file and the node."""
    _corrupt_connectivity(way, lambda g: g[2]['pose'].pop())
    with pytest.raises(WayFormatError,
                       match=r'_connectivity\.json: \[2\]: pose should be 16 finite .*got 15'):
        WayDataset(way['root']).connectivity(way['scan_two'])


@pytest.mark.parametrize('change, message', [
    (lambda g: g[0].pop('image_id'), r"\[0\]: field 'image_id' is missing"),
    (lambda g: g[1]['visible'].pop(), r'\[1\]: visible should have one entry per node \(5\)'),
    (lambda g: g[4].__setitem__('unobstructed', 'none'),
     r"\[4\]: field 'unobstructed' should be list"),
])
def test_connectivity_bad_fields(way: dict[str, Any], change: Any, message: str) -> None:
    """Raise on a missing image_id and on visibility lists that do not fit the graph."""
    _corrupt_connectivity(way, change)
    with pytest.raises(WayFormatError, match=message):
        WayDataset(way['root']).connectivity(way['scan_two'])


def test_connectivity_missing_or_not_a_list(way: dict[str, Any]) -> None:
    """Raise on a missing connectivity file and on one that is not a list."""
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match=r'nope_connectivity\.json: file not found'):
        ds.connectivity('nope')
    _dump(way['root'] / 'connectivity' / f'{way["scan_one"]}_connectivity.json', {})
    with pytest.raises(WayFormatError, match='expected a list of nodes'):
        ds.connectivity(way['scan_one'])


@pytest.mark.parametrize('floor', [True, 1.7, 'upstairs'])
def test_floor_must_be_a_whole_number(way: dict[str, Any], floor: Any) -> None:
    """Refuse a boolean, fractional or wordy floor instead of rounding it."""
    record = _load(_split_path(way, 'valSeen_data.json'))[0]
    record['finalLocation']['floor'] = floor
    with pytest.raises(WayFormatError, match=r'finalLocation.*floor'):
        parse_episode(record, 'inline')


def test_pixel_must_be_finite(way: dict[str, Any]) -> None:
    """Refuse NaN or infinite pixel coordinates."""
    record = _load(_split_path(way, 'valSeen_data.json'))[0]
    record['finalLocation']['pixel_coord'] = [float('nan'), 3.0]
    with pytest.raises(WayFormatError, match='pixel_coord'):
        parse_episode(record, 'inline')


def test_turn_without_moves_keeps_the_previous_location(way: dict[str, Any]) -> None:
    """Give a turn with an empty move list the location where the previous turn ended."""
    record = _load(_split_path(way, 'valSeen_data.json'))[0]
    record['dialogArray'] = ['q1', 'a1', 'q2', 'a2']
    first = record['detailedNavPath'][0]
    record['detailedNavPath'] = [first, []]
    e = parse_episode(record, 'inline')
    assert e.turn_location(1) == e.turn_location(0)
    assert e.turn_location(1).viewpoint == first[-1][0]


def test_loaded_map_is_writable(way: dict[str, Any]) -> None:
    """Return a map array that augmentations may change in place."""
    ds = WayDataset(way['root'])
    array = ds.load_map(way['scan_two'], 0)
    array[0, 0] = 0


def test_paths_that_do_not_match_the_turns_are_named(way: dict[str, Any], tmp_path) -> None:
    """Warn, naming file and episode, when detailedNavPath and Observer turns differ in count."""
    from dialoc_ros.data.way import WayWarning

    records = _load(_split_path(way, 'valSeen_data.json'))
    record = records[0]
    record['dialogArray'] = record['dialogArray'][:2]           # a dialog cut to one turn
    path = tmp_path / 'valSeen_data.json'
    path.write_text(json.dumps(records))
    with pytest.warns(WayWarning, match=rf'{path}: 1 of {len(records)} episodes .*'
                      rf'first: {record["episodeId"]} \(2 for 1\)'):
        episodes = read_episodes(path)
    e = episodes[0]
    assert e.path_turns_differ and e.num_turns == 1
    assert e.turn_location(0).viewpoint == record['detailedNavPath'][0][-1][0]
    ok = [x for x in episodes[1:] if not x.path_turns_differ]
    assert len(ok) == len(records) - 1
