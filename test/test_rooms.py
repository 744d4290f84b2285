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

"""Rooms read from the map alone (data/rooms.py) and the model.room_facts model that uses them."""

from dataclasses import replace
import json

from dialoc_ros.data.rooms import parse_rooms, room_cells, RoomParseError
from dialoc_ros.data.synth.buildings import Building, Door, Floor, Item, Rect, Room, Window
from dialoc_ros.data.synth.observer import load_scenes
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.way import map_to_rgb, WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import preset
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.map_labels import (
    DOOR_CLASSES, POSITION_CLASSES, ROOM_CLASSES, room_fact_labels, WINDOW_CLASSES)
from dialoc_ros.model.room_reader import room_input
import numpy as np
import pytest
import torch

PX_PER_M = 90.0


def _floor() -> tuple[Building, Floor]:
    """Build a 12 x 6 m floor: a hallway below two rooms, three doors, a window on the kitchen."""
    hall = Room(0, Rect(0.5, 5.0, 12.5, 7.0), 'hallway')
    big = Room(1, Rect(0.5, 0.5, 6.5, 5.0), 'bedroom',
               [Item('wardrobe', 'brown', Rect(0.6, 0.6, 3.6, 1.2), 'n')])
    small = Room(2, Rect(6.5, 0.5, 12.5, 5.0), 'kitchen')
    doors = [Door(0, 1, (3.0, 5.0), True), Door(0, 2, (9.0, 5.0), True),
             Door(1, 2, (6.5, 2.5), False)]
    tones = {'hallway': (226, 226, 226), 'bedroom': (236, 222, 196), 'kitchen': (214, 230, 206)}
    floor = Floor(0, Rect(0.5, 0.5, 12.5, 7.0), [hall, big, small], doors,
                  [Window(2, (8.0, 0.5), (10.0, 0.5))], tones)
    return Building('scan', PX_PER_M, [floor]), floor


def test_rooms_of_a_floor_plan_by_hand():
    """Check rooms, doorways, the window and the hallway on a floor plan drawn from a plan."""
    building, floor = _floor()
    rooms = parse_rooms(map_to_rgb(render_floorplan(building, floor)), PX_PER_M)
    assert rooms.count == 3 and not rooms.occupancy

    def room_at(x_m, y_m):
        return rooms.member[int(y_m * PX_PER_M), int(x_m * PX_PER_M)]

    bed, kitchen, hall = room_at(2.0, 3.0), room_at(10.0, 3.0), room_at(6.0, 6.0)
    assert len({bed, kitchen, hall}) == 3 and 0 not in (bed, kitchen, hall)
    assert rooms.hallway == hall
    assert rooms.doors[bed] == 2 and rooms.doors[kitchen] == 2 and rooms.doors[hall] == 2
    assert rooms.window[kitchen] and not rooms.window[bed] and not rooms.window[hall]
    assert room_at(0.1, 0.1) == 0                   # outside the building
    assert room_at(2.0, 0.9) == bed                 # on the wardrobe: still the bedroom
    # Each doorway: the rooms it joins and its centre, where the plan puts the door.
    joined = dict(zip(rooms.door_rooms, rooms.door_px / PX_PER_M))
    plan = {tuple(sorted((hall, bed))): (5.0, 3.0), tuple(sorted((hall, kitchen))): (5.0, 9.0),
            tuple(sorted((bed, kitchen))): (2.5, 6.5)}
    assert set(joined) == set(plan)
    for pair, (y_m, x_m) in plan.items():
        assert np.hypot(joined[pair][0] - y_m, joined[pair][1] - x_m) < 0.3, (pair, joined)
    assert sorted(rooms.neighbours(hall)) == sorted([bed, kitchen])


def test_room_cells_agree_with_the_generator_labels_by_hand():
    """Check every cell inside a room against the generator's own labels of the same floor."""
    building, floor = _floor()
    want = room_fact_labels(building, floor, (28, 56))
    for render, facts in ((render_floorplan, (0, 1, 2)), (render_occupancy, (1, 2))):
        rgb = map_to_rgb(render(building, floor))
        got = room_cells(parse_rooms(rgb, PX_PER_M), (28, 56), PX_PER_M)
        inside = want[2] > 0
        for k in facts:
            assert (got[k][inside] == want[k][inside]).mean() > 0.97, (render.__name__, k)
        if render is render_occupancy:              # no window is drawn: unknown, not 'none'
            assert (got[0][inside] == -1).all()
    assert WINDOW_CLASSES[want[0, 5, 40]] == 'window' and DOOR_CLASSES[want[1, 5, 40]] == '2 doors'
    assert POSITION_CLASSES[want[2, 5, 40]] == 'between'


def test_grey_and_black_on_white_floor_plans_are_read_as_drawings():
    """Check grey and mono plans give the colour plan's rooms; occupancy maps are no drawings."""
    from dialoc_ros.data.rooms import is_line_drawing
    from dialoc_ros.data.synth.styles import render_style

    building, floor = _floor()
    want = room_fact_labels(building, floor, (28, 56))
    inside = want[2] > 0
    colour = parse_rooms(map_to_rgb(render_floorplan(building, floor)), PX_PER_M)
    for style in ('grey', 'mono'):
        rgb = map_to_rgb(render_style(style, building, floor, None))
        assert is_line_drawing(rgb), style
        rooms = parse_rooms(rgb, PX_PER_M)
        assert rooms.count == colour.count == 3 and rooms.occupancy, style
        assert list(rooms.doors) == list(colour.doors), style
        got = room_cells(rooms, (28, 56), PX_PER_M)
        for k in (1, 2):                                    # doorways and place
            assert (got[k][inside] == want[k][inside]).mean() > 0.97, (style, k)
        assert (got[0][inside] == -1).all()                 # a window is not told in greys
        assert rooms.member[int(0.1 * PX_PER_M), int(0.1 * PX_PER_M)] == 0      # outside
    occupancy = map_to_rgb(render_occupancy(building, floor))
    assert not is_line_drawing(occupancy)
    assert not is_line_drawing(map_to_rgb(render_floorplan(building, floor)))
    # An occupancy image saved with white free space (unknown around it) is none either; nor
    # is one whose free space reaches the map's edge but whose walls are thin lidar lines.
    white = np.where(occupancy == 254, 255, occupancy).astype(np.uint8)
    assert not is_line_drawing(white)
    a, b = parse_rooms(occupancy, PX_PER_M), parse_rooms(white, PX_PER_M)
    assert np.array_equal(a.member, b.member) and np.array_equal(a.doors, b.doors)
    thin = np.full((300, 500), 255, np.uint8)
    thin[::60, :] = thin[:, ::100] = 0                  # 1-pixel walls, free space at the edge
    thin = np.repeat(thin[..., None], 3, 2)
    as_254 = parse_rooms(np.where(thin == 255, 254, thin).astype(np.uint8), 20.0)
    assert is_line_drawing(thin) and parse_rooms(thin, 20.0).count == as_254.count == 25


def test_room_cells_agree_with_a_benchmark_root(tiny_synth):
    """Check the parse against the generator's labels on every map of a generated root."""
    dataset = WayDataset(tiny_synth)
    scenes = load_scenes(tiny_synth)
    agree, count = np.zeros((2, 3)), np.zeros((2, 3))
    for scan, scene in scenes.items():
        for floor in scene.building.floors:
            want = room_fact_labels(scene.building, floor, (56, 56))
            inside = want[2] > 0
            for s, style in enumerate(('floorplan', 'occupancy')):
                got = room_input(map_to_rgb(dataset.load_map(scan, floor.level, style)),
                                 dataset.px_per_m(scan, floor.level), (56, 56)).numpy()
                for k in range(3):
                    known = inside & (got[k] >= 0)
                    agree[s, k] += (got[k][known] == want[k][known]).sum()
                    count[s, k] += known.sum()
    share = agree / np.maximum(count, 1)
    assert (share[0] > 0.95).all(), share                     # floor plans: all three
    assert count[1, 0] == 0 and (share[1, 1:] > 0.9).all(), share   # occupancy: no windows


def test_bad_maps_are_refused_in_one_line():
    """Check a map that is not RGB uint8, or a scale that is not positive, is named and refused."""
    with pytest.raises(RoomParseError, match=r'^m\.png: expected an RGB uint8 image'):
        parse_rooms(np.zeros((4, 4), np.uint8), 10.0, 'm.png')
    with pytest.raises(RoomParseError, match=r'^m\.png: pixels per metre must be positive'):
        parse_rooms(np.zeros((4, 4, 3), np.uint8), 0.0, 'm.png')
    rooms = parse_rooms(np.full((40, 60, 3), 205, np.uint8), 10.0)   # all unknown: no rooms
    assert rooms.count == 0 and rooms.occupancy and (room_cells(rooms, (8, 8), 10.0) == 0).all()
    white = np.full((40, 60, 3), 255, np.uint8)
    white[20, 30] = (200, 40, 40)                   # a floor plan, all outside but a speck
    assert parse_rooms(white, 10.0).count == 0


def test_room_facts_model_starts_as_the_plain_one_and_needs_its_rooms():
    """Check the writer starts at zero, changes the belief once trained, and is required."""
    config = preset('test')
    torch.manual_seed(0)
    plain = build_model(config.model).eval()
    rooms_config = replace(config.model, room_facts=True)
    model = build_model(rooms_config).eval()
    model.load_state_dict({**model.state_dict(), **plain.state_dict()})
    maps = torch.randn(2, 3, *model.input_hw)
    texts = torch.randn(2, 2, 5, config.model.text_dim)
    masks = torch.ones(2, 2, 5, dtype=torch.bool)
    rooms = torch.randint(0, 3, (2, 4, *rooms_config.cell_hw))
    with torch.no_grad():
        assert torch.allclose(model(maps, texts, masks, rooms=rooms), plain(maps, texts, masks))
        with pytest.raises(ValueError, match='needs the room facts of its map'):
            model(maps, texts, masks)
        torch.nn.init.normal_(model.room_writer.linear.weight)
        assert not torch.allclose(model(maps, texts, masks, rooms=rooms),
                                  plain(maps, texts, masks))
    with pytest.raises(ValueError, match='model.room_facts=true needs model.arch=dialoc'):
        replace(config.model, arch='lingunet', room_facts=True)


def test_room_facts_train_evaluate_and_localize(tiny_synth, tmp_path, text_encoder, capsys):
    """Train from a plain checkpoint, score it, and run a session on a map with its rooms."""
    from dialoc_ros.cli import main
    from dialoc_ros.localizer.maps import from_image
    from dialoc_ros.localizer.session import LocalizerSession

    plain = tmp_path / 'plain'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(plain),
                 '--set', 'train.max_turns=2']) == 0
    out = tmp_path / 'rooms'
    args = ['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
            '--set', 'train.max_turns=2', '--set', 'model.room_facts=true',
            '--set', f'train.init={plain / "best.pt"}']
    assert main(args) == 0
    model, config, _ = checkpoint.load(out / 'best.pt')
    assert config.model.room_facts and model.room_writer.linear.weight.abs().sum() > 0
    assert main(['eval', '--checkpoint', str(out / 'best.pt'), '--data', str(tiny_synth),
                 '--split', 'valUnseen', '--out', str(tmp_path / 'eval')]) == 0
    assert main(args[:-2] + ['--set', 'train.augment=true', '--out', str(tmp_path / 'aug')]) == 2
    assert 'model.room_facts needs one process and no geometric augmentation' in \
        capsys.readouterr().err
    dataset = WayDataset(tiny_synth)
    episode = dataset.episodes('valUnseen')[0]
    rgb = map_to_rgb(dataset.load_map(episode.scan, episode.final.floor))
    session = LocalizerSession(str(out / 'best.pt'), text_encoder=text_encoder)
    session.set_map(from_image(rgb, 1.0 / dataset.px_per_m(episode.scan, episode.final.floor)))
    belief = session.add_turn('I am in a room with two doors.')
    assert np.isfinite(belief.heatmap).all()


def test_room_pool_hands_every_token_its_rooms_mean():
    """Check RoomPool by hand: a token's room is its cells' commonest; outside tokens get 0."""
    from dialoc_ros.model.map_labels import RoomPool

    pool = RoomPool(2)
    assert pool(torch.ones(1, 4, 2), torch.zeros(1, 4, 8, 8, dtype=torch.long)).abs().sum() == 0
    torch.nn.init.eye_(pool.linear.weight)
    rooms = torch.zeros(1, 4, 8, 8, dtype=torch.long)   # a 2 x 2 token grid of 4 x 4 cells
    rooms[0, 3, :4, :] = 1                              # the top two tokens: room 1
    rooms[0, 3, 4:, :4] = 2                             # bottom left: room 2
    rooms[0, 3, 4:5, 4:] = 2                            # bottom right: 4 of 16 cells in room 2
    tokens = torch.tensor([[[1.0, 0.0], [3.0, 2.0], [5.0, 5.0], [7.0, 1.0]]])
    out = pool(tokens, rooms)
    assert torch.allclose(out, torch.tensor([[[2.0, 1.0], [2.0, 1.0], [5.0, 5.0], [0.0, 0.0]]]))


def _grown_starts_as_base(base, grown, channels: int):
    """Check a model ``grown`` from ``base``, with its weights, computes what ``base`` does."""
    torch.manual_seed(0)
    small, big = build_model(base).eval(), build_model(grown).eval()
    big.load_state_dict({**big.state_dict(), **small.state_dict()})
    maps = torch.randn(1, 3, *big.input_hw)
    texts, masks = torch.randn(1, 2, 5, base.text_dim), torch.ones(1, 2, 5, dtype=bool)
    rooms = torch.randint(0, 3, (1, channels, *big.config.cell_hw))
    with torch.no_grad():
        assert torch.allclose(big(maps, texts, masks, rooms=rooms),
                              small(maps, texts, masks, rooms=rooms))
    return big, (maps, texts, masks, rooms)


def test_room_pool_needs_room_facts_and_loads_from_a_room_facts_model():
    """Check model.room_pool's config rule, and that it starts as the model it grew from."""
    config = preset('test')
    with pytest.raises(ValueError, match='model.room_pool=true needs model.room_facts=true'):
        replace(config.model, room_pool=True)
    _grown_starts_as_base(replace(config.model, room_facts=True),
                          replace(config.model, room_facts=True, room_pool=True), 4)


def test_room_reader_trains_reads_and_refuses_bad_weights(tiny_synth, tmp_path):
    """Train the room reader a little; it names a type per room; bad weights are refused."""
    from dialoc_ros.model.room_reader import (
        load_reader_weights, read_room_types, room_crops, room_type_probabilities, RoomReader,
        train_room_reader, CROP)

    summary = train_room_reader(tiny_synth, tmp_path / 'reader', held_out=tiny_synth, epochs=2,
                                progress=False)
    assert summary['rooms'] > 0 and len(summary['history']) == 2
    assert {'floorplan_acc_pct', 'occupancy_acc_pct'} <= set(summary['history'][-1])
    reader = RoomReader()
    load_reader_weights(reader, tmp_path / 'reader' / 'reader.pt')
    building, floor = _floor()
    rgb = map_to_rgb(render_floorplan(building, floor))
    rooms = parse_rooms(rgb, PX_PER_M)
    assert room_crops(rgb, rooms, PX_PER_M).shape == (3, 3, CROP, CROP)
    types = read_room_types(reader, rgb, rooms, PX_PER_M)
    assert types.shape == (4,) and types[0] == 0 and (types[1:] > 0).all()
    belief = room_type_probabilities(reader, rgb, rooms, PX_PER_M)
    assert belief.shape == (4, len(ROOM_CLASSES)) and np.allclose(belief.sum(1), 1.0)
    assert (belief.argmax(1) == types).all() and (belief[1:, 0] == 0).all()
    cells = room_input(rgb, PX_PER_M, (28, 56), reader=reader)
    assert cells.shape == (5, 28, 56)
    assert torch.equal(cells[4], torch.from_numpy(types)[cells[3]])
    bad = tmp_path / 'bad.pt'
    torch.save({'x': torch.zeros(1)}, bad)
    with pytest.raises(ValueError, match=r'^model.room_reader: .*bad.pt is not a room reader'):
        load_reader_weights(reader, bad)
    with pytest.raises(FileNotFoundError, match='model.room_reader: .* not found'):
        load_reader_weights(reader, tmp_path / 'none.pt')


def test_label_counts_by_blocks_of_rows_are_bincounts():
    """Check the parse's blockwise label counts equal np.bincount on wide and tall arrays."""
    from dialoc_ros.data.rooms import _counts

    rng = np.random.default_rng(0)
    for shape in ((3000, 700), (5, 300000), (1, 1)):
        labels = rng.integers(0, 9, shape).astype(np.int32)
        assert np.array_equal(_counts(labels, 11), np.bincount(labels.ravel(), minlength=12))


def test_neighbour_labels_at_some_pixels_are_the_full_dilations_there():
    """Check the doorways' neighbour labels equal 3 x 3 grey dilations, at the edges too."""
    from dialoc_ros.data.rooms import _neighbour_labels
    from scipy import ndimage

    rng = np.random.default_rng(1)
    for shape in ((40, 31), (1, 9), (7, 1), (300, 200)):
        label = rng.integers(0, 6, shape).astype(np.int32)
        rows, cols = np.nonzero(rng.random(shape) < 0.3)
        rows, cols = np.r_[rows, 0, shape[0] - 1], np.r_[cols, shape[1] - 1, 0]   # corners
        grown, lowest = _neighbour_labels(label, rows, cols, 6)
        assert np.array_equal(grown, ndimage.grey_dilation(label, size=(3, 3))[rows, cols])
        shrunk = -ndimage.grey_dilation(-np.where(label > 0, label, 6), size=(3, 3))
        assert np.array_equal(lowest, shrunk[rows, cols])
        assert grown.dtype == lowest.dtype == np.int32


def test_a_maps_rooms_are_read_a_few_at_a_time_each_as_if_alone():
    """Check the readers see batches of READ_BATCH crops, and a room's logits ignore the rest."""
    from dialoc_ros.model import room_reader

    values = np.full((300, 500), 255, np.uint8)      # a grid of 5 x 4 rooms: 20 rooms
    values[::60, :] = 0
    values[:, ::100] = 0
    values[-1, :] = 0
    values[:, -1] = 0
    rgb = np.repeat(values[..., None], 3, 2)
    rooms = parse_rooms(rgb, 20.0)
    assert rooms.count > room_reader.READ_BATCH
    torch.manual_seed(0)
    reader = room_reader.RoomReader(width=8)
    seen = []
    reader.register_forward_pre_hook(lambda _, args: seen.append(args[0].shape[0]))
    crops = room_reader.room_crops(rgb, rooms, 20.0)
    logits = room_reader._reader_logits(reader, crops)
    assert logits.shape == (rooms.count, len(ROOM_CLASSES))
    assert set(seen) == {room_reader.READ_BATCH}         # the last batch padded
    with torch.no_grad():
        alone = torch.cat([reader(torch.cat([c[None], c.new_zeros(
            room_reader.READ_BATCH - 1, *c.shape)]))[:1] for c in crops])
    assert torch.allclose(logits, alone, atol=1e-5)


def test_room_types_model_trains_and_localizes(tiny_synth, tmp_path, text_encoder):
    """model.room_types: starts as the room-facts model, needs the types, runs in a session."""
    from dialoc_ros.cli import main
    from dialoc_ros.model.room_reader import train_room_reader

    train_room_reader(tiny_synth, tmp_path / 'reader', epochs=1, progress=False)
    weights = tmp_path / 'reader' / 'reader.pt'
    config = preset('test')
    with pytest.raises(ValueError, match='model.room_types=true needs model.room_facts=true'):
        replace(config.model, room_types=True)
    with pytest.raises(ValueError, match='model.room_reader needs model.room_types=true'):
        replace(config.model, room_facts=True, room_reader=str(weights))
    typed, (maps, texts, masks, rooms) = _grown_starts_as_base(
        replace(config.model, room_facts=True),
        replace(config.model, room_facts=True, room_types=True, room_reader=str(weights)), 5)
    with torch.no_grad(), pytest.raises(ValueError, match="lack the rooms' types"):
        typed(maps, texts, masks, rooms=rooms[:, :4])
    plain = tmp_path / 'facts'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(plain),
                 '--set', 'train.max_turns=2', '--set', 'model.room_facts=true']) == 0
    out = tmp_path / 'typed'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                 '--set', 'train.max_turns=2', '--set', 'model.room_facts=true',
                 '--set', 'model.room_types=true', '--set', f'model.room_reader={weights}',
                 '--set', f'train.init={plain / "best.pt"}']) == 0
    model, saved, _ = checkpoint.load(out / 'best.pt')
    reader = torch.load(weights, weights_only=True)
    assert all(torch.equal(v, model.room_reader.state_dict()[k]) for k, v in reader.items())
    assert model.room_type_writer.linear.weight.abs().sum() > 0
    assert np.isfinite(_localize(out / 'best.pt', tiny_synth, text_encoder,
                                 'I am in a kitchen.')).all()


def test_room_reader_on_other_styles_scores_and_replaces_a_models_reader(tiny_synth, tmp_path,
                                                                         capsys):
    """--styles trains on those styles, --epochs 0 scores an --init reader, init swaps it in."""
    from dialoc_ros.cli import main

    first, other = tmp_path / 'first', tmp_path / 'other'
    assert main(['room-reader', '--data', str(tiny_synth), '--out', str(first), '--epochs', '1',
                 '--quiet']) == 0
    assert main(['room-reader', '--data', str(tiny_synth), '--out', str(other), '--epochs', '1',
                 '--styles', 'occupancy', '--seed', '3', '--quiet']) == 0
    summary = json.loads((other / 'summary.json').read_text())
    assert summary['styles'] == ['occupancy']
    assert main(['room-reader', '--data', str(tiny_synth), '--held-out', str(tiny_synth),
                 '--out', str(tmp_path / 'scored'), '--epochs', '0', '--styles', 'occupancy',
                 '--init', str(other / 'reader.pt')]) == 0
    scored = json.loads((tmp_path / 'scored' / 'summary.json').read_text())['history']
    assert set(scored[0]) == {'epoch', 'occupancy_acc_pct'} and 'scored' in capsys.readouterr().out
    assert main(['room-reader', '--data', str(tiny_synth), '--out', str(tmp_path / 'x'),
                 '--epochs', '0']) == 2
    assert main(['room-reader', '--data', str(tiny_synth), '--out', str(tmp_path / 'x'),
                 '--styles', 'sepia']) == 2
    base = ['train', '--preset', 'test', '--data', str(tiny_synth), '--set', 'train.max_turns=2',
            '--set', 'model.room_facts=true', '--set', 'model.room_types=true', '--quiet']
    assert main(base + ['--out', str(tmp_path / 'typed'),
                        '--set', f'model.room_reader={first / "reader.pt"}']) == 0
    assert main(base + ['--out', str(tmp_path / 'swapped'),
                        '--set', f'model.room_reader={other / "reader.pt"}',
                        '--set', f'train.init={tmp_path / "typed" / "best.pt"}']) == 0
    model, _, _ = checkpoint.load(tmp_path / 'swapped' / 'best.pt')
    reader = torch.load(other / 'reader.pt', weights_only=True)
    assert all(torch.equal(v, model.room_reader.state_dict()[k]) for k, v in reader.items())
    # A checkpoint names a reader too: a fresh model takes the swapped model's reader.
    assert main(base + ['--out', str(tmp_path / 'from_ck'),
                        '--set', f'model.room_reader={tmp_path / "swapped" / "best.pt"}']) == 0
    taken, _, _ = checkpoint.load(tmp_path / 'from_ck' / 'best.pt')
    assert all(torch.equal(v, taken.room_reader.state_dict()[k]) for k, v in reader.items())
    from dialoc_ros.model.room_reader import load_reader_weights

    torn = tmp_path / 'torn.pt'
    torn.write_bytes(b'not a torch file')
    with pytest.raises(ValueError, match=r'^model.room_object_reader: .*torn.pt is not a room '
                       r"reader's weights \(not a readable torch file") as torn_error:
        load_reader_weights(model.room_reader, torn, 'objects', 'model.room_object_reader')
    assert str(torn_error.value).count('torn.pt') == 1
    with pytest.raises(ValueError, match=r'^model.room_reader: .*the checkpoint has no room_obj'):
        load_reader_weights(model.room_reader, tmp_path / 'typed' / 'best.pt', 'objects')


def _localize(path, root, text_encoder, turn: str) -> np.ndarray:
    """Run one turn through a session of checkpoint ``path`` on a valUnseen floor plan."""
    from dialoc_ros.localizer.maps import from_image
    from dialoc_ros.localizer.session import LocalizerSession

    dataset = WayDataset(root)
    episode = dataset.episodes('valUnseen')[0]
    rgb = map_to_rgb(dataset.load_map(episode.scan, episode.final.floor))
    session = LocalizerSession(str(path), text_encoder=text_encoder)
    session.set_map(from_image(rgb, 1.0 / dataset.px_per_m(episode.scan, episode.final.floor)))
    return session.add_turn(turn).heatmap


def test_room_objects_reader_and_model(tiny_synth, tmp_path, text_encoder):
    """model.room_objects: the object reader trains; the model starts as the room-types one."""
    from dialoc_ros.cli import main
    from dialoc_ros.model.room_reader import (
        model_room_input, OBJECT_KINDS, read_room_objects, RoomReader, train_room_reader)

    summary = train_room_reader(tiny_synth, tmp_path / 'objects', held_out=tiny_synth,
                                epochs=2, progress=False, target='objects')
    assert summary['target'] == 'objects' and len(summary['history']) == 2
    assert {'floorplan_recall_pct', 'floorplan_precision_pct', 'occupancy_recall_pct'} <= \
        set(summary['history'][-1])
    with pytest.raises(ValueError, match="target 'colour'"):
        train_room_reader(tiny_synth, tmp_path / 'x', target='colour')
    objects = tmp_path / 'objects' / 'reader.pt'
    train_room_reader(tiny_synth, tmp_path / 'types', epochs=1, progress=False)
    types = tmp_path / 'types' / 'reader.pt'
    config = preset('test')
    with pytest.raises(ValueError, match='model.room_objects=true needs model.room_types=true'):
        replace(config.model, room_facts=True, room_objects=True)
    with pytest.raises(ValueError, match='model.room_object_reader needs model.room_objects'):
        replace(config.model, room_facts=True, room_types=True, room_object_reader=str(objects))
    base = replace(config.model, room_facts=True, room_types=True, room_reader=str(types))
    grown = replace(base, room_objects=True, room_object_reader=str(objects))
    assert (base.room_channels, grown.room_channels) == (5, 5 + len(OBJECT_KINDS))
    torch.manual_seed(0)
    small, big = build_model(base).eval(), build_model(grown).eval()
    big.load_state_dict({**big.state_dict(), **small.state_dict()})
    maps = torch.randn(1, 3, *big.input_hw)
    texts, masks = torch.randn(1, 2, 5, base.text_dim), torch.ones(1, 2, 5, dtype=bool)
    rooms = torch.cat([torch.randint(0, 3, (1, 5, *big.config.cell_hw)),
                       torch.randint(0, 2, (1, len(OBJECT_KINDS), *big.config.cell_hw))], 1)
    with torch.no_grad():
        assert torch.allclose(big(maps, texts, masks, rooms=rooms),
                              small(maps, texts, masks, rooms=rooms))
        with pytest.raises(ValueError, match="lack the rooms' furniture"):
            big(maps, texts, masks, rooms=rooms[:, :5])
    # The input: one yes or no per kind, the same in every cell of a room.
    building, floor = _floor()
    rgb = map_to_rgb(render_floorplan(building, floor))
    parsed = parse_rooms(rgb, PX_PER_M)
    reader = RoomReader(classes=len(OBJECT_KINDS))
    reader.load_state_dict(torch.load(objects, weights_only=True))
    seen = read_room_objects(reader, rgb, parsed, PX_PER_M)
    assert seen.shape == (parsed.count + 1, len(OBJECT_KINDS)) and not seen[0].any()
    cells = model_room_input(big, rgb, PX_PER_M)
    assert cells.shape == (5 + len(OBJECT_KINDS), *big.config.cell_hw)
    assert torch.equal(cells[5:], torch.from_numpy(seen)[cells[3]].permute(2, 0, 1))
    # What the readers believe comes out beside the input, as the chooser would read it.
    from dialoc_ros.model.room_reader import (
        readers_of, room_object_probabilities, room_type_probabilities)
    reading = {}
    assert torch.equal(model_room_input(big, rgb, PX_PER_M, rooms=parsed, reading=reading), cells)
    readers = readers_of(big)
    assert np.array_equal(reading['types'], room_type_probabilities(readers['reader'], rgb,
                                                                    parsed, PX_PER_M))
    assert np.array_equal(reading['objects'], room_object_probabilities(
        readers['object_reader'], rgb, parsed, PX_PER_M))
    with pytest.raises(ValueError, match='give both'):
        room_input(rgb, PX_PER_M, (28, 56), object_reader=reader)
    # Trained from a room-types model, it keeps its object reader; the session uses it.
    typed = tmp_path / 'typed.pt'
    checkpoint.save(typed, small, replace(config, model=base))
    out = tmp_path / 'furnished'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                 '--set', 'train.max_turns=2', '--set', 'model.room_facts=true',
                 '--set', 'model.room_types=true', '--set', 'model.room_objects=true',
                 '--set', f'model.room_object_reader={objects}',
                 '--set', f'train.init={typed}']) == 0
    model, saved, _ = checkpoint.load(out / 'best.pt')
    assert saved.model.room_objects
    weights = torch.load(objects, weights_only=True)
    assert all(torch.equal(v, model.room_object_reader.state_dict()[k])
               for k, v in weights.items())
    assert model.room_object_writer.linear.weight.abs().sum() > 0
    assert np.isfinite(_localize(out / 'best.pt', tiny_synth, text_encoder,
                                 'There is a piano next to me.')).all()
    # The question chooser takes the readers' beliefs the session read with the map.
    from dialoc_ros.localizer.choose import QuestionChooser
    from dialoc_ros.localizer.maps import from_image
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model import room_reader

    session = LocalizerSession(str(out / 'best.pt'), text_encoder=text_encoder)
    session.set_map(from_image(rgb, 1.0 / PX_PER_M))
    assert set(session.room_reading) == {'types', 'objects'}
    calls = []
    real = room_reader._reader_logits
    room_reader._reader_logits = lambda *a: calls.append(1) or real(*a)
    try:
        chooser = QuestionChooser(session, answers='objects')
        where = chooser._where()
        assert calls == []
        session.room_reading = {}                      # without them: read again, the same
        again = chooser._where()
        assert len(calls) == 2
    finally:
        room_reader._reader_logits = real
    assert np.array_equal(where.types, again.types) and np.array_equal(where.objects,
                                                                       again.objects)


def test_room_head_follows_the_rooms_and_trains(tiny_synth, tmp_path, text_encoder):
    """model.room_head: starts as the model without it, then its term follows the cells."""
    from dialoc_ros.cli import main
    from dialoc_ros.model.room_reader import OBJECT_KINDS, train_room_reader

    config = preset('test')
    with pytest.raises(ValueError, match='model.room_head=true needs model.room_types=true'):
        replace(config.model, room_facts=True, room_head=True, accumulate='bayes')
    with pytest.raises(ValueError, match="model.accumulate='bayes'"):
        replace(config.model, room_facts=True, room_types=True, room_head=True)
    base = replace(config.model, room_facts=True, room_types=True, room_objects=True,
                   accumulate='bayes')
    torch.manual_seed(0)
    plain, gated = build_model(base).eval(), build_model(replace(base, room_head=True)).eval()
    gated.load_state_dict({**gated.state_dict(), **plain.state_dict()})
    maps = torch.randn(1, 3, *gated.input_hw)
    texts, masks = torch.randn(1, 2, 5, base.text_dim), torch.ones(1, 2, 5, dtype=bool)
    rooms = torch.cat([torch.randint(0, 3, (1, 5, *base.cell_hw)),
                       torch.randint(0, 2, (1, len(OBJECT_KINDS), *base.cell_hw))], 1)
    with torch.no_grad():
        before = plain(maps, texts, masks, rooms=rooms)
        assert torch.allclose(gated(maps, texts, masks, rooms=rooms), before)
        gated.room_gate.embed.weight.normal_()
        after = gated(maps, texts, masks, rooms=rooms)
        assert not torch.allclose(after, before)
        # An all-zero room input: type 0 ('outside') in each of a token's 16 cells, no more.
        assert torch.equal(gated.room_gate.cells(torch.zeros_like(rooms)).sum(-1)[0, 0],
                           torch.tensor(16.0))       # the one-hot of type 0 in 16 cells
    # Grown from a room-objects checkpoint, it trains its gate and localizes in a session.
    train_room_reader(tiny_synth, tmp_path / 'types', epochs=1, progress=False)
    reader = tmp_path / 'types' / 'reader.pt'
    saved = tmp_path / 'objects.pt'
    objects = replace(base, room_reader=str(reader))
    checkpoint.save(saved, build_model(objects), replace(config, model=objects))
    out = tmp_path / 'gated'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                 '--set', 'train.max_turns=2', '--set', 'model.accumulate=bayes',
                 '--set', 'model.room_facts=true', '--set', 'model.room_types=true',
                 '--set', 'model.room_objects=true', '--set', 'model.room_head=true',
                 '--set', f'model.room_reader={reader}', '--set', f'train.init={saved}']) == 0
    model, trained, _ = checkpoint.load(out / 'best.pt')
    moved = model.room_gate.embed.weight.abs().sum()
    assert trained.model.room_head and moved > 0
    assert np.isfinite(_localize(out / 'best.pt', tiny_synth, text_encoder,
                                 'I am in a kitchen.')).all()
    # train.room_head_lr_scale gives the gate its own, higher rate.
    with pytest.raises(ValueError, match='train.room_head_lr_scale must be above 0'):
        replace(config.train, room_head_lr_scale=0.0)
    faster = tmp_path / 'faster'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(faster),
                 '--set', 'train.max_turns=2', '--set', 'model.accumulate=bayes',
                 '--set', 'model.room_facts=true', '--set', 'model.room_types=true',
                 '--set', 'model.room_objects=true', '--set', 'model.room_head=true',
                 '--set', f'model.room_reader={reader}', '--set', f'train.init={saved}',
                 '--set', 'train.room_head_lr_scale=20']) == 0
    model, _, _ = checkpoint.load(faster / 'best.pt')
    assert model.room_gate.embed.weight.abs().sum() > 5 * moved


def test_square_opening_is_scipys():
    """Check the separable opening gives ndimage.binary_opening's mask, odd and even squares."""
    from scipy import ndimage

    from dialoc_ros.data.rooms import _opened

    rng = np.random.default_rng(4)
    for size in (2, 3, 4, 5, 8, 9, 10):
        mask = ndimage.binary_dilation(rng.random((90, 130)) < 0.6, np.ones((2, 2), bool))
        assert np.array_equal(_opened(mask, size),
                              ndimage.binary_opening(mask, np.ones((size, size), bool))), size
