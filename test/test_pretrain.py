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

"""Map-only pre-training of the ViT: labels, the run, and loading its weights into DiaLoc."""

from dataclasses import replace
import json

from dialoc_ros.cli import main
from dialoc_ros.data.synth.buildings import Building, Floor, Item, Rect, Room
from dialoc_ros.model.config import preset, PretrainConfig
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.map_labels import (
    COLOUR_CLASSES, floor_labels, IGNORE, ITEM_CLASSES, pretrain_loss, ROOM_CLASSES)
from dialoc_ros.model.pretrain import make_maps, MapPretrainer, pretrain
import numpy as np
import pytest
import torch

TEST = replace(preset('test').model, vit_stem='conv')


def test_floor_labels_by_hand():
    """Check room, furniture and colour labels on a 12 x 7 m floor drawn at 1 cell per metre."""
    bed = Item('bed', 'red', Rect(1.0, 1.0, 3.0, 3.0), 'n')
    rug = Item('rug', 'blue', Rect(0.0, 2.0, 4.0, 4.0), 'n')
    rooms = [Room(0, Rect(0.0, 0.0, 6.0, 4.0), 'bedroom', [bed, rug]),
             Room(1, Rect(6.0, 0.0, 12.0, 4.0), 'kitchen')]
    floor = Floor(0, Rect(0.0, 0.0, 12.0, 4.0), rooms, [], [], {})
    labels = floor_labels(Building('scan', 100.0, [floor]), floor, (7, 12))
    room, item, colour = labels
    assert room[0, 0] == ROOM_CLASSES.index('bedroom')
    assert room[3, 11] == ROOM_CLASSES.index('kitchen')
    assert (room[4:] == 0).all() and ROOM_CLASSES[0] == 'outside'
    # The bed covers cells (1..2, 1..2) and stands on the rug, which covers rows 2..3.
    assert item[1, 1] == item[2, 2] == ITEM_CLASSES.index('bed')
    assert colour[2, 2] == COLOUR_CLASSES.index('red')
    assert item[3, 0] == ITEM_CLASSES.index('rug') and colour[3, 3] == COLOUR_CLASSES.index('blue')
    assert item[0, 0] == colour[0, 0] == 0
    assert int((item == ITEM_CLASSES.index('bed')).sum()) == 4


def test_maps_come_in_both_styles_without_occupancy_colours():
    """Check each floor gives a floor plan and an occupancy map; the latter has no colours."""
    config = PretrainConfig(buildings=3, held_out=1, two_floor_share=0.0)
    maps, labels = make_maps(config, (64, 64), (16, 16), 0, 2)
    assert maps.shape == (4, 3, 64, 64) and maps.dtype == torch.uint8
    assert labels.shape == (4, 3, 16, 16)
    assert (labels[1::2, 2] == IGNORE).all() and (labels[0::2, 2] >= 0).all()
    assert torch.equal(labels[0, :2], labels[1, :2])
    assert not torch.equal(maps[0], maps[1])
    again, _ = make_maps(config, (64, 64), (16, 16), 0, 2)
    assert torch.equal(maps, again)


def test_loss_ignores_colour_off_furniture():
    """Check the colour term counts furniture cells only (and occupancy maps not at all)."""
    net = MapPretrainer(TEST)
    labels = torch.zeros(1, 3, 16, 16, dtype=torch.long)
    logits = [torch.zeros(1, n, 16, 16) for n in net.sizes]
    expected = np.log(net.sizes[0]) + np.log(net.sizes[1])
    assert float(pretrain_loss(logits, labels)) == pytest.approx(expected, rel=1e-5)
    labels[0, 1, 0, 0], labels[0, 2, 0, 0] = 1, 2
    expected += np.log(net.sizes[2])
    assert float(pretrain_loss(logits, labels)) == pytest.approx(expected, rel=1e-5)


def test_pretrain_writes_weights_that_dialoc_loads(tmp_path):
    """Run a tiny pre-training; its vit.pt loads into DiaLoc's ViT, the conv stem included."""
    config = PretrainConfig(buildings=4, held_out=1, epochs=2, batch_size=4, warmup_steps=1)
    summary = pretrain(TEST, config, tmp_path / 'pre', progress=False)
    log = [json.loads(line) for line in (tmp_path / 'pre' / 'log.jsonl').read_text().splitlines()]
    assert [r['epoch'] for r in log] == [1, 2]
    assert set(log[-1]['held_out']) == {'room_pct', 'furniture_pct', 'colour_pct'}
    assert summary['maps'] >= 6 and summary['held_out_maps'] >= 2
    saved = torch.load(tmp_path / 'pre' / 'vit.pt', weights_only=True)
    model = build_model(replace(TEST, vit_weights=summary['weights']))
    for key, value in model.vit.state_dict().items():
        assert torch.equal(value, saved[key]), key
    assert any(k.startswith('patch_embed.proj.0.') for k in saved)


def test_pretrain_refuses_bad_settings(tmp_path, capsys):
    """Check the settings are checked and errors name them, through the command line too."""
    with pytest.raises(ValueError, match='held_out'):
        PretrainConfig(buildings=3, held_out=3)
    with pytest.raises(ValueError, match='only DiaLoc'):
        pretrain(replace(TEST, arch='lingunet'), PretrainConfig(), tmp_path, progress=False)
    assert main(['pretrain', '--preset', 'test', '--out', str(tmp_path / 'x'),
                 '--buildings', '2', '--held-out', '5', '--quiet']) == 2
    assert 'held_out' in capsys.readouterr().err
    assert main(['pretrain', '--out', str(tmp_path / 'y'), '--bf16', 'maybe']) == 2
    assert 'expected true or false' in capsys.readouterr().err
    assert main(['pretrain', '--preset', 'test', '--out', str(tmp_path / 'z'), '--buildings', '2',
                 '--held-out', '1', '--init', str(tmp_path / 'none.pt'), '--quiet']) == 2
    assert 'none.pt: file not found' in capsys.readouterr().err


def test_pretrain_learns_the_room_facts_from_a_checkpoints_vit(tmp_path, tiny_checkpoint):
    """Check --facts reads out six labels with their majority shares, --init starts from a ViT."""
    from dialoc_ros.model import checkpoint

    model, config, _ = checkpoint.load(tiny_checkpoint)
    pre = PretrainConfig(buildings=3, held_out=1, epochs=1, batch_size=4, two_floor_share=0.0,
                         facts=True, init=str(tiny_checkpoint))
    net = MapPretrainer(config.model, facts=True)
    assert len(net.sizes) == 6
    summary = pretrain(config.model, replace(pre, lr=0.0), tmp_path / 'pre', progress=False)
    saved = torch.load(summary['weights'], weights_only=True)
    for name, value in model.vit.named_parameters():     # at lr 0 they stay the checkpoint's
        assert torch.equal(saved[name], value), name
    held = summary['final']['held_out']
    assert {'window_pct', 'doors_pct', 'position_pct', 'window_majority_pct'} <= set(held)
    assert 0 < held['window_majority_pct'] <= 100
    other = replace(config.model, vit_depth=config.model.vit_depth + 1)
    with pytest.raises(ValueError, match='vit_depth'):
        pretrain(other, pre, tmp_path / 'bad', progress=False)
    # Another input width: the checkpoint's position embeddings are resampled to its grid.
    wide = replace(config.model, map_width=2 * config.model.map_size)
    summary = pretrain(wide, replace(pre, lr=0.0), tmp_path / 'wide', progress=False)
    saved = torch.load(summary['weights'], weights_only=True)
    rows, cols = (s // 16 for s in wide.input_hw)
    assert saved['pos_embed'].shape[1] == model.vit.num_prefix_tokens + rows * cols
    assert torch.equal(saved['blocks.0.attn.qkv.weight'], model.vit.blocks[0].attn.qkv.weight)


def test_pretrain_opens_the_detail_branch_on_request(tmp_path):
    """Check --detail-open: the stem's detail weights start at random, not 0; needs the branch."""
    detail = replace(TEST, map_detail=2)
    pre = PretrainConfig(buildings=2, held_out=1, epochs=1, batch_size=4, two_floor_share=0.0,
                         lr=0.0)
    closed = pretrain(detail, pre, tmp_path / 'closed', progress=False)
    opened = pretrain(detail, replace(pre, detail_open=0.5), tmp_path / 'open', progress=False)
    shut, used = closed['final']['stem_weights'], opened['final']['stem_weights']
    assert shut['detail'] == 0.0 and shut['colour'] > 0
    assert 0 < used['detail'] < used['colour'] == shut['colour']
    weight = torch.load(opened['weights'], weights_only=True)['patch_embed.proj.stem.0.weight']
    assert weight.shape[1] == 3 + 16 and float(weight[:, 3:].abs().mean()) > 0
    with pytest.raises(ValueError, match='detail_open needs the detail branch'):
        pretrain(TEST, replace(pre, detail_open=0.5), tmp_path / 'x', progress=False)
    with pytest.raises(ValueError, match='detail_open must be in'):
        PretrainConfig(detail_open=2.0)
    assert 'stem_weights' not in pretrain(TEST, pre, tmp_path / 'plain', progress=False)['final']


def test_pretrain_resumes_a_stopped_run_to_the_same_weights(tmp_path, monkeypatch, capsys):
    """Check --resume: a run stopped after its first epoch goes on to the uninterrupted weights."""
    from dialoc_ros.model import pretrain as module

    pre = PretrainConfig(buildings=3, held_out=1, epochs=2, batch_size=4, warmup_steps=1,
                         two_floor_share=0.0)
    whole = pretrain(TEST, pre, tmp_path / 'whole', progress=False)
    scored = module.held_out_accuracy
    calls = []

    def stop_in_the_second_epoch(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return scored(*args, **kwargs)

    monkeypatch.setattr(module, 'held_out_accuracy', stop_in_the_second_epoch)
    with pytest.raises(KeyboardInterrupt):
        pretrain(TEST, pre, tmp_path / 'stopped', progress=False)
    monkeypatch.setattr(module, 'held_out_accuracy', scored)
    assert torch.load(tmp_path / 'stopped' / 'state.pt', weights_only=False)['epoch'] == 1
    with (tmp_path / 'stopped' / 'log.jsonl').open('a') as log:     # as if stopped mid-save
        log.write(json.dumps({'epoch': 2}) + '\n')
    resumed = pretrain(TEST, pre, tmp_path / 'stopped', progress=False, resume=True)
    a = torch.load(whole['weights'], weights_only=True)
    b = torch.load(resumed['weights'], weights_only=True)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    log = (tmp_path / 'stopped' / 'log.jsonl').read_text().splitlines()
    assert [json.loads(line)['epoch'] for line in log] == [1, 2]
    assert resumed['final']['held_out'] == whole['final']['held_out']
    with pytest.raises(ValueError, match=r'pretrain\.lr=0\.0005, not 0\.001'):
        pretrain(TEST, replace(pre, lr=1e-3), tmp_path / 'stopped', progress=False, resume=True)
    assert main(['pretrain', '--preset', 'test', '--out', str(tmp_path / 'none'), '--resume',
                 '--buildings', '3', '--held-out', '1', '--quiet']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'state.pt not found' in err
