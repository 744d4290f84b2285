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

"""Per-cell room facts, their targets for a training root, train.map_aux_weight and the oracle."""

import importlib.util
import json
from pathlib import Path

from dialoc_ros.cli import main
from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.synth.buildings import Building, Door, Floor, Rect, Room, Window
from dialoc_ros.data.synth.observer import load_scenes
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model.data import MapStore
from dialoc_ros.model.map_labels import (
    CellWriter, DOOR_CLASSES, IGNORE, MapFactTargets, POSITION_CLASSES, room_fact_labels,
    WINDOW_CLASSES)
import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


def test_room_fact_labels_by_hand():
    """Check window, doors and corner/between/middle on a 12 x 7 m floor at 1 cell per metre."""
    hall = Room(0, Rect(0.0, 5.0, 12.0, 6.0), 'hallway')
    big = Room(1, Rect(0.0, 0.0, 6.0, 5.0), 'bedroom')
    small = Room(2, Rect(6.0, 0.0, 12.0, 5.0), 'kitchen')
    doors = [Door(0, 1, (3.0, 5.0), True), Door(0, 2, (9.0, 5.0), True),
             Door(1, 2, (6.0, 2.0), False)]
    floor = Floor(0, Rect(0.0, 0.0, 12.0, 6.0), [hall, big, small], doors,
                  [Window(2, (7.0, 0.0), (8.0, 0.0))], {})
    window, door, place = room_fact_labels(Building('scan', 100.0, [floor]), floor, (7, 12))
    assert WINDOW_CLASSES[window[0, 0]] == 'no window' and WINDOW_CLASSES[window[0, 7]] == 'window'
    assert DOOR_CLASSES[door[0, 0]] == '2 doors' and DOOR_CLASSES[door[5, 0]] == '2 doors'
    assert (window[6] == 0).all() and (door[6] == 0).all() and (place[6] == 0).all()
    # Cell (row 0, col 0) is 0.5 m from two walls, (0, 2) 0.5 m from one only, and (2, 2)
    # 2.5 m from each of the bedroom's four.
    assert POSITION_CLASSES[place[0, 0]] == 'corner'
    assert POSITION_CLASSES[place[0, 2]] == 'between'
    assert POSITION_CLASSES[place[2, 2]] == 'middle'
    assert (place[5] == POSITION_CLASSES.index('hallway')).all()


def test_targets_of_a_training_root_match_its_buildings(tiny_synth):
    """Check the labels of a root's map agree with its building's rooms, styles apart."""
    dataset = WayDataset(tiny_synth)
    episode = dataset.episodes('train')[0]
    store = MapStore(dataset, (64, 64))
    store.get(episode.scan, episode.final.floor, 'floorplan')
    store.get(episode.scan, episode.final.floor, 'occupancy')
    targets = MapFactTargets(tiny_synth, store, (16, 16))
    labels = targets(torch.tensor([0, 1]))
    assert labels.shape == (2, 6, 16, 16) and labels.dtype == torch.int64
    assert torch.equal(labels[0, :2], labels[1, :2]) and torch.equal(labels[0, 3:], labels[1, 3:])
    assert (labels[1, 2] == IGNORE).all() and (labels[0, 2] >= 0).all()
    scene = load_scenes(tiny_synth, [episode.scan])[episode.scan]
    floor = next(f for f in scene.building.floors if f.level == episode.final.floor)
    windowed = {w.room for w in floor.windows}
    assert set(np.unique(labels[0, 3].numpy())) <= {0, 1, 2}
    assert (2 in np.unique(labels[0, 3].numpy())) == bool(windowed)
    assert (labels[0, 5] == POSITION_CLASSES.index('hallway')).any()


def test_map_aux_weight_trains_a_read_out_beside_the_model(tiny_synth, tmp_path):
    """Check train.map_aux_weight: logged, resumable, best.pt is a plain model; bad settings."""
    def train(out: Path, *sets: str, resume: bool = False) -> int:
        args = ['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                '--cache', str(tmp_path / 'cache'), '--quiet', '--device', 'cpu',
                '--set', 'train.augment=false', '--set', 'train.map_style=mixed']
        for s in sets:
            args += ['--set', s]
        return main(args + (['--resume'] if resume else []))

    out = tmp_path / 'aux'
    assert train(out, 'train.map_aux_weight=0.5') == 0
    log = [json.loads(x) for x in (out / 'log.jsonl').read_text().splitlines()]
    assert log[-1]['train_map_aux'] > 0
    assert log[-1]['train_loss'] > 0.5 * log[-1]['train_map_aux']
    model, config, _ = checkpoint.load(out / 'best.pt')        # strict: no read-out weights
    assert config.train.map_aux_weight == 0.5
    assert 'map_readout' in checkpoint.load_resume(out / 'last.pt', config.model)
    assert train(out, 'train.map_aux_weight=0.5', 'train.epochs=2', resume=True) == 0
    assert [json.loads(x)['epoch'] for x in (out / 'log.jsonl').read_text().splitlines()] \
        == [1, 2]
    assert train(tmp_path / 'aug', 'train.map_aux_weight=0.5', 'train.augment=true') == 2
    assert train(tmp_path / 'frozen', 'train.map_aux_weight=0.5',
                 'train.encoder_lr_scale=0') == 2


def test_cell_writer_writes_each_cell_into_its_own_token():
    """Check CellWriter: zero at the start, a cell's class reaches its token only, IGNORE none."""
    writer = CellWriter(4, (3, 2))
    labels = torch.zeros(1, 2, 8, 12, dtype=torch.int64)      # a 2 x 3 token grid
    labels[0, 0, 5, 6] = 2                                     # token (1, 1), sub-cell (1, 2)
    labels[0, 1, 0, 0] = IGNORE
    assert torch.equal(writer(labels), torch.zeros(1, 6, 4))
    with torch.no_grad():
        writer.linear.weight.zero_()
        writer.linear.weight[0, 2 * 16 + 1 * 4 + 2] = 1.0       # label 0, class 2, sub-cell
        writer.linear.weight[1, (3 + 0) * 16 + 0] = 1.0         # label 1, class 0, sub-cell 0
    out = writer(labels)[0]
    assert out[:, 0].tolist() == [0, 0, 0, 0, 1, 0]
    # Label 1 is class 0 at sub-cell (0, 0) of every token but the ignored one, token 0.
    assert out[:, 1].tolist() == [0, 1, 1, 1, 1, 1]


def test_oracle_map_facts_trains_a_diagnostic_no_localizer_loads(tiny_synth, tmp_path, capsys):
    """Check train.oracle_map_facts: trained, resumable, refused by eval, scored by its script."""
    def train(out: Path, *sets: str, resume: bool = False) -> int:
        args = ['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                '--cache', str(tmp_path / 'cache'), '--quiet', '--device', 'cpu',
                '--set', 'train.augment=false', '--set', 'train.encoder_lr_scale=0',
                '--set', 'train.oracle_map_facts=true']
        for s in sets:
            args += ['--set', s]
        return main(args + (['--resume'] if resume else []))

    out = tmp_path / 'oracle'
    assert train(out) == 0
    capsys.readouterr()
    assert train(tmp_path / 'single', 'model.mode=single') == 2   # predict's prefixes: no facts
    assert 'needs multi-turn DiaLoc' in capsys.readouterr().err
    with pytest.raises(checkpoint.CheckpointError, match='oracle_map_facts'):
        checkpoint.load(out / 'best.pt')
    model, config, meta = checkpoint.load(out / 'best.pt', oracle=True)
    assert config.train.oracle_map_facts and meta['oracle_writer']['linear.weight'].abs().sum() > 0
    assert 'oracle_writer' in checkpoint.load_resume(out / 'last.pt', config.model)
    assert train(out, 'train.epochs=2', resume=True) == 0
    assert [json.loads(x)['epoch'] for x in (out / 'log.jsonl').read_text().splitlines()] \
        == [1, 2]
    capsys.readouterr()
    assert main(['eval', '--checkpoint', str(out / 'best.pt'), '--data', str(tiny_synth),
                 '--split', 'valUnseen', '--out', str(tmp_path / 'ev'), '--quiet']) == 2
    assert 'scripts/oracle_map_facts.py' in capsys.readouterr().err

    spec = importlib.util.spec_from_file_location('oracle', ROOT / 'scripts/oracle_map_facts.py')
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(['--checkpoint', str(out / 'best.pt'), '--data', str(tiny_synth),
                        '--split', 'valUnseen', '--out', str(tmp_path / 'scored'),
                        '--decode', 'acc5', 'argmax']) == 0
    scored = json.loads((tmp_path / 'scored/acc5/metrics.json').read_text())
    assert scored['decode'] == 'acc5' and 'ceiling' in scored
    # A writer at zero leaves the beliefs as the plain model's; the trained one changes them.
    with torch.no_grad():
        for w in meta['oracle_writer'].values():
            w.zero_()
    zero = tmp_path / 'zero.pt'
    checkpoint.save(zero, model, config, oracle_writer=meta['oracle_writer'])
    assert script.main(['--checkpoint', str(zero), '--data', str(tiny_synth), '--split',
                        'valUnseen', '--out', str(tmp_path / 'zeroed'), '--decode', 'acc5']) == 0
    assert main(['eval', '--checkpoint', str(_plain(zero, tmp_path)), '--data',
                 str(tiny_synth), '--split', 'valUnseen', '--out', str(tmp_path / 'plain'),
                 '--decode', 'acc5', '--quiet']) == 0

    def beliefs(folder: str):
        return json.loads((tmp_path / folder / 'metrics.json').read_text())['per_turn']

    assert beliefs('zeroed') == beliefs('plain') != beliefs('scored/acc5')
    assert script.main(['--checkpoint', str(_plain(zero, tmp_path)), '--data', str(tiny_synth),
                        '--out', str(tmp_path / 'no')]) == 2


def _plain(path: Path, tmp_path: Path) -> Path:
    """Write ``path``'s model again as a plain checkpoint (no oracle setting, no writer)."""
    from dataclasses import replace

    model, config, _ = checkpoint.load(path, oracle=True)
    plain = tmp_path / 'plain.pt'
    checkpoint.save(plain, model, replace(config, train=replace(
        config.train, oracle_map_facts=False, oracle_turn_facts=False)))
    return plain


def test_oracle_turn_facts_scores_as_it_validated(tiny_synth, tmp_path, capsys):
    """Check train.oracle_turn_facts: refused as a localizer, scored as training validated it."""
    out = tmp_path / 'words'
    assert main(['train', '--preset', 'test', '--data', str(tiny_synth), '--out', str(out),
                 '--cache', str(tmp_path / 'cache'), '--quiet', '--device', 'cpu',
                 '--set', 'train.augment=false', '--set', 'train.encoder_lr_scale=0',
                 '--set', 'train.oracle_turn_facts=true',
                 '--set', 'train.turn_facts_lr_scale=30',
                 '--set', 'model.accumulate=bayes', '--set', 'model.motion_kernel=3']) == 0
    with pytest.raises(checkpoint.CheckpointError, match='oracle_turn_facts'):
        checkpoint.load(out / 'best.pt')
    model, config, meta = checkpoint.load(out / 'best.pt', oracle=True)
    assert 'oracle_writer' not in meta
    assert meta['oracle_text_writer']['linear.weight'].abs().sum() > 0
    resume = checkpoint.load_resume(out / 'last.pt', config.model)
    assert 'oracle_text_writer' in resume
    rates = [g['initial_lr'] for g in resume['optimizer']['param_groups']]
    assert rates == [config.train.lr, 30 * config.train.lr]      # the model's, the writer's
    spec = importlib.util.spec_from_file_location('oracle', ROOT / 'scripts/oracle_map_facts.py')
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(['--checkpoint', str(out / 'best.pt'), '--data', str(tiny_synth),
                        '--split', 'valUnseen', '--out', str(tmp_path / 'scored'),
                        '--decode', 'argmax', '--limit', str(config.train.val_limit)]) == 0
    scored = json.loads((tmp_path / 'scored/metrics.json').read_text())
    validated = json.loads((out / 'log.jsonl').read_text().splitlines()[-1])['val']
    assert scored['final']['acc_pct'] == validated['acc_pct']
    assert scored['final']['le_m'] == validated['le_m']
    # The plain model (the same weights, no facts) gives the beliefs of a writer at zero, and a
    # writer made strong moves them: the facts reach the fusion.

    def score_with(scale: float, folder: str) -> dict:
        writer = {k: v * scale for k, v in meta['oracle_text_writer'].items()}
        path = tmp_path / f'{folder}.pt'
        checkpoint.save(path, model, config, oracle_text_writer=writer)
        assert script.main(['--checkpoint', str(path), '--data', str(tiny_synth), '--split',
                            'valUnseen', '--out', str(tmp_path / folder), '--decode', 'argmax',
                            '--limit', str(config.train.val_limit)]) == 0
        return json.loads((tmp_path / folder / 'metrics.json').read_text())['per_turn']

    assert main(['eval', '--checkpoint', str(_plain(out / 'best.pt', tmp_path)), '--data',
                 str(tiny_synth), '--split', 'valUnseen', '--out', str(tmp_path / 'plain'),
                 '--decode', 'argmax', '--limit', str(config.train.val_limit), '--quiet']) == 0
    plain = json.loads((tmp_path / 'plain/metrics.json').read_text())['per_turn']
    assert score_with(0.0, 'zero') == plain != score_with(1000.0, 'strong')
    # scripts/evidence_grounding.py reads such a checkpoint with its facts too.
    spec = importlib.util.spec_from_file_location('grounding',
                                                  ROOT / 'scripts/evidence_grounding.py')
    grounding = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(grounding)

    def ground(scale: float | None) -> dict:
        payload = None if scale is None else {'oracle_text_writer': {
            k: v * scale for k, v in meta['oracle_text_writer'].items()}}
        return grounding.grounding(model, config, WayDataset(tiny_synth),
                                   BenchmarkFacts(tiny_synth, 'valUnseen'), 'valUnseen',
                                   limit=8, meta=payload)

    assert ground(None) == ground(0.0) != ground(1000.0)
