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

"""The fact filter: the turn reader's slots, the filter's turns and moves, the map's reading."""

import numpy as np
import pytest
import torch


def _said(*facts):
    from dialoc_ros.model.fact_filter import slot_labels

    return slot_labels(facts)


def test_slot_labels_keep_the_room_level_facts():
    """Check each fact takes its slot, near and on the furniture's, and left or right none."""
    from dialoc_ros.model.fact_filter import SLOT_INDEX

    y = _said(('type', 'kitchen'), ('object', 'fridge', 'white'), ('doors', 7),
              ('window', False), ('corner',), ('facing', 'door', 'sink', 3),
              ('through', 'bedroom'), ('type', 'ward room'), ('near', 'sofa'),
              ('on', 'rug', 'red'), ('hall_door', 'office'))
    on = {s for s, i in SLOT_INDEX.items() if y[i]}
    assert on == {('type', 'kitchen'), ('object', 'fridge'), ('doors', 4), ('window', False),
                  ('corner',), ('through', 'bedroom'), ('object', 'sofa'), ('object', 'rug'),
                  ('hall_door', 'office')}


def test_the_filter_follows_the_turns_and_the_moves():
    """Check a kitchen turn favours the kitchen, a move away forgets it, within keeps it."""
    from dialoc_ros.model.fact_filter import combine, FactFilter, SLOT_INDEX, SLOTS

    # Two spots: one in a kitchen's corner, one in the middle of a bedroom.
    p = np.full((2, len(SLOTS)), 0.0)
    p[0, SLOT_INDEX[('type', 'kitchen')]] = p[1, SLOT_INDEX[('type', 'bedroom')]] = 1.0
    p[0, SLOT_INDEX[('corner',)]] = p[1, SLOT_INDEX[('middle',)]] = 1.0
    f = FactFilter(p)
    assert np.allclose(f.log_evidence, 0.0)
    f.update(_said(('type', 'kitchen')), 0.0, 0.0)
    assert f.log_evidence[0] - f.log_evidence[1] == pytest.approx(np.log(9))
    belief = combine(np.array([0.5, 0.5]), f.log_evidence, 1.0)
    assert belief[0] == pytest.approx(0.9)
    assert np.allclose(combine(np.array([0.3, 0.7]), f.log_evidence, 0.0), [0.3, 0.7])
    f.update(_said(('corner',)), 0.0, 0.0)
    kitchen_corner = f.log_evidence[0] - f.log_evidence[1]
    f.update(_said(), 0.0, 1.0)                          # moved within the room
    assert kitchen_corner == pytest.approx(2 * np.log(9))
    assert f.log_evidence[0] - f.log_evidence[1] == pytest.approx(np.log(9))
    f.update(_said(), 1.0, 0.0)                          # moved to another room
    assert np.allclose(f.log_evidence, 0.0)
    f.update(_said(('type', 'kitchen')), 0.0, 0.0)
    f.reset()
    assert np.allclose(f.log_evidence, 0.0)


def test_slot_probabilities_read_the_parse_and_the_readers():
    """Check a spot's slots come from its parsed room and the readers' beliefs."""
    from dialoc_ros.data.rooms import Rooms
    from dialoc_ros.model.fact_filter import slot_probabilities, SLOT_INDEX
    from dialoc_ros.model.map_labels import ROOM_CLASSES
    from dialoc_ros.model.room_reader import OBJECT_KINDS

    member = np.zeros((40, 80), np.int64)
    member[5:35, 5:38] = 1                                # a room with a window, one door
    member[5:35, 42:75] = 2                               # a corridor
    rooms = Rooms(member=member, doors=np.array([0, 1, 3]),
                  window=np.array([False, True, False]),
                  boxes=np.array([[0, 0, 0, 0], [5, 5, 35, 38], [5, 42, 35, 75]], float),
                  hallways=np.array([False, False, True]), occupancy=False)
    types = np.zeros((3, len(ROOM_CLASSES)))
    types[1, ROOM_CLASSES.index('kitchen')] = 0.8
    types[1, ROOM_CLASSES.index('bathroom')] = 0.2
    types[2, ROOM_CLASSES.index('office')] = 1.0          # the reader is wrong: still a hallway
    objects = np.zeros((3, len(OBJECT_KINDS)))
    objects[1, OBJECT_KINDS.index('fridge')] = 0.7
    p = slot_probabilities(rooms, {'types': types, 'objects': objects}, np.array([20, 20, 1]),
                           np.array([20, 60, 1]), 10.0)
    assert p[0, SLOT_INDEX[('type', 'kitchen')]] == pytest.approx(0.8)
    assert p[0, SLOT_INDEX[('object', 'fridge')]] == pytest.approx(0.7)
    assert p[0, SLOT_INDEX[('doors', 1)]] == 1 and p[1, SLOT_INDEX[('doors', 3)]] == 1
    assert p[0, SLOT_INDEX[('window', True)]] == 1 and p[1, SLOT_INDEX[('window', False)]] == 1
    hallway = SLOT_INDEX[('type', 'hallway')]
    assert p[1, hallway] == 1 and p[0, hallway] == 0
    assert np.allclose(p[2], 0.5)                        # outside every room: no opinion
    occupancy = Rooms(**{**rooms.__dict__, 'occupancy': True})
    q = slot_probabilities(occupancy, {'types': types}, np.array([20]), np.array([20]), 10.0)
    assert q[0, SLOT_INDEX[('window', True)]] == 0.5 and q[0, SLOT_INDEX[('object', 'bed')]] == 0.5


def test_the_rooms_beyond_the_doorways():
    """Check "through" reads a room's neighbours and "by the door" a corridor's doorway."""
    from dialoc_ros.data.rooms import Rooms
    from dialoc_ros.model.fact_filter import FactFilter, slot_probabilities, SLOT_INDEX, SLOTS
    from dialoc_ros.model.map_labels import ROOM_CLASSES

    member = np.zeros((40, 120), np.int64)
    member[5:35, 5:38] = 1                                # a kitchen
    member[5:35, 42:75] = 2                               # a corridor
    member[5:35, 79:115] = 3                              # a bedroom
    rooms = Rooms(member=member, doors=np.array([0, 1, 2, 1]),
                  window=np.zeros(4, bool),
                  boxes=np.array([[0, 0, 0, 0], [5, 5, 35, 38], [5, 42, 35, 75],
                                  [5, 79, 35, 115]], float),
                  hallways=np.array([False, False, True, False]), occupancy=False,
                  door_px=np.array([[20.0, 40.0], [20.0, 77.0]]), door_rooms=((1, 2), (2, 3)))
    types = np.zeros((4, len(ROOM_CLASSES)))
    types[1, ROOM_CLASSES.index('kitchen')] = 0.8
    types[3, ROOM_CLASSES.index('bedroom')] = 0.5
    # A kitchen spot; corridor spots 0.5 m from the kitchen's doorway, 1.5 m from the
    # bedroom's, 2 m from either; a bedroom spot.
    p = slot_probabilities(rooms, {'types': types}, np.array([20, 20, 20, 30, 20]),
                           np.array([20, 45, 62, 58, 100]), 10.0)
    through = {t: p[:, SLOT_INDEX[('through', t)]] for t in ('hallway', 'kitchen', 'bedroom')}
    assert through['hallway'] == pytest.approx([1, 0, 0, 0, 1])
    assert through['kitchen'] == pytest.approx([0, 0.8, 0.8, 0.8, 0])
    assert through['bedroom'] == pytest.approx([0, 0.5, 0.5, 0.5, 0])
    by = {t: p[:, SLOT_INDEX[('hall_door', t)]] for t in ('kitchen', 'bedroom')}
    assert by['kitchen'] == pytest.approx([0, 0.8, 0, 0, 0])
    assert by['bedroom'] == pytest.approx([0, 0, 0.5, 0, 0])
    # "By the kitchen door" is a spot fact: a move within the corridor forgets it.
    f = FactFilter(p)
    f.update(_said(('hall_door', 'kitchen')), 0.0, 0.0)
    assert f.log_evidence[1] > f.log_evidence[2] + 1
    f.update(_said(), 0.0, 1.0)
    assert f.log_evidence[1] == pytest.approx(f.log_evidence[2])
    assert len(SLOTS) == len(SLOT_INDEX)


def test_the_reader_learns_the_slots_and_the_moves(tmp_path):
    """Check the reader learns features that carry the slots, and saves and loads alike."""
    from dialoc_ros.model.fact_filter import load_reader, save_reader, SLOT_INDEX, SLOTS, \
        train_reader

    g = torch.Generator().manual_seed(0)
    keys = [('type', 'kitchen'), ('type', 'bedroom'), ('object', 'sofa'), ('corner',)]
    codes = torch.randn(len(keys) + 2, 16, generator=g)
    features, slots, moves = [], [], []
    for i in range(600):
        on = [k for j, k in enumerate(keys) if (i >> j) & 1]
        move = i % 3
        x = 0.3 * torch.randn(5, 16, generator=g)
        for j, k in enumerate(keys):
            if k in on:
                x[j] += codes[j]
        x[4] += codes[len(keys) + move - 1] if move else 0
        features.append(x)
        y = np.zeros(len(SLOTS), np.float32)
        for k in on:
            y[SLOT_INDEX[k]] = 1
        slots.append(y)
        moves.append(move)
    reader = train_reader(features, np.stack(slots), moves, epochs=60, seed=0)
    x = torch.stack(features[:64])
    mask = torch.ones(64, 5, dtype=torch.bool)
    read = reader.read(x, mask)
    with torch.no_grad():                              # read() is the forward, in numpy
        slot_logits, move_logits = reader(x, mask)
    assert np.allclose(np.stack([r[0] for r in read]), torch.sigmoid(slot_logits), atol=1e-5)
    assert np.allclose([r[1] for r in read], torch.softmax(move_logits, -1)[:, 1], atol=1e-5)
    cols = [SLOT_INDEX[k] for k in keys]
    said = np.stack([r[0][cols] for r in read]) > 0.5
    assert (said == (np.stack(slots[:64])[:, cols] > 0.5)).mean() > 0.95
    heard = [int(np.argmax([1 - r[1] - r[2], r[1], r[2]])) for r in read]
    assert np.mean(np.asarray(heard) == np.asarray(moves[:64])) > 0.95
    path = tmp_path / 'reader.pt'
    save_reader(reader, path)
    again = load_reader(path).read(x, mask)
    assert all(np.allclose(a[0], b[0]) for a, b in zip(read, again))
    (tmp_path / 'bad.pt').write_bytes(b'not a reader')
    with pytest.raises(ValueError, match='bad.pt'):
        load_reader(tmp_path / 'bad.pt')


def test_a_reader_of_fewer_slots_still_reads(tmp_path):
    """Check a reader saved for a subset of the slots loads, and leaves the others unsaid."""
    from dialoc_ros.model.fact_filter import (
        load_reader, reader_entry, save_reader, SLOT_INDEX, SLOTS, TurnReader)

    torch.manual_seed(0)
    older = TurnReader(16, 32, slots=SLOTS[:20]).eval()
    save_reader(older, tmp_path / 'older.pt')
    again = load_reader(tmp_path / 'older.pt')
    x, mask = torch.randn(3, 4, 16), torch.ones(3, 4, dtype=torch.bool)
    read = again.read(x, mask)
    assert all(r[0].shape == (len(SLOTS),) for r in read)
    assert all((r[0][20:] == 0).all() and (r[0][:20] > 0).all() for r in read)
    assert np.allclose(read[0][0], older.read(x, mask)[0][0])
    assert again.slots == list(SLOTS[:20]) and SLOT_INDEX[SLOTS[19]] == 19
    entry = reader_entry(older)
    entry['slots'] = entry['slots'] + [['type', 'ward room']]
    torch.save(entry, tmp_path / 'other.pt')
    with pytest.raises(ValueError, match='other slots.*ward room'):
        load_reader(tmp_path / 'other.pt')


def _checkpoint(tmp_path, weight=1.0, reader=True, floors=False):
    """Save a tiny model that reads rooms, with a turn reader at ``weight`` (``floors``: too)."""
    from dataclasses import replace

    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.config import preset
    from dialoc_ros.model.fact_filter import PAYLOAD_KEY, reader_entry, TurnReader
    from dialoc_ros.model.factory import build_model

    config = preset('test')
    model_config = replace(config.model, room_facts=True, room_types=True, room_objects=True,
                           fact_weight=weight, fact_floors=floors)
    torch.manual_seed(0)
    model = build_model(model_config).eval()
    turn_reader = TurnReader(model_config.text_dim)
    with torch.no_grad():                  # its slots barely depend on the words
        turn_reader.net[-1].weight.mul_(0.01)
    path = tmp_path / f'facts{weight}{"floors" if floors else ""}.pt'
    extra = {PAYLOAD_KEY: reader_entry(turn_reader)} if reader else {}
    checkpoint.save(path, model, replace(config, model=model_config), **extra)
    return path


def _plan(seed):
    from dialoc_ros.data.synth.generate import make_synth_building
    from dialoc_ros.data.synth.render import render_floorplan
    from dialoc_ros.data.way import map_to_rgb
    from dialoc_ros.localizer.maps import from_image

    b = make_synth_building(seed, 0, 0.0, set()).building
    rgb = map_to_rgb(render_floorplan(b, b.floors[0]))
    return from_image(rgb, 1 / b.px_per_m, (0.0, 0.0, 0.0)), b.px_per_m


@pytest.fixture(scope='module')
def plan():
    """Draw a synthetic floor plan as the node takes it, with its scale."""
    return _plan(1)


TURN = 'Locator: what do you see?\nObserver: a kitchen with a sofa, one door.'


def test_the_session_adds_the_filter_to_its_belief(tmp_path, plan):
    """Check the belief is the model's times the filter's evidence, cell by cell, per turn."""
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model.fact_filter import cell_probabilities, FactFilter, heard

    grid, px_per_m = plan
    on = LocalizerSession(str(_checkpoint(tmp_path, 1.0)), runtime='torch')
    off = LocalizerSession(str(_checkpoint(tmp_path, 0.0)), runtime='torch')
    assert on.turn_reader is not None and off.turn_reader is None
    for s in (on, off):
        s.set_map(grid)
    facts = None
    for turn in range(2):
        a, b = on.add_turn(TURN), off.add_turn(TURN)
        h, w = b.probabilities.shape
        if facts is None:
            facts = FactFilter(cell_probabilities(on.room_parse, on.room_reading, px_per_m,
                                                  (h, w)))
        features, mask = on.text([TURN], on.config.model.max_turn_tokens)
        read = on.turn_reader.read(features, mask)[0]
        facts.update(*read)
        assert a.heard == heard(*read) and b.heard == []        # in words, for an operator
        gap = np.log(a.probabilities) - np.log(b.probabilities) - facts.log_evidence.reshape(h, w)
        assert np.ptp(gap) < 1e-3, turn                # equal up to the normaliser
        assert np.ptp(facts.log_evidence) > 0.1         # and the filter did weigh something
    on.reset()
    again = on.add_turn(TURN)
    first = LocalizerSession(str(_checkpoint(tmp_path, 1.0)), runtime='torch')
    first.set_map(grid)
    assert np.allclose(again.probabilities, first.add_turn(TURN).probabilities, atol=1e-6)


def test_a_fact_weight_without_a_reader_is_refused(tmp_path):
    """Check a checkpoint that weighs a filter it does not carry fails with one clear line."""
    from dialoc_ros.model import checkpoint

    path = _checkpoint(tmp_path, 1.0, reader=False)
    with pytest.raises(checkpoint.CheckpointError, match='carries no turn reader'):
        checkpoint.load(path)


def test_eval_adds_the_filter_to_each_turn(tmp_path, tiny_synth, text_encoder):
    """Check dialoc eval's beliefs: the model's with the filter's evidence, turn by turn."""
    from dataclasses import replace

    from dialoc_ros.data.way import WayDataset
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.data import collate
    from dialoc_ros.model.evaluate import build_eval_data, predict
    from dialoc_ros.model.fact_filter import batch_evidence

    model, config, _ = checkpoint.load(_checkpoint(tmp_path, 1.0))
    data = build_eval_data(WayDataset(tiny_synth), 'valSeen', config, text_encoder, 'floorplan',
                           True, 3, None, progress=False, model=model)
    with_facts = predict(model, data, torch.device('cpu'), progress=False, decode='acc5')
    batch = collate([data[0]])
    hw = with_facts[0].probabilities.shape[-2:]
    facts = batch_evidence(model, data, batch, [data.episodes[0].final.floor], hw, {})[0]
    model.config = replace(config.model, fact_weight=0.0)
    assert batch_evidence(model, data, batch, [data.episodes[0].final.floor], hw, {}) is None
    alone = predict(model, data, torch.device('cpu'), progress=False, decode='acc5')
    a, b = with_facts[0].probabilities, alone[0].probabilities
    for t in range(len(a)):
        gap = np.log(a[t]) - np.log(b[t]) - facts[t].numpy()
        assert np.ptp(gap) < 1e-3, t
    assert float(np.ptp(facts.numpy())) > 0.1


def test_what_the_evidence_is_worth_under_a_belief():
    """Check log_worth is log sum_cells p(cell) e^E(cell), p the logits' softmax."""
    from dialoc_ros.data.floors import weigh_shares
    from dialoc_ros.model.fact_filter import log_worth

    g = torch.Generator().manual_seed(0)
    logits, evidence = torch.randn(3, 4, 5, generator=g), torch.randn(3, 4, 5, generator=g)
    p = torch.softmax(logits.flatten(-2), -1)
    want = torch.log((p * evidence.flatten(-2).exp()).sum(-1))
    assert torch.allclose(log_worth(logits, evidence), want, atol=1e-5)
    assert np.allclose(weigh_shares([0.5, 0.25, 0.25], np.log([1, 2, 2])), [1 / 3, 1 / 3, 1 / 3])


def test_the_floors_shares_weigh_what_the_filter_says_on_each(tmp_path, plan):
    """Check model.fact_floors: a floor's share times its evidence's worth under its belief."""
    from dialoc_ros.data.floors import weigh_shares
    from dialoc_ros.localizer.floors import MultiFloorSession
    from dialoc_ros.localizer.session import LocalizerSession

    maps = {'ground': plan[0], 'first': _plan(2)[0]}
    shares, worth = {}, {}
    for joint in (False, True):
        floors = MultiFloorSession(LocalizerSession(
            str(_checkpoint(tmp_path, 1.0, floors=joint)), runtime='torch'), list(maps))
        for name, grid in maps.items():
            floors.set_map(name, grid)
        for _ in range(2):
            last = floors.add_turn(TURN)
        shares[joint] = [last.shares[n] for n in maps]
        worth[joint] = [floors[n].fact_log_worth for n in maps]
    assert np.allclose(worth[False], worth[True])         # the same model, the same filter
    assert abs(worth[True][0] - worth[True][1]) > 1e-3     # which says more on one floor
    assert np.allclose(shares[True], weigh_shares(shares[False], worth[True]), atol=1e-6)
    assert not np.allclose(shares[True], shares[False], atol=1e-4)


def test_what_a_turn_was_heard_to_say_in_words():
    """Check the operator's words for a reading: the slots said surely, then the move."""
    from dialoc_ros.model.fact_filter import heard

    said = _said(('type', 'kitchen'), ('object', 'sofa', ''), ('doors', 1), ('window', False),
                 ('through', 'bedroom'), ('hall_door', 'office'), ('corner',))
    assert heard(said, 0.0, 0.0) == ['kitchen', 'a sofa', '1 door', 'no window', 'in a corner',
                                     'a bedroom through a doorway', "by the office's door"]
    assert heard(0.4 * _said(('type', 'kitchen')), 0.9, 0.0) == ['moved to another room']
    assert heard(_said(('doors', 9)), 0.2, 0.7) == ['4 or more doors', 'moved within the room']


def test_the_node_says_what_it_heard_in_its_diagnostics(tmp_path):
    """Check /diagnostics carries the filter's reading of the last turn, in words."""
    from diagnostic_msgs.msg import DiagnosticArray
    from dialoc_ros.model.fact_filter import heard
    from test_node import Graph, occupancy_grid

    g = Graph(_checkpoint(tmp_path, 1.0))
    try:
        diagnostics = []
        g.probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        g.map_pub.publish(occupancy_grid())
        assert g.wait(lambda: g.node.session.map is not None)
        g.say(TURN)
        session = g.node.session
        features, mask = session.text([TURN], session.config.model.max_turn_tokens)
        want = '; '.join(heard(*session.turn_reader.read(features, mask)[0]))

        def told():
            values = [{v.key: v.value for v in s.values} for d in diagnostics for s in d.status]
            return any(v.get('facts_heard') == want and v.get('turns_applied') == '1'
                       for v in values)
        assert g.wait(told, 5.0)
    finally:
        g.close()


def test_localize_prints_what_it_heard(tmp_path, plan):
    """Check dialoc localize prints the filter's reading of each turn, and none without one."""
    import io

    from PIL import Image

    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.localizer.terminal import localize
    from dialoc_ros.model.fact_filter import heard

    grid, px_per_m = plan
    Image.fromarray(grid.rgb).save(tmp_path / 'map.png')
    printed = {}
    for weight in (1.0, 0.0):
        echo = io.StringIO()
        localize(tmp_path / 'map.png', io.StringIO(TURN.replace('\n', '\\n') + '\n'),
                 tmp_path / 'out', str(_checkpoint(tmp_path, weight)),
                 resolution_m=1 / px_per_m, echo=echo, runtime='torch')
        printed[weight] = echo.getvalue()
    session = LocalizerSession(str(_checkpoint(tmp_path, 1.0)), runtime='torch')
    features, mask = session.text([TURN], session.config.model.max_turn_tokens)
    words = heard(*session.turn_reader.read(features, mask)[0])
    assert words and f'  heard: {"; ".join(words)}\n' in printed[1.0]
    assert 'heard:' not in printed[0.0]


def test_eval_with_the_floor_unknown_weighs_the_floors_by_the_filter(
        tmp_path, tiny_synth, text_encoder):
    """Check --floors all with model.fact_floors: shares move on two floors, not on one."""
    from dataclasses import replace

    from dialoc_ros.cli import main
    from dialoc_ros.data.way import WayDataset
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.evaluate import build_eval_data
    from dialoc_ros.model.floors import predict_all_floors

    path = _checkpoint(tmp_path, 1.0)
    model, config, _ = checkpoint.load(path)
    data = build_eval_data(WayDataset(tiny_synth), 'valUnseen', config, text_encoder,
                           'floorplan', True, 0, None, progress=False, model=model)
    outcomes = {}
    for joint in (False, True):
        model.config = replace(config.model, fact_floors=joint)
        outcomes[joint] = predict_all_floors(model, data, torch.device('cpu'), decode='acc5',
                                             progress=False)[1]
    several = [k for k, o in enumerate(outcomes[False]) if len(o.levels) > 1]
    assert several and len(several) < len(outcomes[False])
    for k, (off, on) in enumerate(zip(outcomes[False], outcomes[True])):
        assert np.allclose(on.probabilities.sum(-1), 1.0)
        if k not in several:
            assert np.allclose(on.probabilities, off.probabilities)
    # The tiny untrained reader says about as much on every floor: the shares move a little.
    assert any(not np.allclose(outcomes[True][k].probabilities, outcomes[False][k].probabilities,
                               atol=1e-6, rtol=0) for k in several)
    assert main(['eval', '--checkpoint', str(path), '--data', str(tiny_synth), '--split',
                 'valUnseen', '--out', str(tmp_path / 'e'), '--cache', str(tmp_path / 'c'),
                 '--decode', 'acc5', '--floors', 'all', '--fact-floors', 'on', '--limit', '4',
                 '--quiet', '--device', 'cpu']) == 0
