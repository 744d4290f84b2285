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

"""Training, resuming, evaluation, tables and multi-process training on a tiny benchmark."""

import json
import os
from pathlib import Path
import subprocess
import sys

from dialoc_ros.cli import main
from dialoc_ros.data.way import WayDataset
from dialoc_ros.localizer import DEFAULT_DECODE
from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import override, preset
from dialoc_ros.model.data import augment, collate, EpisodeDataset, MapStore, normalise
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.losses import dialoc_loss, gaussian_target
from dialoc_ros.model.text import TextCache
import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


def _train(data: Path, out: Path, cache: Path, *sets: str, resume: bool = False) -> int:
    args = ['train', '--preset', 'test', '--data', str(data), '--out', str(out),
            '--cache', str(cache), '--quiet', '--device', 'cpu']
    for s in sets:
        args += ['--set', s]
    return main(args + (['--resume'] if resume else []))


@pytest.fixture(scope='module')
def run_e(tiny_synth, tmp_path_factory) -> Path:
    """Train DiaLoc-e with the test preset for two epochs."""
    out = tmp_path_factory.mktemp('runs') / 'e'
    assert _train(tiny_synth, out, out.parent / 'cache', 'train.epochs=2') == 0
    return out


def test_training_writes_log_and_checkpoints(run_e):
    """Check the log has one line per epoch with losses and validation, and best.pt loads."""
    lines = [json.loads(x) for x in (run_e / 'log.jsonl').read_text().splitlines()]
    assert [x['epoch'] for x in lines] == [1, 2]
    assert all('train_loss' in x and 'val' in x for x in lines)
    assert any(x.get('best') for x in lines)
    model, config, meta = checkpoint.load(run_e / 'best.pt')
    assert config.model.mode == 'e' and 'versions' in meta and 'metrics' in meta
    assert json.loads((run_e / 'config.json').read_text())['train']['epochs'] == 2


def test_resume_continues_after_the_last_epoch(run_e, tiny_synth, tmp_path):
    """Check --resume picks up at epoch 3 and refuses another architecture."""
    import shutil

    out = tmp_path / 'e'
    shutil.copytree(run_e, out)
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=3', resume=True) == 0
    lines = [json.loads(x) for x in (out / 'log.jsonl').read_text().splitlines()]
    assert [x['epoch'] for x in lines] == [1, 2, 3]
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=4',
                  'model.fusion_depth=2', resume=True) == 2


def test_init_starts_from_a_checkpoints_weights(run_e, tiny_synth, tmp_path):
    """Check train.init loads the weights (the first validation matches) and checks the arch."""
    out = tmp_path / 'f'
    init = run_e / 'best.pt'
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=1', 'train.lr=0',
                  'train.warmup_steps=0', f'train.init={init}') == 0
    start, _, _ = checkpoint.load(init)
    tuned, _, _ = checkpoint.load(out / 'last.pt')
    # At lr 0 nothing moves: the run's weights are the checkpoint's (BatchNorm statistics
    # of a conv stem aside, which follow the training maps).
    same = {k: torch.equal(v, tuned.state_dict()[k]) for k, v in start.state_dict().items()
            if 'running_' not in k and 'num_batches' not in k}
    assert all(same.values()), [k for k, v in same.items() if not v]
    assert _train(tiny_synth, tmp_path / 'g', run_e.parent / 'cache', 'train.epochs=1',
                  f'train.init={init}', 'model.head_channels=16') == 2


@pytest.mark.parametrize('width', [0, 128])
def test_init_with_vit_weights_swaps_in_that_map_encoder(run_e, tiny_synth, tmp_path, width):
    """
    Check train.init plus model.vit_weights: the checkpoint's fusion and head, that ViT.

    That ViT may take another map input size (here twice as wide) than the checkpoint did;
    without vit_weights the other size is refused.
    """
    from dataclasses import replace

    init = run_e / 'best.pt'
    torch.manual_seed(5)
    other = build_model(replace(preset('test').model, map_width=width))
    vit_file = tmp_path / 'vit.pt'
    torch.save(other.map_encoder().state_dict(), vit_file)
    out = tmp_path / 'swap'
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=1', 'train.lr=0',
                  'train.warmup_steps=0', f'train.init={init}', f'model.map_width={width}',
                  f'model.vit_weights={vit_file}') == 0
    if width:
        assert _train(tiny_synth, tmp_path / 'no', run_e.parent / 'cache', 'train.epochs=1',
                      f'train.init={init}', f'model.map_width={width}') == 2
    start, _, _ = checkpoint.load(init)
    tuned, _, _ = checkpoint.load(out / 'last.pt')
    moving = ('running_', 'num_batches')
    for k, v in tuned.state_dict().items():
        if any(m in k for m in moving):
            continue
        source = other.state_dict() if k.startswith('vit.') else start.state_dict()
        assert torch.equal(v, source[k]), k
    token = 'vit.cls_token'
    assert not torch.equal(other.state_dict()[token], start.state_dict()[token])


def test_init_grows_a_detail_stem_from_a_plain_checkpoint(run_e, tiny_synth, tmp_path):
    """
    Check model.map_detail=2 from a 1x checkpoint: its weights, the stem's detail channels at 0.

    The checkpoint is its own model.vit_weights (a checkpoint's ViT loads as one), so its
    stem moves into the detail stem and the run trains on maps of twice the size.
    """
    from dataclasses import replace

    torch.manual_seed(3)
    config = preset('test')
    conv = replace(config, model=replace(config.model, vit_stem='conv'))
    init = tmp_path / 'conv.pt'
    checkpoint.save(init, build_model(conv.model), conv)
    out = tmp_path / 'detail'
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=1', 'train.lr=0',
                  'train.warmup_steps=0', f'train.init={init}', 'model.vit_stem=conv',
                  'model.map_detail=2', f'model.vit_weights={init}') == 0
    start, _, _ = checkpoint.load(init)
    tuned, saved, _ = checkpoint.load(out / 'last.pt')
    assert saved.model.map_detail == 2 and tuned.input_hw == (128, 128)
    tuned_state, start_state = tuned.state_dict(), start.state_dict()
    first = tuned_state['vit.patch_embed.proj.stem.0.weight']
    assert torch.equal(first[:, :3], start_state['vit.patch_embed.proj.0.weight'])
    assert not first[:, 3:].any()
    for k, v in start_state.items():
        if not k.startswith('vit.patch_embed.') and 'running_' not in k and 'num_batches' not in k:
            assert torch.equal(v, tuned_state[k]), k


def _two_turn_beliefs(*models) -> list:
    """Each model's belief after two turns of the same random map and text."""
    torch.manual_seed(0)
    maps = torch.randn(1, 3, *models[0].input_hw)
    dim = models[0].config.text_dim
    text, mask = torch.randn(1, 5, dim), torch.ones(1, 5, dtype=torch.bool)
    beliefs = []
    with torch.no_grad():
        for model in models:
            v = model.encode_map(maps)
            state = model.step(v, model.initial_state(v), text, mask)
            beliefs.append(model.heatmap(model.step(v, state, text, mask)))
    return beliefs


def test_init_grows_a_shallower_fusion_with_identity_blocks(run_e, tiny_synth, tmp_path):
    """Check a depth-1 checkpoint starts a depth-2 run that first computes what it did."""
    from dataclasses import replace

    small, config, _ = checkpoint.load(run_e / 'best.pt')
    grown = build_model(replace(config.model, fusion_depth=2)).eval()
    grown.load_shallower(small.state_dict(), 1)
    beliefs = _two_turn_beliefs(small, grown)
    assert torch.allclose(beliefs[0], beliefs[1], atol=1e-5)
    with pytest.raises(ValueError):
        grown.load_shallower(small.state_dict(), 2)
    # Through train.init, and on: at lr 0 the grown run's first block keeps the loaded one.
    out = tmp_path / 'grown'
    assert _train(tiny_synth, out, run_e.parent / 'cache', 'train.epochs=1', 'train.lr=0',
                  'train.warmup_steps=0', f'train.init={run_e / "best.pt"}',
                  'model.fusion_depth=2') == 0
    tuned, tuned_config, _ = checkpoint.load(out / 'last.pt')
    assert tuned_config.model.fusion_depth == 2
    assert all(torch.equal(v, tuned.state_dict()[k]) for k, v in small.state_dict().items()
               if k.startswith('fusion.0.'))


def test_init_adds_the_plain_map_path_at_zero_and_training_moves_it(run_e, tiny_synth, tmp_path):
    """Check model.plain_map: a run from a checkpoint without it starts as it; training moves A."""
    plain_run = tmp_path / 'plain'
    assert _train(tiny_synth, plain_run, run_e.parent / 'cache', 'train.epochs=1',
                  f'train.init={run_e / "best.pt"}', 'model.plain_map=true') == 0
    base, _, _ = checkpoint.load(run_e / 'best.pt')
    tuned, tuned_config, _ = checkpoint.load(plain_run / 'last.pt')
    assert tuned_config.model.plain_map and tuned.plain.weight.abs().sum() > 0
    # The same weights with A at zero compute what the checkpoint without A computes.
    tuned.load_state_dict({**base.state_dict(), **{f'plain.{k}': torch.zeros_like(v)
                                                   for k, v in tuned.plain.state_dict().items()}})
    beliefs = _two_turn_beliefs(base, tuned)
    assert torch.equal(beliefs[0], beliefs[1])
    # A checkpoint with the path is another architecture for one without it, and the path is
    # DiaLoc-e's only.
    with pytest.raises(checkpoint.CheckpointError, match='plain_map'):
        checkpoint.load(plain_run / 'last.pt',
                        expected=checkpoint.load(run_e / 'best.pt')[1].model)
    with pytest.raises(ValueError, match='plain_map'):
        override(preset('test'), ['model.plain_map=true', 'model.mode=i'])


def test_text_layers_fine_tune_score_and_answer_on_their_own_features(
        run_e, tiny_synth, tmp_path, text_encoder):
    """
    Check a run on fewer text-encoder layers starts from a full-encoder checkpoint, keeps them.

    Its checkpoint records the layers; resuming it with others is refused; dialoc eval keys its
    feature cache by the encoder, so a cache filled by the full encoder's model changes nothing;
    and a session given the full encoder encodes with the checkpoint's own.
    """
    from dialoc_ros.localizer.session import LocalizerSession

    cache = run_e.parent / 'cache'
    out = tmp_path / 'short'
    assert _train(tiny_synth, out, cache, 'train.epochs=1', f'train.init={run_e / "best.pt"}',
                  'model.text_layers=2') == 0
    assert checkpoint.load(out / 'best.pt')[1].model.text_layers == 2
    assert _train(tiny_synth, out, cache, 'train.epochs=2', 'model.text_layers=3',
                  resume=True) == 2
    scored = []
    for name, where in (('full', cache), ('short', cache), ('short_fresh', tmp_path / 'c2')):
        ckpt = run_e / 'best.pt' if name == 'full' else out / 'best.pt'
        assert main(['eval', '--checkpoint', str(ckpt), '--data', str(tiny_synth), '--split',
                     'valUnseen', '--out', str(tmp_path / name), '--cache', str(where),
                     '--quiet']) == 0
        scored.append(json.loads((tmp_path / name / 'predictions.json').read_text()))
    assert scored[1] == scored[2]
    session = LocalizerSession(str(out / 'best.pt'), text_encoder=text_encoder)
    assert session.text.layers == 2 and session.text is not text_encoder


def test_train_skip_takes_the_episodes_after_the_first_ones(run_e, tiny_synth, tmp_path,
                                                            capsys):
    """Check train.train_skip drops the first episodes, and refuses to drop all of them."""
    n = len(WayDataset(tiny_synth).episodes('train'))
    cache = run_e.parent / 'cache'
    assert _train(tiny_synth, tmp_path / 's', cache, 'train.epochs=1',
                  f'train.train_skip={n - 1}') == 0
    summary = json.loads((tmp_path / 's' / 'train_summary.json').read_text())
    assert summary['steps'] == 1                 # one episode left: one batch
    capsys.readouterr()
    assert _train(tiny_synth, tmp_path / 't', cache, f'train.train_skip={n}') == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'train.train_skip' in err[0], err


def test_a_few_steps_learn_a_batch(tiny_synth, text_encoder):
    """Check the loss falls when fitting one small batch: gradients flow end to end."""
    config = override(preset('test'), ['train.max_turns=3'])
    dataset = WayDataset(tiny_synth)
    model = build_model(config.model)
    texts = TextCache(text_encoder)
    data = EpisodeDataset(dataset, dataset.episodes('train')[:4], config, texts,
                          MapStore(dataset, model.input_hw), 'floorplan', 'turns')
    texts.fill([k[0] for k in data.text_keys()], config.model.max_turn_tokens, progress=False)
    batch = collate([data[i] for i in range(4)])
    torch.manual_seed(0)
    optimizer = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(25):
        logits = model(normalise(batch.maps), batch.texts, batch.text_masks)
        b, t, h, w = logits.shape
        targets = gaussian_target(batch.center_uv.view(-1, 2), batch.sigma_uv.view(-1, 2),
                                  (h, w)).view(b, t, h, w)
        loss, _ = dialoc_loss(logits, targets, batch.num_turns, 0.5, 1.0)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.6 * losses[0]


def test_turn_buckets_cover_every_episode_once_with_one_length_per_batch():
    """Check the bucketed batches: a permutation, one turn count each, seeded."""
    from dialoc_ros.model.data import TurnBuckets

    lengths = [1, 2, 3, 4, 2, 3, 3, 1, 2, 6, 5, 2, 3, 3, 4] * 7
    buckets = TurnBuckets(lengths, batch_size=4, seed=3, chunk=2)
    batches = list(buckets)
    assert sorted(i for b in batches for i in b) == list(range(len(lengths)))
    assert all(len({lengths[i] for i in b}) == 1 and len(b) <= 4 for b in batches)
    assert batches == list(TurnBuckets(lengths, 4, 3, 2)) and len(buckets) == len(batches)
    buckets.set_epoch(1)
    assert list(buckets) != batches


def test_bayes_posterior_recipe_trains_with_cached_maps(tiny_synth, tmp_path, monkeypatch):
    """Check the frozen-encoder recipe: V computed once per map, posterior targets, a best.pt."""
    from dialoc_ros.model import train as train_module

    calls = []
    original = train_module.EncodedMaps.__call__

    def counting(self, batch):
        calls.append(len(self.features))
        return original(self, batch)

    monkeypatch.setattr(train_module.EncodedMaps, '__call__', counting)
    out = tmp_path / 'bayes'
    assert _train(tiny_synth, out, tmp_path / 'cache', 'train.epochs=2',
                  'model.accumulate=bayes', 'model.motion_kernel=3', 'train.target=posterior',
                  'train.encoder_lr_scale=0', 'train.augment=false', 'train.beta=0',
                  'train.select_decode=acc5', f'train.select_root={tiny_synth}') == 0
    assert calls, 'the cached path ran'
    maps = {(e.scan, e.final.floor) for e in WayDataset(tiny_synth).episodes('train')}
    assert calls[-1] <= len(maps), 'each map encoded once (one style: floorplan)'
    log = [json.loads(x) for x in (out / 'log.jsonl').read_text().splitlines()]
    assert log[-1]['val']['decode'] == 'acc5'
    model, config, _ = checkpoint.load(out / 'best.pt')
    assert config.model.accumulate == 'bayes' and config.train.target == 'posterior'


def test_evidence_loss_trains_each_turns_evidence_towards_its_alone_set(tiny_synth, tmp_path):
    """Check train.evidence_weight: logged as train_ev; it needs the Bayes filter (exit 2)."""
    bayes = ('model.accumulate=bayes', 'model.motion_kernel=3', 'train.target=posterior',
             'train.beta=0', 'train.evidence_weight=1.0')
    out = tmp_path / 'ev'
    assert _train(tiny_synth, out, tmp_path / 'cache', *bayes) == 0
    log = [json.loads(x) for x in (out / 'log.jsonl').read_text().splitlines()]
    assert log[-1]['train_ev'] > 0 and log[-1]['train_loss'] > log[-1]['train_ms']
    assert _train(tiny_synth, tmp_path / 'plain', tmp_path / 'cache', 'train.target=posterior',
                  'train.evidence_weight=1.0') == 2
    import shutil

    old = tmp_path / 'old'
    shutil.copytree(tiny_synth, old)
    path = old / 'facts' / 'train_facts.json'
    facts = json.loads(path.read_text())
    for record in facts['episodes'].values():
        for turn in record['turns']:
            del turn['alone']
    path.write_text(json.dumps(facts))
    assert _train(old, tmp_path / 'old_run', tmp_path / 'cache', *bayes) == 2
    assert not (tmp_path / 'old_run' / 'last.pt').exists()


def test_alone_targets_differ_from_the_consistent_ones_after_turn_one(tiny_synth, text_encoder,
                                                                      tmp_path):
    """Check a sample's alone sets: the first turn's is the consistent set, later ones wider."""
    from dialoc_ros.data.facts import BenchmarkFacts

    config = override(preset('test'), ['train.evidence_weight=1.0', 'train.target=posterior'])
    dataset = WayDataset(tiny_synth)
    episodes = [e for e in dataset.episodes('train') if e.num_turns >= 2]
    data = EpisodeDataset(dataset, episodes, config, TextCache(text_encoder),
                          MapStore(dataset, (64, 64)), 'floorplan', 'turns',
                          facts=BenchmarkFacts(tiny_synth, 'train'))
    data.texts.fill_keys(data.text_keys(), progress=False)
    wider = 0
    for i in range(len(episodes)):
        sample = data[i]
        assert len(sample.alone_uv) == len(sample.consistent_uv)
        assert torch.equal(sample.alone_uv[0], sample.consistent_uv[0]) or \
            episodes[i].num_turns > config.train.max_turns
        wider += any(len(a) > len(c)
                     for a, c in zip(sample.alone_uv[1:], sample.consistent_uv[1:]))
    assert wider
    batch = collate([data[0], data[1]])
    assert batch.alone_uv.shape[:2] == batch.consistent_uv.shape[:2]


def test_posterior_target_needs_facts(tiny_synth, tmp_path):
    """Check train.target=posterior on a root without facts/ ends in one line, exit 2."""
    import shutil

    bare = tmp_path / 'bare'
    shutil.copytree(tiny_synth, bare, ignore=shutil.ignore_patterns('facts'))
    assert _train(bare, tmp_path / 'run', tmp_path / 'cache', 'train.target=posterior') == 2


def test_augment_moves_the_ground_truth_with_the_map():
    """Check the 180-degree turn and the crop keep the marked pixel under the target."""
    image = torch.zeros(3, 32, 64, dtype=torch.uint8)
    image[:, 8, 16] = 255                       # a white dot at u = 16.5/64, v = 8.5/32
    center = torch.tensor([[16.5 / 64, 8.5 / 32]])
    sigma = torch.tensor([[0.01, 0.01]])
    for seed in range(20):
        out, move = augment(image, center, np.random.default_rng(seed), (0.75, 1.0),
                            (0.9, 1.0))
        c, s = move(center), move.scale(sigma)
        assert out.shape == image.shape
        assert ((c >= 0) & (c <= 1)).all() and (s >= sigma).all()
        row, col = divmod(int(out.float().sum(0).argmax()), 64)
        assert abs(col + 0.5 - c[0, 0].item() * 64) <= 2.5
        assert abs(row + 0.5 - c[0, 1].item() * 32) <= 2.5


def test_eval_writes_predictions_metrics_and_figures(run_e, tiny_synth, tmp_path):
    """Check dialoc eval on both map styles, in single-shot mode and with another decoder."""
    cache = str(run_e.parent / 'cache')
    out = tmp_path / 'ev'
    assert main(['eval', '--checkpoint', str(run_e / 'best.pt'), '--data', str(tiny_synth),
                 '--split', 'valUnseen', '--out', str(out), '--cache', cache, '--quiet']) == 0
    predictions = json.loads((out / 'predictions.json').read_text())
    episodes = {e.episode_id: e for e in WayDataset(tiny_synth).episodes('valUnseen')}
    assert set(predictions) == set(episodes)
    assert all(len(p['turns']) == episodes[k].num_turns for k, p in predictions.items())
    metrics = json.loads((out / 'metrics.json').read_text())
    assert 'confidence' in metrics['per_turn']['by_turn'][0]
    for name in ('cmc.png', 'le_per_turn.png', 'confidence_per_turn.png'):
        assert (out / name).stat().st_size > 1000
    assert list(out.glob('qualitative_*.png'))
    occ = tmp_path / 'occ'
    assert main(['eval', '--checkpoint', str(run_e / 'best.pt'), '--data', str(tiny_synth),
                 '--split', 'valSeen', '--out', str(occ), '--map-style', 'occupancy',
                 '--mode', 'single', '--decode', 'le', '--cache', cache, '--quiet']) == 0
    single = json.loads((occ / 'metrics.json').read_text())
    assert single['map_style'] == 'occupancy' and 'per_turn' not in single
    assert metrics['decode'] == DEFAULT_DECODE and single['decode'] == 'le'


def test_eval_errors(run_e, tiny_synth, tmp_path, capsys):
    """Check a bad checkpoint and the test split fail with a message."""
    bad = tmp_path / 'x.pt'
    bad.write_text('junk')
    args = ['--data', str(tiny_synth), '--out', str(tmp_path / 'o'), '--quiet']
    assert main(['eval', '--checkpoint', str(bad), '--split', 'valSeen'] + args) == 2
    assert 'x.pt' in capsys.readouterr().err
    assert main(['eval', '--checkpoint', str(run_e / 'best.pt'), '--split', 'test',
                 '--cache', str(run_e.parent / 'cache')] + args) == 2
    assert 'ground truth' in capsys.readouterr().err


def test_tables_from_runs(run_e, tiny_synth, tmp_path):
    """Check the comparison table and the e-vs-i ablation from two trained runs."""
    run_i = tmp_path / 'i'
    lingunet = tmp_path / 'lingunet'
    cache = run_e.parent / 'cache'
    assert _train(tiny_synth, run_i, cache, 'train.epochs=2', 'model.mode=i') == 0
    assert _train(tiny_synth, lingunet, cache, 'train.epochs=1', 'model.arch=lingunet',
                  'model.mode=single') == 0
    out = tmp_path / 'tables'
    assert main(['tables', '--runs', str(run_e), str(run_i), str(lingunet), '--data',
                 str(tiny_synth), '--out', str(out), '--quiet']) == 0
    text = (out / 'tables.md').read_text()
    minutes = sum(json.loads(line)['epoch_seconds'] for line in
                  (lingunet / 'log.jsonl').read_text().splitlines()) / 60
    assert f'| single-shot | LingUNet (lingunet) | 1 | {minutes:.0f} |' in text
    assert '| chance | random node | - | - |' in text
    assert 'DiaLoc-e (e)' in text and 'DiaLoc-i (i)' in text and 'random node' in text
    ablation = text.split('## Ablation: e vs i')[1].split('##')[0]
    assert 'DiaLoc-i (i)' in ablation and '| model.mode | model | epochs |' in ablation
    assert (run_e / 'eval' / 'valUnseen_multi_floorplan' / 'metrics.json').is_file()
    paired = text.split('## Paired differences against LingUNet (lingunet)')[1].split('##')[0]
    assert '| DiaLoc-e (e) |' in paired and '| DiaLoc-i (i) |' in paired
    against_e = text.split('## Paired differences against DiaLoc-e (e)')[1].split('##')[0]
    assert '| DiaLoc-i (i) |' in against_e and '| DiaLoc-e (e) |' not in against_e
    entries = {Path(e['run']).name: e for e in json.loads((out / 'tables.json').read_text())}
    assert 'paired' not in entries['lingunet'] and 'paired_dialoc' not in entries['e']
    assert entries['i']['paired_dialoc']['valUnseen']['acc_pct']['5']['mean'] == pytest.approx(
        entries['i']['valUnseen']['acc_pct']['5'] - entries['e']['valUnseen']['acc_pct']['5'],
        abs=1e-3)
    for split in ('valSeen', 'valUnseen'):
        diff = entries['e']['paired'][split]
        assert diff['le_m']['mean'] == pytest.approx(
            entries['e'][split]['le_m'] - entries['lingunet'][split]['le_m'], abs=1e-3)
        assert diff['le_m']['low'] <= diff['le_m']['mean'] <= diff['le_m']['high']
    (run_e / 'eval' / 'valUnseen_multi_floorplan' / 'metrics.json').write_text('{"final": ')
    (lingunet / 'eval' / 'valSeen_single_floorplan' / 'predictions.json').unlink()
    assert main(['tables', '--runs', str(run_e), str(run_i), str(lingunet), '--data',
                 str(tiny_synth), '--out', str(out), '--quiet']) == 0      # stale caches redone
    assert (out / 'tables.md').read_text() == text
    assert main(['tables', '--runs', str(run_e), '--data', str(tiny_synth), '--out',
                 str(tmp_path / 'acc5'), '--decode', 'acc5', '--quiet']) == 0
    assert '## Comparison (floor given, decoded by acc5)' in (tmp_path / 'acc5' / 'tables.md'
                                                              ).read_text()
    decoded = json.loads((run_e / 'eval' / 'valUnseen_multi_floorplan_acc5' / 'metrics.json'
                          ).read_text())
    assert decoded['decode'] == 'acc5'


def test_train_seconds_sums_every_logged_epoch(tmp_path):
    """Sum the epochs of a resumed log, skip records without a time; name a corrupt line."""
    from dialoc_ros.model.tables import train_seconds

    assert train_seconds(tmp_path) is None
    log = tmp_path / 'log.jsonl'
    log.write_text('{"epoch": 1, "epoch_seconds": 30.5}\n\n{"epoch": 2}\n'
                   '{"epoch": 2, "epoch_seconds": 12.0}\n')
    assert train_seconds(tmp_path) == 42.5
    log.write_text('{"epoch": 1}\n')
    assert train_seconds(tmp_path) is None
    log.write_text('{"epoch": 1, "epoch_seconds": 30.5}\n{"epoch": 2, "epo\n')
    with pytest.raises(ValueError, match=r'log\.jsonl:2: not a JSON record'):
        train_seconds(tmp_path)


def test_encoder_lr_scale_zero_keeps_the_loaded_vit(run_e, tiny_synth, tmp_path):
    """Check train.encoder_lr_scale: at 0 the loaded ViT leaves training as it came."""
    source = build_model(preset('test').model)
    weights = tmp_path / 'vit.pt'
    torch.save(source.vit.state_dict(), weights)
    out = tmp_path / 'frozen'
    assert _train(tiny_synth, out, run_e.parent / 'cache', f'model.vit_weights={weights}',
                  'train.encoder_lr_scale=0') == 0
    model, _, _ = checkpoint.load(out / 'best.pt')
    for key, value in model.vit.state_dict().items():
        assert torch.equal(value, source.vit.state_dict()[key]), key
    with pytest.raises(ValueError, match='encoder_lr_scale'):
        override(preset('test'), ['train.encoder_lr_scale=2'])


@pytest.mark.parametrize('arch', ['dialoc', 'lingunet'])
def test_param_groups_follow_encoder_lr_scale(arch):
    """Check the optimiser groups: one at 1, the encoder slower at 0.2, frozen at 0."""
    from dialoc_ros.model.train import param_groups

    config = override(preset('test'), [f'model.arch={arch}']).model
    for scale in (1.0, 0.2, 0.0):
        model = build_model(config)
        encoder = {id(p) for p in model.map_encoder().parameters()}
        trainable = {id(p) for p in model.parameters() if p.requires_grad}
        groups = param_groups(model, 1e-3, scale)
        grouped = [{id(p) for p in g['params']} for g in groups]
        if scale == 1.0:
            assert grouped == [trainable] and 'lr' not in groups[0]
        elif scale == 0.2:
            assert grouped == [trainable - encoder, encoder]
            assert groups[1]['lr'] == pytest.approx(2e-4) and 'lr' not in groups[0]
        else:
            assert grouped == [trainable - encoder] and encoder
            assert not any(p.requires_grad for p in model.map_encoder().parameters())
    # The frozen encoder gets no gradients from a training step; the rest still does.
    maps = torch.rand(2, 3, *model.input_hw)
    texts, masks = torch.randn(2, 2, 4, config.text_dim), torch.ones(2, 2, 4, dtype=torch.bool)
    model(maps, texts, masks).logsumexp((-2, -1)).sum().backward()
    assert all(p.grad is None for p in model.map_encoder().parameters())
    assert all(p.grad is not None for g in groups for p in g['params'])


def test_bf16_autocast_only_where_the_cpu_has_bf16(monkeypatch, capsys):
    """Check ``bf16_autocast``: off unless wanted, and fp32 with a note on a CPU without bf16."""
    from dialoc_ros.model import base

    base._warn_no_bf16.cache_clear()
    cpu, cuda = torch.device('cpu'), torch.device('cuda')
    cases = [(False, True, cpu, False), (True, True, cpu, True), (True, False, cpu, False),
             (True, True, cuda, False)]
    for wanted, native, device, expected in cases:
        monkeypatch.setattr(base, 'cpu_has_bf16', lambda native=native: native)
        with base.bf16_autocast(wanted, device):
            assert torch.is_autocast_enabled('cpu') == expected, (wanted, native, device)
    assert capsys.readouterr().err.count('no native bf16') == 1
    monkeypatch.undo()
    assert isinstance(base.cpu_has_bf16(), bool)


def test_budget_counts_pretraining(tmp_path):
    """Check the budget cell adds the pre-training minutes from ``dialoc pretrain``'s summary."""
    from dialoc_ros.model.tables import _budget, pretraining

    config = preset('test')
    assert pretraining(config) is None and _budget(config, 120.0) == ['1', '2']
    weights = tmp_path / 'pre' / 'vit.pt'
    weights.parent.mkdir()
    weights.write_bytes(b'')
    pre = override(config, [f'model.vit_weights={weights}'])
    assert pretraining(pre) == {'weights': str(weights), 'seconds': None}
    assert _budget(pre, 120.0) == ['1', '2 + pre-trained']
    (weights.parent / 'summary.json').write_text('{"seconds": 600.0}')
    assert pretraining(pre) == {'weights': str(weights), 'seconds': 600.0}
    assert _budget(pre, 120.0) == ['1', '2 + 10 pre-training']


@pytest.mark.parametrize('sets', [[], ['train.encoder_lr_scale=0']], ids=['full', 'frozen'])
def test_torchrun_two_processes(tiny_synth, tmp_path, sets):
    """Check DistributedDataParallel training on 2 CPU processes (gloo) with torchrun."""
    out = tmp_path / 'ddp'
    env = {**os.environ, 'OMP_NUM_THREADS': '1'}
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node',
           '2', '-m', 'dialoc_ros.cli', 'train', '--preset', 'test', '--data', str(tiny_synth),
           '--out', str(out), '--cache', str(tmp_path / 'cache'), '--quiet', '--device', 'cpu',
           '--set', 'train.epochs=1'] + [a for s in sets for a in ('--set', s)]
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / 'train_summary.json').read_text())
    assert summary['world_size'] == 2
    checkpoint.load(out / 'best.pt')


def test_floor_loss_follows_the_share_of_the_consistent_waypoints():
    """Check L_floor: low when the given floor's log mass leads as its share says, else high."""
    from dialoc_ros.model.losses import floor_loss

    shape = (1, 2, 4, 4)
    flat = torch.zeros(shape)
    high = torch.full(shape, 3.0)          # evidence level 3 everywhere: log Z = 3 per turn
    share = torch.tensor([[1.0, 1.0]])
    turns = torch.tensor([2])
    right = floor_loss(flat + high, high, flat, flat, share, turns)
    wrong = floor_loss(flat, flat, flat + high, high, share, turns)
    assert float(right) < 0.05 < 2.5 < float(wrong)
    # an even split wants equal mass; a turn past num_turns or a NaN share counts for nothing
    assert float(floor_loss(flat, flat, flat, flat, torch.tensor([[0.5, 0.5]]), turns)) == \
        pytest.approx(float(np.log(2)), abs=1e-5)
    skipped = floor_loss(flat + high, high, flat, flat, torch.tensor([[1.0, float('nan')]]),
                         torch.tensor([1]))
    assert float(skipped) == pytest.approx(float(np.log1p(np.exp(-3.0))), abs=1e-5)


def test_floor_loss_reads_the_dialog_on_another_floor_of_the_building(text_encoder, tmp_path):
    """Check train.floor_weight: samples of several floors draw one, training logs train_floor."""
    from dataclasses import replace

    from dialoc_ros.data.facts import BenchmarkFacts
    from dialoc_ros.data.synth.generate import generate, PRESETS

    tiny_synth = tmp_path / 'two_floors'
    generate(tiny_synth, seed=1, progress=False,
             config=replace(PRESETS['tiny'], train_buildings=2, two_floor_share=1.0))
    config = override(preset('test'), ['train.floor_weight=1.0', 'train.target=posterior'])
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('train')
    data = EpisodeDataset(dataset, episodes, config, TextCache(text_encoder),
                          MapStore(dataset, (64, 64)), 'floorplan', 'turns',
                          facts=BenchmarkFacts(tiny_synth, 'train'))
    data.texts.fill_keys(data.text_keys(), progress=False)
    several = 0
    for i, e in enumerate(episodes):
        sample = data[i]
        if len(dataset.floors(e.scan)) < 2:
            assert sample.other_map_id == -1 and sample.floor_share is None
            continue
        several += 1
        scan, floor, _ = data.maps.key_of(sample.other_map_id)
        assert scan == e.scan and floor != e.final.floor
        assert len(sample.floor_share) == len(sample.texts)
        kept = sample.floor_share[torch.isfinite(sample.floor_share)]
        assert ((kept >= 0) & (kept <= 1)).all() and kept[-1] > 0, 'the observer is there'
    assert several, 'the tiny benchmark has buildings of two floors'
    bayes = ('model.accumulate=bayes', 'model.motion_kernel=3', 'train.target=posterior',
             'train.beta=0', 'train.encoder_lr_scale=0', 'train.augment=false')
    out = tmp_path / 'floor'
    assert _train(tiny_synth, out, tmp_path / 'cache', *bayes, 'train.floor_weight=1.0') == 0
    log = [json.loads(x) for x in (out / 'log.jsonl').read_text().splitlines()]
    assert log[-1]['train_floor'] > 0 and log[-1]['train_loss'] > log[-1]['train_ms']
    assert _train(tiny_synth, tmp_path / 'plain', tmp_path / 'cache', 'train.target=posterior',
                  'train.floor_weight=1.0') == 2
